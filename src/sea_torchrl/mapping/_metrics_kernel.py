""":func:`~sea_torchrl.mapping.metrics.coverage_deltas`'s CPU kernel: each env's written cells counted once
each in one pass, as the torch ops count them (same counts; ``tests/test_twins.py``).

:func:`coverage_deltas_kernel` is the kernel twin of the torch body; it takes ``coverage_deltas``'s arguments
and runs the compiled :func:`_count_deltas` on one bundle of arrays, parallel over envs.
"""

from __future__ import annotations

from typing import NamedTuple

import numba
import numpy as np
import torch

from sea_torchrl.backend import kernel_threads
from sea_torchrl.kernel_math import quotient
from sea_torchrl.mapping.frame import FusedCells


class _DeltaArrays(NamedTuple):
    """What :func:`_count_deltas` reads and writes.

    Attributes:
        target: (K,) int64 flat map cells ``(i * H + row) * W + col`` written, env by env (env order), each
            in env ``i``'s window; before, after: (K,) uint8 their labels.
        truth: (n * H * W,) uint8 flat ground truth.
        corner: (n, 2) int64 map cell of each env's window cell (0, 0); window: S, its side.
        height, width: the maps' H and W.
        scratch: (>= n * S * S,) uint8 work buffer (content ignored): one byte per window cell.
        known, correct: (n,) int64 out.
    """

    target: np.ndarray
    before: np.ndarray
    after: np.ndarray
    truth: np.ndarray
    corner: np.ndarray
    window: int
    height: int
    width: int
    scratch: np.ndarray
    known: np.ndarray
    correct: np.ndarray


def coverage_deltas_kernel(
    fused: FusedCells, ground_truth: torch.Tensor, corner: torch.Tensor, window: int, scratch: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """``coverage_deltas`` by the compiled loop: its arguments, with ``scratch`` given, on a CPU.

    Raises:
        ValueError: ``fused.target`` is not in env order or leaves a window.
    """
    n, height, width = ground_truth.shape
    known, correct = torch.empty(n, dtype=torch.int64), torch.empty(n, dtype=torch.int64)
    # The kernel marks a byte per window cell: the int32 buffer's first quarter, a quarter of the cache lines.
    seen = scratch.view(torch.uint8)
    kernel_threads()
    ordered = _count_deltas(_DeltaArrays(
        fused.target.contiguous().numpy(), fused.before.contiguous().numpy(),
        fused.after.contiguous().numpy(), ground_truth.contiguous().view(-1).numpy(),
        corner.to(torch.int64).contiguous().numpy(), window, height, width, seen.numpy(), known.numpy(),
        correct.numpy(),
    ))
    if not ordered:
        raise ValueError("fused.target must list each env's cells in env order, inside its window, as "
                         "fuse_window does")
    return known, correct


@numba.njit(parallel=True, cache=True, nogil=True)
def _count_deltas(arrays: _DeltaArrays) -> bool:  # pragma: no cover - compiled; tested through its twin
    """Cells that became known, and the change in correctly labelled cells, per env.

    Returns:
        False if ``arrays.target`` is not in env order or leaves a window (the counts are then not written).
    """
    # One name per field, bound before the parallel loops: numba's parallel loops lose writes to arrays read
    # through a tuple (numba issue 7135), and a tuple assignment of the fields lost them too (tested).
    target = arrays.target
    before = arrays.before
    after = arrays.after
    truth = arrays.truth
    corner = arrays.corner
    window = arrays.window
    height = arrays.height
    width = arrays.width
    scratch = arrays.scratch
    known = arrays.known
    correct = arrays.correct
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
