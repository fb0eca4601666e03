"""Heuristic explorers: policies that write a long-term ``goal`` from the local maps, without learning.

All four read the local crops that ``SemanticMapping`` writes and return ``goal`` (N, 2) float32 in
[-1, 1]^2 in the goal convention of :mod:`sea_torchrl.geometry`:

- :class:`RandomGoal`: uniform over the local map (the paper's random baseline).
- :class:`NearestFrontier`: Yamauchi (1997): go to the closest frontier cell, an explored free cell next to an
  unknown one, closest along a path (a geodesic distance from the agent, by
  :func:`~sea_torchrl.planning.fmm.fmm_distance`), not in a straight line.
- :class:`UtilityFrontier`: frontier clusters (frontier cells grouped on a coarse grid) scored by the unknown
  area within sensor range of the cluster over the path cost to it: the information-gain-over-cost utility
  that TARE and ARiADNE refine.
- :class:`ConfidenceFrontier`: nearest frontier toward low-confidence areas: the frontier cell of lowest path
  length minus a weight times the mean unconfidence ``1 - m_conf`` of the completed map around it (a
  control for SEA's confidence reward; nearest frontier where there is no ``m_conf``).

Each falls back to a random goal where its map has no reachable frontier. The functional core
(:func:`frontier_mask`, :func:`geodesic_from`, :func:`disk_counts`, :func:`nearest_frontier_cell`,
:func:`utility_frontier_cell`, :func:`confidence_frontier_cell`) works on anyone's (N, M, M) maps.

Examples:
    >>> import torch
    >>> explored = torch.zeros(1, 5, 5, dtype=torch.bool); explored[0, :, :3] = True
    >>> frontier_mask(explored, torch.zeros_like(explored))[0].int()
    tensor([[0, 0, 1, 0, 0],
            [0, 0, 1, 0, 0],
            [0, 0, 1, 0, 0],
            [0, 0, 1, 0, 0],
            [0, 0, 1, 0, 0]], dtype=torch.int32)
"""

from __future__ import annotations

import math

import numpy as np
import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase

from sea_torchrl.backend import check_backend
from sea_torchrl.geometry import AGENT_RADIUS_M, cell_to_goal, squared_cell_distances
from sea_torchrl.planning.dilate import dilate_disk
from sea_torchrl.planning.fmm import fmm_distance

#: Frontier cells closer than this to the agent (geodesic, metres) are skipped while farther ones exist. A
#: goal is held for a whole period (25 steps); one reached in a few steps leaves the agent turning on the spot
#: for the rest (and the cells beside and behind a fresh agent are always unknown). 2.5 m is about ten forward
#: steps; measured on val (``nearest_frontier``, 50 episodes, CovP m^2): 0.5 m 65.2, 2.5 m 71.2, 3.5 m 62.7
#: (docs/results.md).
MIN_FRONTIER_DISTANCE_M = 2.5
#: Sensor range for the utility, metres: the depth camera's range (paper: 5 m).
SENSOR_RANGE_M = 5.0
#: Side of the coarse grid cells that group frontier cells into clusters, metres.
CLUSTER_SIZE_M = 1.0
#: Path costs below this count as this, metres, so that a cluster beside the agent does not win on a
#: vanishing cost alone.
COST_FLOOR_M = 1.0
#: Path length, metres, that a frontier cell with no confidence at all around it (mean ``1 - m_conf`` = 1)
#: saves over one with full confidence: :class:`ConfidenceFrontier` takes a detour of up to this to look at
#: less certain cells. Chosen, not tuned: a little under the 2.5 m minimum frontier distance, so that the
#: path still matters as much as the confidence.
CONFIDENCE_WEIGHT_M = 2.0
#: Half side of the square around a frontier cell over which :class:`ConfidenceFrontier` averages
#: ``1 - m_conf``, metres: the 2 m square the agent sees from close by once there (the depth range is 5 m).
CONFIDENCE_RADIUS_M = 1.0


