"""``python -m sea_torchrl.train recipe=impact``: ``recipe=semexp``'s run (PPO, ``policy.pt``, the val
evaluation, ``learning_curve.csv``, ``metrics.json``) with :class:`ImpactLearner`."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from sea_torchrl.baselines.impact.learner import ImpactLearner
from sea_torchrl.baselines.impact.recipe import ImpactRecipe
from sea_torchrl.baselines.semexp import run as semexp_run
from sea_torchrl.config import RunConfig


def run(cfg: RunConfig, recipe: ImpactRecipe, out_dir: str | Path) -> dict[str, Any]:
    """The whole recipe; returns ``metrics.json``'s content (:func:`sea_torchrl.baselines.semexp.run.run`)."""
    return semexp_run.run(cfg, recipe, out_dir, learner_cls=ImpactLearner)
