"""``python -m sea_torchrl.train recipe=<name> [key=value ...]``: every training recipe behind one command.

**Config design.** The root node is :class:`TrainConfig`: the run-wide :class:`~sea_torchrl.config.RunConfig`
(seed, device, env with its noise, mapping, planner, completion), ``out_dir``, and ``recipe``, a hydra config
group. Each option of the group is a file ``recipes/recipe/<name>.yaml`` whose defaults list pulls the
recipe's own structured config from the ConfigStore (group ``recipe_schema``), so ``recipe.*`` overrides are
typed and checked by that dataclass, and a key the recipe does not declare is refused::

    # recipes/recipe/completion.yaml
    defaults:
      - /recipe_schema/completion@_here_     # CompletionRecipe: fields, one-line docs, checks
      - _self_

Every recipe dataclass has a ``name`` equal to its file name; :data:`RECIPES` maps the name to the schema and
to the function that runs it, ``run(cfg, recipe, out_dir) -> dict``. Adding a recipe (``sac``, say) is a
dataclass with ``name: str = "sac"``, one ``RECIPES`` entry and ``recipes/recipe/sac.yaml``; nothing else
changes. ``recipe`` has no default: ``python -m sea_torchrl.train`` alone lists the recipes.

The run checks the composed config (a bad value fails before any work, in one line naming its key), prints it
and saves it as ``config.yaml`` in the run folder ``out_dir`` (default ``outputs/train/<recipe>``), where the
recipe writes its outputs. Rerunning with the same ``out_dir`` resumes an interrupted run.

Recipes:

- ``sac`` and ``sac_hour`` (:mod:`sea_torchrl.sac`, ``docs/sac.md``): SEA's goal policy trained with SAC
  over the pipeline with completion and the SEA reward, then evaluated on val against random goals; ``sac``
  is the package's main job (minutes on a CPU), ``sac_hour`` the first real test (about an hour).
- ``completion`` (:mod:`sea_torchrl.completion.trainer`, ``docs/completion.md``): collects completion pairs
  if needed, trains the completion then the confidence network, reports on val.
- ``semexp`` (:mod:`sea_torchrl.baselines.semexp`, ``docs/baselines.md``): the SemExp-style global policy,
  PPO on the increase of explored area, then evaluated on val.
- ``impact`` (:mod:`sea_torchrl.baselines.impact`, ``docs/baselines.md``): the same policy and PPO on the
  impact reward (a learned feature of the depth view, its change over a visit count), then val.

Examples:
    >>> from sea_torchrl.completion.trainer import CompletionRecipe
    >>> cfg = TrainConfig(recipe=CompletionRecipe())
    >>> resolve_out_dir(cfg)
    'outputs/train/completion'
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from hydra.core.config_store import ConfigStore
from omegaconf import MISSING, DictConfig, OmegaConf

from sea_torchrl.atomic import atomic_write
from sea_torchrl.baselines.impact import run as impact_run
from sea_torchrl.baselines.impact.recipe import ImpactRecipe
from sea_torchrl.baselines.semexp import run as semexp_run
from sea_torchrl.baselines.semexp.recipe import SemExpRecipe
from sea_torchrl.cli import command
from sea_torchrl.completion import trainer as completion_trainer
from sea_torchrl.config import RunConfig, check
from sea_torchrl.sac import run as sac_run
from sea_torchrl.sac.recipe import SACRecipe


@dataclass(frozen=True)
class Recipe:
    """One training recipe: its structured config and the function that runs it."""

    schema: type
    run: Callable[[RunConfig, Any, str], dict]


#: Recipe name -> schema and run function; each also has ``recipes/recipe/<name>.yaml``.
RECIPES: dict[str, Recipe] = {
    "completion": Recipe(completion_trainer.CompletionRecipe, completion_trainer.run),
    "impact": Recipe(ImpactRecipe, impact_run.run),
    "sac": Recipe(SACRecipe, sac_run.run),
    "sac_hour": Recipe(SACRecipe, sac_run.run),
    "semexp": Recipe(SemExpRecipe, semexp_run.run),
}


@dataclass
class TrainConfig(RunConfig):
    """``python -m sea_torchrl.train``: the run-wide config, the recipe and the run folder."""

    recipe: Any = MISSING  # the recipe= group: one of RECIPES, its fields in recipes/recipe/<name>.yaml
    out_dir: str = ""  # run folder (config.yaml, checkpoints, logs, report); "" = outputs/train/<recipe>

    def __post_init__(self) -> None:
        super().__post_init__()
        schemas = tuple(r.schema for r in RECIPES.values())
        check(
            isinstance(self.recipe, schemas),
            f"recipe must be one of {tuple(RECIPES)} (recipe=<name>); got {type(self.recipe).__name__}",
        )
        check(isinstance(self.out_dir, str), f"out_dir must be a folder path; got {self.out_dir!r}")
        if hasattr(self.recipe, "check_run"):
            self.recipe.check_run(self)


ConfigStore.instance().store(name="train_schema", node=TrainConfig)
for _name, _recipe in RECIPES.items():
    ConfigStore.instance().store(group="recipe_schema", name=_name, node=_recipe.schema)


def resolve_out_dir(cfg: TrainConfig) -> str:
    """``cfg.out_dir``, or ``outputs/train/<recipe name>`` when it is empty."""
    return cfg.out_dir or f"outputs/train/{cfg.recipe.name}"


def save_config(cfg: TrainConfig | DictConfig, out_dir: str | Path) -> Path:
    """Write the full config as ``out_dir/config.yaml`` (atomically); returns its path."""
    node = cfg if isinstance(cfg, DictConfig) else OmegaConf.structured(cfg)
    path = Path(out_dir) / "config.yaml"
    path.parent.mkdir(parents=True, exist_ok=True)
    text = OmegaConf.to_yaml(node).encode()
    atomic_write(path, lambda f: f.write(text))
    return path


def run(cfg: TrainConfig) -> dict:
    """Run ``cfg.recipe`` in its run folder (saving ``config.yaml`` there first); returns its results."""
    out_dir = resolve_out_dir(cfg)
    save_config(cfg, out_dir)
    return RECIPES[cfg.recipe.name].run(cfg, cfg.recipe, out_dir)


@command("train", out_dir=resolve_out_dir)
def main(cfg: TrainConfig) -> None:
    print(OmegaConf.to_yaml(OmegaConf.structured(cfg)))
    print(json_summary(run(cfg)))


def json_summary(result: dict) -> str:
    """The recipe's headline numbers, one per line."""
    return json.dumps(result.get("summary", result), indent=1)


if __name__ == "__main__":
    main()
