"""MapEx-style explorer: the viewpoint of highest probabilistic information gain per metre of path.

After MapEx (Ho, Kim et al., ICRA 2025, arXiv 2409.15590): candidate viewpoints are scored by what a sensor
would see from them in the *predicted* map, weighted by how unsure the prediction is there, over the path
cost. Here, on the local maps that ``SemanticMapping``, ``MapCompletion`` and ``ConfidenceEstimation`` write:

- candidates (:func:`candidate_cells`): per block of ``block`` x ``block`` cells, the geodesically nearest
  reachable frontier cell of the projected map, and the block's centre cell where it is reachable and not a
  predicted occluder (a thinned set of reachable cells, so that a room seen through a doorway counts);
- the gain of a candidate (:mod:`~sea_torchrl.planning.info_gain`): the camera's rays from it, at ``views``
  headings, over the predicted occluders of ``m_cmplt`` on a grid ``coarsen`` times coarser than the map;
  the cells seen summed with weights ``unknown * ((1 - a) + a (1 - m_conf))`` (m^2), the best heading's sum;
- the goal: the candidate of highest ``gain / max(path, cost_floor)`` among those at least ``min_distance``
  away (when any is), the path the geodesic distance of :func:`~sea_torchrl.planning.frontier.geodesic_from`
  (obstacles inflated by the agent radius, unknown cells free).

:class:`~sea_torchrl.planning.pipe.PipeExplorer` scores the same candidates by the gain along the whole path.
docs/explorers.md says what is kept from the paper and what is changed.

Examples:
    >>> import torch
    >>> from tensordict import TensorDict
    >>> explored = torch.zeros(1, 64, 64, dtype=torch.bool); explored[0, 24:40, 8:40] = True
    >>> td = TensorDict(m_explored=explored, m_obstacle=torch.zeros_like(explored),
    ...                 agent_local_cell=torch.tensor([[32, 12]]), batch_size=[1])
    >>> goal = MapExExplorer(resolution=0.1, min_distance=0.0)(td)["goal"]
    >>> goal.shape, bool((goal.abs() <= 1).all())
    (torch.Size([1, 2]), True)
"""

from __future__ import annotations

import math
from typing import NamedTuple

import torch
from tensordict import TensorDictBase

from sea_torchrl.camera import Camera
from sea_torchrl.geometry import AGENT_RADIUS_M
from sea_torchrl.planning.dilate import dilate_disk
from sea_torchrl.planning.frontier import (
    COST_FLOOR_M,
    MIN_FRONTIER_DISTANCE_M,
    _first_frontier,
    _FrontierExplorer,
    frontier_mask,
    geodesic_from,
)
from sea_torchrl.planning.info_gain import (
    GAIN_KINDS,
    cell_weights,
    coarsen,
    heading_gains,
    predicted_occluders,
    ring_rays,
    view_cells,
)

#: Side of the candidate blocks, metres: one frontier viewpoint and one reachable cell per 0.6 m block
#: (64 blocks of 16 cells on the 4.8 m local map).
BLOCK_M = 0.6
#: The gain's grid is this many times coarser than the map (0.15 m cells): the ray casts cost the square of
#: it less, and a 0.15 m cell is still well under a doorway (about 0.9 m).
COARSEN = 4
#: Headings sampled per viewpoint (45 degrees apart; the camera's field of view is 79 degrees, so
#: neighbouring headings overlap).
VIEWS = 8
#: Rays per heading step: 64 rays around a viewpoint, 5.6 degrees apart (at 3 m, 0.29 m: two coarse cells);
#: a heading sees the 15 of them within the camera's 79 degree field of view.
RAYS_PER_VIEW = 8
#: Weight ``a`` of the uncertainty ``1 - m_conf`` against the plain unknown area in the cell weights
#: (:func:`~sea_torchrl.planning.info_gain.cell_weights`); 1 is MapEx's gain, uncertainty only.
UNCERTAINTY_WEIGHT = 1.0
#: Extra weight of object-class cells in the semantic gain.
SEMANTIC_WEIGHT = 1.0


