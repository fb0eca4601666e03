"""``python -m sea_torchrl.train recipe=semexp``: train the SemExp-style global policy, then score it on val.

:func:`run` is the recipe: :func:`~sea_torchrl.baselines.semexp.loop.collect_and_learn` (resumable), then
``policy.pt``, ``evaluate policy=semexp`` on ``eval_episodes`` val episodes (``eval/semexp_val.json``,
exactly ``evaluate``'s format), ``learning_curve.csv`` (every training episode) and ``metrics.json``. A
finished run rerun prints its result and exits.
"""

from __future__ import annotations

import csv
import io
import json
from dataclasses import asdict, replace
from pathlib import Path
from typing import Any

from sea_torchrl.baselines.semexp.loop import EPISODE_KEYS, Learner, collect_and_learn
from sea_torchrl.baselines.semexp.policy_io import save_policy
from sea_torchrl.baselines.semexp.recipe import SemExpRecipe
from sea_torchrl.config import RunConfig
from sea_torchrl.runs import Timings, finished_run, write_json, write_text

#: The final, frozen policy inside a run folder.
POLICY_FILE = "policy.pt"
#: Every training episode, one row each (the study's learning curve).
CURVE_FILE = "learning_curve.csv"


def evaluate_policy(cfg: RunConfig, recipe: SemExpRecipe, out: Path) -> dict[str, Any]:
    """``evaluate policy=<recipe> split=val episodes=<eval_episodes>`` into ``out/eval``; its JSON."""
    from sea_torchrl.evaluate import EvaluateConfig, result_path
    from sea_torchrl.evaluate import run as evaluate

    fields = {k: getattr(cfg, k) for k in RunConfig.__dataclass_fields__}
    ecfg = EvaluateConfig(**fields, policy=recipe.name, split="val", episodes=recipe.eval_episodes,
                          out_dir=str(out / "eval"), checkpoint=str(out / POLICY_FILE))
    ecfg = replace(ecfg, env=replace(ecfg.env, num_envs=min(cfg.env.num_envs, recipe.eval_episodes)))
    evaluate(ecfg)
    return json.loads(result_path(out / "eval", recipe.name, "val").read_text())


def curve_csv(history: list[dict[str, float]], goal_period: int) -> str:
    """The episode history as CSV: ``env_steps`` (low-level steps collected when the episode ended),
    ``return`` and the metrics.

    Examples:
        >>> print(curve_csv([{"decisions": 4, "return": 0.5, "covp": 2.0}], 25), end="")
        env_steps,return,covp
        100,0.5,2.0
    """
    keys = [k for k in ("return", *EPISODE_KEYS) if history and k in history[0]]
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(["env_steps", *keys])
    for row in history:
        writer.writerow([row["decisions"] * goal_period, *(row[k] for k in keys)])
    return buf.getvalue()


def run(cfg: RunConfig, recipe: SemExpRecipe, out_dir: str | Path,
        learner_cls: type[Learner] = Learner) -> dict[str, Any]:
    """The whole recipe (module docstring) with a ``learner_cls`` learner (``recipe=impact`` passes its
    own); returns ``metrics.json``'s content.

    Raises:
        TrainingInterrupted: ``recipe.stop_after`` was reached.
        ValueError: ``state.pt`` belongs to a run of another config (naming the keys), or is unreadable.
    """
    recipe.check_run(cfg)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    metrics_path = out / "metrics.json"
    done = finished_run(out, recipe.total_frames, POLICY_FILE)
    if done is not None:
        return {**done, "summary": headline(done)}
    timings = Timings()
    trained = collect_and_learn(cfg, recipe, out, timings, learner_cls)
    save_policy(out / POLICY_FILE, trained["model"], recipe.policy, cfg.mapping.local_size, cfg.seed,
                recipe.name)
    write_text(out / CURVE_FILE, curve_csv(trained["history"], cfg.planner.goal_period))
    with timings("evaluate"):
        score = evaluate_policy(cfg, recipe, out)
    metrics = [m for m in EPISODE_KEYS if m in score]
    result = {
        "recipe": recipe.name,
        "seed": cfg.seed,
        "decisions": trained["decisions"],
        "env_steps": trained["decisions"] * cfg.planner.goal_period,
        "updates": trained["updates"],
        "wall_s": round(trained["wall_s"], 1),
        "decisions_per_s": round(trained["decisions"] / max(trained["wall_s"], 1e-9), 3),
        recipe.name: {m: score[m]["mean"] for m in metrics},
        "episodes": {"train": len(trained["history"]), "eval": recipe.eval_episodes},
        "history_last": trained["history"][-8:],
        "timings": timings.summary(),
        "config": {**asdict(cfg), "recipe": asdict(recipe)},
    }
    write_json(metrics_path, result)
    return {**result, "summary": headline(result)}


def headline(result: dict[str, Any]) -> dict[str, Any]:
    """The numbers ``train`` prints at the end."""
    keys = ("decisions", "env_steps", "updates", "wall_s", result.get("recipe", "semexp"))
    return {k: result[k] for k in keys if k in result}