# ------------------------------------------------------------------------------------------ functional core
def frontier_mask(explored: torch.Tensor, obstacle: torch.Tensor) -> torch.Tensor:
    """Frontier cells (Yamauchi): explored, not obstacle, with an unexplored 4-neighbour on the map.

    Args:
        explored: (N, H, W) bool, cells seen.
        obstacle: (N, H, W) bool, cells seen as obstacles.

    Returns:
        (N, H, W) bool. Cells beyond the map border do not count as unknown.

    Examples:
        >>> explored = torch.tensor([[[True, True, False]]])
        >>> frontier_mask(explored, torch.tensor([[[False, True, False]]]))   # the obstacle is not a frontier
        tensor([[[False, False, False]]])
    """
    for name, t in (("explored", explored), ("obstacle", obstacle)):
        if t.dtype != torch.bool or t.ndim != 3:
            raise TypeError(f"{name} must be (N, H, W) bool, got {t.dtype} {tuple(t.shape)}")
    unknown = ~explored
    near = torch.zeros_like(unknown)
    near[:, 1:, :] |= unknown[:, :-1, :]
    near[:, :-1, :] |= unknown[:, 1:, :]
    near[:, :, 1:] |= unknown[:, :, :-1]
    near[:, :, :-1] |= unknown[:, :, 1:]
    return explored & ~obstacle & near


def geodesic_from(cell: torch.Tensor, free: torch.Tensor, obstacle: torch.Tensor,
                  escape_radius: float, backend: str = "auto") -> torch.Tensor:
    """Geodesic distance, in cells, from each map's ``cell`` through its ``free`` cells.

    Raw-free cells (not ``obstacle``) within ``escape_radius`` of ``cell`` count as free too, so that an agent
    standing inside the inflation of an obstacle still reaches the free space around it.

    Args:
        cell: (N, 2) int64 ``(row, col)`` sources.
        free: (N, H, W) bool, traversible cells (e.g. not an inflated obstacle).
        obstacle: (N, H, W) bool, raw obstacles.
        escape_radius: cells.
        backend: :func:`~sea_torchrl.planning.fmm.fmm_distance`'s (the same field either way).

    Returns:
        (N, H, W) float32 distances in cells, ``inf`` where unreachable.

    Examples:
        >>> free = torch.ones(1, 3, 3, dtype=torch.bool); free[0, 1, :2] = False
        >>> geodesic_from(torch.tensor([[0, 0]]), free, ~free, 0.0)[0, 2, 0]    # around the wall
        tensor(6.)
    """
    d2 = squared_cell_distances(cell, free.shape[1:])
    source = d2 == 0
    traversible = free | ((d2 <= escape_radius * escape_radius) & ~obstacle)
    return fmm_distance(traversible, source, backend=backend)


def disk_counts(mask: torch.Tensor, cells: torch.Tensor, radius: int) -> torch.Tensor:
    """How many set cells of each map lie within ``radius`` cells of each of its query cells.

    Row prefix sums, read at the ends of each row of the disk: ``2 radius + 1`` gathers per query.

    Args:
        mask: (N, H, W) bool.
        cells: (N, K, 2) int64 ``(row, col)`` query cells (may lie off the map).
        radius: cells, an int >= 0.

    Returns:
        (N, K) int64 counts (cells off the map count 0).

    Examples:
        >>> mask = torch.ones(1, 5, 5, dtype=torch.bool)
        >>> disk_counts(mask, torch.tensor([[[2, 2], [0, 0]]]), 1).tolist()
        [[5, 3]]
    """
    n, h, w = mask.shape
    dev = mask.device
    prefix = torch.zeros(n, h, w + 1, dtype=torch.int32, device=dev)
    prefix[..., 1:] = mask.cumsum(-1, dtype=torch.int32)
    dy = torch.arange(-radius, radius + 1, device=dev)
    half = torch.sqrt((radius * radius - dy * dy).to(torch.float32)).floor().long()  # (R,)
    rows = cells[..., :1] + dy  # (N, K, R)
    lo = (cells[..., 1:] - half).clamp(0, w)
    hi = (cells[..., 1:] + half + 1).clamp(0, w)
    valid = (rows >= 0) & (rows < h)
    base = (torch.arange(n, device=dev)[:, None, None] * h + rows.clamp(0, h - 1)) * (w + 1)
    flat = prefix.reshape(-1)
    total = torch.where(valid, flat[base + hi] - flat[base + lo], 0)
    return total.sum(-1)


