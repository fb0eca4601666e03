"""Batched grid patches: per-map windows and cell lookups with off-grid cells masked, for the controller.

The controller plans on a window of the full map that is fixed for a goal period, while the local crop it is
fed moves with the agent; these functions move values between such grids: :func:`gather_window` reads a
patch of each map at its own offset, :func:`or_window` adds a patch into a window in place,
:func:`gather_cells` reads listed cells. Cells off the source grid read its clamped border cell and come
with a mask that says so.

Examples:
    >>> import torch
    >>> values, inside = gather_cells(torch.arange(6).view(1, 2, 3), torch.tensor([[[1, 2], [2, 0]]]))
    >>> values.tolist(), inside.tolist()
    ([[5, 3]], [[True, False]])
"""

from __future__ import annotations

import torch

from sea_torchrl.backend import use_kernel


def gather_window(src: torch.Tensor, offset: torch.Tensor,
                  size: tuple[int, int]) -> tuple[torch.Tensor, torch.Tensor]:
    """Per-map patches ``src[n, offset[n, 0] + i, offset[n, 1] + j]`` of a batch, off-grid cells masked.

    Args:
        src: (N, H, W) grids of any dtype.
        offset: (N, 2) int64 ``(row, col)`` of each patch's corner in ``src`` (may lie off the grid).
        size: ``(P, Q)`` patch size, cells.

    Returns:
        values (N, P, Q), ``src``'s dtype (the clamped border cell where off-grid), and inside (N, P, Q) bool.

    Examples:
        >>> src = torch.arange(9).view(1, 3, 3)
        >>> vals, inside = gather_window(src, torch.tensor([[1, -1]]), (2, 2))
        >>> vals[0].tolist(), inside[0].tolist()
        ([[3, 3], [6, 6]], [[False, True], [False, True]])
    """
    n, h, w = src.shape
    p, q = size
    dev = src.device
    rows = torch.arange(p, device=dev)[None, :] + offset[:, :1]  # (N, P)
    cols = torch.arange(q, device=dev)[None, :] + offset[:, 1:]  # (N, Q)
    inside = ((rows >= 0) & (rows < h))[:, :, None] & ((cols >= 0) & (cols < w))[:, None, :]
    # Rows, then columns: two gathers of (N, P, W) and (N, P, Q), cheaper than one flat-index gather.
    picked = torch.gather(src, 1, rows.clamp(0, h - 1)[:, :, None].expand(n, p, w))
    return torch.gather(picked, 2, cols.clamp(0, w - 1)[:, None, :].expand(n, p, q)), inside


def or_window(dst: torch.Tensor, src: torch.Tensor, offset: torch.Tensor, backend: str = "auto") -> None:
    """``dst |=`` the patches of ``src`` at ``offset`` (:func:`gather_window`), in place; off-grid cells add
    nothing.

    Args:
        dst: (N, P, Q) bool, updated.
        src: (N, H, W) bool.
        offset: (N, 2) int64 ``(row, col)`` of each patch's corner in ``src``.
        backend: torch ops or, on a CPU, the loop of ``planning._controller_kernel`` (the same result;
            :data:`~sea_torchrl.backend.BACKENDS`).

    Examples:
        >>> dst = torch.zeros(1, 2, 2, dtype=torch.bool)
        >>> or_window(dst, torch.ones(1, 3, 3, dtype=torch.bool), torch.tensor([[2, 0]]))
        >>> dst[0].tolist()
        [[True, True], [False, False]]
    """
    if use_kernel(backend, dst.device):
        from sea_torchrl.planning._controller_kernel import or_window_kernel  # noqa: PLC0415 - numba loads slowly

        return or_window_kernel(dst, src, offset)
    return _or_window_torch(dst, src, offset)


def _or_window_torch(dst: torch.Tensor, src: torch.Tensor, offset: torch.Tensor) -> None:
    """:func:`or_window` in torch ops."""
    window, inside = gather_window(src, offset, tuple(dst.shape[1:]))
    dst |= window & inside


def gather_cells(grid: torch.Tensor, cells: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Values of each map of a batch at its own cells, and whether each cell is on the grid.

    Args:
        grid: (N, H, W) any dtype.
        cells: (N, ..., 2) int64 ``(row, col)`` cells of each map (may lie off the grid).

    Returns:
        values (N, ...), ``grid``'s dtype (the clamped border cell where off-grid), and inside (N, ...) bool.
    """
    n, h, w = grid.shape
    r, c = cells[..., 0], cells[..., 1]
    inside = (r >= 0) & (r < h) & (c >= 0) & (c < w)
    batch = torch.arange(n, device=grid.device).view(n, *([1] * (cells.ndim - 2)))
    flat = batch * (h * w) + r.clamp(0, h - 1) * w + c.clamp(0, w - 1)
    return grid.reshape(-1)[flat], inside
