"""The mapping step's CPU kernels: project a frame, fuse it, mark the near floor, crop the maps.

:mod:`sea_torchrl.mapping.projection` does each step with batched torch ops on any device. On a CPU those
ops are bound by dispatch and memory traffic: projecting a frame makes about twenty passes over
``(N, h', w)`` float and bool images (levels, keys, cells, the repeat masks), fusing makes several over the
listed cells, and every crop is a gather. These kernels make one pass per stage, parallel over envs (each
env owns its window, its maps and its part of the lists, so threads never write the same memory), and
compute the same float32 arithmetic as the torch ops, with the fused multiply-adds of ``torch.addcmul``
(:func:`~sea_torchrl.kernel_math.fma32`): the same cells, keys, labels and lists, bit for bit (tested).

Compiled by numba (``cache=True``: once per machine, a few seconds) and run on numba's OpenMP threads,
which are torch's (:func:`~sea_torchrl.backend.kernel_threads`).
"""

from __future__ import annotations

import numba
import numpy as np

from sea_torchrl.kernel_math import fma32, quotient
from sea_torchrl.mapping.projection import _CLASS_BITS, _CLASS_MASK, _OBSTACLE_KEY, HEIGHT_LEVELS


@numba.njit(parallel=True, cache=True, nogil=True)
def project_pixels(
    depth, semantic, first_row, level_per_metre, camera_level, max_depth, nudge, start, step_col, step_row,
    size, cells, keys,
):  # pragma: no cover - compiled; tested through project_frame against the torch path
    """List the window cells a frame observes and the key of each, as ``project_frame``'s torch ops do.

    Args:
        depth: (n, h, w) float32 metres of forward distance; rows ``first_row`` on are projected.
        semantic: (n, h, w) uint8 classes.
        first_row: the first image row that can keep a point.
        level_per_metre: (h - first_row,) float32 height levels per metre of depth of each projected row.
        camera_level, max_depth, nudge: float32, the camera's height level, the range (m), and the push
            along the ray (m, ``SURFACE_NUDGE_CELLS`` cells).
        start: (n, 2) float32 agent position in window cells ``(col, row)``.
        step_col, step_row: (n, w) float32 window cells per metre of depth along each column's ray.
        size: S, the window side in cells.
        cells: (n * (h - first_row) * w,) int64 out, the listed cells ``i * S * S + row * S + col``.
        keys: the same length, int16 out, each listed cell's key (its top-most point).

    Returns:
        K, the number of listed cells (the first K entries of ``cells`` and ``keys``).
    """
    n, h, w = depth.shape
    rows = h - first_row
    pixels, window = rows * w, size * size
    zero, top = np.float32(0.0), np.float32(2 * HEIGHT_LEVELS)
    # Per pixel: window cell and key, both 0 where dropped (no kept point reaches window cell 0), and
    # whether it is listed. The loops over image rows are branch-free so that the compiler vectorises them;
    # only the scatter into the window and the compaction are scalar.
    cell = np.empty((n, rows, w), np.int32)
    key = np.empty((n, rows, w), np.int16)
    new = np.empty((n, rows, w), np.uint8)
    order = np.empty((n, pixels + 1), np.int32)  # each env's listed pixels (+1: a branch-free compaction)
    scratch = np.empty((n, window), np.int16)  # each env's window of keys, cleared where a point lands
    listed = np.zeros(n + 1, np.int64)  # then the offset of each env's part of the lists
    for i in numba.prange(n):
        col0, row0, gain_col, gain_row = start[i, 0], start[i, 1], step_col[i], step_row[i]
        for r in range(rows):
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
                k_row[c] = ((np.int16(level) << _CLASS_BITS) + s_row[c]) * keep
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
            keys[o + j] = win[k]
    return listed[n]


