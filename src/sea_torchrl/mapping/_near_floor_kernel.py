""":func:`~sea_torchrl.mapping.near_floor.mark_near_floor`'s CPU kernel: each kept column's free floor samples
marked explored in one loop, as the torch ops mark them (same maps, bit for bit; ``tests/test_twins.py``).

:func:`mark_near_floor_kernel` is the kernel twin of the torch body; it takes ``mark_near_floor``'s checked
arguments and runs the compiled :func:`_mark_floor_samples` on one bundle of arrays, parallel over envs.
"""

from __future__ import annotations

from typing import NamedTuple

import numba
import numpy as np
import torch

from sea_torchrl.backend import kernel_threads
from sea_torchrl.camera import Camera
from sea_torchrl.geometry import world_to_cell
from sea_torchrl.mapping._rays import near_floor_rays


class _FloorArrays(NamedTuple):
    """What :func:`_mark_floor_samples` reads and writes.

    Attributes:
        bottom: (n, w') float32 forward metres of each kept column's lowest pixel, 0 = no return.
        reach: float32 metres of forward distance covered.
        forward: (K,) float32 forward metres of each sample; left: (w',) float32 left slope of each column.
        cos, sin: (n,) float32 of each heading; position: (n, 2) float32 world ``x, y``; origin: (n, 2)
            float32 world ``x, y`` of each map's corner; resolution: float32 metres per cell.
        agent: (n, 2) int64 map cell of each agent, clamped onto the map: marked where some sample is not.
        envs: (n,) int64 distinct maps of the envs in ``explored``.
        explored: (E, F, F) bool, updated in place.
    """

    bottom: np.ndarray
    reach: np.float32
    forward: np.ndarray
    left: np.ndarray
    cos: np.ndarray
    sin: np.ndarray
    position: np.ndarray
    origin: np.ndarray
    resolution: np.float32
    agent: np.ndarray
    envs: np.ndarray
    explored: np.ndarray


def mark_near_floor_kernel(
    full_explored: torch.Tensor, depth: torch.Tensor, pose: torch.Tensor, camera: Camera, resolution: float,
    origin: torch.Tensor, reach: float, envs: torch.Tensor,
) -> None:
    """``mark_near_floor`` by the compiled loop: its arguments, checked, with ``envs`` given, on a CPU."""
    f = full_explored.shape[-1]
    agent = world_to_cell(pose[:, :2] - origin, resolution).clamp(0, f - 1)  # where missed samples go
    left, bottom, forward = near_floor_rays(depth, camera, resolution, reach)
    pose = pose.to(torch.float32)
    kernel_threads()
    _mark_floor_samples(_FloorArrays(
        bottom.contiguous().numpy(), np.float32(reach), forward.numpy(), left.contiguous().numpy(),
        torch.cos(pose[:, 2]).numpy(), torch.sin(pose[:, 2]).numpy(), pose[:, :2].contiguous().numpy(),
        origin.to(torch.float32).contiguous().numpy(), np.float32(resolution), agent.numpy(),
        envs.contiguous().numpy(), full_explored.numpy(),
    ))


@numba.njit(parallel=True, cache=True, nogil=True)
def _mark_floor_samples(arrays: _FloorArrays) -> None:  # pragma: no cover - compiled; tested through its twin
    """Mark explored the free floor samples of each kept column, as ``near_floor_cells`` and the torch
    marking compute them."""
    # One name per field, bound before the parallel loops: numba's parallel loops lose writes to arrays read
    # through a tuple (numba issue 7135), and a tuple assignment of the fields lost them too (tested).
    bottom = arrays.bottom
    reach = arrays.reach
    forward = arrays.forward
    left = arrays.left
    cos = arrays.cos
    sin = arrays.sin
    position = arrays.position
    origin = arrays.origin
    resolution = arrays.resolution
    agent = arrays.agent
    envs = arrays.envs
    explored = arrays.explored
    n, columns = bottom.shape
    f = explored.shape[1]
    zero = np.float32(0.0)
    for i in numba.prange(n):
        px, py, ox, oy = position[i, 0], position[i, 1], origin[i, 0], origin[i, 1]
        co, si, grid = cos[i], sin[i], explored[envs[i]]
        missed = False
        for c in range(columns):
            b = bottom[i, c]
            free = min(b if b > zero else reach, reach)
            for k in range(forward.shape[0]):
                ahead = forward[k]
                lateral = left[c] * ahead
                x = (px + ahead * co) - lateral * si
                y = (py + ahead * si) + lateral * co
                row = np.int64(np.floor((y - oy) / resolution))
                col = np.int64(np.floor((x - ox) / resolution))
                if ahead < free and row >= 0 and row < f and col >= 0 and col < f:
                    grid[row, col] = True
                else:
                    missed = True
        if missed:  # the torch path writes such samples onto the agent's own cell
            grid[agent[i, 0], agent[i, 1]] = True
