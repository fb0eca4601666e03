"""The agents' motion as one compiled CPU loop: the kernel twin of :func:`sea_torchrl.sim.motion.step_agents`.

:func:`step_agents_kernel` takes the torch body's arguments and returns its poses and collisions bit for bit
(``sim.step_agents`` in :data:`sea_torchrl.twins.TWINS`). Each agent's moves run in float32 with torch's
rounding: every product and sum rounded on its own, as separate torch ops round them (numba emits no fused
multiply-adds here), stopping at the first blocked sub-step. The cosines and sines of the headings stay
torch's (its vectorised ``cos``/``sin`` need not round as libm's do). ``docs/simulator.md`` has the timings.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numba
import numpy as np
import torch

from sea_torchrl.sim.actions import MOVE_FORWARD, TURN_LEFT, TURN_RIGHT, substep_count


class _MotionArrays(NamedTuple):
    """The arrays of one call of :func:`_step_poses` (N agents, P scenes of H x W cells)."""

    pose: np.ndarray  # (N, 3) float32: x, y metres, theta radians
    action: np.ndarray  # (N,) int64
    cos_theta: np.ndarray  # (N,) float32, torch's cosine of each heading
    sin_theta: np.ndarray  # (N,) float32, torch's sine
    navigable: np.ndarray  # (P, H, W) bool
    scene_idx: np.ndarray  # (N,) int64
    new_pose: np.ndarray  # (N, 3) float32, written
    collision: np.ndarray  # (N,) bool, written


def step_agents_kernel(
    pose: torch.Tensor, action: torch.Tensor, navigable: torch.Tensor, scene_idx: torch.Tensor,
    resolution: float, *, forward_step: float, turn_angle: float,
) -> tuple[torch.Tensor, torch.Tensor]:
    """:func:`~sea_torchrl.sim.motion.step_agents` (same arguments, CPU tensors) as one compiled loop.

    Returns:
        new pose (N, 3) float32 and collision (N,) bool.
    """
    theta = pose[:, 2]
    new_pose = torch.empty_like(pose)
    collision = torch.empty(pose.shape[0], dtype=torch.bool)
    arrays = _MotionArrays(pose.numpy(), action.numpy(), torch.cos(theta).numpy(), torch.sin(theta).numpy(),
                           navigable.numpy(), scene_idx.numpy(), new_pose.numpy(), collision.numpy())
    _step_poses(arrays, np.float32(resolution), np.float32(forward_step), np.float32(turn_angle),
                substep_count(forward_step, resolution))
    return new_pose, collision


@numba.njit(cache=True, nogil=True)
def _step_poses(a, resolution, forward_step, turn_angle, substeps):  # pragma: no cover - compiled
    """One action per agent of the :class:`_MotionArrays` ``a``, into ``a.new_pose`` and ``a.collision``;
    ``resolution``, ``forward_step``, ``turn_angle`` float32 (metres per cell, metres, radians),
    ``substeps`` the forward move's sub-step count."""
    n = a.pose.shape[0]
    _, h, w = a.navigable.shape
    zero = np.float32(0.0)
    k32 = np.float32(substeps)
    pi = np.float32(math.pi)
    two_pi = np.float32(2 * math.pi)
    for i in range(n):
        x, y, theta = a.pose[i, 0], a.pose[i, 1], a.pose[i, 2]
        act = a.action[i]
        forward = act == MOVE_FORWARD
        reach = 0
        if forward:
            scene = a.navigable[a.scene_idx[i]]
            while reach < substeps:
                step = forward_step * (np.float32(reach + 1) / k32)
                col = np.int64(math.floor((x + step * a.cos_theta[i]) / resolution))
                row = np.int64(math.floor((y + step * a.sin_theta[i]) / resolution))
                if not (0 <= row < h and 0 <= col < w and scene[row, col]):
                    break
                reach += 1
        dist = (forward_step * np.float32(reach)) / k32 if forward else zero
        a.collision[i] = forward and reach < substeps
        turn = (turn_angle if act == TURN_LEFT else zero) - (turn_angle if act == TURN_RIGHT else zero)
        a.new_pose[i, 0] = x + dist * a.cos_theta[i]
        a.new_pose[i, 1] = y + dist * a.sin_theta[i]
        a.new_pose[i, 2] = _remainder(theta + turn + pi, two_pi) - pi


@numba.njit(cache=True, inline="always")
def _remainder(a, b):  # pragma: no cover - compiled; tested as above
    """``torch.remainder`` of float32 ``a`` by ``b > 0``: ``fmod`` (exact), moved into ``[0, b)``."""
    mod = np.fmod(a, b)
    if mod < 0:  # torch's test, (mod != 0) and (b < 0) != (mod < 0), for b > 0
        mod += b
    return mod
