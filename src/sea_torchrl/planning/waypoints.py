"""The controller's waypoint geometry: goal sets, collision marks, the short-term goal and the heading action.

Pure batched functions over a planner window (``(N, P, P)`` grids, positions as continuous ``(row, col)``
cells); :class:`~sea_torchrl.planning.controller.FMMController` chains them every step, and each works on
anyone's maps:

- :func:`goal_set`: the cells a long-term goal stands for (its disk on free cells, else the nearest free
  cell), where the distance field starts;
- :func:`collision_cells`: the strip ahead of an agent that a blocked forward move marks as obstacles;
- :func:`waypoint_offsets` and :func:`short_term_goal`: the candidate cells one forward step away, and the
  one lowest on the distance field that the agent reaches in a straight line;
- :func:`heading_action`: turn towards the waypoint or move forward.

Examples:
    >>> import math, torch
    >>> from sea_torchrl.planning.fmm import fmm_distance
    >>> free = torch.ones(1, 9, 9, dtype=torch.bool)
    >>> goal = goal_set(free, torch.tensor([[4, 8]]), 1.0)                 # east, mid-height
    >>> field = fmm_distance(free, goal)
    >>> pos, theta = torch.tensor([[4.5, 0.5]]), torch.tensor([math.pi / 2])  # west, facing north
    >>> waypoint, value = short_term_goal(field, free, ~free, pos, waypoint_offsets(3.0), escape_radius=0.0)
    >>> waypoint.tolist(), heading_action(pos, waypoint, theta, math.radians(30)).tolist()   # turn right
    ([[4.5, 3.5]], [2])
"""

from __future__ import annotations

import math

import torch

from sea_torchrl.backend import use_kernel
from sea_torchrl.geometry import squared_cell_distances
from sea_torchrl.planning.dilate import disk_offsets
from sea_torchrl.planning.windows import gather_cells
from sea_torchrl.sim.actions import MOVE_FORWARD, TURN_LEFT, TURN_RIGHT
from sea_torchrl.sim.motion import wrap_angle

#: Collision marks span this much ahead of the agent's edge, metres: SemExp marks cells 4 to 5 cells of 5 cm
#: ahead of its 0.18 m agent's centre (``buf = 4, length = 2``), i.e. from 2 cm to 12 cm past its edge.
COLLISION_AHEAD_M = (0.02, 0.12)
#: Width of the collision marks after 1, 2 and 3 or more blocked forward moves in a row, metres: SemExp's
#: ``col_width`` 1, 3, 5 cells of 5 cm, widened while the agent keeps bumping into the same place.
COLLISION_WIDTHS_M = (0.05, 0.15, 0.25)


def goal_set(free: torch.Tensor, goal_cell: torch.Tensor, radius: float) -> torch.Tensor:
    """The cells a goal stands for: its disk of ``radius`` cells on free cells, else the nearest free cell.

    The disk is :func:`~sea_torchrl.geometry.goal_disk`'s; the fallback for a goal deep in an obstacle is
    Neural-SLAM's ``_find_nearest_goal``.

    Args:
        free: (N, H, W) bool, traversible cells.
        goal_cell: (N, 2) int64 ``(row, col)``.
        radius: cells, >= 0.

    Returns:
        (N, H, W) bool; empty only for a map without free cells.

    Examples:
        >>> free = torch.ones(1, 3, 5, dtype=torch.bool); free[0, :, :3] = False   # goal deep in an obstacle
        >>> goal_set(free, torch.tensor([[1, 0]]), 1.0)[0].int().tolist()
        [[0, 0, 0, 0, 0], [0, 0, 0, 1, 0], [0, 0, 0, 0, 0]]
    """
    n, h, w = free.shape
    d2 = squared_cell_distances(goal_cell, (h, w))
    mask = (d2 <= radius * radius) & free
    empty = ~mask.flatten(1).any(1)
    if bool(empty.any()):
        nearest = torch.where(free, d2, torch.iinfo(d2.dtype).max).flatten(1).argmin(1)
        one = torch.zeros_like(mask).flatten(1).scatter_(1, nearest[:, None], True).view(n, h, w)
        mask = torch.where(empty[:, None, None], one & free, mask)
    return mask


