""":func:`~sea_torchrl.mapping.projection.project_frame`'s CPU kernel: one pass over the pixels lists the
window cells a frame observes and the key of each, as the torch ops list them (same cells, same order, same
keys, bit for bit; ``tests/test_twins.py``).

:func:`project_frame_kernel` is the kernel twin of the torch body; it takes ``project_frame``'s checked
arguments and runs the compiled :func:`_project_pixels` on one bundle of arrays, parallel over envs.
"""

from __future__ import annotations

from typing import NamedTuple

import numba
import numpy as np
import torch

from sea_torchrl.backend import kernel_threads
from sea_torchrl.camera import Camera
from sea_torchrl.kernel_math import fma32
from sea_torchrl.mapping._rays import frame_rays, view_tables
from sea_torchrl.mapping._view_quality_kernel import view_quality_row
from sea_torchrl.mapping.frame import CLASS_BITS, HEIGHT_LEVELS, FrameProjection
from sea_torchrl.mapping.view_quality import QUALITY_BITS, QUALITY_LEVELS


class _ProjectArrays(NamedTuple):
    """What :func:`_project_pixels` reads and writes.

    Attributes:
        depth: (n, h, w) float32 metres of forward distance; rows ``first_row`` on are projected.
        semantic: (n, h, w) uint8 classes.
        first_row: the first image row that can keep a point.
        level_per_metre: (h - first_row,) float32 height levels per metre of depth of each projected row.
        camera_level, max_depth, nudge: float32, the camera's height level, the range (m), and the push
            along the ray (m, ``SURFACE_NUDGE_CELLS`` cells).
        start: (n, 2) float32 agent position in window cells ``(col, row)``.
        step_col, step_row: (n, w) float32 window cells per metre of depth along each column's ray.
        size: S, the window side in cells.
        near: float32 metres, the view quality's ``near_range``; 0 = no quality.
        left, up, ray: (w,), (h,), (h, w) float32, the pixels' ray slopes and lengths (``_rays.view_tables``).
        slope_col, slope_row: float32 slope change per pixel along columns and rows (1 / fx, 1 / fy).
        rank: (n, h - first_row, w) work buffer, each pixel's rank: its key, or with quality
            ``key << 8 | quality`` (int16 without quality, int32 with: numba compiles one loop for each).
        scratch: (n, S * S) work buffer of ``rank``'s dtype, each env's window of ranks.
        cells: (n * (h - first_row) * w,) int64 out, the listed cells ``i * S * S + row * S + col``.
        keys: the same length, int16 out, each listed cell's key (its top-most point).
        quality: the same length uint8 out (empty when ``near`` is 0), each listed cell's view quality.
    """

    depth: np.ndarray
    semantic: np.ndarray
    first_row: int
    level_per_metre: np.ndarray
    camera_level: np.float32
    max_depth: np.float32
    nudge: np.float32
    start: np.ndarray
    step_col: np.ndarray
    step_row: np.ndarray
    size: int
    near: np.float32
    left: np.ndarray
    up: np.ndarray
    ray: np.ndarray
    slope_col: np.float32
    slope_row: np.float32
    rank: np.ndarray
    scratch: np.ndarray
    cells: np.ndarray
    keys: np.ndarray
    quality: np.ndarray


def project_frame_kernel(
    depth: torch.Tensor, semantic: torch.Tensor, pose: torch.Tensor, camera: Camera, resolution: float,
    origin: torch.Tensor, bands, near_range: float | None,
) -> FrameProjection:
    """``project_frame`` by the compiled loop: its arguments, checked, with ``semantic`` (N, 1, h, w) and
    ``bands`` a :class:`~sea_torchrl.mapping.projection.HeightBands`, on a CPU."""
    n, _, h, w = depth.shape
    rays = frame_rays(pose, camera, resolution, origin, bands.obstacle_low, bands.obstacle_high, depth.device)
    listed = torch.empty(n * (h - rays.first_row) * w, dtype=torch.int64)
    keys = torch.empty(listed.shape, dtype=torch.int16)
    quality = torch.empty(0 if near_range is None else listed.shape[0], dtype=torch.uint8)
    left, up, ray = view_tables(camera)
    rank = np.empty((n, h - rays.first_row, w), np.int16 if near_range is None else np.int32)
    scratch = np.empty((n, rays.size * rays.size), rank.dtype)
    kernel_threads()
    count = _project_pixels(_ProjectArrays(
        depth[:, 0].to(torch.float32).contiguous().numpy(), semantic[:, 0].contiguous().numpy(),
        rays.first_row, rays.level_per_metre.numpy(), np.float32(rays.camera_level),
        np.float32(camera.max_depth), np.float32(rays.nudge), rays.start.numpy(), rays.step_col.numpy(),
        rays.step_row.numpy(), rays.size, np.float32(near_range or 0.0), left.numpy(), up.numpy(),
        ray.numpy(), np.float32(1.0 / camera.fx), np.float32(1.0 / camera.fy), rank, scratch, listed.numpy(),
        keys.numpy(), quality.numpy(),
    ))
    corner = rays.agent_cell - rays.size // 2
    return FrameProjection(cells=listed[:count], keys=keys[:count], corner=corner, size=rays.size,
                           quality=None if near_range is None else quality[:count])


