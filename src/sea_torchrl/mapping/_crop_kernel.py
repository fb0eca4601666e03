""":func:`~sea_torchrl.mapping.crops.crop_at`'s CPU kernel: crops that lie on their grid copied row by row, as
the torch ops copy them (same crops, bit for bit; ``tests/test_twins.py``).

:func:`crop_at_kernel` is the kernel twin of the torch body for uint8 and bool grids without ``limits``; it
returns None when a crop leaves its grid, and ``crop_at`` then gathers with the torch ops.
"""

from __future__ import annotations

import numba
import torch

from sea_torchrl.backend import kernel_threads


def crop_at_kernel(grid: torch.Tensor, corner: torch.Tensor, size: tuple[int, int]) -> torch.Tensor | None:
    """``crop_at`` by the compiled copy: (N, H, W) uint8 or bool grids on a CPU, ``corner`` (N, 2) int64.

    Returns:
        (N, rows, cols) of ``grid``'s dtype, or None if some crop leaves its grid (nothing is copied then).
    """
    out = torch.empty((grid.shape[0], *size), dtype=grid.dtype)
    kernel_threads()
    return out if _crop_windows(grid.numpy(), corner.contiguous().numpy(), out.numpy()) else None


@numba.njit(parallel=True, cache=True, nogil=True)
def _crop_windows(grid, corner, out):  # pragma: no cover - compiled; tested through its twin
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
