"""Frames, the goal convention and the agent's size: the one place where ``x, y`` become ``row, col``.

World frame: metres, ``x`` east, ``y`` north, ``theta`` counter-clockwise from ``+x``. A grid of cell size
``resolution`` (metres) has its origin at its corner: cell ``(row, col)`` covers
``x in [col * res, (col + 1) * res)`` and ``y in [row * res, (row + 1) * res)``. So ``row`` grows with ``y``;
pictures flip rows to show north up (:func:`world_to_cell`, :func:`cell_to_world`).

Goal convention: a long-term ``goal`` is (N, 2) float32 in [-1, 1]^2 on an ``M x M`` local map,
``goal[..., 0]`` along the column axis (world x), ``goal[..., 1]`` along the row axis (world y); its cell is
``floor((g + 1) / 2 * M)`` clamped to ``[0, M - 1]`` (:func:`goal_to_cell`; :func:`cell_to_goal` gives the
cell centre, so the two round-trip exactly). The controller, the explorers, the policy and the reward all
convert through these two functions, and read "the goal's disk" (the cells within a radius of its cell)
through :func:`goal_disk` and :func:`goal_disk_mean`.

Examples:
    >>> import torch
    >>> world_to_cell(torch.tensor([[0.10, 0.05]]), 0.05)
    tensor([[1, 2]])
    >>> cell_to_world(torch.tensor([[1, 2]]), 0.05)
    tensor([[0.1250, 0.0750]])
    >>> goal_to_cell(torch.tensor([[-1.0, 1.0], [0.0, 0.0]]), 64)
    tensor([[63,  0],
            [32, 32]])
    >>> cell_to_goal(torch.tensor([[63, 0]]), 64)
    tensor([[-0.9844,  0.9844]])
"""

from __future__ import annotations

import torch

#: The agent's radius, metres: Habitat's ObjectNav agent (SemExp's config, ``RADIUS: 0.18``). The simulator
#: keeps agents this far from obstacles; planners inflate obstacles by it, rounded up to whole cells.
AGENT_RADIUS_M = 0.18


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


def goal_to_cell(goal: torch.Tensor, size: int) -> torch.Tensor:
    """Cells of continuous goals on a ``size x size`` map (module docstring: the goal convention).

    Args:
        goal: (..., 2) float, ``(x-axis, y-axis)`` in [-1, 1]; values outside are clamped to the border cells.
        size: M, cells per side.

    Returns:
        (..., 2) int64 ``(row, col)`` in ``[0, size - 1]``.

    Examples:
        >>> goal_to_cell(torch.tensor([1.0, -1.0]), 10)
        tensor([0, 9])
    """
    cell = torch.floor((goal.flip(-1) + 1.0) * (0.5 * size)).long()
    return cell.clamp_(0, size - 1)


def cell_to_goal(cell: torch.Tensor, size: int) -> torch.Tensor:
    """Continuous goals at cell centres, the inverse of :func:`goal_to_cell`.

    Args:
        cell: (..., 2) integer ``(row, col)`` on a ``size x size`` map.
        size: M, cells per side.

    Returns:
        (..., 2) float32 ``(x-axis, y-axis)`` in (-1, 1).

    Examples:
        >>> cell_to_goal(torch.tensor([0, 9]), 10)
        tensor([ 0.9000, -0.9000])
    """
    return (cell.flip(-1).to(torch.float32) + 0.5) * (2.0 / size) - 1.0


def squared_cell_distances(cell: torch.Tensor, shape: tuple[int, int]) -> torch.Tensor:
    """Squared distance, in cells^2, from each map's ``cell`` to every cell of an ``(H, W)`` grid.

    Args:
        cell: (N, 2) int64 ``(row, col)``, one per map (may lie off the grid).
        shape: ``(H, W)``, cells.

    Returns:
        (N, H, W) int64 ``drow^2 + dcol^2``.

    Examples:
        >>> squared_cell_distances(torch.tensor([[0, 1]]), (2, 3))[0].tolist()
        [[1, 0, 1], [2, 1, 2]]
    """
    h, w = shape
    dr = torch.arange(h, device=cell.device)[None, :, None] - cell[:, 0, None, None]
    dc = torch.arange(w, device=cell.device)[None, None, :] - cell[:, 1, None, None]
    return dr * dr + dc * dc


def goal_disk(goal: torch.Tensor, size: int, radius: float) -> torch.Tensor:
    """The cells within ``radius`` cells of each goal's cell: the disk a controller aims at around a goal.

    Args:
        goal: (N, 2) float in [-1, 1]^2 (module docstring: the goal convention).
        size: M, cells per side of the local map.
        radius: cells, >= 0 (for the controller's goal set: ``GOAL_RADIUS_M / resolution``).

    Returns:
        (N, M, M) bool; never empty (the goal's own cell is in it).

    Examples:
        >>> goal_disk(torch.tensor([[-1.0, -1.0]]), 4, 1.0)[0].int().tolist()
        [[1, 1, 0, 0], [1, 0, 0, 0], [0, 0, 0, 0], [0, 0, 0, 0]]
    """
    if not radius >= 0:
        raise ValueError(f"radius must be >= 0 cells, got {radius!r}")
    return squared_cell_distances(goal_to_cell(goal, size), (size, size)) <= radius * radius


def goal_disk_mean(local_map: torch.Tensor, goal: torch.Tensor, radius: float) -> torch.Tensor:
    """Mean of each local map over its goal's disk (:func:`goal_disk`), e.g. the confidence at a goal.

    Args:
        local_map: (N, M, M) numbers (bool and integer maps are averaged as float32).
        goal: (N, 2) float in [-1, 1]^2.
        radius: cells, >= 0.

    Returns:
        (N,) float32 (float64 for a float64 map).

    Examples:
        >>> conf = torch.zeros(1, 4, 4); conf[0, 0, :2] = 1.0
        >>> goal_disk_mean(conf, torch.tensor([[-1.0, -1.0]]), 1.0)   # 2 of the disk's 3 cells
        tensor([0.6667])
    """
    if local_map.ndim != 3 or local_map.shape[-1] != local_map.shape[-2]:
        raise ValueError(f"local_map must be (N, M, M), got shape {tuple(local_map.shape)}")
    if goal.shape != (local_map.shape[0], 2):
        raise ValueError(f"goal must be ({local_map.shape[0]}, 2), got shape {tuple(goal.shape)}")
    disk = goal_disk(goal, local_map.shape[-1], radius)
    values = local_map if local_map.is_floating_point() else local_map.to(torch.float32)
    return (values * disk).sum((1, 2)) / disk.sum((1, 2))