def collision_cells(pos: torch.Tensor, theta: torch.Tensor, width: torch.Tensor, *, agent_radius: float,
                    resolution: float) -> tuple[torch.Tensor, torch.Tensor]:
    """The cells just ahead of each agent that a blocked forward move marks as obstacles (SemExp).

    A rectangle from ``agent_radius + COLLISION_AHEAD_M[0]`` to ``agent_radius + COLLISION_AHEAD_M[1]`` metres
    ahead of the agent's centre, ``width`` metres across, sampled every half cell.

    Args:
        pos: (N, 2) float32 continuous ``(row, col)`` of the agents, cells.
        theta: (N,) float32 headings, radians CCW from +x (the column axis).
        width: (N,) float32 rectangle widths, metres.
        agent_radius: metres.
        resolution: metres per cell.

    Returns:
        cells (N, K, 2) int64 ``(row, col)`` and valid (N, K) bool (the samples within each env's width).

    Examples:
        >>> pos, theta, width = torch.tensor([[5.5, 5.5]]), torch.tensor([0.0]), torch.tensor([0.05])
        >>> cells, valid = collision_cells(pos, theta, width, agent_radius=0.18, resolution=0.05)
        >>> sorted({tuple(c) for c in cells[0][valid[0]].tolist()})   # 0.20 to 0.30 m east, one cell wide
        [(5, 9), (5, 10), (5, 11)]
    """
    step = 0.5 * resolution
    a0, a1 = agent_radius + COLLISION_AHEAD_M[0], agent_radius + COLLISION_AHEAD_M[1]
    half = 0.5 * max(COLLISION_WIDTHS_M)
    dev = pos.device
    ahead = torch.arange(a0, a1 + 1e-6, step, device=dev)
    side = torch.arange(-math.floor(half / step), math.floor(half / step) + 1, device=dev) * step
    a, b = (t.flatten() for t in torch.meshgrid(ahead, side, indexing="ij"))  # (K,) metres ahead, to the left
    cos, sin = torch.cos(theta)[:, None], torch.sin(theta)[:, None]
    dx, dy = a * cos - b * sin, a * sin + b * cos  # world offsets, metres
    rows, cols = pos[:, None, 0] + dy / resolution, pos[:, None, 1] + dx / resolution
    cells = torch.floor(torch.stack((rows, cols), -1))
    valid = b.abs()[None, :] < 0.5 * width[:, None] - 1e-6  # samples strictly inside the width
    valid[:, b.abs() < 1e-6] = True  # and the centre line, always
    return cells.long(), valid


def waypoint_offsets(radius: float) -> torch.Tensor:
    """Candidate waypoint offsets: the ring of cells ``radius - 1 < d <= radius`` away, and the 3 x 3
    neighbourhood (Neural-SLAM's ``get_mask``: the ring one step away, and the agent's cell).

    The ring is where a forward step ends; the neighbours keep a descent possible next to obstacles.

    Args:
        radius: cells, > 0.

    Returns:
        (K, 2) int64 ``(drow, dcol)`` offsets, row-major.

    Examples:
        >>> len(waypoint_offsets(1.0)), len(waypoint_offsets(6.67))
        (9, 45)
    """
    if not radius > 0:
        raise ValueError(f"radius must be > 0 cells, got {radius}")
    off = disk_offsets(max(radius, math.sqrt(2.0)))
    d2 = off.square().sum(-1)
    ring = (d2 > (radius - 1.0) ** 2) & (d2 <= radius**2)
    return off[ring | (off.abs().amax(-1) <= 1)]


def short_term_goal(field: torch.Tensor, free: torch.Tensor, obstacle: torch.Tensor, pos: torch.Tensor,
                    offsets: torch.Tensor, escape_radius: float,
                    backend: str = "auto") -> tuple[torch.Tensor, torch.Tensor]:
    """The next waypoint: the candidate cell lowest on the distance field that the agent reaches straight.

    Candidates are the cells ``floor(pos) + offsets``; one counts if it is free and the segment from ``pos``
    to its centre stays on free cells, sampled every half cell. Within ``escape_radius`` of the agent the
    segment may also cross inflated (not raw) obstacle cells, so that an agent that ended up inside the
    inflation (after a collision mark, or when the map grew around it) can step out. The straight-line test
    replaces Neural-SLAM's ``ratio < -1.5`` filter against jumping across walls.

    Args:
        field: (N, H, W) float32 distances to the goal set, cells, ``inf`` where unreachable.
        free: (N, H, W) bool, the inflated map's free cells (the field's domain, or a smaller one).
        obstacle: (N, H, W) bool, raw (not inflated) obstacles.
        pos: (N, 2) float32 continuous ``(row, col)`` of the agents, cells.
        offsets: (K, 2) int64 candidate offsets (a disk of the forward step), including ``(0, 0)``.
        escape_radius: cells.
        backend: torch ops or, on a CPU, the loop of ``planning._controller_kernel`` (the same waypoint;
            :data:`~sea_torchrl.backend.BACKENDS`).

    Returns:
        waypoint (N, 2) float32 ``(row, col)`` of the chosen cell's centre, and its field value (N,) float32
        (``inf`` when no candidate counts).

    Examples:
        >>> from sea_torchrl.planning.fmm import fmm_distance
        >>> free = torch.ones(1, 5, 5, dtype=torch.bool); free[0, 1:4, 2] = False   # a wall, agent west of it
        >>> goal = torch.zeros_like(free); goal[0, 2, 4] = True
        >>> field = fmm_distance(free, goal)
        >>> pos = torch.tensor([[2.5, 0.5]])
        >>> wp, value = short_term_goal(field, free, ~free, pos, disk_offsets(2.5), escape_radius=0.0)
        >>> wp.tolist(), round(value.item(), 2)      # towards the wall's end, not through it
        ([[0.5, 1.5]], 4.55)
    """
    cand, t = waypoint_candidates(pos, offsets)
    if use_kernel(backend, field.device):
        from sea_torchrl.planning._controller_kernel import lowest_reachable_kernel  # noqa: PLC0415 - numba

        best, value = lowest_reachable_kernel(field, free, obstacle, pos, cand, t, escape_radius)
    else:
        best, value = _lowest_reachable_torch(field, free, obstacle, pos, cand, t, escape_radius)
    centre = cand[torch.arange(len(best), device=best.device), best].to(torch.float32) + 0.5
    return centre, value


