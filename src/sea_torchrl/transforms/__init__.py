"""The TorchRL transforms of the pipeline: mapping, metrics, SEA's local and full mappers, and the base
they share. Compose them in a ``TransformedEnv`` over the simulator (see ``docs/transforms.md``)::

    from sea_torchrl.transforms import SemanticMapping, ExplorationMetrics, MapCompletion, ...

Every transform here keeps per-env state and subclasses :class:`EnvTransform`; the full-size maps are read
through :func:`full_maps` (a :class:`FullMaps`).
"""

from sea_torchrl.transforms.base import EnvTransform, find_transform
from sea_torchrl.transforms.completed_metrics import CompletedMapMetrics
from sea_torchrl.transforms.confidence_estimation import ConfidenceEstimation
from sea_torchrl.transforms.exploration_metrics import ExplorationMetrics
from sea_torchrl.transforms.full_mapper import ConfidenceAwareFullMapper
from sea_torchrl.transforms.full_maps import FullMaps, completed_full_map, confidence_full_map, full_maps
from sea_torchrl.transforms.map_completion import MapCompletion
from sea_torchrl.transforms.sea_reward import SEAReward
from sea_torchrl.transforms.semantic_mapping import SemanticMapping

__all__ = [
    "CompletedMapMetrics",
    "ConfidenceAwareFullMapper",
    "ConfidenceEstimation",
    "EnvTransform",
    "ExplorationMetrics",
    "FullMaps",
    "MapCompletion",
    "SEAReward",
    "SemanticMapping",
    "completed_full_map",
    "confidence_full_map",
    "find_transform",
    "full_maps",
]
