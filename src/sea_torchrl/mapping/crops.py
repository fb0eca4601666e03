"""Crops of full maps: the agent-centred local map (:func:`local_crop`, the policy's ``m_proj``) and any
rectangle from a corner on (:func:`crop_at`, also used to place padded scene batches into map frames); cells
off the grid read 0.

Examples:
    >>> full = torch.arange(1, 10, dtype=torch.uint8).view(1, 3, 3)
    >>> local_crop(full, torch.tensor([[2, 2]]), 2)[0].tolist(), crop_at(full, torch.tensor([[1, 0]]), (1, 2))
    ([[5, 6], [8, 9]], tensor([[[4, 5]]], dtype=torch.uint8))
"""

from __future__ import annotations

import torch

from sea_torchrl.backend import check_backend, use_kernel
from sea_torchrl.mapping._checks import check_cells

#: The grid dtypes the compiled crop copies (the maps' labels, obstacle and explored); others are gathered.
_KERNEL_DTYPES = (torch.uint8, torch.bool)


def local_crop(full: torch.Tensor, center_cell: torch.Tensor, size: int) -> torch.Tensor:
    """Agent-centred square crops of full maps (allocentric: map axes, not rotated), 0 off the map.

    Crop cell ``(size // 2, size // 2)`` is ``center_cell``; for an even ``size`` that is the lower-right of
    the four middle cells.

    Args:
        full: (N, H, W) any dtype.
        center_cell: (N, 2) integer map cells ``(row, col)``, may lie off the map.
        size: M, cells, >= 1.

    Returns:
        (N, M, M) of ``full``'s dtype.

    Examples:
        >>> full = torch.arange(1, 10).view(1, 3, 3)
        >>> local_crop(full, torch.tensor([[0, 0]]), 3)[0]
        tensor([[0, 0, 0],
                [0, 1, 2],
                [0, 4, 5]])
    """
    if not isinstance(size, int) or size < 1:
        raise ValueError(f"size must be an int >= 1 cells; got {size!r}")
    check_cells(center_cell, "center_cell", full.shape[0])
    return crop_at(full, center_cell - size // 2, (size, size))


def crop_at(
    grid: torch.Tensor,
    corner: torch.Tensor,
    size: tuple[int, int],
    limits: torch.Tensor | None = None,
    backend: str = "auto",
) -> torch.Tensor:
    """Crop ``size`` cells of each grid from ``corner`` on, 0 where the crop leaves the grid.

    Args:
        grid: (N, H, W) any dtype.
        corner: (N, 2) integer, grid cell ``(row, col)`` of crop cell ``(0, 0)``; may be negative.
        size: ``(rows, cols)`` of the crop.
        limits: optional (N, 2) integer, each grid's own valid ``(rows, cols)`` when ``grid`` is a padded
            batch; cells beyond read 0. Default: ``(H, W)``.
        backend: one of :data:`~sea_torchrl.backend.BACKENDS`; on a CPU, uint8 and bool grids without
            ``limits`` whose crops all lie on the grid are copied row by row by the compiled loop of
            ``mapping._crop_kernel``, other calls run the torch ops.

    Returns:
        (N, rows, cols) of ``grid``'s dtype, in one gather.

    Examples:
        >>> crop_at(torch.arange(1, 7).view(1, 2, 3), torch.tensor([[1, 1]]), (2, 3))
        tensor([[[5, 6, 0],
                 [0, 0, 0]]])
    """
    check_backend(backend)
    if grid.ndim != 3:
        raise ValueError(f"grid must have shape (N, H, W); got {tuple(grid.shape)}")
    check_cells(corner, "corner", grid.shape[0])
    if limits is not None:
        check_cells(limits, "limits", grid.shape[0])
    corner = corner.to(device=grid.device, dtype=torch.int64)
    if limits is None and grid.dtype in _KERNEL_DTYPES and use_kernel(backend, grid.device):
        # numba loads slowly: its kernels are imported on first use
        from sea_torchrl.mapping._crop_kernel import crop_at_kernel  # noqa: PLC0415

        crop = crop_at_kernel(grid, corner, size)
        if crop is not None:
            return crop
    return _crop_at_torch(grid, corner, size, limits)


def _crop_at_torch(
    grid: torch.Tensor, corner: torch.Tensor, size: tuple[int, int], limits: torch.Tensor | None = None
) -> torch.Tensor:
    """:func:`crop_at` in torch ops: its arguments, checked, ``corner`` int64 on the grid's device."""
    n, height, width = grid.shape
    device = grid.device
    bound = torch.tensor([height, width], device=device)
    if limits is not None:
        bound = limits.to(device=device, dtype=torch.int64).clamp(max=bound)
    env = torch.arange(n, device=device)
    if bool(((corner >= 0) & (corner + torch.tensor(size, device=device) <= bound)).all()):
        # Every crop inside: index a (copy-free) view of all crop-sized windows by each env's corner, which
        # copies whole crop rows; five times faster on CPU than a gather cell by cell.
        s0, s1, s2 = grid.stride()
        windows = grid.as_strided(
            (n, height - size[0] + 1, width - size[1] + 1, *size), (s0, s1, s2, s1, s2), grid.storage_offset()
        )
        return windows[env, corner[:, 0], corner[:, 1]]
    rows = corner[:, 0:1] + torch.arange(size[0], device=device)  # (N, rows)
    cols = corner[:, 1:2] + torch.arange(size[1], device=device)  # (N, cols)
    bound = bound.expand(n, 2)
    row_in = (rows >= 0) & (rows < bound[:, 0:1])
    col_in = (cols >= 0) & (cols < bound[:, 1:2])
    inside = row_in[:, :, None] & col_in[:, None, :]
    rows, cols = rows.clamp(0, height - 1), cols.clamp(0, width - 1)
    values = grid[env[:, None, None], rows[:, :, None], cols[:, None, :]]
    return torch.where(inside, values, torch.zeros((), dtype=grid.dtype, device=device))