def _first_frontier(distance: torch.Tensor, frontier: torch.Tensor, min_cells: float,
                    score: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor]:
    """Per map, the reachable frontier cell of lowest ``score`` (default: ``distance``), preferring those at
    ``distance >= min_cells``.

    Returns ``(row, col)`` (N, 2) int64 and found (N,) bool."""
    n, h, w = distance.shape
    reach = frontier & torch.isfinite(distance)
    far = reach & (distance >= min_cells)
    use_far = far.flatten(1).any(1)
    cand = torch.where(use_far[:, None, None], far, reach)
    flat = torch.where(cand, distance if score is None else score, math.inf).flatten(1).argmin(1)
    found = cand.flatten(1).any(1)
    return torch.stack((flat // w, flat % w), -1), found


def nearest_frontier_cell(explored: torch.Tensor, obstacle: torch.Tensor, agent_cell: torch.Tensor, *,
                          dilation: int = 0, min_cells: float = 0.0,
                          backend: str = "auto") -> tuple[torch.Tensor, torch.Tensor]:
    """Yamauchi's goal: the frontier cell geodesically closest to the agent.

    Paths avoid obstacles inflated by ``dilation`` and may cross unknown cells, as the controller's do
    (optimistic planning): the floor around and behind a fresh agent is unseen, so known free space alone
    would often not connect the agent to anything.

    Args:
        explored: (N, H, W) bool, cells seen.
        obstacle: (N, H, W) bool, cells seen as obstacles.
        agent_cell: (N, 2) int64 ``(row, col)`` of the agents on these maps.
        dilation: cells by which obstacles are inflated for the path (the agent's radius).
        min_cells: frontier cells closer than this (cells, geodesic) are used only when no other is reachable.
        backend: the geodesic distances' (:func:`geodesic_from`).

    Returns:
        cell (N, 2) int64 ``(row, col)`` and found (N,) bool (False: no reachable frontier, cell 0, 0).

    Examples:
        >>> explored = torch.zeros(1, 5, 7, dtype=torch.bool); explored[0, :, 1:6] = True
        >>> obstacle = torch.zeros_like(explored); obstacle[0, :4, 2] = True    # a wall west of the agent
        >>> nearest_frontier_cell(explored, obstacle, torch.tensor([[0, 3]]))   # east: going round is longer
        (tensor([[0, 5]]), tensor([True]))
    """
    distance = geodesic_from(agent_cell, ~dilate_disk(obstacle, dilation), obstacle, dilation + 1.0, backend)
    return _first_frontier(distance, frontier_mask(explored, obstacle), min_cells)


def utility_frontier_cell(explored: torch.Tensor, obstacle: torch.Tensor, agent_cell: torch.Tensor, *,
                          cluster: int, sensor_radius: int, cost_floor: float, dilation: int = 0,
                          min_cells: float = 0.0, backend: str = "auto") -> tuple[torch.Tensor, torch.Tensor]:
    """The best frontier cluster's nearest cell, by unknown area in sensor range over path cost.

    Frontier cells are grouped by the ``cluster x cluster`` cell blocks of a coarse grid. Each block's
    viewpoint is its geodesically nearest reachable frontier cell (preferring those at ``>= min_cells``), its
    cost ``max(distance, cost_floor)`` cells, its utility the number of unknown cells within ``sensor_radius``
    of the viewpoint; the block with the highest ``utility / cost`` wins.

    Args:
        explored, obstacle: (N, H, W) bool local maps.
        agent_cell: (N, 2) int64 ``(row, col)`` of the agents.
        cluster: block side, cells.
        sensor_radius: cells.
        cost_floor: cells.
        dilation: cells by which obstacles are inflated for the path.
        min_cells: geodesic distance, cells, under which frontier cells are used only when nothing else is.
        backend: the geodesic distances' (:func:`geodesic_from`).

    Returns:
        cell (N, 2) int64 ``(row, col)`` and found (N,) bool.

    Examples:
        >>> explored = torch.zeros(1, 8, 8, dtype=torch.bool); explored[0, 2:6, 2:6] = True
        >>> cell, found = utility_frontier_cell(explored, torch.zeros_like(explored), torch.tensor([[3, 3]]),
        ...                                     cluster=4, sensor_radius=3, cost_floor=1.0)
        >>> cell, found
        (tensor([[2, 3]]), tensor([True]))
    """
    n, h, w = explored.shape
    distance = geodesic_from(agent_cell, ~dilate_disk(obstacle, dilation), obstacle, dilation + 1.0, backend)
    frontier = frontier_mask(explored, obstacle)
    # Blocks as an extra axis: (N, Gh, Gw, cluster * cluster) after padding the maps to whole blocks.
    gh, gw = -(-h // cluster), -(-w // cluster)
    pad = (0, gw * cluster - w, 0, gh * cluster - h)
    blocks = torch.nn.functional.pad(distance, pad, value=math.inf)
    front = torch.nn.functional.pad(frontier, pad, value=False)

    def by_block(t: torch.Tensor) -> torch.Tensor:
        return t.view(n, gh, cluster, gw, cluster).permute(0, 1, 3, 2, 4).reshape(n, gh * gw, -1)

    d, f = by_block(blocks), by_block(front)
    reach = f & torch.isfinite(d)
    far = reach & (d >= min_cells)
    use_far = far.flatten(1).any(1)[:, None, None]
    cand = torch.where(use_far, far, reach)
    cost, inner = torch.where(cand, d, math.inf).min(-1)  # (N, B)
    has = cand.any(-1)
    block = torch.arange(gh * gw, device=explored.device)
    rows = (block // gw)[None] * cluster + inner // cluster
    cols = (block % gw)[None] * cluster + inner % cluster
    view = torch.stack((rows, cols), -1)  # (N, B, 2)
    gain = disk_counts(~explored, view, sensor_radius).to(torch.float32)
    score = torch.where(has, gain / cost.clamp_min(cost_floor), -math.inf)
    best = score.argmax(1)
    batch = torch.arange(n, device=explored.device)
    return view[batch, best], has.any(1)


def _square_means(values: torch.Tensor, radius: int) -> torch.Tensor:
    """Mean of each (N, H, W) map over the ``(2 radius + 1)^2`` square around every cell, clipped to the map.

    A summed-area table (float64): four reads per cell whatever the radius. Returns (N, H, W) float64."""
    n, h, w = values.shape
    table = torch.nn.functional.pad(values.double().cumsum(1).cumsum(2), (1, 0, 1, 0))  # (N, H + 1, W + 1)
    ends = []
    for size in (h, w):
        i = torch.arange(size, device=values.device)
        ends.append(((i - radius).clamp(min=0), (i + radius + 1).clamp(max=size)))
    (r0, r1), (c0, c1) = ends

    def at(r: torch.Tensor, c: torch.Tensor) -> torch.Tensor:
        return table[:, r[:, None], c[None, :]]

    area = ((r1 - r0)[:, None] * (c1 - c0)[None, :]).double()
    return (at(r1, c1) - at(r0, c1) - at(r1, c0) + at(r0, c0)) / area


def confidence_frontier_cell(explored: torch.Tensor, obstacle: torch.Tensor, agent_cell: torch.Tensor,
                             m_conf: torch.Tensor, *, weight: float, radius: int, dilation: int = 0,
                             min_cells: float = 0.0,
                             backend: str = "auto") -> tuple[torch.Tensor, torch.Tensor]:
    """Nearest frontier drawn toward doubt: the frontier cell of lowest ``distance - weight * u``.

    ``distance`` is the geodesic path length to the cell (as :func:`nearest_frontier_cell`'s), ``u`` the mean
    of ``1 - m_conf`` over the square of half side ``radius`` around it (clipped to the map): how unsure
    the completed map is of what lies there. ``weight = 0`` gives :func:`nearest_frontier_cell`'s goal.

    Args:
        explored, obstacle: (N, H, W) bool local maps.
        agent_cell: (N, 2) int64 ``(row, col)`` of the agents.
        m_conf: (N, H, W) float in [0, 1], the confidence of each cell of the completed local map.
        weight: cells of path that a neighbourhood of no confidence (``u = 1``) is worth, >= 0.
        radius: cells, the square's half side, an int >= 0.
        dilation: cells by which obstacles are inflated for the path.
        min_cells: frontier cells nearer than this (cells of path, not score) are used only when no other is.
        backend: the geodesic distances' (:func:`geodesic_from`).

    Returns:
        cell (N, 2) int64 ``(row, col)`` and found (N,) bool.

    Examples:
        >>> explored = torch.zeros(1, 5, 9, dtype=torch.bool); explored[0, :, 2:7] = True  # unknown W and E
        >>> conf = torch.ones(1, 5, 9); conf[0, :, 7:] = 0.0                               # unsure: the east
        >>> obstacle, agent = torch.zeros_like(explored), torch.tensor([[2, 4]])           # 2 cells from both
        >>> confidence_frontier_cell(explored, obstacle, agent, conf, weight=1.0, radius=1)
        (tensor([[2, 6]]), tensor([True]))
        >>> nearest_frontier_cell(explored, obstacle, agent)                               # a tie: the first
        (tensor([[2, 2]]), tensor([True]))
    """
    if m_conf.shape != explored.shape:
        raise ValueError(f"m_conf must be (N, H, W) like explored {tuple(explored.shape)}, got "
                         f"{tuple(m_conf.shape)}")
    if not weight >= 0 or not (isinstance(radius, int) and radius >= 0):
        raise ValueError(f"weight must be >= 0 cells and radius an int >= 0 cells, got {weight!r}, "
                         f"{radius!r}")
    distance = geodesic_from(agent_cell, ~dilate_disk(obstacle, dilation), obstacle, dilation + 1.0, backend)
    doubt = _square_means(1.0 - m_conf.to(torch.float64), radius)
    return _first_frontier(distance, frontier_mask(explored, obstacle), min_cells,
                           score=distance.double() - weight * doubt)


def _random_goals(n: int, generator: torch.Generator, device: torch.device) -> torch.Tensor:
    """(n, 2) float32 goals uniform in [-1, 1]^2, drawn on the CPU (device-independent), on ``device``."""
    return (torch.rand(n, 2, generator=generator) * 2.0 - 1.0).to(device)


class _GoalStreams:
    """Uniform random goals in [-1, 1]^2, one random stream per episode.

    Where the tensordict carries ``episode_seed`` (N,) int64 (the sim env writes it), env ``i`` draws from a
    CPU generator of its own, restarted from ``(seed, episode_seed[i])`` when its episode changes (another
    episode seed, or ``is_init``): an episode's goals are the same whatever batch it runs in. Without
    ``episode_seed`` (maps from elsewhere), one generator seeded by ``seed`` serves the whole batch.
    """

    def __init__(self, seed: int) -> None:
        self.seed = int(seed)
        self.shared = torch.Generator().manual_seed(self.seed)
        self.episodes: torch.Tensor | None = None  # (N,) int64, the episode seed each stream started from
        self.streams: list[torch.Generator] = []

    def draw(self, tensordict: TensorDictBase, n: int, device: torch.device) -> torch.Tensor:
        """(n, 2) float32 goals on ``device``, one per env of ``tensordict``."""
        seeds = tensordict.get("episode_seed", None)
        if seeds is None:
            return _random_goals(n, self.shared, device)
        seeds = seeds.reshape(n).cpu()
        if self.episodes is None or len(self.episodes) != n:
            self.streams = [torch.Generator() for _ in range(n)]
            new = torch.ones(n, dtype=torch.bool)
        else:
            new = seeds != self.episodes
        init = tensordict.get("is_init", None)
        if init is not None:
            new |= init.reshape(n).cpu()
        for i in torch.nonzero(new).flatten().tolist():
            # SeedSequence mixes the two seeds (any int64 episode seed, as 64 bits) into one stream seed.
            mixed = np.random.SeedSequence([self.seed, int(seeds[i]) & (2**64 - 1)])
            self.streams[i].manual_seed(int(mixed.generate_state(1, np.uint64)[0]))
        self.episodes = seeds.clone()
        return (torch.stack([torch.rand(2, generator=g) for g in self.streams]) * 2.0 - 1.0).to(device)


# ------------------------------------------------------------------------------------------------- modules
class RandomGoal(TensorDictModuleBase):
    """Uniform random long-term goals on the local map.

    Card: in keys ``agent_local_cell`` (N, 2) int64 (only for the batch and device), and ``episode_seed``
    (N,) int64 and ``is_init`` where present; out keys ``goal`` (N, 2) float32 uniform in [-1, 1]^2; state:
    one random stream per episode, restarted from ``(seed, episode_seed)`` at each episode (the goals of an
    episode do not depend on the batch), or one generator seeded by ``seed`` without ``episode_seed``.

    Examples:
        >>> from tensordict import TensorDict
        >>> td = TensorDict(agent_local_cell=torch.zeros(3, 2, dtype=torch.long), batch_size=[3])
        >>> goal = RandomGoal(seed=0)(td)["goal"]
        >>> goal.shape, bool((goal.abs() <= 1).all())
        (torch.Size([3, 2]), True)
    """

    def __init__(self, seed: int = 0, *, goal_key: str = "goal") -> None:
        super().__init__()
        self.in_keys = ["agent_local_cell"]
        self.out_keys = [goal_key]
        self.goal_key = goal_key
        self.set_seed(seed)

    def set_seed(self, seed: int) -> None:
        """Restart the goal sequences from ``seed``."""
        self.goals = _GoalStreams(seed)

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        ref = tensordict.get("agent_local_cell")
        return tensordict.set(self.goal_key, self.goals.draw(tensordict, ref.shape[0], ref.device))


class _FrontierExplorer(TensorDictModuleBase):
    """Shared shell of the frontier explorers: keys, metre-to-cell conversion, the random fallback (per
    episode where the tensordict has ``episode_seed``, as :class:`RandomGoal`'s goals).

    Subclasses define ``_cell(explored, obstacle, agent, tensordict) -> (cell (N, 2) int64, found (N,)
    bool)``; ``tensordict`` is there for the other keys an explorer reads.
    """

    def __init__(self, resolution: float, *, agent_radius: float, min_distance: float, seed: int,
                 goal_key: str, backend: str) -> None:
        if not resolution > 0:
            raise ValueError(f"resolution must be > 0 metres per cell, got {resolution!r}")
        for name, value in (("agent_radius", agent_radius), ("min_distance", min_distance)):
            if not value >= 0:
                raise ValueError(f"{name} must be >= 0 metres, got {value!r}")
        super().__init__()
        self.in_keys = ["m_explored", "m_obstacle", "agent_local_cell"]
        self.out_keys = [goal_key]
        self.goal_key = goal_key
        self.resolution = float(resolution)
        self.dilation = math.ceil(agent_radius / resolution - 1e-6)
        self.min_cells = min_distance / resolution
        self.backend = check_backend(backend)
        self.set_seed(seed)

    def set_seed(self, seed: int) -> None:
        """Restart the fallback goals' random sequences from ``seed``."""
        self.goals = _GoalStreams(seed)

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        explored, obstacle = tensordict.get("m_explored"), tensordict.get("m_obstacle")
        agent = tensordict.get("agent_local_cell")
        if explored.shape != obstacle.shape or explored.ndim != 3 or explored.shape[-1] != explored.shape[-2]:
            raise ValueError(f"m_explored and m_obstacle must be (N, M, M), got {tuple(explored.shape)} and "
                             f"{tuple(obstacle.shape)}")
        cell, found = self._cell(explored, obstacle, agent, tensordict)
        fallback = self.goals.draw(tensordict, cell.shape[0], cell.device)
        goal = torch.where(found[:, None], cell_to_goal(cell, explored.shape[-1]), fallback)
        return tensordict.set(self.goal_key, goal)


class NearestFrontier(_FrontierExplorer):
    """Yamauchi's frontier explorer: the geodesically nearest frontier cell of the local map.

    Card: in keys ``m_explored``, ``m_obstacle`` (N, M, M) bool, ``agent_local_cell`` (N, 2) int64; out keys
    ``goal`` (N, 2) float32 in [-1, 1]^2 (the chosen cell's centre); state: the fallback's generator. Paths
    avoid obstacles inflated by ``agent_radius`` (unknown cells are free); frontier cells closer than
    ``min_distance`` are used only when no other is reachable; a map with no reachable frontier gets a
    uniform random goal.

    Args:
        resolution: metres per map cell.
        agent_radius: metres, obstacle inflation for the paths.
        min_distance: metres (geodesic).
        seed: seed of the random fallback.
        goal_key: the key written.
        backend: the geodesic distances' (:func:`~sea_torchrl.planning.fmm.fmm_distance`; the same goals
            either way).

    Examples:
        >>> from tensordict import TensorDict
        >>> explored = torch.zeros(1, 16, 16, dtype=torch.bool); explored[0, 4:12, 4:12] = True
        >>> td = TensorDict(m_explored=explored, m_obstacle=torch.zeros_like(explored),
        ...                 agent_local_cell=torch.tensor([[8, 5]]), batch_size=[1])
        >>> NearestFrontier(resolution=0.1, agent_radius=0.0, min_distance=0.0)(td)["goal"]   # the west edge
        tensor([[-0.4375,  0.0625]])
    """

    def __init__(self, resolution: float, *, agent_radius: float = AGENT_RADIUS_M,
                 min_distance: float = MIN_FRONTIER_DISTANCE_M, seed: int = 0,
                 goal_key: str = "goal", backend: str = "auto") -> None:
        super().__init__(resolution, agent_radius=agent_radius, min_distance=min_distance, seed=seed,
                         goal_key=goal_key, backend=backend)

    def _cell(self, explored: torch.Tensor, obstacle: torch.Tensor, agent: torch.Tensor,
              tensordict: TensorDictBase) -> tuple[torch.Tensor, torch.Tensor]:
        return nearest_frontier_cell(explored, obstacle, agent, dilation=self.dilation,
                                     min_cells=self.min_cells, backend=self.backend)


class UtilityFrontier(_FrontierExplorer):
    """Frontier clusters scored by the unknown area in sensor range over the path cost (TARE, ARiADNE).

    Card: as :class:`NearestFrontier` (same keys and fallback). Frontier cells are grouped by the blocks of
    a ``cluster_size`` grid; each cluster is reached at its nearest frontier cell, and scored by the unknown
    area of the local map within ``sensor_range`` of that cell (m^2) over the path cost to it (metres, at
    least ``cost_floor``). The unknown area is counted on the local map only, so it saturates once the sensor
    disk covers the map.

    Args:
        resolution: metres per map cell.
        agent_radius: metres, obstacle inflation for the paths.
        min_distance: metres (geodesic), as in :class:`NearestFrontier`.
        sensor_range: metres.
        cluster_size: metres.
        cost_floor: metres.
        seed: seed of the random fallback.
        goal_key: the key written.
        backend: as :class:`NearestFrontier`'s.

    Examples:
        >>> from tensordict import TensorDict
        >>> explored = torch.ones(1, 32, 32, dtype=torch.bool); explored[0, :, 24:] = False   # unknown east
        >>> explored[0, 15:17, 12:14] = False                                   # and a small pocket nearby
        >>> td = TensorDict(m_explored=explored, m_obstacle=torch.zeros_like(explored),
        ...                 agent_local_cell=torch.tensor([[16, 8]]), batch_size=[1])
        >>> kw = dict(resolution=0.1, agent_radius=0.0, min_distance=0.0)
        >>> UtilityFrontier(**kw, sensor_range=1.0, cluster_size=0.8)(td)["goal"]   # the large unknown area
        tensor([[0.4688, 0.0312]])
        >>> NearestFrontier(**kw)(td)["goal"]                                     # the pocket
        tensor([[-0.2812,  0.0312]])
    """

    def __init__(self, resolution: float, *, agent_radius: float = AGENT_RADIUS_M,
                 min_distance: float = MIN_FRONTIER_DISTANCE_M, sensor_range: float = SENSOR_RANGE_M,
                 cluster_size: float = CLUSTER_SIZE_M, cost_floor: float = COST_FLOOR_M, seed: int = 0,
                 goal_key: str = "goal", backend: str = "auto") -> None:
        super().__init__(resolution, agent_radius=agent_radius, min_distance=min_distance, seed=seed,
                         goal_key=goal_key, backend=backend)
        for name, value in (("sensor_range", sensor_range), ("cluster_size", cluster_size),
                            ("cost_floor", cost_floor)):
            if not value > 0:
                raise ValueError(f"{name} must be > 0 metres, got {value!r}")
        self.sensor_radius = max(1, round(sensor_range / resolution))
        self.cluster = max(1, round(cluster_size / resolution))
        self.cost_floor = cost_floor / resolution

    def _cell(self, explored: torch.Tensor, obstacle: torch.Tensor, agent: torch.Tensor,
              tensordict: TensorDictBase) -> tuple[torch.Tensor, torch.Tensor]:
        return utility_frontier_cell(explored, obstacle, agent, cluster=self.cluster,
                                     sensor_radius=self.sensor_radius, cost_floor=self.cost_floor,
                                     dilation=self.dilation, min_cells=self.min_cells, backend=self.backend)


class ConfidenceFrontier(_FrontierExplorer):
    """Nearest frontier toward low-confidence areas: a heuristic control for SEA's confidence term.

    Card: in keys as :class:`NearestFrontier`'s, and ``m_conf`` (N, M, M) float32 in [0, 1], the
    confidence map :class:`~sea_torchrl.transforms.ConfidenceEstimation` writes when completion is on; out
    keys ``goal`` (N, 2) float32 in [-1, 1]^2; state: the fallback's generator. The goal is the frontier
    cell of lowest ``path length - weight * mean(1 - m_conf)``, the mean over the square of half side
    ``radius`` around the cell (:func:`confidence_frontier_cell`), among those at least ``min_distance``
    away when any is. A tensordict without ``m_conf`` (completion off) gets :class:`NearestFrontier`'s goal:
    ``evaluate`` refuses ``policy=confidence_frontier`` without ``completion.enabled=true`` for that reason.

    Args:
        resolution: metres per map cell.
        agent_radius: metres, obstacle inflation for the paths.
        min_distance: metres (geodesic), as in :class:`NearestFrontier`.
        weight: metres of path that a neighbourhood of no confidence is worth, >= 0.
        radius: metres, the half side of the square.
        seed: seed of the random fallback.
        goal_key: the key written.
        backend: as :class:`NearestFrontier`'s.

    Examples:
        >>> from tensordict import TensorDict
        >>> explored = torch.zeros(1, 16, 16, dtype=torch.bool); explored[0, :, 4:12] = True
        >>> m_conf = torch.ones(1, 16, 16); m_conf[0, :, :4] = 0.2           # the west is the unsure side
        >>> td = TensorDict(m_explored=explored, m_obstacle=torch.zeros_like(explored), m_conf=m_conf,
        ...                 agent_local_cell=torch.tensor([[8, 8]]), batch_size=[1])
        >>> explorer = ConfidenceFrontier(resolution=0.1, agent_radius=0.0, min_distance=0.0, radius=0.3)
        >>> explorer(td)["goal"]                               # the west edge, 4 cells away, beside the doubt
        tensor([[-0.4375,  0.0625]])
        >>> explorer(td.exclude("m_conf"))["goal"]             # no m_conf: the nearest, the east (3 cells)
        tensor([[0.4375, 0.0625]])
    """

    def __init__(self, resolution: float, *, agent_radius: float = AGENT_RADIUS_M,
                 min_distance: float = MIN_FRONTIER_DISTANCE_M, weight: float = CONFIDENCE_WEIGHT_M,
                 radius: float = CONFIDENCE_RADIUS_M, seed: int = 0, goal_key: str = "goal",
                 backend: str = "auto") -> None:
        super().__init__(resolution, agent_radius=agent_radius, min_distance=min_distance, seed=seed,
                         goal_key=goal_key, backend=backend)
        for name, value in (("weight", weight), ("radius", radius)):
            if not value >= 0:
                raise ValueError(f"{name} must be >= 0 metres, got {value!r}")
        self.in_keys = [*self.in_keys, "m_conf"]
        self.weight = weight / resolution
        self.radius = round(radius / resolution)

    def _cell(self, explored: torch.Tensor, obstacle: torch.Tensor, agent: torch.Tensor,
              tensordict: TensorDictBase) -> tuple[torch.Tensor, torch.Tensor]:
        m_conf = tensordict.get("m_conf", None)
        if m_conf is None:
            return nearest_frontier_cell(explored, obstacle, agent, dilation=self.dilation,
                                         min_cells=self.min_cells, backend=self.backend)
        return confidence_frontier_cell(explored, obstacle, agent, m_conf, weight=self.weight,
                                        radius=self.radius, dilation=self.dilation, min_cells=self.min_cells,
                                        backend=self.backend)