class Candidates(NamedTuple):
    """Candidate viewpoints of each map: ``(N, K, 2)`` int64 ``cell`` ``(row, col)``, ``(N, K)`` bool
    ``valid``, ``(N, K)`` float32 ``distance`` (cells, geodesic from the agent); the first ``B`` are the
    blocks' frontier viewpoints, the next ``B`` their centre cells."""

    cell: torch.Tensor
    valid: torch.Tensor
    distance: torch.Tensor


def block_view(t: torch.Tensor, block: int) -> torch.Tensor:
    """(N, M, M) -> (N, B, block * block), the cells of each ``block`` x ``block`` block (M a multiple)."""
    n, m, _ = t.shape
    g = m // block
    return t.view(n, g, block, g, block).permute(0, 1, 3, 2, 4).reshape(n, g * g, block * block)


def candidate_cells(explored: torch.Tensor, obstacle: torch.Tensor, occluder: torch.Tensor,
                    distance: torch.Tensor, block: int) -> Candidates:
    """The candidates of :mod:`this module <sea_torchrl.planning.mapex>`'s docstring.

    Args:
        explored, obstacle: (N, M, M) bool, the projected map.
        occluder: (N, M, M) bool, predicted occluders (a block centre there is no candidate).
        distance: (N, M, M) float32 geodesic distance from the agent, cells (inf: unreachable).
        block: cells per block side; M must be a multiple of it.

    Examples:
        >>> explored = torch.zeros(1, 4, 4, dtype=torch.bool); explored[0, :, :2] = True
        >>> free = torch.zeros_like(explored)
        >>> distance = torch.arange(4.0).expand(1, 4, 4).contiguous()      # the agent in column 0
        >>> c = candidate_cells(explored, free, free, distance, 2)
        >>> c.cell[0, :4].tolist(), c.valid[0, :4].tolist()               # frontier viewpoints
        ([[0, 1], [0, 2], [2, 1], [2, 2]], [True, False, True, False])
        >>> c.cell[0, 4:].tolist(), c.valid[0].tolist()[4:]                # the block centres
        ([[1, 1], [1, 3], [3, 1], [3, 3]], [True, True, True, True])
    """
    n, m, _ = explored.shape
    if m % block:
        raise ValueError(f"the local map side {m} must be a multiple of the candidate block {block} cells")
    g = m // block
    dev = explored.device
    frontier = frontier_mask(explored, obstacle) & torch.isfinite(distance)
    d = block_view(distance, block)
    cost, inner = torch.where(block_view(frontier, block), d, math.inf).min(-1)  # (N, B)
    base = torch.arange(g * g, device=dev)
    rows = (base // g)[None] * block + inner // block
    cols = (base % g)[None] * block + inner % block
    front = torch.stack((rows, cols), -1)
    # The block centres (the cell right and below the middle for an even block).
    centre = torch.stack(((base // g) * block + block // 2, (base % g) * block + block // 2), -1)
    centre = centre[None].expand(n, -1, -1)
    flat = centre[..., 0] * m + centre[..., 1]
    c_dist = distance.view(n, -1).gather(1, flat)
    blocked = occluder.view(n, -1).gather(1, flat) | obstacle.view(n, -1).gather(1, flat)
    c_ok = torch.isfinite(c_dist) & ~blocked
    return Candidates(torch.cat((front, centre), 1), torch.cat((torch.isfinite(cost), c_ok), 1),
                      torch.cat((cost, c_dist), 1))


class GainMaps(NamedTuple):
    """What the gains are computed from: the coarse ``occluder`` (N, G, G) bool and ``weight`` (N, G * G)
    float32 m^2, the fine ``distance`` (N, M, M) float32 cells and ``occluder_fine`` (N, M, M) bool."""

    occluder: torch.Tensor
    weight: torch.Tensor
    distance: torch.Tensor
    occluder_fine: torch.Tensor


def gain_maps(explored: torch.Tensor, obstacle: torch.Tensor, agent_cell: torch.Tensor, *, resolution: float,
              camera: Camera, labels: torch.Tensor | None, m_conf: torch.Tensor | None, kind: str,
              uncertainty_weight: float, semantic_weight: float, factor: int, dilation: int,
              backend: str) -> GainMaps:
    """The predicted occluders (tall classes of ``labels``, else the seen obstacles), the cell weights
    (:func:`~sea_torchrl.planning.info_gain.cell_weights`) and the path distances, fine and coarse."""
    distance = geodesic_from(agent_cell, ~dilate_disk(obstacle, dilation), obstacle, dilation + 1.0, backend)
    occluder = obstacle if labels is None else predicted_occluders(labels, camera.mount_height)
    weight = cell_weights(explored, resolution, kind=kind, m_conf=m_conf, labels=labels,
                          uncertainty_weight=uncertainty_weight, semantic_weight=semantic_weight)
    occ_c, w_c = coarsen(occluder, weight, factor)
    return GainMaps(occ_c, w_c.flatten(1), distance, occluder)


def viewpoint_casts(cells: torch.Tensor, valid: torch.Tensor, occluder: torch.Tensor, factor: int,
                    camera: Camera, resolution: float, views: int, rays_per_view: int) -> tuple:
    """The ring of rays from each candidate cell (fine ``(row, col)``, (N, K, 2)) over the coarse occluders:
    ``(flat, seen, ring)``, :func:`~sea_torchrl.planning.info_gain.view_cells`'s (N, K, S, A) samples (none
    seen from invalid candidates) and the :class:`~sea_torchrl.planning.info_gain.RingRays`."""
    start = torch.stack((cells[..., 1], cells[..., 0]), -1).to(torch.float32).add_(0.5).div_(factor)
    ring = ring_rays(camera, resolution * factor, views, rays_per_view, device=occluder.device)
    flat, seen = view_cells(occluder, start, 0.0, ring.fan)
    return flat, seen & valid[..., None, None], ring


def pick(score: torch.Tensor, cand: Candidates, min_cells: float, frontier_only_fallback: tuple) -> tuple:
    """The candidate of highest ``score`` (N, K) among the valid ones at ``>= min_cells`` (all valid ones when
    none is that far); where no candidate scores above 0, the nearest frontier cell
    (``frontier_only_fallback``: its ``(cell, found)``). Returns ``(cell (N, 2), found (N,))``."""
    n = score.shape[0]
    far = cand.valid & (cand.distance >= min_cells)
    use = torch.where(far.any(1, keepdim=True), far, cand.valid)
    masked = torch.where(use, score, -math.inf)
    best = masked.argmax(1)
    batch = torch.arange(n, device=score.device)
    cell = cand.cell[batch, best]
    good = masked[batch, best] > 0
    near_cell, near_found = frontier_only_fallback
    return torch.where(good[:, None], cell, near_cell), good | near_found


def mapex_gains(maps: GainMaps, cand: Candidates, *, factor: int, camera: Camera, resolution: float,
                views: int, rays_per_view: int) -> tuple:
    """Each candidate's gain at each heading, (N, K, D) float32 m^2 (the area integral of
    :func:`~sea_torchrl.planning.info_gain.heading_gains`), with the casts ``(flat, seen, ring)`` it came
    from."""
    flat, seen, ring = viewpoint_casts(cand.cell, cand.valid, maps.occluder, factor, camera, resolution,
                                       views, rays_per_view)
    cell = resolution * factor
    gain = heading_gains(flat, seen, maps.weight / (cell * cell), ring, cell)
    return gain, flat, seen, ring


def mapex_cell(explored: torch.Tensor, obstacle: torch.Tensor, agent_cell: torch.Tensor, *, resolution: float,
               camera: Camera, labels: torch.Tensor | None = None, m_conf: torch.Tensor | None = None,
               kind: str = "coverage", uncertainty_weight: float = UNCERTAINTY_WEIGHT,
               semantic_weight: float = SEMANTIC_WEIGHT, block: int = 16, factor: int = COARSEN,
               views: int = VIEWS, rays_per_view: int = RAYS_PER_VIEW, cost_floor: float = 0.0,
               dilation: int = 0, min_cells: float = 0.0,
               backend: str = "auto") -> tuple[torch.Tensor, torch.Tensor]:
    """MapEx's goal: the candidate of highest best-heading gain over ``max(path, cost_floor)`` (cells).

    Args:
        explored, obstacle: (N, M, M) bool, the projected map; agent_cell: (N, 2) int64 ``(row, col)``.
        resolution: metres per cell; camera: the simulator's camera (range, field of view, height).
        labels: (N, M, M) uint8 ``m_cmplt`` (None: the seen obstacles occlude, unknown cells are free).
        m_conf: (N, M, M) float32 confidence (None: uncertainty 1 on unknown cells).
        kind, uncertainty_weight, semantic_weight: :func:`~sea_torchrl.planning.info_gain.cell_weights`'s.
        block: candidate block side, cells; factor: the gain grid's coarsening; views: headings;
        rays_per_view: rays per heading step (``views * rays_per_view`` around a viewpoint).
        cost_floor, min_cells: cells; dilation: obstacle inflation of the paths, cells.
        backend: the geodesic distances'.

    Returns:
        cell (N, 2) int64 ``(row, col)`` and found (N,) bool (False: no reachable candidate).
    """
    maps = gain_maps(explored, obstacle, agent_cell, resolution=resolution, camera=camera, labels=labels,
                     m_conf=m_conf, kind=kind, uncertainty_weight=uncertainty_weight,
                     semantic_weight=semantic_weight, factor=factor, dilation=dilation, backend=backend)
    cand = candidate_cells(explored, obstacle, maps.occluder_fine, maps.distance, block)
    gain = mapex_gains(maps, cand, factor=factor, camera=camera, resolution=resolution, views=views,
                       rays_per_view=rays_per_view)[0].amax(-1)  # (N, K) m^2, the best heading's
    score = gain / cand.distance.clamp(min=max(cost_floor, 1.0))
    nearest = _first_frontier(maps.distance, frontier_mask(explored, obstacle), min_cells)
    return pick(score, cand, min_cells, nearest)


class _PredictionExplorer(_FrontierExplorer):
    """Shared shell of :class:`MapExExplorer` and the PIPE explorer: the keys they read and their settings.

    Reads ``m_cmplt`` (predicted occluders and classes) and ``m_conf`` (uncertainty) where the tensordict
    has them (completion on); without them the gain is the unknown area the camera would see, the seen
    obstacles occluding.
    """

    def __init__(self, resolution: float, *, camera: Camera | None = None, gain: str = "coverage",
                 agent_radius: float = AGENT_RADIUS_M, min_distance: float = MIN_FRONTIER_DISTANCE_M,
                 cost_floor: float = COST_FLOOR_M, uncertainty_weight: float = UNCERTAINTY_WEIGHT,
                 semantic_weight: float = SEMANTIC_WEIGHT, block_size: float = BLOCK_M,
                 coarsen_factor: int = COARSEN, views: int = VIEWS, rays_per_view: int = RAYS_PER_VIEW,
                 seed: int = 0, goal_key: str = "goal", backend: str = "auto") -> None:
        super().__init__(resolution, agent_radius=agent_radius, min_distance=min_distance, seed=seed,
                         goal_key=goal_key, backend=backend)
        if gain not in GAIN_KINDS:
            raise ValueError(f"gain must be one of {GAIN_KINDS}; got {gain!r}")
        if not cost_floor >= 0:
            raise ValueError(f"cost_floor must be >= 0 metres, got {cost_floor!r}")
        if not 0.0 <= uncertainty_weight <= 1.0:
            raise ValueError(f"uncertainty_weight must lie in [0, 1]; got {uncertainty_weight!r}")
        if not semantic_weight >= 0:
            raise ValueError(f"semantic_weight must be >= 0; got {semantic_weight!r}")
        for name, value in (("coarsen_factor", coarsen_factor), ("views", views),
                            ("rays_per_view", rays_per_view)):
            if not (isinstance(value, int) and value >= 1):
                raise ValueError(f"{name} must be an int >= 1; got {value!r}")
        if rays_per_view % 2:
            raise ValueError(f"rays_per_view must be even; got {rays_per_view}")
        if not block_size > 0:
            raise ValueError(f"block_size must be > 0 metres, got {block_size!r}")
        self.camera = Camera() if camera is None else camera
        self.gain = gain
        self.cost_floor = cost_floor / resolution
        self.uncertainty_weight = float(uncertainty_weight)
        self.semantic_weight = float(semantic_weight)
        self.factor = coarsen_factor
        # Blocks of a whole number of coarse cells.
        self.block = max(1, round(block_size / resolution / coarsen_factor)) * coarsen_factor
        self.views = views
        self.rays_per_view = rays_per_view

    def _settings(self, tensordict: TensorDictBase) -> dict:
        return dict(resolution=self.resolution, camera=self.camera, labels=tensordict.get("m_cmplt", None),
                    m_conf=tensordict.get("m_conf", None), kind=self.gain,
                    uncertainty_weight=self.uncertainty_weight, semantic_weight=self.semantic_weight,
                    block=self.block, factor=self.factor, views=self.views, rays_per_view=self.rays_per_view,
                    cost_floor=self.cost_floor, dilation=self.dilation, min_cells=self.min_cells,
                    backend=self.backend)


class MapExExplorer(_PredictionExplorer):
    """MapEx-style explorer: the viewpoint of highest predicted, uncertainty-weighted visible area per metre.

    Card: in keys ``m_explored``, ``m_obstacle`` (N, M, M) bool, ``agent_local_cell`` (N, 2) int64, and where
    present ``m_cmplt`` (N, M, M) uint8 and ``m_conf`` (N, M, M) float32 (completion on); out keys ``goal``
    (N, 2) float32 in [-1, 1]^2 (the chosen cell's centre); state: the fallback's generator. The goal is
    :func:`mapex_cell`'s; the nearest frontier where no candidate has any gain; a uniform random goal where
    nothing is reachable. M must be a multiple of the candidate block (16 cells by default).

    Args:
        resolution: metres per map cell.
        camera: the simulator's camera (default :class:`~sea_torchrl.camera.Camera`): range, field of view
            and height of the rays.
        gain: ``coverage`` or ``semantic`` (:func:`~sea_torchrl.planning.info_gain.cell_weights`).
        agent_radius: metres, obstacle inflation of the paths.
        min_distance: metres (geodesic): nearer candidates only when no other is valid.
        cost_floor: metres, the least path cost a candidate's gain is divided by.
        uncertainty_weight: ``a`` in [0, 1] (1: uncertainty only, MapEx; 0: unknown area only).
        semantic_weight: extra weight of object-class cells (``gain="semantic"``).
        block_size: metres, candidate block side (rounded to whole coarse cells).
        coarsen_factor: the gain grid is this many times coarser than the map.
        views: headings sampled per viewpoint.
        rays_per_view: rays per heading step (``views * rays_per_view`` around a viewpoint).
        seed, goal_key, backend: as :class:`~sea_torchrl.planning.frontier.NearestFrontier`'s.

    Examples:
        >>> from tensordict import TensorDict
        >>> explored = torch.zeros(1, 64, 64, dtype=torch.bool); explored[0, 28:36, 4:60] = True  # a corridor
        >>> td = TensorDict(m_explored=explored, m_obstacle=torch.zeros_like(explored),
        ...                 agent_local_cell=torch.tensor([[32, 32]]), batch_size=[1])
        >>> MapExExplorer(resolution=0.1, min_distance=0.0)(td)["goal"].shape
        torch.Size([1, 2])
    """

    def _cell(self, explored: torch.Tensor, obstacle: torch.Tensor, agent: torch.Tensor,
              tensordict: TensorDictBase) -> tuple[torch.Tensor, torch.Tensor]:
        return mapex_cell(explored, obstacle, agent, **self._settings(tensordict))
