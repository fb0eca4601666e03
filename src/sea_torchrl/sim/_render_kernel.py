"""The ray caster's CPU kernel: one compiled loop per image column, front to back, stopping when covered.

:func:`render_kernel` is the twin of :meth:`RayCaster._render_torch <sea_torchrl.sim.render.RayCaster>`
(``sim.render`` in :data:`sea_torchrl.twins.TWINS`): the same arguments, the same images bit for bit, from
the same float32 arithmetic. Where the torch ops touch every sample of every column and every pixel several
times, this loop works the way a voxel-space renderer does: march a column's samples front to back, keep
``y``, the highest row covered so far (rows covered by the first samples always form a suffix ``[y, h)`` of
the column), fill the rows ``[q_k, y)`` that sample ``k`` newly covers, and stop once the column is
settled: covered to its top row, or left only with ceiling rows whose ceiling point the march has passed.
Each pixel is written once. ``docs/rendering.md`` has the derivation and the timings.

Compiled by numba (``cache=True``: once per machine, a few seconds) and run in parallel over columns on
numba's OpenMP threads, which are torch's (:func:`~sea_torchrl.backend.kernel_threads`).
"""

from __future__ import annotations

from typing import NamedTuple

import numba
import numpy as np
import torch

from sea_torchrl.backend import kernel_threads
from sea_torchrl.categories import CEILING
from sea_torchrl.kernel_math import fma32
from sea_torchrl.sim._render_tables import DECOR_FLAG, HEIGHT_TOLERANCE, CameraTables, SceneGrids

# numba freezes DECOR_FLAG and CEILING into the compiled code; its cache is keyed on this file only, so a
# change to either constant needs the cache cleared (neither is meant to change).


class _RenderArrays(NamedTuple):
    """The arrays of one call of :func:`_render_columns` (n envs, h x w images, K samples per column; the
    grids are :class:`SceneGrids`, the per-column and per-row tables :class:`CameraTables`)."""

    cells: np.ndarray  # (P*(H+2)*(W+2),) float32: the packed bordered grids
    codes: np.ndarray  # the same memory as int32 (the class code is the low byte)
    decor_id: np.ndarray  # (P*(H+2)*(W+2),) int32: row of ``decor`` of each decorated cell
    decor: np.ndarray  # (D, 3) float32: bottom (m), top (m) and class of each decoration
    start_row: np.ndarray  # (n,) float32: the camera's row in its bordered grid, cells
    start_col: np.ndarray  # (n,) float32: its column
    sin_phi: np.ndarray  # (n, w) float32: sine of each column's world angle
    cos_phi: np.ndarray  # (n, w) float32: its cosine
    scene_base: np.ndarray  # (n,) int64: offset of the env's bordered scene in ``cells``
    ceiling_depth: np.ndarray  # (n, ceiling_rows) float32: forward metres to the ceiling plane per row
    sample_cells: np.ndarray  # (w, K+1) float32: each sample's distance in cells (CameraTables.by_column[0])
    row_gain: np.ndarray  # (w, K+1) float32: rows per metre of height (by_column[1])
    front: np.ndarray  # (w, K+1) float32: forward metres to each sample's near edge (by_column[2])
    in_range: np.ndarray  # (w,) int64: samples within each column's range
    ceil_gain: np.ndarray  # (w,) float32: samples per forward metre
    up: np.ndarray  # (h,) float32: each row's rise per forward metre
    inv_up_low: np.ndarray  # (h - low_start,) float32: 1 / up of the rows below the horizon
    depth: np.ndarray  # (n, h, w) float32, C-contiguous, written
    labels: np.ndarray  # (n, h, w) uint8, C-contiguous, written


class _RenderScalars(NamedTuple):
    """The scalars of one call of :func:`_render_columns`."""

    grid_rows: int  # H+2, rows of a bordered grid
    grid_cols: int  # W+2
    low_start: int  # first image row below the horizon
    ceiling_rows: int  # top image rows whose ceiling can lie within range
    row_shift: np.float32  # cy + 0.5
    mount: np.float32  # camera height, metres
    tolerance: np.float32  # HEIGHT_TOLERANCE


