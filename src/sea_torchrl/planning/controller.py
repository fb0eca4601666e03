"""Goal-to-action control: :class:`FMMController` turns a long-term goal on the local map into MoveForward /
TurnLeft / TurnRight at every low-level step.

Use it as the controller of ``ClosedLoopMultiAction(FMMController(resolution), steps=period)`` after the
transform that writes the local maps (``SemanticMapping``); :func:`sea_torchrl.envs.make_controller` builds
it from the config. Each step it chains the pure functions of :mod:`~sea_torchrl.planning.waypoints` on its
planner window (an ``M x M`` patch of the full map, fixed for the goal period):

1. **Map.** Obstacles seen so far plus the cells marked after blocked moves, inflated by the agent's radius
   (:func:`~sea_torchrl.planning.dilate.stamp_new_obstacles`); unknown cells are free (optimistic).
2. **Goal set.** :func:`~sea_torchrl.planning.waypoints.goal_set`, fixed for the goal period.
3. **Distance field.** :func:`~sea_torchrl.planning.fmm.fmm_distance` from the goal set, solved cold once
   per goal and re-solved warm only when the map changed where it can change the next decision.
4. **Waypoint and action.** :func:`~sea_torchrl.planning.waypoints.short_term_goal`, then
   :func:`~sea_torchrl.planning.waypoints.heading_action`.

The goal convention is :mod:`sea_torchrl.geometry`'s. The defaults below are also
:class:`~sea_torchrl.config.PlannerConfig`'s (it takes them from here); ``docs/explorers.md`` has the recipe's
sources (SemExp, Neural-SLAM) and the measurements behind them.

Examples:
    >>> import math, torch
    >>> from tensordict import TensorDict
    >>> from sea_torchrl.geometry import cell_to_goal
    >>> td = TensorDict(goal=cell_to_goal(torch.tensor([[32, 60]]), 64),   # east; the agent faces north
    ...                 m_obstacle=torch.zeros(1, 64, 64, dtype=torch.bool),
    ...                 agent_local_cell=torch.tensor([[32, 32]]), agent_cell=torch.tensor([[50, 50]]),
    ...                 pose=torch.tensor([[1.89375, 1.89375, math.pi / 2]]),
    ...                 collision=torch.zeros(1, 1, dtype=torch.bool), batch_size=[1])
    >>> FMMController(resolution=0.0375)(td)["action"]     # TurnRight
    tensor([2])
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase

from sea_torchrl.backend import check_backend, use_kernel
from sea_torchrl.geometry import AGENT_RADIUS_M, goal_to_cell
from sea_torchrl.planning.dilate import dilate_disk, disk_offsets, stamp_new_obstacles
from sea_torchrl.planning.fmm import fmm_distance
from sea_torchrl.planning.waypoints import (
    COLLISION_WIDTHS_M,
    collision_cells,
    goal_set,
    heading_action,
    short_term_goal,
    waypoint_offsets,
)
from sea_torchrl.planning.windows import gather_cells, gather_window, or_window
from sea_torchrl.sim.actions import MOVE_FORWARD, TURN_LEFT

#: Goal set radius, metres. Neural-SLAM plans to the goal cell itself (or the nearest free cell), SemExp to
#: its ``disk(10)`` of 5 cm cells (0.5 m, for object goals); a quarter metre lets a goal on a thin wall
#: or just inside an inflated obstacle keep a goal set near the goal point.
GOAL_RADIUS_M = 0.25
#: The goal counts as reached when the agent's field value is at most this, metres (Neural-SLAM's and
#: SemExp's ``stop``: ``subset[du, du] < 0.25 * 100 / 5``, 25 cm).
REACH_RADIUS_M = 0.25
#: Goal-period length in low-level steps (paper: mu = 25); keep equal to ``ClosedLoopMultiAction(steps=)``.
PERIOD = 25
#: Steps between the re-solves that pending map changes may wait for (1: at once, decisions as a re-solve at
#: every step would give; None: only when the agent is stuck); see FMMController. None: in nearest-frontier
#: episodes on val it explored as much as 4 with 2.4x fewer solves (docs/explorers.md).
REPLAN_INTERVAL = None
#: Status codes of :attr:`FMMController.status`.
MOVING, REACHED, UNREACHABLE = 0, 1, 2


def pending_changes(plan_free: torch.Tensor, free: torch.Tensor, field: torch.Tensor,
                    backend: str = "auto") -> tuple[torch.Tensor, torch.Tensor]:
    """Which maps lost free cells since their field was solved, and the lowest old value on those cells.

    Args:
        plan_free: (N, P, P) bool, the traversible map each field was solved on.
        free: (N, P, P) bool, the current traversible map.
        field: (N, P, P) float32 distances, cells.
        backend: torch ops or, on a CPU, the loop of ``planning._controller_kernel`` (the same result;
            :data:`~sea_torchrl.backend.BACKENDS`).

    Returns:
        (N,) bool maps with a cell of ``plan_free`` that is no longer ``free``, and (N,) float32 the lowest
        ``field`` value on such cells (``inf`` if none).

    Examples:
        >>> plan_free = torch.ones(1, 2, 2, dtype=torch.bool); free = plan_free.clone(); free[0, 1, 1] = False
        >>> pending_changes(plan_free, free, torch.arange(4.0).view(1, 2, 2))
        (tensor([True]), tensor([3.]))
    """
    if use_kernel(backend, field.device):
        from sea_torchrl.planning._controller_kernel import pending_changes_kernel  # noqa: PLC0415 - numba

        return pending_changes_kernel(plan_free, free, field)
    return _pending_changes_torch(plan_free, free, field)


def _pending_changes_torch(plan_free: torch.Tensor, free: torch.Tensor,
                           field: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """:func:`pending_changes` in torch ops."""
    pending = plan_free & ~free
    return pending.flatten(1).any(1), torch.where(pending, field, math.inf).flatten(1).amin(1)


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
        """Forget the episode of the (N,) bool ``envs``: no obstacles or collision marks on their windows, no
        bumps, a left turn as their last action (the caller starts their new goal period)."""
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

    - in keys: ``goal`` (N, 2) float32 in [-1, 1]^2 on the local crop (:mod:`sea_torchrl.geometry`'s goal
      convention);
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
    (:func:`~sea_torchrl.planning.waypoints.collision_cells`) in the collision map, wider after repeated
    bumps, kept for the episode (shifted with the window, cells that leave it are dropped).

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
        backend: who runs the per-step grid work (window updates, inflation, pending changes, waypoint
            search: the loops of ``planning._controller_kernel`` on a CPU) and the distance fields' sweeps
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

    def reset_state(self, reset: torch.Tensor | None = None) -> None:
        """Forget every env's episode, or those of the ``reset`` envs.

        Args:
            reset: None drops all buffers (the next call starts every env afresh), or (N,) / (N, 1) bool,
                a ``"_reset"``-style mask: those envs lose their obstacles and collision marks and start a
                new goal period at their next call; an all-False mask changes nothing.
        """
        if reset is None:
            self.state = None
            return
        reset = reset.reshape(-1).to(torch.bool)
        if self.state is None:
            return
        if reset.shape[0] != self.state.num_envs:
            raise ValueError(f"reset must hold one flag per env ({self.state.num_envs}); got {len(reset)}")
        if not bool(reset.any()):
            return
        self.state.clear(reset)
        self.state.period_step.masked_fill_(reset, self.period)  # a new goal is due at the next call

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
        _, inside = gather_cells(s.collision, cells)
        keep = valid & inside & collision[:, None]
        n, size = s.num_envs, s.size
        batch = torch.arange(n, device=pos.device)[:, None].expand_as(keep)
        flat = (batch * size + cells[..., 0].clamp(0, size - 1)) * size + cells[..., 1].clamp(0, size - 1)
        s.collision.view(-1)[flat[keep]] = True

    def _inflate(self, s: ControllerState, fresh: torch.Tensor) -> None:
        """Update ``free = ~dilate(obstacle | collision)``: from scratch for the (N,) bool ``fresh`` maps, by
        stamping the inflation disk on the raw cells that appeared since the last call elsewhere (both
        give ``~dilate(raw)``, as obstacles only accumulate between re-anchorings, which make a map fresh)."""
        stamp_new_obstacles(s.obstacle, s.collision, s.raw, s.free, fresh, self.disk, self.dilation,
                            self.backend)
        if bool(fresh.any()):
            idx = fresh.nonzero().flatten()
            s.free[idx] = ~dilate_disk(s.raw[idx], self.dilation)

    def _waypoint(self, s: ControllerState,
                  pos: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """The waypoint (N, 2), its field value (N,) and the agent's own field value (N,), all in cells."""
        waypoint, value = short_term_goal(s.field, s.free, s.raw, pos, self.offsets, self.dilation + 1.0,
                                          self.backend)
        agent_value, _ = gather_cells(s.field, torch.floor(pos).long()[:, None, :])
        return waypoint, value, agent_value[:, 0]

    def _replan(self, s: ControllerState, waypoint_value: torch.Tensor, stuck: torch.Tensor,
                cold: torch.Tensor) -> bool:
        """Solve the ``cold`` maps, and re-solve, warm, the moving maps whose pending changes matter: now if
        ``stuck``, else on the steps the replanning interval allows. True if anything was solved."""
        has_pending, lowest_new = pending_changes(s.plan_free, s.free, s.field, self.backend)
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
