"""The ray caster's CPU kernel: one compiled loop per image column, front to back, stopping when covered.

:class:`~sea_torchrl.sim.render.RayCaster` renders with vectorised torch ops on any device; on a CPU
those ops touch every sample of every column (172 per column at 5 m and 3.75 cm cells) and every pixel
several times, and the render is bound by that memory traffic. This kernel computes the same
image with the same float32 arithmetic, the way a voxel-space renderer does: march a column's samples
front to back, keep ``y``, the highest row covered so far (rows covered by the first samples always form
a suffix ``[y, h)`` of the column, see ``docs/rendering.md``), fill the rows ``[q_k, y)`` that sample
``k`` newly covers, and stop once the column is settled: covered to its top row, or left only with
ceiling rows whose ceiling point the march has passed. Indoors most columns settle at a wall or under
the ceiling before the end of their range (without the ceiling test a column marched 88 of its 172
samples on average over generated houses), and each pixel is written once.

Compiled by numba (``cache=True``: once per machine, a few seconds) and run in parallel over columns on
numba's OpenMP threads, which are torch's (:func:`~sea_torchrl.backend.kernel_threads`).
"""

from __future__ import annotations

import numba
import numpy as np

from sea_torchrl.kernel_math import fma32

#: Bit set in a cell's class code when the cell carries a wall decoration (as in ``render.DECOR_FLAG``).
_DECOR = 128
#: The ceiling's class index (``categories.CEILING``), a literal so that the kernel compiles standalone.
_CEILING = 17


@numba.njit(parallel=True, cache=True, nogil=True)
def render_columns(
    cells, codes, decor_id, decor, grid_rows, grid_cols, start_row, start_col, sin_phi, cos_phi,
    scene_base, ceiling_depth, sample_cells, row_gain, front, in_range, up, low_start, inv_up_low, row_shift,
    ceil_gain, ceiling_rows, mount, tolerance, depth, labels,
):  # pragma: no cover - compiled; tested through RayCaster against the torch path
    """Depth and labels of every pixel, written into ``depth`` (n, h, w) float32 and ``labels`` (n, h, w)
    uint8, both C-contiguous.

    ``cells`` (P*(H+2)*(W+2),) float32 and ``codes``, the same memory as int32, are the bordered packed
    grids of ``render._Grids``; ``decor_id`` and ``decor`` its decorations. Per env ``i``:
    ``start_row/col`` (n,) float32 grid coordinates of the camera (bordered grid, cells),
    ``sin_phi/cos_phi`` (n, w) float32 of each column's world angle, ``scene_base`` (n,) int64 offset of
    the env's bordered scene in ``cells``, ``ceiling_depth`` (n, ceiling_rows) float32 the forward distance
    (m) at which each ceiling row meets the ceiling plane (its height above the camera over ``up``).
    Per column ``c`` and sample ``k``: ``sample_cells[c, k]``, ``row_gain[c, k]``, ``front[c, k]``
    float32 (``render._Tables.by_column``) and ``in_range`` (w,) int64. Per row ``r``: ``up`` (h,)
    float32, and for the rows ``r >= low_start`` below the horizon ``inv_up_low`` (h - low_start,) float32.

    The pixels are written through flat views with unsigned indices: numba then drops the negative-index
    wraparound and the stride multiply of every access (7-14 % of the render at N = 64).
    """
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
                        labels_flat[at] = _CEILING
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
                        labels_flat[at] = _CEILING
                        continue
                    if label >= _DECOR:
                        row = decor_id[cell]
                        z = d * up[r] + mount
                        in_band = decor[row, 0] <= z <= decor[row, 1]
                        label = np.int64(decor[row, 2]) if in_band else label - _DECOR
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
                labels_flat[at] = _CEILING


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
