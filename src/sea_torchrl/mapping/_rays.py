"""What the torch and the kernel bodies of the projection and of the near-floor marking derive from the
camera's rays and the poses, computed once here so that both bodies start from the same float32 tables
(and neither imports its twin).

The per-camera tables are cached by the camera's fields (a mutable dataclass is unhashable); the per-frame
ones are a dozen small torch ops.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from typing import NamedTuple

import torch

from sea_torchrl.camera import Camera, pixel_ray_slopes, ray_lengths
from sea_torchrl.geometry import world_to_cell
from sea_torchrl.mapping.frame import HEIGHT_LEVELS, SURFACE_NUDGE_CELLS


class FrameRays(NamedTuple):
    """Where each column's ray runs in window cells, and each image row's height levels, for one frame.

    Attributes:
        size: S, the window side in cells (odd).
        agent_cell: (N, 2) int64 map cell ``(row, col)`` of each agent; window cell ``(S // 2, S // 2)``.
        start: (N, 2) float32 agent position in window cells ``(col, row)``, in ``[S // 2, S // 2 + 1)``.
        step_col, step_row: (N, w) float32 window cells moved per metre of depth along each column's ray.
        first_row: the first image row that can keep a point (the rows above cannot reach below
            ``obstacle_high`` within ``max_depth``).
        level_per_metre: (h - first_row,) float32 height levels per metre of depth of each row from it.
        camera_level: the camera's height level (float).
        nudge: metres, :data:`~sea_torchrl.mapping.frame.SURFACE_NUDGE_CELLS` cells.
    """

    size: int
    agent_cell: torch.Tensor
    start: torch.Tensor
    step_col: torch.Tensor
    step_row: torch.Tensor
    first_row: int
    level_per_metre: torch.Tensor
    camera_level: float
    nudge: float


def window_half(camera: Camera, resolution: float) -> int:
    """Cells from the agent's cell to the window's edge: the farthest point's reach, rounded up, plus one."""
    max_left = (camera.cx - 0.5) / camera.fx  # the outermost column's ray, through its pixel centre
    reach = camera.max_depth * math.hypot(1.0, max_left)
    return math.ceil(reach / resolution) + 1


def frame_rays(
    pose: torch.Tensor, camera: Camera, resolution: float, origin: torch.Tensor, obstacle_low: float,
    obstacle_high: float, device: torch.device,
) -> FrameRays:
    """The rays of one frame per env in window cells: ``project_frame``'s arguments, checked, in; tables out.

    Args:
        pose: (N, 3) float, ``(x, y, theta)``; origin: (N, 2) float, world ``(x, y)`` of the map's corner.
        camera, resolution: the camera and metres per cell; obstacle_low, obstacle_high: the bands, metres.
        device: where the tables go (the depth's device).
    """
    half = window_half(camera, resolution)
    left, first_row, level_per_metre, camera_level = _ray_tables(
        dataclasses.astuple(camera), obstacle_low, obstacle_high, device
    )
    pose = pose.to(device=device, dtype=torch.float32)
    offset = pose[:, :2] - origin.to(device=device, dtype=torch.float32)  # (N, 2) x, y metres from the corner
    agent_cell = world_to_cell(offset, resolution)  # (N, 2) row, col
    # Agent position in window cells (col, row), in [half, half + 1) per axis: every point lands in [0, size).
    start = offset / resolution - agent_cell.flip(-1) + half  # (N, 2)
    cos, sin = torch.cos(pose[:, 2:3]), torch.sin(pose[:, 2:3])  # (N, 1)
    # Cells moved per metre of depth along each column's ray: (forward 1, left l) rotated by theta.
    step_col = (cos - sin * left) / resolution  # (N, w)
    step_row = (sin + cos * left) / resolution
    return FrameRays(2 * half + 1, agent_cell, start, step_col, step_row, first_row, level_per_metre,
                     camera_level, SURFACE_NUDGE_CELLS * resolution)


@functools.lru_cache(maxsize=16)
def _ray_tables(
    camera_fields: tuple, obstacle_low: float, obstacle_high: float, device: torch.device
) -> tuple[torch.Tensor, int, torch.Tensor, float]:
    """What :func:`frame_rays` derives from the camera and the bands alone, built once per camera (a dozen
    small ops a frame otherwise): the columns' left slopes (w,) float32, the first image row that can keep a
    point, the height levels per metre of depth of the rows from it (h',) float32, and the camera's height
    level."""
    camera = Camera(*camera_fields)
    left, up = pixel_ray_slopes(camera, device=device)
    # Rows whose lowest reachable point (at max_depth) is not below obstacle_high keep nothing (counted on the
    # CPU: no device sync).
    lowest = camera.mount_height + camera.max_depth * pixel_ray_slopes(camera)[1].clamp(max=0.0)
    first_row = int((lowest >= obstacle_high).sum())
    # Height level (float) = (z - obstacle_low) / step + HEIGHT_LEVELS, with z = mount_height + depth * up.
    step = (obstacle_high - obstacle_low) / HEIGHT_LEVELS
    camera_level = (camera.mount_height - obstacle_low) / step + HEIGHT_LEVELS
    return left, first_row, up[first_row:] / step, camera_level


def view_tables(camera: Camera) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """What :func:`~sea_torchrl.camera.view_geometry` derives from the camera alone, as it computes it, for
    the projection kernel's view quality: each column's left slope (w,), each row's up slope (h,) and each
    pixel's ray length (h, w) (:func:`~sea_torchrl.camera.ray_lengths`), float32 on the CPU."""
    return _view_tables(dataclasses.astuple(camera))


@functools.lru_cache(maxsize=16)
def _view_tables(camera_fields: tuple) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    camera = Camera(*camera_fields)
    return (*pixel_ray_slopes(camera), ray_lengths(camera))


def near_floor_rays(
    depth: torch.Tensor, camera: Camera, resolution: float, reach: float
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """The rays ``near_floor_cells`` follows: left slope (w',) float32 of each kept column, forward metres
    (N, w') float32 of its lowest pixel (0 = no return), and forward metres (K,) float32 of each sample."""
    left, stride, forward = _near_floor_tables(dataclasses.astuple(camera), resolution, reach, depth.device)
    return left, depth[:, 0, -1, ::stride].to(torch.float32), forward


@functools.lru_cache(maxsize=16)
def _near_floor_tables(
    camera_fields: tuple, resolution: float, reach: float, device: torch.device
) -> tuple[torch.Tensor, int, torch.Tensor]:
    """What :func:`near_floor_rays` derives from the camera alone, built once per camera: the kept columns'
    left slopes (w',) float32, the column stride, and the samples' forward metres (K,) float32."""
    camera = Camera(*camera_fields)
    # Neighbouring columns' rays lie closer together than a cell over this short range: take every
    # ``stride``-th column so that neighbouring kept rays stay at most a cell apart at ``reach`` (a cell a
    # ray pair straddles is filled from the next pose).
    spacing = reach / camera.fx  # metres between neighbouring columns' rays at the far end
    stride = max(1, int(resolution / spacing))
    left = pixel_ray_slopes(camera, device=device)[0][::stride]
    k = max(1, math.ceil(reach / resolution))
    forward = (torch.arange(k, device=device, dtype=torch.float32) + 0.5) * (reach / k)
    return left, stride, forward
