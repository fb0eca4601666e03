"""Goal-to-action control: a long-term goal on the local map becomes MoveForward / TurnLeft / TurnRight.

The recipe of SemExp and Neural-SLAM (SemExp's ``agents/sem_exp.py``, ``_plan`` and ``_get_stg``, and
``envs/utils/fmm_planner.py``), batched over envs and with the distance field kept between steps:

1. **Map.** Obstacles seen so far, plus the cells the controller marked after blocked moves (the collision
   map), inflated by the agent's radius (:func:`~sea_torchrl.planning.dilate.dilate_disk`). Unknown cells
   are free: planning is optimistic, as in SemExp, and ``m_explored`` is not needed.
2. **Goal set.** The goal cell's disk of ``goal_radius`` intersected with the free cells, or, if that is
   empty (a goal deep in an obstacle), the free cell nearest to the goal (Neural-SLAM's
   ``_find_nearest_goal``). Fixed for the goal period.
3. **Distance field.** :func:`~sea_torchrl.planning.fmm.fmm_distance` from the goal set, solved cold once per
   goal and then re-solved from the previous field (the warm start) only when the map changed where it can
   change the next decision (see :class:`FMMController`).
4. **Short-term goal.** Among the cells within one forward step of the agent that it can reach in a straight
   line without crossing an inflated obstacle, the one lowest on the field (Neural-SLAM's
   ``get_short_term_goal``; the straight-line test replaces its ``ratio < -1.5`` filter against jumping across
   walls).
5. **Action.** Turn towards the short-term goal while the heading error exceeds half a turn, else move
   forward (SemExp's deterministic local policy).

Everything works on the planner's *window*: an ``M x M`` patch of the full map (the local crop at the start of
the goal period), fixed in full-map cells for the whole period, as SemExp fixes its local map boundaries
between global steps. Each step the window takes the obstacles of the current local crop where the two
overlap, so the field stays in one frame and the warm start applies.

Goal convention: ``goal`` (N, 2) in [-1, 1]^2 on the local crop, ``goal[..., 0]`` along the column axis
(world x), ``goal[..., 1]`` along the row axis (world y); cell ``floor((g + 1) / 2 * M)`` clamped to
``[0, M - 1]`` (:func:`goal_to_cell`, :func:`cell_to_goal`).

Examples:
    >>> import torch
    >>> goal_to_cell(torch.tensor([[-1.0, 1.0], [0.0, 0.0]]), 64)
    tensor([[63,  0],
            [32, 32]])
    >>> cell_to_goal(torch.tensor([[63, 0]]), 64)
    tensor([[-0.9844,  0.9844]])
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase

from sea_torchrl.backend import check_backend, use_kernel
from sea_torchrl.planning.dilate import dilate_disk, disk_offsets
from sea_torchrl.planning.fmm import fmm_distance
from sea_torchrl.sim.motion import MOVE_FORWARD, TURN_LEFT, TURN_RIGHT, wrap_angle

#: Habitat's ObjectNav agent radius (SemExp's config), metres; the simulator's default
#: (``sim.scene.DEFAULT_AGENT_RADIUS``). Obstacles are inflated by it, rounded up to whole cells. (SemExp
#: itself inflates by ``disk(3)`` cells of 5 cm, 0.15 m, and relies on its collision map for the rest.)
AGENT_RADIUS_M = 0.18
#: Goal set radius, metres. Neural-SLAM plans to the goal cell itself (or the nearest free cell), SemExp to
#: its ``disk(10)`` of 5 cm cells (0.5 m, for object goals); a quarter metre lets a goal on a thin wall
#: or just inside an inflated obstacle keep a goal set near the goal point.
GOAL_RADIUS_M = 0.25
#: The goal counts as reached when the agent's field value is at most this, metres (Neural-SLAM's and
#: SemExp's ``stop``: ``subset[du, du] < 0.25 * 100 / 5``, 25 cm).
REACH_RADIUS_M = 0.25
#: Collision marks span this much ahead of the agent's edge, metres: SemExp marks cells 4 to 5 cells of 5 cm
#: ahead of its 0.18 m agent's centre (``buf = 4, length = 2``), i.e. from 2 cm to 12 cm past its edge.
COLLISION_AHEAD_M = (0.02, 0.12)
#: Width of the collision marks after 1, 2 and 3 or more blocked forward moves in a row, metres: SemExp's
#: ``col_width`` 1, 3, 5 cells of 5 cm, widened while the agent keeps bumping into the same place.
COLLISION_WIDTHS_M = (0.05, 0.15, 0.25)
#: Goal-period length in low-level steps (paper: mu = 25); keep equal to ``ClosedLoopMultiAction(steps=)``.
PERIOD = 25
#: Steps between the re-solves that pending map changes may wait for (1: at once, decisions as a re-solve at
#: every step would give; None: only when the agent is stuck); see FMMController and docs/explorers.md. None:
#: in nearest-frontier episodes on val it explored as much as 4 with 2.4x fewer solves (docs/explorers.md).
REPLAN_INTERVAL = None
#: Status codes of :attr:`FMMController.status`.
MOVING, REACHED, UNREACHABLE = 0, 1, 2


# ------------------------------------------------------------------------------------------ goal <-> cell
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


# ------------------------------------------------------------------------------------------- grid helpers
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
        backend: torch ops or, on a CPU, the loop of :mod:`~sea_torchrl.planning.controller_kernel` (the
            same result; :data:`~sea_torchrl.backend.BACKENDS`).

    Examples:
        >>> dst = torch.zeros(1, 2, 2, dtype=torch.bool)
        >>> or_window(dst, torch.ones(1, 3, 3, dtype=torch.bool), torch.tensor([[2, 0]]))
        >>> dst[0].tolist()
        [[True, True], [False, False]]
    """
    if use_kernel(backend, dst.device):
        from sea_torchrl.planning.controller_kernel import or_windows  # noqa: PLC0415 - numba import

        or_windows(src.contiguous().view(torch.uint8).numpy(), offset.contiguous().numpy(),
                   dst.view(torch.uint8).numpy())
        return
    window, inside = gather_window(src, offset, tuple(dst.shape[1:]))
    dst |= window & inside


