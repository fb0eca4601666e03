"""World <-> grid conversion: the one place where ``x, y`` become ``row, col``.

World frame: metres, ``x`` east, ``y`` north, ``theta`` counter-clockwise from ``+x``. A grid of cell size
``resolution`` (metres) has its origin at its corner: cell ``(row, col)`` covers
``x in [col * res, (col + 1) * res)`` and ``y in [row * res, (row + 1) * res)``. So ``row`` grows with ``y``;
pictures flip rows to show north up.

Examples:
    >>> import torch
    >>> world_to_cell(torch.tensor([[0.10, 0.05]]), 0.05)
    tensor([[1, 2]])
    >>> cell_to_world(torch.tensor([[1, 2]]), 0.05)
    tensor([[0.1250, 0.0750]])
"""

from __future__ import annotations

import torch


def world_to_cell(xy: torch.Tensor, resolution: float) -> torch.Tensor:
    """Cells containing world points.

    Args:
        xy: (..., 2) float, world ``x, y`` in metres.
        resolution: metres per cell.

    Returns:
        (..., 2) int64 ``row, col`` (unclipped: may lie outside a grid).
    """
    rc = torch.floor(xy.flip(-1) / resolution)
    return rc.long()


def cell_to_world(rc: torch.Tensor, resolution: float) -> torch.Tensor:
    """World coordinates of cell centres.

    Args:
        rc: (..., 2) integer ``row, col``.
        resolution: metres per cell.

    Returns:
        (..., 2) float32 ``x, y`` in metres.
    """
    return (rc.flip(-1).to(torch.float32) + 0.5) * resolution
