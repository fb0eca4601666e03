"""PIPE-style explorer: MapEx's candidates scored by the gain along the whole path to them.

After PIPE (Baek, Moon, Kim et al., IROS 2025, arXiv 2503.07504): the information a goal is worth is what the
camera sees on the way there as well as at the end, counted once per cell (the union of the views), over the
path's length. A ray cast per path cell per candidate would cost K paths x hundreds of cells of casts; here
the views are shared instead:

1. the paths (:func:`path_views`): every candidate's path is walked back down the geodesic distance field
   to the agent (steepest descent over the 8 neighbours, all candidates of all maps in one batched walk);
   each cell passed is snapped to its block's centre (a waypoint) and to the heading of travel there
   (quantised to the ``views`` headings), giving an incidence (N, K, B * D) of waypoint views per path;
2. the views: every block centre's D view masks are cast once (they are MapEx's candidates already);
3. the union (:func:`~sea_torchrl.planning.info_gain.union_gain`): one batched matrix product counts, per
   candidate and cell, the waypoint views that see the cell; a cell seen by any of them, or from the
   endpoint at its best heading, counts once.

Examples:
    >>> import torch
    >>> distance = torch.arange(6.0).expand(1, 6, 6).contiguous()           # the agent in column 0
    >>> incidence = path_views(distance, torch.tensor([[[3, 5]]]), torch.tensor([[True]]), block=2, views=4)
    >>> incidence.view(1, 1, 9, 4)[0, 0].nonzero().tolist()                  # blocks 3, 4, 5 heading east
    [[3, 0], [4, 0], [5, 0]]
"""

from __future__ import annotations

import math

import torch
from tensordict import TensorDictBase

from sea_torchrl.camera import Camera
from sea_torchrl.planning.frontier import _first_frontier, frontier_mask
from sea_torchrl.planning.info_gain import heading_masks, scatter_masks, union_gain
from sea_torchrl.planning.mapex import (
    COARSEN,
    RAYS_PER_VIEW,
    SEMANTIC_WEIGHT,
    UNCERTAINTY_WEIGHT,
    VIEWS,
    Candidates,
    GainMaps,
    _PredictionExplorer,
    candidate_cells,
    gain_maps,
    mapex_gains,
    pick,
)

#: The 8 neighbour steps ``(drow, dcol)`` of the path walk, the straight ones first (they win ties).
_STEPS = ((0, 1), (1, 0), (0, -1), (-1, 0), (-1, -1), (-1, 1), (1, -1), (1, 1))


