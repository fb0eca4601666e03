"""The study's learning-curve figure: CovP against low-level env-steps for every method of a plan, with a
band over training seeds (``results/<plan>/learning_curves.png``).

A trained row's curve is its training episodes' CovP (the ``learning_curve.csv`` every run folder holds:
one row per finished training episode, on train houses), averaged in :func:`binned_curve`'s bins of
env-steps per seed, then over seeds with the 95 % normal band of the mean over seeds
(:func:`sea_torchrl.curves_plot.mean_band`). A control has no learning: it is drawn as a dashed level at
its evaluation's mean CovP on the plan's split, so the figure says where each learner ends against the
controls. (The curve is on training episodes, not on the plan's test episodes: scoring a checkpoint on
test at every bin would cost an evaluation per bin per run.)

Examples:
    >>> binned_curve([500, 1000, 1500, 4000], [1.0, 3.0, 5.0, 7.0], budget=4000, bins=4)
    [2.0, 5.0, 5.0, 7.0]
"""

from __future__ import annotations

import csv
import math
from pathlib import Path
from typing import TYPE_CHECKING

import torch

from sea_torchrl.atomic import atomic_write
from sea_torchrl.curves_plot import mean_band
from sea_torchrl.study.folders import CURVE_FILE, read_json

if TYPE_CHECKING:
    from sea_torchrl.study.execute import Settings

#: The figure's file in ``results/<plan>/``.
FIGURE = "learning_curves.png"


def binned_curve(env_steps: list[int], values: list[float], budget: int, bins: int) -> list[float]:
    """Mean of ``values`` (one per episode, ended at ``env_steps``) in each of ``bins`` equal bins of
    ``(0, budget]`` env-steps; a bin without an episode repeats the one before (the curve's latest value),
    and leading empty bins take the first value. Empty input gives NaNs."""
    width = budget / bins
    sums, counts = [0.0] * bins, [0] * bins
    for step, value in zip(env_steps, values, strict=True):
        k = min(max(math.ceil(step / width) - 1, 0), bins - 1)
        sums[k] += value
        counts[k] += 1
    curve = [s / c if c else math.nan for s, c in zip(sums, counts, strict=True)]
    first = next((v for v in curve if not math.isnan(v)), math.nan)
    last = first
    for i, v in enumerate(curve):
        last = curve[i] = last if math.isnan(v) else v
    return curve


def read_curve(path: Path) -> tuple[list[int], list[float]]:
    """``(env_steps, covp)`` of a run's ``learning_curve.csv``."""
    with path.open() as f:
        rows = list(csv.DictReader(f))
    return [int(r["env_steps"]) for r in rows], [float(r["covp"]) for r in rows]


def plot_learning_curves(settings: Settings, bins: int = 20) -> Path | None:
    """Write ``results/<plan>/learning_curves.png`` from the done runs of a plan's ``settings``; its path, or
    None when no trained run has a curve yet."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    s = settings
    fig, ax = plt.subplots(figsize=(7.0, 4.2))
    drawn = False
    steps = [s.budget * (i + 1) / bins for i in range(bins)]
    for method in s.plan.methods:
        runs = [r for m, r in s.runs() if m is method and s.state(m, r) == "done"]
        if method.trained:
            curves = [binned_curve(*read_curve(r.results(s.results) / CURVE_FILE), s.budget, bins)
                      for r in runs]
            if not curves:
                continue
            mean, half = mean_band(torch.tensor(curves))
            (line,) = ax.plot(steps, mean, label=f"{method.name} ({len(curves)} seeds)")
            low, high = ([m + sign * h for m, h in zip(mean, half, strict=True)] for sign in (-1, 1))
            ax.fill_between(steps, low, high, color=line.get_color(), alpha=0.2)
            drawn = True
        elif runs:
            levels = [read_json(r.results(s.results) / r.eval_name(s.plan.split))["covp"]["mean"]
                      for r in runs]
            ax.axhline(sum(levels) / len(levels), linestyle="--", linewidth=1,
                       label=f"{method.name} (no learning; {s.plan.split})", color=f"C{len(ax.lines) % 10}")
    if not drawn:
        plt.close(fig)
        return None
    ax.set_xlabel("low-level env-steps")
    ax.set_ylabel("CovP, m^2 (training episodes; controls: evaluation)")
    ax.set_title(f"plan={s.plan.name}: CovP while training, band 95 % over seeds")
    ax.legend(fontsize=7, loc="lower right")
    fig.tight_layout()
    path = Path(s.results) / s.plan.name / FIGURE
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write(path, lambda f: fig.savefig(f, format="png", dpi=110))
    plt.close(fig)
    return path


__all__ = ["FIGURE", "binned_curve", "plot_learning_curves", "read_curve"]
