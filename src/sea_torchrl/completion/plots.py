"""The reliability diagram of the confidence net (issue 15), as a PNG: accuracy against mean confidence per
bin, with the cell count of each bin, from :func:`~sea_torchrl.completion.evaluation.reliability`."""

from __future__ import annotations

from pathlib import Path
from typing import Any


def reliability_png(reliability: dict[str, list], path: str | Path, title: str) -> Path:
    """Write the reliability diagram of one report's ``confidence.reliability`` to ``path`` (PNG).

    Args:
        reliability: ``{"count", "accuracy", "confidence"}`` per equal-width bin (None / NaN for empty bins).
        path: the PNG to write (folders made).
        title: the figure's title (what was scored, e.g. the val pairs and houses).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    bins = len(reliability["count"])
    centers = [(k + 0.5) / bins for k in range(bins)]
    ok = [a is not None and a == a for a in reliability["accuracy"]]  # a == a: not NaN
    fig, (ax, hist) = plt.subplots(2, 1, figsize=(4.8, 5.6), sharex=True, height_ratios=(3, 1))
    ax.plot([0, 1], [0, 1], color="0.6", linestyle="--", linewidth=1, label="calibrated")
    ax.bar([c for c, o in zip(centers, ok, strict=True) if o],
           [a for a, o in zip(reliability["accuracy"], ok, strict=True) if o],
           width=1 / bins * 0.9, color="tab:blue", alpha=0.7, label="accuracy of the bin")
    ax.plot([c for c, o in zip(reliability["confidence"], ok, strict=True) if o],
            [a for a, o in zip(reliability["accuracy"], ok, strict=True) if o],
            "o-", color="tab:orange", markersize=3, label="(mean confidence, accuracy)")
    ax.set_ylabel("fraction of completed unseen cells right")
    ax.set_xlim(0, 1)
    ax.set_ylim(0, 1)
    ax.legend(loc="upper left", fontsize=7)
    ax.set_title(title, fontsize=8)
    hist.bar(centers, reliability["count"], width=1 / bins * 0.9, color="0.5")
    hist.set_yscale("log")
    hist.set_xlabel("confidence")
    hist.set_ylabel("cells")
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def report_png(report: dict[str, Any], path: str | Path, title: str) -> Path:
    """:func:`reliability_png` of a :func:`~sea_torchrl.completion.report.final_report`."""
    return reliability_png(report["confidence"]["reliability"], path, title)