def waypoint_candidates(pos: torch.Tensor, offsets: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """The candidate cells of :func:`short_term_goal`, and where its segments to them are sampled.

    Args:
        pos: (N, 2) float32 continuous ``(row, col)`` of the agents, cells.
        offsets: (K, 2) int64 candidate offsets.

    Returns:
        cand (N, K, 2) int64 ``floor(pos) + offsets``, and t (L,) float32 fractions ``0 .. 1`` along a
        segment from ``pos`` to a candidate's centre, at most half a cell apart on the longest segment.
    """
    cand = torch.floor(pos).long()[:, None, :] + offsets[None]  # (N, K, 2)
    length = (cand.to(torch.float32) + 0.5 - pos[:, None, :]).norm(dim=-1).amax()
    samples = max(2, int(math.ceil(2.0 * float(length))) + 1)
    return cand, torch.linspace(0.0, 1.0, samples, device=pos.device)


def _lowest_reachable_torch(field: torch.Tensor, free: torch.Tensor, obstacle: torch.Tensor,
                            pos: torch.Tensor, cand: torch.Tensor, t: torch.Tensor,
                            escape_radius: float) -> tuple[torch.Tensor, torch.Tensor]:
    """Per env, the first candidate lowest on ``field`` among those reached in a straight line, in torch ops.

    Args:
        field, free, obstacle, pos, escape_radius: as :func:`short_term_goal`'s.
        cand: (N, K, 2) int64 candidate cells.
        t: (L,) float32 sample fractions along each segment to a candidate's centre.

    Returns:
        best (N,) int64 the chosen candidate's index (0 when none counts) and its value (N,) float32
        (``inf`` when none counts).
    """
    centre = cand.to(torch.float32) + 0.5
    ray = (centre - pos[:, None, :])[:, :, None, :]
    pts = pos[:, None, None, :] + t[None, None, :, None] * ray  # (N, K, L, 2) samples, cells
    pt_cells = torch.floor(pts).long()
    pt_free, inside = gather_cells(free, pt_cells)
    pt_obst, _ = gather_cells(obstacle, pt_cells)
    near = (pts - pos[:, None, None, :]).square().sum(-1) <= escape_radius * escape_radius
    seen = (inside & (pt_free | (near & ~pt_obst))).all(-1)
    cand_free, cand_inside = gather_cells(free, cand)
    value, _ = gather_cells(field, cand)
    value = torch.where(seen & cand_free & cand_inside, value, math.inf)
    best = value.argmin(1)
    return best, value[torch.arange(len(best), device=best.device), best]


def heading_action(pos: torch.Tensor, target: torch.Tensor, theta: torch.Tensor,
                   turn_angle: float) -> torch.Tensor:
    """SemExp's local policy: turn towards ``target`` while the heading error exceeds half a turn, else go.

    Args:
        pos: (N, 2) float32 ``(row, col)`` of the agents, cells (row along world y, col along world x).
        target: (N, 2) float32 ``(row, col)`` waypoints, cells.
        theta: (N,) float32 headings, radians CCW from +x.
        turn_angle: radians per turn action.

    Returns:
        (N,) int64 actions: ``MOVE_FORWARD``, ``TURN_LEFT`` (CCW) or ``TURN_RIGHT``.

    Examples:
        >>> pos = torch.zeros(3, 2); theta = torch.zeros(3)
        >>> target = torch.tensor([[0.0, 5.0], [5.0, 0.0], [-5.0, 1.0]])   # ahead, to the left, behind right
        >>> heading_action(pos, target, theta, math.radians(30)).tolist()
        [0, 1, 2]
    """
    d = target - pos
    err = wrap_angle(torch.atan2(d[:, 0], d[:, 1]) - theta)
    half = 0.5 * turn_angle
    turn = torch.where(err > 0, TURN_LEFT, TURN_RIGHT)
    return torch.where(err.abs() > half, turn, MOVE_FORWARD).long()
