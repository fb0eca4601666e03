"""The incremental coverage count's CPU kernel: each env's written cells, counted once each, in one pass.

:func:`~sea_torchrl.mapping.metrics.coverage_deltas` finds the first listing of each written cell with a
``scatter_reduce(amin)`` into a window-sized scratch and then counts with masks and ``index_add``: about
fifteen passes over the fusion's lists. This kernel visits each listing twice (clear its scratch cell,
then count it if its cell is not yet marked), parallel over envs (each env owns its part of the lists and
of the scratch). The counts are integers and every listing of a cell carries the same labels, so both give
the same numbers (tested).

Compiled by numba (``cache=True``) and run on numba's OpenMP threads, which are torch's
(:func:`~sea_torchrl.backend.kernel_threads`).
"""

from __future__ import annotations

import numba
import numpy as np

from sea_torchrl.kernel_math import quotient


@numba.njit(parallel=True, cache=True, nogil=True)
def count_deltas(
    target, before, after, truth, corner, window, height, width, scratch, known, correct,
):  # pragma: no cover - compiled; tested through coverage_deltas against the torch ops
    """Cells that became known, and the change in correctly labelled cells, per env.

    Args:
        target: (K,) int64 flat map cells ``(i * H + row) * W + col`` written, env by env (env order), each
            in env ``i``'s window; before, after: (K,) uint8 their labels.
        truth: (n * H * W,) uint8 flat ground truth.
        corner: (n, 2) int64 map cell of each env's window cell (0, 0); window: S, its side.
        height, width: the maps' H and W.
        scratch: (>= n * S * S,) uint8 work buffer (content ignored): one byte per window cell.
        known, correct: (n,) int64 out.

    Returns:
        False if ``target`` is not in env order or leaves a window (the counts are then not written).
    """
    n = corner.shape[0]
    cells_per_map, cells_per_window = height * width, window * window
    bounds = np.searchsorted(target, np.arange(n + 1) * cells_per_map)  # each env's run of listings
    if bounds[0] != 0 or bounds[n] != target.shape[0]:
        return False
    cell = np.empty(target.shape[0], np.int64)  # window cell of each listing, -1 if misplaced
    for i in numba.prange(n):
        seen = scratch[i * cells_per_window : (i + 1) * cells_per_window]
        for j in range(bounds[i], bounds[i + 1]):
            local = target[j] - i * cells_per_map
            row = quotient(local, width)
            col = local - row * width - corner[i, 1]
            row -= corner[i, 0]
            if local < 0 or local >= cells_per_map or row < 0 or row >= window or col < 0 or col >= window:
                cell[j] = -1
            else:
                cell[j] = row * window + col
                seen[cell[j]] = 0
    if (cell < 0).any():
        return False
    for i in numba.prange(n):
        seen = scratch[i * cells_per_window : (i + 1) * cells_per_window]
        became, gained = 0, 0
        for j in range(bounds[i], bounds[i + 1]):
            if seen[cell[j]] == 0:  # the cell's first listing
                seen[cell[j]] = 1
                was, now, true = before[j], after[j], truth[target[j]]
                if was == 0 and now != 0:
                    became += 1
                if true != 0:
                    gained += np.int64(now == true) - np.int64(was == true)
        known[i] = became
        correct[i] = gained
    return True