# error_model="numpy": the view quality's divisions (by numbers >= a positive floor) skip Python's
# zero-division check, a branch per division.
@numba.njit(parallel=True, cache=True, nogil=True, error_model="numpy")
def _project_pixels(arrays: _ProjectArrays) -> int:  # pragma: no cover - compiled; tested through its twin
    """List the window cells a frame observes and the key of each, as ``project_frame``'s torch ops do.

    Returns:
        K, the number of listed cells (the first K entries of ``arrays.cells`` and ``arrays.keys``).
    """
    # One name per field, bound before the parallel loops: numba's parallel loops lose writes to arrays read
    # through a tuple (numba issue 7135), and a tuple assignment of the fields lost them too (tested).
    depth = arrays.depth
    semantic = arrays.semantic
    first_row = arrays.first_row
    level_per_metre = arrays.level_per_metre
    camera_level = arrays.camera_level
    max_depth = arrays.max_depth
    nudge = arrays.nudge
    start = arrays.start
    step_col = arrays.step_col
    step_row = arrays.step_row
    size = arrays.size
    near = arrays.near
    left = arrays.left
    up = arrays.up
    ray = arrays.ray
    slope_col = arrays.slope_col
    slope_row = arrays.slope_row
    key = arrays.rank
    scratch = arrays.scratch
    cells = arrays.cells
    keys = arrays.keys
    quality = arrays.quality
    n, h, w = depth.shape
    # With the cells' view quality, a point ranks by key << QUALITY_BITS | quality: the maximum is the
    # top-most point, and among the points of its key the best view.
    rated = near > 0
    shift = np.int32(QUALITY_BITS if rated else 0)
    rows = h - first_row
    pixels, window = rows * w, size * size
    zero, top = np.float32(0.0), np.float32(2 * HEIGHT_LEVELS)
    # Per pixel: window cell and rank, both 0 where dropped (no kept point reaches window cell 0), and
    # whether it is listed. The loops over image rows are branch-free so that the compiler vectorises them;
    # only the scatter into the window and the compaction are scalar. The scratch window of ranks is
    # cleared where a point lands.
    cell = np.empty((n, rows, w), np.int32)
    new = np.empty((n, rows, w), np.uint8)
    order = np.empty((n, pixels + 1), np.int32)  # each env's listed pixels (+1: a branch-free compaction)
    pixel_quality = np.zeros((n, w), np.uint8)  # each env's current row of qualities (0 without)
    pixel_range, pixel_cos = np.empty((n, w), np.float32), np.empty((n, w), np.float32)  # its work rows
    listed = np.zeros(n + 1, np.int64)  # then the offset of each env's part of the lists
    for i in numba.prange(n):
        col0, row0, gain_col, gain_row = start[i, 0], start[i, 1], step_col[i], step_row[i]
        q_row = pixel_quality[i]
        for r in range(rows):
            if rated:
                view_quality_row(depth[i], first_row + r, left, up, ray, slope_col, slope_row, near,
                                 pixel_range[i], pixel_cos[i], q_row)
            gain = level_per_metre[r]
            d_row, s_row = depth[i, first_row + r], semantic[i, first_row + r]
            c_row, k_row = cell[i, r], key[i, r]
            for c in range(w):
                d = d_row[c]
                level = fma32(d, gain, camera_level)
                keep = (d > zero) & (d <= max_depth) & (level < top)  # False for NaN
                d = d if keep else zero  # dropped pixels compute on a harmless number
                level = max(level, np.float32(1.0)) if keep else zero  # level 0 is left for "no point"
                dist = d + nudge
                col = np.int32(np.floor(fma32(dist, gain_col[c], col0)))
                row = np.int32(np.floor(fma32(dist, gain_row[c], row0)))
                c_row[c] = (row * size + col) * keep
                k_row[c] = ((((np.int32(level) << CLASS_BITS) + s_row[c]) << shift) | q_row[c]) * keep
        # The torch path's list: a kept pixel whose left or upper neighbour lies in the same cell is a repeat.
        for r in range(rows):
            here, above, k_row, n_row = cell[i, r], cell[i, max(r - 1, 0)], key[i, r], new[i, r]
            top_row = r == 0
            n_row[0] = (k_row[0] > 0) & (top_row | (above[0] != here[0]))
            for c in range(1, w):
                k = here[c]
                n_row[c] = (k_row[c] > 0) & (here[c - 1] != k) & (top_row | (above[c] != k))
        win, flat_cell, flat_key, flat_new = scratch[i], cell[i].ravel(), key[i].ravel(), new[i].ravel()
        mine = order[i]
        for p in range(pixels):
            win[flat_cell[p]] = 0
        count = 0
        for p in range(pixels):
            k = flat_cell[p]
            win[k] = max(win[k], flat_key[p])  # the top-most point of each cell
            mine[count] = p
            count += flat_new[p]
        listed[i + 1] = count
    for i in range(n):
        listed[i + 1] += listed[i]
    for i in numba.prange(n):
        o, win, flat_cell, mine = listed[i], scratch[i], cell[i].ravel(), order[i]
        for j in range(listed[i + 1] - o):
            k = flat_cell[mine[j]]
            cells[o + j] = i * window + k
            keys[o + j] = win[k] >> shift
        if rated:
            for j in range(listed[i + 1] - o):
                quality[o + j] = win[flat_cell[mine[j]]] & QUALITY_LEVELS
    return listed[n]