def render_kernel(
    caster, tables: CameraTables, grids: SceneGrids, scenes, scene_idx: torch.Tensor, pose: torch.Tensor,
    depth: torch.Tensor, semantic: torch.Tensor,
) -> None:
    """Render every env with the compiled column loop (CPU) into ``depth`` (n, h, w) float32 and
    ``semantic`` (n, h, w) uint8, both contiguous; the arguments of ``RayCaster._render_torch``, after the
    caster (a :class:`~sea_torchrl.sim.render.RayCaster`) and with its ``scenes`` (a
    :class:`~sea_torchrl.sim.scene.SceneTensors`)."""
    hp, wp = grids.shape
    phi = pose[:, 2:3] + tables.column_angle
    start = pose[:, :2] / caster.resolution + 1.0
    rise = scenes.wall_height[scene_idx] - caster.camera.mount_height
    # Forward distance to the ceiling plane of each ceiling row, as the torch ops divide it (once per call,
    # not once per pixel in the loop).
    ceiling_depth = rise[:, None] / tables.up[: grids.ceiling_rows]
    arrays = _RenderArrays(
        cells=grids.cells.numpy(), codes=grids.cells.view(torch.int32).numpy(),
        decor_id=grids.decor_id.numpy(), decor=grids.decor.numpy(),
        start_row=start[:, 1].numpy(), start_col=start[:, 0].numpy(),
        sin_phi=torch.sin(phi).numpy(), cos_phi=torch.cos(phi).numpy(),
        scene_base=(scene_idx * (hp * wp)).numpy(), ceiling_depth=ceiling_depth.numpy(),
        sample_cells=tables.by_column[0].numpy(), row_gain=tables.by_column[1].numpy(),
        front=tables.by_column[2].numpy(), in_range=tables.in_range.numpy(),
        ceil_gain=tables.ceil_gain[0, 0].numpy(), up=tables.up.numpy(),
        inv_up_low=tables.inv_up[:, 0].numpy(),
        depth=depth.numpy(), labels=semantic.numpy(),
    )
    scalars = _RenderScalars(
        grid_rows=hp, grid_cols=wp, low_start=caster.camera.image_height - tables.inv_up.shape[0],
        ceiling_rows=grids.ceiling_rows, row_shift=np.float32(tables.row_shift),
        mount=np.float32(caster.camera.mount_height), tolerance=np.float32(HEIGHT_TOLERANCE),
    )
    kernel_threads()
    _render_columns(arrays, scalars)