@numba.njit(parallel=True, cache=True, nogil=True)
def fuse_cells(
    cells, keys, corner, size, height, width, labels, obstacle, explored, target, before, after,
):  # pragma: no cover - compiled; tested through fuse_window against the torch path
    """Write a frame's listed cells into the full maps, as ``fuse_window``'s torch ops do.

    Args:
        cells: (K,) int64 listed window cells ``i * S * S + row * S + col``, env by env (env order).
        keys: (K,) int16 their keys.
        corner: (n, 2) int64 map cell of each env's window cell (0, 0).
        size: S, the window side.
        height, width: the maps' H and W.
        labels: (n * H * W,) uint8, obstacle and explored (n * H * W,) bool: the flat maps, updated in place.
        target, before, after: (K,) int64, uint8, uint8 out: the map cells written (window cells off the map
            skipped, order kept) and their labels before and after.

    Returns:
        The number of map cells written (the first entries of ``target``, ``before``, ``after``), or -1 if
        ``cells`` are not in env order (nothing is written then).
    """
    n = corner.shape[0]
    window = size * size
    bounds = np.searchsorted(cells, np.arange(n + 1) * window)  # each env's run of cells
    if bounds[0] != 0 or bounds[n] != cells.shape[0]:
        return -1
    mapped = np.empty(cells.shape[0], np.int64)  # map cell of each listed cell, -1 off the map
    written = np.zeros(n + 1, np.int64)
    misplaced = np.zeros(n, np.bool_)
    for i in numba.prange(n):
        count, bad, row0, col0 = 0, False, corner[i, 0], corner[i, 1]
        for j in range(bounds[i], bounds[i + 1]):  # branch-free
            local = cells[j] - i * window
            bad |= (local < 0) | (local >= window)  # runs found by bisection hold one env only if ordered
            row = quotient(local, size)
            col = col0 + local - row * size
            row += row0
            inside = (row >= 0) & (row < height) & (col >= 0) & (col < width)
            mapped[j] = ((i * height + row) * width + col + 1) * inside - 1
            count += inside
        written[i + 1] = count
        misplaced[i] = bad
    if misplaced.any():
        return -1
    for i in range(n):
        written[i + 1] += written[i]
    for i in numba.prange(n):
        # Every label before any write: a cell listed twice reads the same label both times.
        o = written[i]
        for j in range(bounds[i], bounds[i + 1]):
            t = mapped[j]
            if t >= 0:
                label = np.uint8(keys[j] & _CLASS_MASK)
                target[o] = t
                before[o] = labels[t]
                after[o] = before[o] if label == 0 else label  # void keeps the class
                o += 1
        o = written[i]
        for j in range(bounds[i], bounds[i + 1]):
            t = mapped[j]
            if t >= 0:
                explored[t] = True
                obstacle[t] |= keys[j] >= _OBSTACLE_KEY
                labels[t] = after[o]
                o += 1
    return written[n]


@numba.njit(parallel=True, cache=True, nogil=True)
def mark_floor_samples(
    bottom, reach, forward, left, cos, sin, position, origin, resolution, agent, envs, explored,
):  # pragma: no cover - compiled; tested through mark_near_floor against the torch path
    """Mark explored the free floor samples of each kept column, as ``near_floor_cells`` and the torch
    marking compute them.

    Args:
        bottom: (n, w') float32 forward metres of each kept column's lowest pixel, 0 = no return.
        reach: float32 metres of forward distance covered.
        forward: (K,) float32 forward metres of each sample; left: (w',) float32 left slope of each column.
        cos, sin: (n,) float32 of each heading; position: (n, 2) float32 world ``x, y``; origin: (n, 2)
            float32 world ``x, y`` of each map's corner; resolution: float32 metres per cell.
        agent: (n, 2) int64 map cell of each agent, clamped onto the map: marked where some sample is not.
        envs: (n,) int64 distinct maps of the envs in ``explored``.
        explored: (E, F, F) bool, updated in place.
    """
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


@numba.njit(parallel=True, cache=True, nogil=True)
def crop_windows(grid, corner, out):  # pragma: no cover - compiled; tested through crop_at
    """``out[i] = grid[i, r:r + R, c:c + C]`` with ``(r, c) = corner[i]``: (n, H, W) -> (n, R, C).

    Returns:
        Whether every crop lies on its grid; if one does not, nothing is written (the caller gathers).
    """
    n, rows, cols = out.shape
    for i in range(n):
        r, c = corner[i, 0], corner[i, 1]
        if r < 0 or c < 0 or r + rows > grid.shape[1] or c + cols > grid.shape[2]:
            return False
    for i in numba.prange(n):
        for r in range(rows):
            # Row views indexed by the loop counter: the copy compiles to vector moves.
            src, dst = grid[i, corner[i, 0] + r, corner[i, 1]:], out[i, r]
            for c in range(cols):
                dst[c] = src[c]
    return True
