"""What a ``recipe=sac`` run shows a reader: the learning curve (PNG) and a short markdown report."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from sea_torchrl.atomic import atomic_write
from sea_torchrl.paired_stats import bootstrap_means, percentile_interval, resample_counts

#: Bootstrap resamples of the paired intervals.
RESAMPLES = 10_000

#: Table headers of the metrics.
NAMES = {"covp": "CovP", "ascp": "ASCP", "covc": "CovC", "ascc": "ASCC"}


def learning_curve(path: Path, history: list[dict[str, Any]], random_scores: dict[str, Any]) -> Path:
    """Episode return and CovP against decisions, warm-up (random goals) episodes and learned ones apart,
    with the random-goal level as a line: the warm-up episodes' mean return, and the val evaluation's mean
    CovP of random goals.

    Args:
        path: the PNG to write.
        history: one dict per training episode (``decisions``, ``random``, ``return``, ``covp``, ...).
        random_scores: ``evaluate``'s JSON for random goals.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 3.6))
    warm = [r for r in history if r["random"]]
    for ax, key, label in (
        (axes[0], "return", "episode return"),
        (axes[1], "covp", "CovP m^2 (train houses)"),
    ):
        for group, style, name in (
            (warm, "o", "random warm-up"),
            ([r for r in history if not r["random"]], ".", "SAC (exploring)"),
        ):
            if group:
                ax.plot([r["decisions"] for r in group], [r[key] for r in group], style, ms=3, label=name)
        if key == "return" and warm:
            ax.axhline(
                sum(r["return"] for r in warm) / len(warm), color="grey", ls="--", label="random level"
            )
        if key == "covp":
            ax.axhline(random_scores["covp"]["mean"], color="grey", ls=":", label="random goals on val")
        ax.set_xlabel("decisions (goal periods, all envs)")
        ax.set_ylabel(label)
        ax.legend(fontsize=7)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write(path, lambda f: fig.savefig(f, format="png", dpi=110))
    plt.close(fig)
    return path


def paired_difference(a: dict[str, Any], b: dict[str, Any], metric: str, seed: int) -> dict[str, float]:
    """Mean of ``a - b`` over the episodes both ran (``evaluate`` JSONs of the same episodes), with a 95 %
    percentile bootstrap interval over houses (:mod:`sea_torchrl.paired_stats`, as ``compare`` draws it;
    each episode its own house when the JSON does not record ``episode_scenes``).

    Examples:
        >>> a = {"covp": {"episodes": [3.0, 5.0, 4.0]}}
        >>> b = {"covp": {"episodes": [1.0, 2.0, 3.0]}}
        >>> d = paired_difference(a, b, "covp", seed=0)
        >>> d["mean"], d["lo"] <= d["mean"] <= d["hi"]
        (2.0, True)
    """
    x, y = np.asarray(a[metric]["episodes"], np.float64), np.asarray(b[metric]["episodes"], np.float64)
    if x.shape != y.shape:
        raise ValueError(f"{metric}: {len(x)} and {len(y)} episodes: only runs of the same episodes pair")
    scenes = a.get("episode_scenes", list(range(len(x))))
    _, house = np.unique(np.asarray(scenes), return_inverse=True)
    houses, seeds = resample_counts(int(house.max()) + 1, 1, resamples=RESAMPLES, seed=seed)
    lo, hi = percentile_interval(bootstrap_means((x - y)[None], house, houses, seeds), 0.05)
    return {"mean": float((x - y).mean()), "lo": lo, "hi": hi, "episodes": len(x)}


def markdown(result: dict[str, Any], scores: dict[str, dict[str, Any]], metrics: tuple[str, ...]) -> str:
    """``report.md``: the run's counters, and SAC against random goals on the val episodes."""
    shown = [m for m in metrics if m in scores["sac"]]
    lines = [
        f"# recipe={result['recipe']} seed={result['seed']}",
        "",
        f"{result['decisions']} decisions, {result['updates']} updates, {result['wall_s']:.0f} s of "
        f"training; {result['transition_bytes'] / 1e3:.1f} kB per stored transition.",
        "",
        f"Val, {result['episodes']['eval']} episodes (mean ± 95 % half-width, m^2 after the episode):",
        "",
        "| policy | " + " | ".join(NAMES[m] for m in shown) + " |",
        "|---|" + "---:|" * len(shown),
    ]
    for policy, s in scores.items():
        lines.append(
            f"| {policy} | " + " | ".join(f"{s[m]['mean']:.2f} ± {s[m]['ci95']:.2f}" for m in shown) + " |"
        )
    for base, diffs in result.get("paired", {}).items():
        lines += [
            "",
            f"sac - {base}, paired by episode (mean, 95 % bootstrap interval over houses):",
            "",
            "| metric | difference m^2 | interval | verdict |",
            "|---|---:|---|---|",
        ]
        for m in shown:
            d = diffs[m]
            verdict = "sac better" if d["lo"] > 0 else f"{base} better" if d["hi"] < 0 else "not resolved"
            lines.append(f"| {NAMES[m]} | {d['mean']:+.2f} | [{d['lo']:+.2f}, {d['hi']:+.2f}] | {verdict} |")
    lines += ["", "![learning curve](learning_curve.png)", ""]
    return "\n".join(lines)