def _gather_cells(grid: torch.Tensor, cells: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Values of (N, H, W) ``grid`` at (N, ..., 2) int64 ``(row, col)`` cells of each map, and whether each
    cell is on the grid (off-grid cells read the clamped border cell)."""
    n, h, w = grid.shape
    r, c = cells[..., 0], cells[..., 1]
    inside = (r >= 0) & (r < h) & (c >= 0) & (c < w)
    batch = torch.arange(n, device=grid.device).view(n, *([1] * (cells.ndim - 2)))
    flat = batch * (h * w) + r.clamp(0, h - 1) * w + c.clamp(0, w - 1)
    return grid.reshape(-1)[flat], inside


def goal_set(free: torch.Tensor, goal_cell: torch.Tensor, radius: float) -> torch.Tensor:
    """The cells a goal stands for: its disk of ``radius`` cells on free cells, else the nearest free cell.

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
    dev = free.device
    dr = torch.arange(h, device=dev)[None, :, None] - goal_cell[:, 0, None, None]
    dc = torch.arange(w, device=dev)[None, None, :] - goal_cell[:, 1, None, None]
    d2 = dr * dr + dc * dc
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
    inflation (after a collision mark, or when the map grew around it) can step out.

    Args:
        field: (N, H, W) float32 distances to the goal set, cells, ``inf`` where unreachable.
        free: (N, H, W) bool, the inflated map's free cells (the field's domain, or a smaller one).
        obstacle: (N, H, W) bool, raw (not inflated) obstacles.
        pos: (N, 2) float32 continuous ``(row, col)`` of the agents, cells.
        offsets: (K, 2) int64 candidate offsets (a disk of the forward step), including ``(0, 0)``.
        escape_radius: cells.
        backend: torch ops or, on a CPU, the loop of :mod:`~sea_torchrl.planning.controller_kernel` (the
            same waypoint; :data:`~sea_torchrl.backend.BACKENDS`).

    Returns:
        waypoint (N, 2) float32 ``(row, col)`` of the chosen cell's centre, and its field value (N,) float32
        (``inf`` when no candidate counts).

    Examples:
        >>> free = torch.ones(1, 5, 5, dtype=torch.bool); free[0, 1:4, 2] = False   # a wall, agent west of it
        >>> goal = torch.zeros_like(free); goal[0, 2, 4] = True
        >>> field = fmm_distance(free, goal)
        >>> pos = torch.tensor([[2.5, 0.5]])
        >>> wp, value = short_term_goal(field, free, ~free, pos, disk_offsets(2.5), escape_radius=0.0)
        >>> wp.tolist(), round(value.item(), 2)      # towards the wall's end, not through it
        ([[0.5, 1.5]], 4.55)
    """
    n = field.shape[0]
    cand = torch.floor(pos).long()[:, None, :] + offsets[None]  # (N, K, 2)
    centre = cand.to(torch.float32) + 0.5
    length = (centre - pos[:, None, :]).norm(dim=-1).amax()
    samples = max(2, int(math.ceil(2.0 * float(length))) + 1)
    t = torch.linspace(0.0, 1.0, samples, device=pos.device)
    rows = torch.arange(n, device=field.device)
    if use_kernel(backend, field.device):
        from sea_torchrl.planning.controller_kernel import lowest_reachable  # noqa: PLC0415 - numba import

        best = torch.empty(n, dtype=torch.long)
        value = lowest_reachable(field.numpy(), free.numpy(), obstacle.numpy(), pos.numpy(), cand.numpy(),
                                 t.numpy(), np.float32(escape_radius * escape_radius), best.numpy())
        return centre[rows, best], torch.from_numpy(value)
    ray = (centre - pos[:, None, :])[:, :, None, :]
    pts = pos[:, None, None, :] + t[None, None, :, None] * ray  # (N, K, L, 2) samples, cells
    pt_cells = torch.floor(pts).long()
    pt_free, inside = _gather_cells(free, pt_cells)
    pt_obst, _ = _gather_cells(obstacle, pt_cells)
    near = (pts - pos[:, None, None, :]).square().sum(-1) <= escape_radius * escape_radius
    seen = (inside & (pt_free | (near & ~pt_obst))).all(-1)
    cand_free, cand_inside = _gather_cells(free, cand)
    value, _ = _gather_cells(field, cand)
    value = torch.where(seen & cand_free & cand_inside, value, math.inf)
    best = value.argmin(1)
    return centre[rows, best], value[rows, best]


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


# ---------------------------------------------------------------------------------------------- the module
@dataclass
class ControllerState:
    """Per-env controller buffers, allocated at the first call and mutated in place (``P`` = window side).

    Attributes:
        corner: (N, 2) int64 full-map ``(row, col)`` of the window's cell (0, 0).
        goal_cell: (N, 2) int64 the period's goal, window cells.
        goal_input: (N, 2) float32 the last ``goal`` read, to notice a new one.
        period_step: (N,) int64 calls since the goal was set.
        obstacle: (N, P, P) bool obstacles of the local crops, accumulated on the window.
        collision: (N, P, P) bool cells marked after blocked forward moves.
        raw: (N, P, P) bool ``obstacle | collision`` as last inflated.
        free: (N, P, P) bool ``~dilate(raw)``.
        plan_free: (N, P, P) bool the traversible map ``field`` was solved on (a superset of ``free``).
        goal_mask: (N, P, P) bool the period's goal set.
        field: (N, P, P) float32 distances to ``goal_mask`` on ``plan_free``, cells.
        status: (N,) int64 ``MOVING``, or ``REACHED`` / ``UNREACHABLE`` (latched for the rest of the goal
            period: the agent turns in place).
        last_action: (N,) int64 the action of the last call.
        bumps: (N,) int64 blocked forward moves in a row.
        last_cell: (N, 2) int64 full-map agent cell at the last call.
    """

    corner: torch.Tensor
    goal_cell: torch.Tensor
    goal_input: torch.Tensor
    period_step: torch.Tensor
    obstacle: torch.Tensor
    collision: torch.Tensor
    raw: torch.Tensor
    free: torch.Tensor
    plan_free: torch.Tensor
    goal_mask: torch.Tensor
    field: torch.Tensor
    status: torch.Tensor
    last_action: torch.Tensor
    bumps: torch.Tensor
    last_cell: torch.Tensor

    @classmethod
    def empty(cls, n: int, size: int, device: torch.device) -> ControllerState:
        grid = (n, size, size)
        long2 = torch.zeros(n, 2, dtype=torch.long, device=device)
        flags = torch.zeros(grid, dtype=torch.bool, device=device)
        return cls(
            corner=long2, goal_cell=long2.clone(), goal_input=torch.zeros(n, 2, device=device),
            period_step=torch.zeros(n, dtype=torch.long, device=device), obstacle=flags,
            collision=flags.clone(), raw=flags.clone(), free=~flags, plan_free=~flags,
            goal_mask=flags.clone(),
            field=torch.full(grid, math.inf, device=device),
            status=torch.zeros(n, dtype=torch.long, device=device),
            last_action=torch.full((n,), TURN_LEFT, dtype=torch.long, device=device),
            bumps=torch.zeros(n, dtype=torch.long, device=device), last_cell=long2.clone(),
        )

    @property
    def num_envs(self) -> int:
        return self.corner.shape[0]

    @property
    def size(self) -> int:
        return self.obstacle.shape[-1]

    def clear(self, envs: torch.Tensor) -> None:
        """Forget the episode of the (N,) bool ``envs``: no collision marks, a new goal due."""
        if not bool(envs.any()):  # most steps: nothing to clear, no pass over the windows
            return
        e3 = envs[:, None, None]
        self.collision.masked_fill_(e3, False)
        self.obstacle.masked_fill_(e3, False)
        self.bumps.masked_fill_(envs, 0)
        self.last_action.masked_fill_(envs, TURN_LEFT)


class FMMController(TensorDictModuleBase):
    """Goal-to-action controller over the mapped env, for ``ClosedLoopMultiAction`` (module docstring).

    Card:

    - in keys: ``goal`` (N, 2) float32 in [-1, 1]^2 on the local crop (module docstring: convention);
      ``m_obstacle`` (N, M, M) bool; ``agent_local_cell``, ``agent_cell`` (N, 2) int64; ``pose`` (N, 3)
      float32 (metres, radians); ``collision`` (N, 1) bool; ``is_init`` (N, 1) bool if present
      (``InitTracker``, which ``ClosedLoopMultiAction.from_env`` installs).
    - out keys: ``action`` (N,) int64, 0 MoveForward, 1 TurnLeft, 2 TurnRight.
    - runs: at every low-level step, as ``ClosedLoopMultiAction(controller, steps=period, ...)``'s controller,
      after the transform that writes the local maps (``SemanticMapping``).
    - state: :class:`ControllerState` buffers, allocated at the first call for its batch and mutated in place.

    **Episodes and goals.** An env's state is cleared when ``is_init`` is set (without that key: when the
    agent cell jumps by more than a forward step, as a reset re-centres the map). A new goal period starts
    on a reset, after ``period`` calls, or when ``goal`` changes: the window is re-anchored at the current
    crop, the goal stored as a window cell (so a full-map cell: it does not move with the crop), the goal set
    fixed and the field solved cold. An agent that walks off the window re-anchors it and keeps its goal.

    **Re-planning.** Obstacles only accumulate during a period, so distances only grow, and a field value
    depends only on lower ones: a cell newly blocked at an old value ``t`` leaves every value below ``t``
    exact. The waypoint is the lowest valid candidate; if its value is below ``t``, a re-solve could not
    change it. So changes stay pending until a newly blocked cell lies at or below the waypoint's value
    (*relevant*). A relevant map is re-solved, warm, at once with ``replan_interval=1`` (the waypoints are
    then those of a re-solve at every step, as in SemExp), or on the next call whose count is a multiple
    of ``replan_interval``; ``None`` waits until the agent is stuck. A map whose agent is stuck (no valid
    candidate lowers its value) and has pending changes is re-solved at once. One ``fmm_distance`` call
    serves all maps that need it; envs that reached their goal are not re-planned.

    **Collisions.** A forward move reported blocked (``collision``) marks the cells just ahead of the agent
    (:func:`collision_cells`) in the collision map, wider after repeated bumps, kept for the episode (shifted
    with the window, cells that leave it are dropped).

    **End of progress.** When the agent's value is within ``reach_radius`` of the goal set, or no candidate
    waypoint has a finite value after a fresh solve (the goal is unreachable), the env turns left in place
    for the rest of the period (latched: no back-and-forth; turning looks around, which still maps). A
    waypoint that does not lower the value (a local minimum) gives a left turn for that step only.
    :attr:`status` tells which (``MOVING``, ``REACHED``, ``UNREACHABLE``).

    **Subsets.** ``ClosedLoopMultiAction`` hands the controller only the live rows once an env finished inside
    a period; rows cannot then be matched to buffers, so a call with another batch size than the buffers'
    plans from a fresh state (cold, no collision memory) and leaves the buffers alone.

    Args:
        resolution: metres per map cell.
        agent_radius: metres; obstacles are inflated by ``ceil(agent_radius / resolution)`` cells.
        forward_step: metres per MoveForward; the waypoint search radius.
        turn_angle_deg: degrees per turn action.
        goal_radius: metres, radius of the goal set.
        reach_radius: metres, distance to the goal set that counts as reached.
        period: low-level steps per goal (``ClosedLoopMultiAction``'s ``steps``).
        replan_interval: calls between the re-solves that relevant changes wait for; 1 = at once, None =
            only when stuck (see above).
        goal_key, action_key: the keys read and written.
        backend: who runs the per-step grid work (window updates, inflation, waypoint search: the loops of
            :mod:`~sea_torchrl.planning.controller_kernel` on a CPU) and the distance fields' sweeps
            (:func:`~sea_torchrl.planning.fmm.fmm_distance`), one of :data:`~sea_torchrl.backend.BACKENDS`;
            the same actions either way.

    Examples:
        >>> from tensordict import TensorDict
        >>> m = 32
        >>> obstacle = torch.zeros(1, m, m, dtype=torch.bool); obstacle[0, 8:24, 20] = True   # a wall east
        >>> td = TensorDict(goal=torch.tensor([[0.9, 0.0]]), m_obstacle=obstacle,
        ...                 agent_local_cell=torch.tensor([[16, 16]]), agent_cell=torch.tensor([[100, 100]]),
        ...                 pose=torch.tensor([[3.81, 3.81, 0.0]]),
        ...                 collision=torch.zeros(1, 1, dtype=torch.bool), batch_size=[1])
        >>> controller = FMMController(resolution=0.0375)
        >>> controller(td)["action"], controller.status     # the goal lies behind the wall: turn to go round
        (tensor([1]), tensor([0]))
    """

    def __init__(
        self,
        resolution: float,
        *,
        agent_radius: float = AGENT_RADIUS_M,
        forward_step: float = 0.25,
        turn_angle_deg: float = 30.0,
        goal_radius: float = GOAL_RADIUS_M,
        reach_radius: float = REACH_RADIUS_M,
        period: int = PERIOD,
        replan_interval: int | None = REPLAN_INTERVAL,
        goal_key: str = "goal",
        action_key: str = "action",
        backend: str = "auto",
    ) -> None:
        for name, value in (("resolution", resolution), ("forward_step", forward_step)):
            if not value > 0:
                raise ValueError(f"{name} must be > 0 metres, got {value!r}")
        for name, value in (("agent_radius", agent_radius), ("goal_radius", goal_radius),
                            ("reach_radius", reach_radius)):
            if not value >= 0:
                raise ValueError(f"{name} must be >= 0 metres, got {value!r}")
        if not 0 < turn_angle_deg < 180:
            raise ValueError(f"turn_angle_deg must lie in (0, 180) degrees, got {turn_angle_deg!r}")
        if isinstance(period, bool) or not isinstance(period, int) or period < 1:
            raise ValueError(f"period must be an int >= 1 low-level steps, got {period!r}")
        if replan_interval is not None and (
            isinstance(replan_interval, bool) or not isinstance(replan_interval, int) or replan_interval < 1
        ):
            raise ValueError(f"replan_interval must be None or an int >= 1 steps, got {replan_interval!r}")
        self.backend = check_backend(backend)
        super().__init__()
        self.in_keys = [goal_key, "m_obstacle", "agent_local_cell", "agent_cell", "pose", "collision"]
        self.out_keys = [action_key]
        self.goal_key, self.action_key = goal_key, action_key
        self.resolution = float(resolution)
        self.agent_radius = float(agent_radius)
        self.dilation = math.ceil(agent_radius / resolution - 1e-6)
        self.step_cells = forward_step / resolution
        self.turn_angle = math.radians(turn_angle_deg)
        self.goal_cells = goal_radius / resolution
        self.reach_cells = reach_radius / resolution
        self.period = period
        self.offsets = waypoint_offsets(self.step_cells)
        self.disk = disk_offsets(self.dilation)
        self.replan_interval = replan_interval
        self._clock = 0
        self.state: ControllerState | None = None
        #: Counters since construction: ``calls``, ``solves`` (fmm_distance calls), ``solved_maps``.
        self.stats = {"calls": 0, "solves": 0, "solved_maps": 0}

    @property
    def status(self) -> torch.Tensor | None:
        """(N,) int64 per-env ``MOVING`` / ``REACHED`` / ``UNREACHABLE`` at the last call (None before)."""
        return None if self.state is None else self.state.status

    def reset_state(self) -> None:
        """Drop all buffers: the next call starts every env afresh."""
        self.state = None

    # ------------------------------------------------------------------------------------------- forward
    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        goal = tensordict.get(self.goal_key)
        obstacle = tensordict.get("m_obstacle")
        if obstacle.dtype != torch.bool or obstacle.ndim != 3 or obstacle.shape[-1] != obstacle.shape[-2]:
            raise TypeError(f"m_obstacle must be (N, M, M) bool, got {obstacle.dtype} "
                            f"{tuple(obstacle.shape)}")
        n, m = obstacle.shape[0], obstacle.shape[-1]
        if goal.shape != (n, 2) or not goal.is_floating_point():
            raise ValueError(f"{self.goal_key} must be ({n}, 2) float in [-1, 1]^2, got {goal.dtype} "
                             f"{tuple(goal.shape)}")
        init = tensordict.get("is_init", None)
        init = None if init is None else init.reshape(n).to(torch.bool)
        fresh = torch.ones(n, dtype=torch.bool, device=obstacle.device)
        if self.state is None or self.state.size != m or self.state.num_envs < n:
            self.state = ControllerState.empty(n, m, obstacle.device)
            state, init = self.state, fresh
        elif self.state.num_envs == n:
            state = self.state
        else:  # a subset of the envs (see the class docstring): plan from a throw-away state
            state, init = ControllerState.empty(n, m, obstacle.device), fresh
        action = self._act(state, tensordict, goal.to(torch.float32), obstacle, init)
        self.stats["calls"] += 1
        self._clock += 1
        return tensordict.set(self.action_key, action)

    def _act(self, s: ControllerState, td: TensorDictBase, goal: torch.Tensor, crop: torch.Tensor,
             init: torch.Tensor | None) -> torch.Tensor:
        agent_cell = td.get("agent_cell")
        crop_corner = agent_cell - td.get("agent_local_cell")
        pose = td.get("pose")
        if init is None:
            init = (agent_cell - s.last_cell).abs().amax(-1) > self.step_cells + 2
        s.clear(init)
        pos = self._position(pose, agent_cell, s.corner)
        new_goal = init | (s.period_step >= self.period) | (goal != s.goal_input).any(-1)
        off_window = ((pos < 0) | (pos >= s.size)).any(-1)
        if self._anchor(s, new_goal | off_window, new_goal, crop_corner, goal):
            pos = self._position(pose, agent_cell, s.corner)  # in the moved windows
        self._mark_collisions(s, td.get("collision").reshape(-1) & ~init, pos, pose[:, 2])
        or_window(s.obstacle, crop, s.corner - crop_corner, self.backend)
        anchored = new_goal | off_window
        self._inflate(s, anchored)
        if bool(anchored.any()):
            s.goal_mask[anchored] = goal_set(s.free[anchored], s.goal_cell[anchored], self.goal_cells)
        waypoint, value, agent_value = self._waypoint(s, pos)
        if self._replan(s, value, ~(value < agent_value), anchored):
            waypoint, value, agent_value = self._waypoint(s, pos)
        ended = torch.where(agent_value <= self.reach_cells, REACHED,
                            torch.where(torch.isfinite(value), MOVING, UNREACHABLE))
        s.status.copy_(torch.where(s.status == MOVING, ended, s.status))  # latched until the next goal
        idle = s.status != MOVING
        action = heading_action(pos, waypoint, pose[:, 2], self.turn_angle)
        action = torch.where(idle | ~(value < agent_value), TURN_LEFT, action)
        s.period_step += 1
        s.last_action.copy_(action)
        s.last_cell.copy_(agent_cell)
        return action

    # ----------------------------------------------------------------------------------------- helpers
    def _position(self, pose: torch.Tensor, agent_cell: torch.Tensor, corner: torch.Tensor) -> torch.Tensor:
        """(N, 2) float32 continuous ``(row, col)`` of the agents on the window, cells.

        The sub-cell part comes from ``pose``: the map's origin lies on whole cells (``SemanticMapping``), so
        ``pose / resolution`` and the map share their fractional part.
        """
        frac = torch.remainder(pose[:, :2] / self.resolution, 1.0).flip(-1)
        return (agent_cell - corner).to(torch.float32) + frac

    def _anchor(self, s: ControllerState, envs: torch.Tensor, new_goal: torch.Tensor,
                crop_corner: torch.Tensor, goal: torch.Tensor) -> bool:
        """Re-anchor the windows of the (N,) bool ``envs`` at the current crop; new goals at ``new_goal``.
        Returns whether any env was re-anchored."""
        if not bool(envs.any()):
            return False
        size = s.size
        shift = crop_corner - s.corner
        moved, inside = gather_window(s.collision, shift, (size, size))
        e2, e3 = envs[:, None], envs[:, None, None]
        s.collision.copy_(torch.where(e3, moved & inside, s.collision))
        s.obstacle.masked_fill_(e3, False)
        kept = (s.goal_cell - shift).clamp(0, size - 1)
        kept = torch.where(e2, kept, s.goal_cell)
        s.goal_cell.copy_(torch.where(new_goal[:, None], goal_to_cell(goal, size), kept))
        s.corner.copy_(torch.where(e2, crop_corner, s.corner))
        s.goal_input.copy_(goal)
        s.period_step.masked_fill_(new_goal, 0)
        s.status.masked_fill_(new_goal, MOVING)
        s.field.masked_fill_(e3, math.inf)  # solve cold: the old field is in another frame or another goal's
        return True

    def _mark_collisions(self, s: ControllerState, collision: torch.Tensor, pos: torch.Tensor,
                         theta: torch.Tensor) -> None:
        """Count blocked forward moves in a row and mark the cells ahead of the agents that were blocked."""
        moved = (s.last_action == MOVE_FORWARD) & ~collision
        s.bumps.copy_(torch.where(collision, s.bumps + 1, torch.where(moved, 0, s.bumps)))
        if not bool(collision.any()):
            return
        widths = torch.tensor(COLLISION_WIDTHS_M, device=pos.device)
        width = widths[(s.bumps - 1).clamp(0, len(COLLISION_WIDTHS_M) - 1)]
        cells, valid = collision_cells(pos, theta, width, agent_radius=self.agent_radius,
                                       resolution=self.resolution)
        _, inside = _gather_cells(s.collision, cells)
        keep = valid & inside & collision[:, None]
        n, size = s.num_envs, s.size
        batch = torch.arange(n, device=pos.device)[:, None].expand_as(keep)
        flat = (batch * size + cells[..., 0].clamp(0, size - 1)) * size + cells[..., 1].clamp(0, size - 1)
        s.collision.view(-1)[flat[keep]] = True

    def _inflate(self, s: ControllerState, fresh: torch.Tensor) -> None:
        """Update ``free = ~dilate(obstacle | collision)``: from scratch for the (N,) bool ``fresh`` maps, by
        stamping the inflation disk on the raw cells that appeared since the last call elsewhere (both
        give ``~dilate(raw)``, as obstacles only accumulate between re-anchorings, which make a map fresh)."""
        if use_kernel(self.backend, s.raw.device):
            from sea_torchrl.planning.controller_kernel import stamp_new_obstacles  # noqa: PLC0415 - numba

            grids = (t.view(torch.uint8).numpy() for t in (s.obstacle, s.collision, s.raw, s.free))
            stamp_new_obstacles(*grids, fresh.numpy(), self.disk.numpy())
        else:
            self._stamp_new_obstacles(s, fresh)
        if bool(fresh.any()):
            idx = fresh.nonzero().flatten()
            s.free[idx] = ~dilate_disk(s.raw[idx], self.dilation)

    def _stamp_new_obstacles(self, s: ControllerState, fresh: torch.Tensor) -> None:
        """``raw = obstacle | collision``; on the maps not ``fresh``, the inflation disk stamped off ``free``
        around the cells that became raw (a dense dilation of those maps where that is cheaper)."""
        raw = s.obstacle | s.collision
        grown = (raw & ~s.raw).masked_fill_(fresh[:, None, None], False).nonzero()  # (K, 3) map, row, col
        s.raw.copy_(raw)
        if len(grown) == 0:
            return
        size = s.size
        if len(grown) * len(self.disk) > raw.numel() // 4:  # many new cells: a dense pass is cheaper
            idx = grown[:, 0].unique()
            s.free[idx] = ~dilate_disk(raw[idx], self.dilation)
            return
        cells = grown[:, None, 1:] + self.disk[None]  # (K, D, 2)
        ok = ((cells >= 0) & (cells < size)).all(-1)
        flat = (grown[:, :1] * size + cells[..., 0]) * size + cells[..., 1]
        s.free.view(-1)[flat[ok]] = False

    def _waypoint(self, s: ControllerState,
                  pos: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """The waypoint (N, 2), its field value (N,) and the agent's own field value (N,), all in cells."""
        waypoint, value = short_term_goal(s.field, s.free, s.raw, pos, self.offsets, self.dilation + 1.0,
                                          self.backend)
        agent_value, _ = _gather_cells(s.field, torch.floor(pos).long()[:, None, :])
        return waypoint, value, agent_value[:, 0]

    def _pending(self, s: ControllerState) -> tuple[torch.Tensor, torch.Tensor]:
        """(N,) bool maps whose field's map lost free cells since its solve, and (N,) float32 the lowest old
        value on those cells (``inf`` if none)."""
        if use_kernel(self.backend, s.field.device):
            from sea_torchrl.planning.controller_kernel import pending_changes  # noqa: PLC0415 - numba import

            lowest = torch.empty(s.num_envs)
            maps = (s.plan_free.view(torch.uint8).numpy(), s.free.view(torch.uint8).numpy(), s.field.numpy())
            return torch.from_numpy(pending_changes(*maps, lowest.numpy())), lowest
        pending = s.plan_free & ~s.free
        return pending.flatten(1).any(1), torch.where(pending, s.field, math.inf).flatten(1).amin(1)

    def _replan(self, s: ControllerState, waypoint_value: torch.Tensor, stuck: torch.Tensor,
                cold: torch.Tensor) -> bool:
        """Solve the ``cold`` maps, and re-solve, warm, the moving maps whose pending changes matter: now if
        ``stuck``, else on the steps the replanning interval allows. True if anything was solved."""
        has_pending, lowest_new = self._pending(s)
        has_pending &= s.status == MOVING
        relevant = has_pending & ~(lowest_new > waypoint_value)
        due = self.replan_interval is not None and self._clock % self.replan_interval == 0
        solve = cold | (stuck & has_pending) | (relevant if due else torch.zeros_like(relevant))
        if not bool(solve.any()):
            return False
        traversible = torch.where(solve[:, None, None], s.free, s.plan_free)
        s.field.copy_(fmm_distance(traversible, s.goal_mask, init=s.field, backend=self.backend))
        s.plan_free.copy_(traversible)
        self.stats["solves"] += 1
        self.stats["solved_maps"] += int(solve.sum())
        return True
