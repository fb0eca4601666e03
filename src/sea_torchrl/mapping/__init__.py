"""Depth + semantics + pose -> top-down class maps, and the paper's coverage metrics, as batched torch
functions over ``(N, ...)`` tensors (any device; compiled CPU kernels behind ``backend``).

The public catalogue, one module per stage: :mod:`~sea_torchrl.mapping.projection` (a frame into the cells it
observes), :mod:`~sea_torchrl.mapping.frame` (the records passed on), :mod:`~sea_torchrl.mapping.fusion`
(into the full maps, by the rules and evidence of :mod:`~sea_torchrl.mapping.evidence`, views ranked by
:mod:`~sea_torchrl.mapping.view_quality`), :mod:`~sea_torchrl.mapping.near_floor` (the free floor below the
image), :mod:`~sea_torchrl.mapping.crops` (local maps), :mod:`~sea_torchrl.mapping.metrics` (CovP / ASCP,
CovC / ASCC) and :mod:`~sea_torchrl.mapping.confidence_fusion` (local completed maps into full ones). Modules
and names with a leading underscore (the kernels, the shared ray tables, the input checks) are private.

Examples:
    >>> import torch
    >>> from sea_torchrl.mapping import coverage_area
    >>> coverage_area(torch.tensor([[[0, 1], [2, 0]]], dtype=torch.uint8), 0.5)   # CovP, m^2
    tensor([0.5000])
"""

from sea_torchrl.mapping.confidence_fusion import (
    CONFIDENCE_STEPS,
    completed_map,
    dequantize_confidence,
    fuse_confidence,
    gate_projected,
    quantize_confidence,
    window_cells,
)
from sea_torchrl.mapping.crops import crop_at, local_crop
from sea_torchrl.mapping.evidence import (
    DEFAULT_FUSION,
    FUSION_MODES,
    MAX_WEIGHT,
    VOTE_SHIFT,
    ViewEvidence,
    check_fusion,
    vote_weight,
)
from sea_torchrl.mapping.frame import HEIGHT_LEVELS, SURFACE_NUDGE_CELLS, FrameProjection, FusedCells
from sea_torchrl.mapping.fusion import fuse_window
from sea_torchrl.mapping.metrics import (
    SNAP_TOLERANCE_CELLS,
    accurate_semantic_coverage,
    area_of,
    coverage_area,
    coverage_deltas,
    ground_truth_in_map_frame,
    snap_origin,
)
from sea_torchrl.mapping.near_floor import blind_floor_distance, mark_near_floor, near_floor_cells
from sea_torchrl.mapping.projection import (
    HeightBands,
    camera_to_world,
    depth_to_camera_points,
    project_frame,
    window_size,
)
from sea_torchrl.mapping.view_quality import NEAR_RANGE, QUALITY_LEVELS, check_near_range, view_quality

__all__ = [
    # projection of a frame
    "HeightBands",
    "camera_to_world",
    "depth_to_camera_points",
    "project_frame",
    "window_size",
    # the records passed on
    "FrameProjection",
    "FusedCells",
    "HEIGHT_LEVELS",
    "SURFACE_NUDGE_CELLS",
    # view quality
    "NEAR_RANGE",
    "QUALITY_LEVELS",
    "check_near_range",
    "view_quality",
    # fusion and its evidence, near floor, crops
    "fuse_window",
    "DEFAULT_FUSION",
    "FUSION_MODES",
    "MAX_WEIGHT",
    "VOTE_SHIFT",
    "ViewEvidence",
    "check_fusion",
    "vote_weight",
    "blind_floor_distance",
    "mark_near_floor",
    "near_floor_cells",
    "crop_at",
    "local_crop",
    # metrics
    "SNAP_TOLERANCE_CELLS",
    "accurate_semantic_coverage",
    "area_of",
    "coverage_area",
    "coverage_deltas",
    "ground_truth_in_map_frame",
    "snap_origin",
    # confidence-aware fusion of completed maps
    "CONFIDENCE_STEPS",
    "completed_map",
    "dequantize_confidence",
    "fuse_confidence",
    "gate_projected",
    "quantize_confidence",
    "window_cells",
]
