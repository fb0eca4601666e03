"""``python -m sea_torchrl.study status plan=<name>``: what is done, running, interrupted and to do, and the
time left at the measured rate.

The rate of a trained method is its done runs' env-steps over their training wall time (the loop's, summed
over resumes), pooled over every plan under ``results/`` that trained the same recipe when the plan itself
has none done yet; an evaluation's time is the mean of the done runs' ``eval_s`` of that method (of any
method when none). With nothing measured, the time left is unknown and says so.
"""

from __future__ import annotations

from pathlib import Path

from sea_torchrl.study.execute import Settings
from sea_torchrl.study.folders import STATES, read_json


def _measured(results: Path, recipe: str) -> tuple[float, float]:
    """(env-steps, training seconds) of every done run of ``recipe`` under ``results``."""
    steps = seconds = 0.0
    for path in results.glob("*/*/seed*/metrics.json"):
        metrics = read_json(path) or {}
        study = metrics.get("study") or {}
        if metrics.get("recipe") == recipe and study.get("train_wall_s"):
            steps += study.get("env_steps", 0)
            seconds += study["train_wall_s"]
    return steps, seconds


def _eval_seconds(results: Path, plan: str, method: str | None) -> float | None:
    folder = results / plan
    pattern = f"{method}/seed*/metrics.json" if method else "*/seed*/metrics.json"
    times = [(read_json(p) or {}).get("study", {}).get("eval_s") for p in folder.glob(pattern)]
    times = [t for t in times if t]
    return sum(times) / len(times) if times else None


def hours(seconds: float | None) -> str:
    """``1.5 h`` / ``12 min`` / ``unknown``.

    Examples:
        >>> hours(5400), hours(720), hours(None)
        ('1.5 h', '12 min', 'unknown')
    """
    if seconds is None:
        return "unknown"
    return f"{seconds / 3600:.1f} h" if seconds >= 3600 else f"{seconds / 60:.0f} min"


def status(s: Settings) -> str:
    """The status table of a plan (one line per run) and the totals with the time left."""
    lines = [f"plan {s.plan.name}: {len(s.plan.methods)} methods x seeds {list(s.seeds)}, budget {s.budget} "
             f"env-steps, evaluate on {s.episodes} {s.plan.split} episodes", "",
             "| method | seed | state | env-steps/s | time left |", "|---|---:|---|---:|---:|"]
    counts = dict.fromkeys(STATES, 0)
    left, unknown = 0.0, False
    for method, run in s.runs():
        state = s.state(method, run)
        counts[state] += 1
        rate = None
        if method.trained:
            steps, seconds = _measured(s.results, method.recipe)
            rate = steps / seconds if seconds else None
        need = None
        if state != "done":
            ev = _eval_seconds(s.results, s.plan.name, method.name)
            ev = ev or _eval_seconds(s.results, s.plan.name, None)
            train = (s.budget / rate if rate else None) if method.trained else 0.0
            need = None if train is None or ev is None else train + ev
            unknown |= need is None
            left += need or 0.0
        speed = f"{rate:.1f}" if rate else ("-" if not method.trained else "unknown")
        lines.append(f"| {run.method} | {run.seed} | {state} | {speed} | "
                     f"{hours(need) if state != 'done' else '-'} |")
    summary = ", ".join(f"{counts[k]} {k}" for k in STATES)
    total = hours(left) + (" (and runs with no measured rate yet)" if unknown and left else "")
    if unknown and not left:
        total = "unknown (no run of these methods is done yet: nothing measured)"
    lines += ["", f"{summary}; time left at the measured rate: {total}"]
    return "\n".join(lines)
