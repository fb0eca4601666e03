"""SEA's completion and confidence networks (SSCNav's ResNet FCN, paper III.B), their equations and
checkpoints. ``docs/models.md`` is the guide::

    from sea_torchrl.models import CompletionNet, ConfidenceNet, load_completion_checkpoint

    completion, confidence, meta = load_completion_checkpoint("")   # the shipped default pair

- :mod:`~sea_torchrl.models.resnet_fcn`: :class:`ResNetFCN` and its presets, :class:`CompletionNet`
  (``m_proj -> m_pred`` logits), :class:`ConfidenceNet` (``(m_pred, m_proj) -> confidence`` logits);
- :mod:`~sea_torchrl.models.completion_v2`: :class:`CompletionNetV2`, one small trunk with features at M/8,
  skip connections and a confidence head (:class:`TrunkConfidence` is that head, called like a
  ``ConfidenceNet``): the recipe's default architecture since issue 15 (the shipped checkpoint stays v1);
- :mod:`~sea_torchrl.models.completion_ops`: :func:`complete` (``m_cmplt`` from ``m_proj`` and ``m_pred``)
  and the two training losses;
- :mod:`~sea_torchrl.models.checkpoint`: saving and loading a network pair with its metadata.

SEA's goal policy (actor and critics) lives with its recipe, in :mod:`sea_torchrl.sac`.
"""

from sea_torchrl.models.checkpoint import (
    DEFAULT_CHECKPOINT,
    load_completion_checkpoint,
    save_completion_checkpoint,
)
from sea_torchrl.models.completion_ops import (
    accuracy_target,
    complete,
    completion_loss,
    confidence_loss,
    unseen_mask,
)
from sea_torchrl.models.completion_v2 import V2_PRESETS, CompletionNetV2, TrunkConfidence, UNetSpec
from sea_torchrl.models.resnet_fcn import (
    PRESETS,
    SIZE_MULTIPLE,
    CompletionNet,
    ConfidenceNet,
    FCNSpec,
    ResNetFCN,
    count_parameters,
    one_hot_map,
)

__all__ = [
    "DEFAULT_CHECKPOINT",
    "PRESETS",
    "SIZE_MULTIPLE",
    "CompletionNet",
    "CompletionNetV2",
    "ConfidenceNet",
    "FCNSpec",
    "ResNetFCN",
    "TrunkConfidence",
    "UNetSpec",
    "V2_PRESETS",
    "accuracy_target",
    "complete",
    "completion_loss",
    "confidence_loss",
    "count_parameters",
    "load_completion_checkpoint",
    "one_hot_map",
    "save_completion_checkpoint",
    "unseen_mask",
]