@numba.njit(parallel=True, cache=True, nogil=True)
def _render_columns(a, p):  # pragma: no cover - compiled; tested against the torch ops (TWINS: sim.render)
    """Depth and labels of every pixel of the :class:`_RenderArrays` ``a`` (scalars ``p``, a
    :class:`_RenderScalars`), into ``a.depth`` and ``a.labels``.

    The pixels are written through flat views with unsigned indices: numba then drops the negative-index
    wraparound and the stride multiply of every access (7-14 % of the render at N = 64).
    """
    cells, codes, decor_id, decor = a.cells, a.codes, a.decor_id, a.decor
    start_row, start_col, sin_phi, cos_phi = a.start_row, a.start_col, a.sin_phi, a.cos_phi
    scene_base, ceiling_depth, sample_cells, row_gain, front = (
        a.scene_base, a.ceiling_depth, a.sample_cells, a.row_gain, a.front)
    in_range, ceil_gain, up, inv_up_low, depth, labels = (
        a.in_range, a.ceil_gain, a.up, a.inv_up_low, a.depth, a.labels)
    grid_rows, grid_cols, low_start, ceiling_rows = p.grid_rows, p.grid_cols, p.low_start, p.ceiling_rows
    row_shift, mount, tolerance = p.row_shift, p.mount, p.tolerance
    n, h, w = depth.shape
    depth_flat, labels_flat = depth.reshape(n * h * w), labels.reshape(n * h * w)
    row_step = np.uint64(w)
    f_h = np.float32(h)
    zero = np.float32(0.0)
    half = np.float32(-0.5)
    max_row = np.float32(grid_rows - 1)
    max_col = np.float32(grid_cols - 1)
    for t in numba.prange(n * w):
        i = t // w
        c = t - i * w
        s, co = sin_phi[i, c], cos_phi[i, c]
        r0, c0, base = start_row[i], start_col[i], scene_base[i]
        gain = ceil_gain[c]
        ray = (r0, c0, s, co, base, grid_cols, max_row, max_col)
        pixel = np.uint64(i * h * w + c)  # flat index of the column's top pixel
        cells_k, gain_k, front_k = sample_cells[c], row_gain[c], front[c]
        ceiling = ceiling_depth[i]
        y = h  # rows [y, h) are covered
        # Ceiling sample of row y - 1, once y is a ceiling row: every uncovered row then sees the ceiling
        # (if over an interior cell) as soon as the march passes it, whatever lies behind (one check).
        j_low = np.int64(2**62)
        if y <= ceiling_rows:
            j_low = _ceiling_sample(ceiling[y - 1], gain, half)
        settled = False
        previous = zero
        k_end = in_range[c]
        k = 0
        while k < k_end and y > 0:
            if not settled and j_low < k:
                settled = True
                interior = True
                for r in range(y):
                    if not _sees_ceiling(k, ceiling[r], gain, half, ray, cells_k, codes):
                        interior = False
                        break
                if interior:
                    for r in range(y):
                        at = pixel + np.uint64(r) * row_step
                        depth_flat[at] = ceiling[r]
                        labels_flat[at] = CEILING
                    y = 0
                    break
            cell = _cell(k, ray, cells_k)
            rel = cells[np.uint64(cell)]
            q = min(max(fma32(rel, gain_k[np.uint64(k)], row_shift), zero), f_h)
            top_row = np.int64(q)
            if top_row < y:
                # Entered through the near face when higher than the sample before, else onto its top.
                face = front_k[np.uint64(k)] if k == 0 or rel - previous > tolerance else zero
                code = np.int64(codes[np.uint64(cell)] & 255)
                for r in range(top_row, y):
                    at = pixel + np.uint64(r) * row_step
                    d = face
                    if r >= low_start:
                        d = max(d, rel * inv_up_low[np.uint64(r - low_start)])
                    label = code
                    if r < ceiling_rows and _sees_ceiling(k, ceiling[r], gain, half, ray, cells_k,
                                                          codes):
                        depth_flat[at] = ceiling[r]
                        labels_flat[at] = CEILING
                        continue
                    if label >= DECOR_FLAG:
                        row = decor_id[cell]
                        z = d * up[r] + mount
                        in_band = decor[row, 0] <= z <= decor[row, 1]
                        label = np.int64(decor[row, 2]) if in_band else label - DECOR_FLAG
                    depth_flat[at] = d
                    labels_flat[at] = label
                y = top_row
                if 0 < y <= ceiling_rows:
                    j_low = _ceiling_sample(ceiling[y - 1], gain, half)
            previous = rel
            k += 1
        for r in range(y):  # never hit within range: nothing, or the ceiling
            at = pixel + np.uint64(r) * row_step
            depth_flat[at] = zero
            labels_flat[at] = 0
            if r < ceiling_rows and _sees_ceiling(k_end, ceiling[r], gain, half, ray, cells_k,
                                                  codes):
                depth_flat[at] = ceiling[r]
                labels_flat[at] = CEILING


@numba.njit(cache=True, inline="always")
def _ceiling_sample(ceiling, gain, half):
    """Index of the first sample whose centre lies at or past the ceiling point of a row (``ceiling`` m
    ahead)."""
    return max(np.int64(np.ceil(fma32(ceiling, gain, half))), np.int64(0))


@numba.njit(cache=True, inline="always")
def _sees_ceiling(hit, ceiling, gain, half, ray, cells_k, codes):
    """Whether a row of a column (``cells_k`` its samples' distances) meets the ceiling plane ``ceiling`` m
    ahead, before its hit sample ``hit`` and over an interior cell (class code not 0): the torch path's
    test."""
    j = _ceiling_sample(ceiling, gain, half)
    return j < hit and codes[np.uint64(_cell(j, ray, cells_k))] & 255 != 0


@numba.njit(cache=True, inline="always")
def _cell(k, ray, cells_k):
    """Flat index in the bordered grids of sample ``k`` of a column (``cells_k`` (K+1,) float32 its
    samples' distances in cells, ``sample_cells[c]``): the same float32 steps as
    ``RayCaster._sample_columns`` (grid coordinates clamped onto the border ring, then truncated)."""
    r0, c0, s, co, base, grid_cols, max_row, max_col = ray
    zero = np.float32(0.0)
    dk = cells_k[np.uint64(k)]
    gr = min(max(fma32(dk, s, r0), zero), max_row)
    gc = min(max(fma32(dk, co, c0), zero), max_col)
    return base + np.int64(gr) * grid_cols + np.int64(gc)
