"""Planning: batched geodesic distance fields, the goal-to-action controller, and heuristic explorers.

- :func:`fmm_distance` (:mod:`~sea_torchrl.planning.fmm`): distance fields from goal cells, a batch of
  maps per call, with warm re-solves;
- :class:`FMMController` (:mod:`~sea_torchrl.planning.controller`): a long-term ``goal`` to low-level
  actions, for ``ClosedLoopMultiAction``; its pure steps in :mod:`~sea_torchrl.planning.waypoints`,
  :mod:`~sea_torchrl.planning.windows` and :mod:`~sea_torchrl.planning.dilate`;
- :class:`RandomGoal`, :class:`NearestFrontier`, :class:`UtilityFrontier`, :class:`ConfidenceFrontier`
  (:mod:`~sea_torchrl.planning.frontier`): goals without learning; :class:`BouncePolicy`: actions without
  a map;
- :class:`MapExExplorer` (:mod:`~sea_torchrl.planning.mapex`), :class:`PipeExplorer`
  (:mod:`~sea_torchrl.planning.pipe`): prediction-guided goals, by the information gain of
  :mod:`~sea_torchrl.planning.info_gain` at a viewpoint or along the path to it.

The goal convention and the agent radius are :mod:`sea_torchrl.geometry`'s.

Examples:
    >>> import torch
    >>> from sea_torchrl.planning import fmm_distance
    >>> free = torch.ones(1, 1, 4, dtype=torch.bool)
    >>> fmm_distance(free, torch.tensor([[[True, False, False, False]]]))
    tensor([[[0., 1., 2., 3.]]])
"""

from sea_torchrl.planning.bounce import BouncePolicy
from sea_torchrl.planning.controller import (
    MOVING,
    REACHED,
    UNREACHABLE,
    ControllerState,
    FMMController,
    pending_changes,
)
from sea_torchrl.planning.dilate import dilate_disk, disk_offsets, stamp_new_obstacles
from sea_torchrl.planning.fmm import fmm_distance
from sea_torchrl.planning.frontier import (
    ConfidenceFrontier,
    NearestFrontier,
    RandomGoal,
    UtilityFrontier,
    confidence_frontier_cell,
    disk_counts,
    frontier_mask,
    geodesic_from,
    nearest_frontier_cell,
    utility_frontier_cell,
)
from sea_torchrl.planning.mapex import MapExExplorer
from sea_torchrl.planning.pipe import PipeExplorer
from sea_torchrl.planning.waypoints import (
    collision_cells,
    goal_set,
    heading_action,
    short_term_goal,
    waypoint_offsets,
)
from sea_torchrl.planning.windows import gather_cells, gather_window, or_window

__all__ = [
    "MOVING",
    "REACHED",
    "UNREACHABLE",
    "BouncePolicy",
    "ConfidenceFrontier",
    "ControllerState",
    "FMMController",
    "MapExExplorer",
    "NearestFrontier",
    "PipeExplorer",
    "RandomGoal",
    "UtilityFrontier",
    "collision_cells",
    "confidence_frontier_cell",
    "dilate_disk",
    "disk_counts",
    "disk_offsets",
    "fmm_distance",
    "frontier_mask",
    "gather_cells",
    "gather_window",
    "geodesic_from",
    "goal_set",
    "heading_action",
    "nearest_frontier_cell",
    "or_window",
    "pending_changes",
    "short_term_goal",
    "stamp_new_obstacles",
    "utility_frontier_cell",
    "waypoint_offsets",
]
