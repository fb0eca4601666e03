"""The agents' motion as one compiled CPU loop: the same poses and collisions as ``motion.step_agents``.

:func:`~sea_torchrl.sim.motion.step_agents` is about twenty small torch ops over ``N`` agents (sub-step
positions, a gather of the navigable cells, a running product), each a dispatch that costs more than
its arithmetic at a few dozen agents: 0.6 ms of a 11 ms env step at N = 64. This loop does each agent's
moves in float32 with torch's rounding (every product and sum rounded on its own, as separate torch ops
round them: numba emits no fused multiply-adds here) and stops at the first blocked sub-step. The cosines
and sines of the headings stay torch's (its vectorised ``cos``/``sin`` need not round as libm's do).
"""

from __future__ import annotations

import math

import numba
import numpy as np

from sea_torchrl.sim.motion import MOVE_FORWARD, TURN_LEFT, TURN_RIGHT


@numba.njit(cache=True, nogil=True)
def step_poses(
    pose, action, cos_theta, sin_theta, navigable, scene_idx, resolution, forward_step, turn_angle, substeps,
    new_pose, collision,
):  # pragma: no cover - compiled; tested against the torch ops in tests/test_motion.py
    """Apply one action per agent, writing ``new_pose`` (N, 3) float32 and ``collision`` (N,) bool.

    Args: ``pose`` (N, 3) float32 ``x, y`` metres and ``theta`` radians; ``action`` (N,) int64;
    ``cos_theta``/``sin_theta`` (N,) float32 of the headings; ``navigable`` (P, H, W) bool;
    ``scene_idx`` (N,) int64; ``resolution``, ``forward_step``, ``turn_angle`` float32 (metres per
    cell, metres, radians); ``substeps`` the forward move's sub-step count ``k``.
    """
    n = pose.shape[0]
    _, h, w = navigable.shape
    zero = np.float32(0.0)
    k32 = np.float32(substeps)
    pi = np.float32(math.pi)
    two_pi = np.float32(2 * math.pi)
    for i in range(n):
        x, y, theta = pose[i, 0], pose[i, 1], pose[i, 2]
        a = action[i]
        forward = a == MOVE_FORWARD
        reach = 0
        if forward:
            scene = navigable[scene_idx[i]]
            while reach < substeps:
                step = forward_step * (np.float32(reach + 1) / k32)
                col = np.int64(math.floor((x + step * cos_theta[i]) / resolution))
                row = np.int64(math.floor((y + step * sin_theta[i]) / resolution))
                if not (0 <= row < h and 0 <= col < w and scene[row, col]):
                    break
                reach += 1
        dist = (forward_step * np.float32(reach)) / k32 if forward else zero
        collision[i] = forward and reach < substeps
        turn = (turn_angle if a == TURN_LEFT else zero) - (turn_angle if a == TURN_RIGHT else zero)
        new_pose[i, 0] = x + dist * cos_theta[i]
        new_pose[i, 1] = y + dist * sin_theta[i]
        new_pose[i, 2] = _remainder(theta + turn + pi, two_pi) - pi


@numba.njit(cache=True, inline="always")
def _remainder(a, b):  # pragma: no cover - compiled; tested as above
    """``torch.remainder`` of float32 ``a`` by ``b > 0``: ``fmod`` (exact), moved into ``[0, b)``."""
    mod = np.fmod(a, b)
    if mod < 0:  # torch's test, (mod != 0) and (b < 0) != (mod < 0), for b > 0
        mod += b
    return mod
