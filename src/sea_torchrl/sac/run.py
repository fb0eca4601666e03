"""``python -m sea_torchrl.train recipe=sac``: train SEA's goal policy, then score it against random goals.

:func:`run` is the recipe: :func:`~sea_torchrl.sac.loop.collect_and_learn` (resumable), then
``policy.pt`` (the frozen actor), ``evaluate`` of ``sac`` and of ``random`` on the same val episodes
(``eval/<recipe name>_val.json``, ``eval/random_val.json``, exactly ``evaluate``'s format),
``learning_curve.png``, ``metrics.json`` and ``report.md`` (:mod:`sea_torchrl.sac.report`). A finished run
rerun prints its result and exits.
"""

from __future__ import annotations

import json
from dataclasses import asdict, replace
from pathlib import Path
from typing import Any

from sea_torchrl.config import RunConfig
from sea_torchrl.runs import Timings, finished_run, log_scalars, write_json, write_text
from sea_torchrl.sac.loop import EPISODE_KEYS, collect_and_learn
from sea_torchrl.sac.policy_io import save_policy
from sea_torchrl.sac.recipe import SACRecipe
from sea_torchrl.sac.report import learning_curve, markdown, paired_difference

#: The final, frozen actor inside a run folder.
POLICY_FILE = "policy.pt"
#: The metrics the evaluation reports for each policy.
METRICS = ("covp", "ascp", "covc", "ascc")


def evaluate_policy(cfg: RunConfig, recipe: SACRecipe, out: Path, policy: str) -> dict[str, Any]:
    """``evaluate policy=<policy> split=val episodes=<eval_episodes>`` into ``out/eval``; its JSON."""
    from sea_torchrl.evaluate import EvaluateConfig, result_path
    from sea_torchrl.evaluate import run as evaluate

    fields = {k: getattr(cfg, k) for k in RunConfig.__dataclass_fields__}
    ecfg = EvaluateConfig(
        **fields,
        policy=policy,
        split="val",
        episodes=recipe.eval_episodes,
        out_dir=str(out / "eval"),
        checkpoint=str(out / POLICY_FILE) if policy == "sac" else "",
    )
    ecfg = replace(ecfg, env=replace(ecfg.env, num_envs=min(cfg.env.num_envs, recipe.eval_episodes)))
    evaluate(ecfg)
    method = recipe.name if policy == "sac" else policy  # evaluate names a SAC run by its recipe
    return json.loads(result_path(out / "eval", method, "val").read_text())


def run(cfg: RunConfig, recipe: SACRecipe, out_dir: str | Path) -> dict[str, Any]:
    """The whole recipe (module docstring); returns ``metrics.json``'s content.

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
    trained = collect_and_learn(cfg, recipe, out, timings)
    save_policy(out / POLICY_FILE, trained["actor"], recipe.policy, cfg.mapping.local_size, recipe.name,
                cfg.seed)
    with timings("evaluate"):
        scores = {p: evaluate_policy(cfg, recipe, out, p) for p in ("sac", *recipe.eval_baselines)}
    history = trained["history"]
    with timings("report"):
        learning_curve(out / "learning_curve.png", history, scores["random"])
        summary = {p: {m: s[m]["mean"] for m in METRICS if m in s} for p, s in scores.items()}
        paired = {
            p: {m: paired_difference(scores["sac"], scores[p], m, cfg.seed) for m in METRICS}
            for p in recipe.eval_baselines
        }
        log_scalars(
            trained["logger"],
            {f"final/{p}_{m}": v for p, d in summary.items() for m, v in d.items()},
            trained["decisions"],
        )
    result = {
        "recipe": recipe.name,
        "seed": cfg.seed,
        "decisions": trained["decisions"],
        "updates": trained["updates"],
        "wall_s": round(trained["wall_s"], 1),
        "workers": recipe.collector.workers,
        "backend": recipe.collector.backend,
        # collection and learning together (the loop's wall time), as the progress bar shows it
        "decisions_per_s": round(trained["decisions"] / max(trained["wall_s"], 1e-9), 3),
        "transition_bytes": trained["transition_bytes"],
        **summary,
        "paired": paired,
        "episodes": {"train": len(history), "eval": recipe.eval_episodes},
        "history_last": history[-8:],
        "timings": timings.summary(),
        "config": {**asdict(cfg), "recipe": asdict(recipe)},
    }
    write_json(metrics_path, result)
    write_text(out / "report.md", markdown(result, scores, EPISODE_KEYS))
    return {**result, "summary": headline(result)}  # what train prints; metrics.json holds the rest once


def headline(result: dict[str, Any]) -> dict[str, Any]:
    """The numbers ``train`` prints at the end: counters, and SAC's and random goals' val means."""
    keys = ("decisions", "updates", "wall_s", "transition_bytes", "sac", "random", "paired")
    return {k: result[k] for k in keys if k in result}