def path_views(distance: torch.Tensor, cells: torch.Tensor, valid: torch.Tensor, *, block: int,
               views: int) -> torch.Tensor:
    """Which waypoint views each candidate's path takes: (N, K, B * D) bool, index ``b * D + d``.

    The path from the agent to candidate ``k`` is the steepest descent of ``distance`` from the candidate
    back to the agent (the source, distance 0); at each cell passed, the agent travels from the next cell of
    the descent to this one: that direction, quantised to the ``views`` headings ``2 pi d / D``, and the
    cell's block make the view taken there. The candidate's own cell counts too (with the heading it is
    entered at).

    Args:
        distance: (N, M, M) float32 geodesic distance from the agent, cells (inf: unreachable).
        cells: (N, K, 2) int64 ``(row, col)`` candidates; valid: (N, K) bool (invalid ones take no view).
        block: cells per block side (M a multiple of it); views: D.
    """
    n, m, _ = distance.shape
    k = cells.shape[1]
    dev = distance.device
    g = m // block
    steps = torch.tensor(_STEPS, device=dev)  # (8, 2)
    # Heading of travel for each step: the agent moves against the descent, by -(drow, dcol); +row is +y.
    angle = torch.atan2(-steps[:, 0].double(), -steps[:, 1].double())
    heading = torch.remainder(torch.round(angle / (2 * math.pi / views)), views).long()  # (8,)
    padded = torch.nn.functional.pad(distance, (1, 1, 1, 1), value=math.inf).view(n, -1)
    row, col = cells[..., 0].clone(), cells[..., 1].clone()
    here = distance.view(n, -1).gather(1, row * m + col)  # (N, K)
    active = valid & torch.isfinite(here) & (here > 0)
    slots = g * g * views
    incidence = torch.zeros(n, k, slots + 1, dtype=torch.bool, device=dev)  # the last: a spare slot
    offsets = (steps[:, 0] * (m + 2) + steps[:, 1])  # (8,) flat offsets on the padded grid
    limit = int(torch.where(torch.isfinite(distance), distance, 0).amax()) * 2 + 2 if distance.numel() else 0
    for _ in range(limit):
        if not bool(active.any()):
            break
        flat = (row + 1) * (m + 2) + (col + 1)
        around = padded.gather(1, (flat[..., None] + offsets).view(n, -1)).view(n, k, 8)
        low, which = around.min(-1)
        moving = active & (low < here)
        b = (row // block) * g + col // block
        slot = b * views + heading[which]
        incidence.scatter_(2, torch.where(moving, slot, slots)[..., None], True)
        row = torch.where(moving, row + steps[which, 0], row)
        col = torch.where(moving, col + steps[which, 1], col)
        here = torch.where(moving, low, here)
        active = moving & (here > 0)
    return incidence[..., :slots]


def coarse_distance(distance: torch.Tensor, factor: int) -> torch.Tensor:
    """(N, M, M) -> (N, M // factor, M // factor): the least distance within each block (the path walk runs
    on the gain's coarse grid: ``factor`` times fewer steps)."""
    n, m, _ = distance.shape
    g = m // factor
    return distance.view(n, g, factor, g, factor).amin((2, 4))


def pipe_gains(maps: GainMaps, cand: Candidates, *, block: int, factor: int, camera: Camera,
               resolution: float, views: int, rays_per_view: int) -> tuple[torch.Tensor, torch.Tensor]:
    """Each candidate's endpoint gain (its best heading's mask) and pathwise gain (the union of the views
    along its path and at its end), (N, K) float32 m^2 each, on the same cell masks: the pathwise one is at
    least the endpoint one, and counts a cell seen from several views once."""
    heading_gain, flat, seen, ring = mapex_gains(maps, cand, factor=factor, camera=camera,
                                                 resolution=resolution, views=views,
                                                 rays_per_view=rays_per_view)
    n, k2 = flat.shape[:2]
    cells = maps.weight.shape[1]
    # Each candidate's own view: the samples its best heading sees.
    best = heading_gain.argmax(-1)  # (N, K)
    own = scatter_masks(flat, seen & ring.in_view[best], cells)  # (N, K, C)
    # The waypoints' views: the block centres (the candidates' second half) at every heading.
    waypoints = heading_masks(flat[:, k2 // 2 :], seen[:, k2 // 2 :], ring, cells).reshape(n, -1, cells)
    incidence = path_views(coarse_distance(maps.distance, factor), cand.cell // factor, cand.valid,
                           block=block // factor, views=views)
    path = union_gain(waypoints, incidence, own, maps.weight)
    return (own.to(torch.float32) * maps.weight[:, None]).sum(-1), path


def pipe_cell(explored: torch.Tensor, obstacle: torch.Tensor, agent_cell: torch.Tensor, *, resolution: float,
              camera: Camera, labels: torch.Tensor | None = None, m_conf: torch.Tensor | None = None,
              kind: str = "coverage", uncertainty_weight: float = UNCERTAINTY_WEIGHT,
              semantic_weight: float = SEMANTIC_WEIGHT, block: int = 16, factor: int = COARSEN,
              views: int = VIEWS, rays_per_view: int = RAYS_PER_VIEW, cost_floor: float = 0.0,
              dilation: int = 0, min_cells: float = 0.0,
              backend: str = "auto") -> tuple[torch.Tensor, torch.Tensor]:
    """PIPE's goal: the candidate of highest pathwise gain (:func:`pipe_gains`) over
    ``max(path, cost_floor)``; the arguments and the result are
    :func:`~sea_torchrl.planning.mapex.mapex_cell`'s."""
    maps = gain_maps(explored, obstacle, agent_cell, resolution=resolution, camera=camera, labels=labels,
                     m_conf=m_conf, kind=kind, uncertainty_weight=uncertainty_weight,
                     semantic_weight=semantic_weight, factor=factor, dilation=dilation, backend=backend)
    cand = candidate_cells(explored, obstacle, maps.occluder_fine, maps.distance, block)
    gain = pipe_gains(maps, cand, block=block, factor=factor, camera=camera, resolution=resolution,
                      views=views, rays_per_view=rays_per_view)[1]
    score = gain / cand.distance.clamp(min=max(cost_floor, 1.0))
    nearest = _first_frontier(maps.distance, frontier_mask(explored, obstacle), min_cells)
    return pick(score, cand, min_cells, nearest)


class PipeExplorer(_PredictionExplorer):
    """PIPE-style explorer: MapEx's candidates, each scored by the union of what the camera sees along the
    path to it and at its end, per metre.

    Card: as :class:`~sea_torchrl.planning.mapex.MapExExplorer`'s (same keys, arguments and fallbacks); the
    goal is :func:`pipe_cell`'s.

    Examples:
        >>> from tensordict import TensorDict
        >>> explored = torch.zeros(1, 64, 64, dtype=torch.bool); explored[0, 28:36, 4:60] = True
        >>> td = TensorDict(m_explored=explored, m_obstacle=torch.zeros_like(explored),
        ...                 agent_local_cell=torch.tensor([[32, 32]]), batch_size=[1])
        >>> PipeExplorer(resolution=0.1, min_distance=0.0)(td)["goal"].shape
        torch.Size([1, 2])
    """

    def _cell(self, explored: torch.Tensor, obstacle: torch.Tensor, agent: torch.Tensor,
              tensordict: TensorDictBase) -> tuple[torch.Tensor, torch.Tensor]:
        return pipe_cell(explored, obstacle, agent, **self._settings(tensordict))
