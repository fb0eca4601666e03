"""The picture of an evaluation: each metric's mean over episodes against low-level steps, with its band.

``evaluate`` writes it beside its JSON and markdown as ``<policy>_<split>_curves.png``.

Examples:
    >>> import tempfile, torch
    >>> from pathlib import Path
    >>> curves = {"covp": torch.tensor([[1.0, 3.0], [2.0, 5.0]]), "ascp": torch.ones(2, 2)}
    >>> path = plot_curves(Path(tempfile.mkdtemp()) / "c.png", curves, period=25, title="random on val")
    >>> path.read_bytes()[:4] == b"\\x89PNG"
    True
"""

from __future__ import annotations

import math
from pathlib import Path

import torch

from sea_torchrl.atomic import atomic_write

#: Legend names of the metrics (areas in m^2).
NAMES = {"covp": "CovP", "ascp": "ASCP", "covc": "CovC", "ascc": "ASCC"}
#: The band: the 95 % normal interval of the mean, ``1.96 * std / sqrt(k)`` (the one ``evaluate``'s table
#: gives for the final values).
Z95 = 1.96


def mean_band(curve: torch.Tensor) -> tuple[list[float], list[float]]:
    """Mean over episodes and the band's half-width per period of ``curve`` (episodes, periods) m^2
    (zero for a single episode)."""
    c = curve.double()
    half = Z95 * c.std(0) / math.sqrt(len(c)) if len(c) > 1 else torch.zeros(c.shape[1], dtype=c.dtype)
    return c.mean(0).tolist(), half.tolist()


def plot_curves(path: str | Path, curves: dict[str, torch.Tensor], period: int, title: str) -> Path:
    """Write a PNG of each metric's mean curve and its band (:data:`Z95`) against low-level steps.

    Args:
        path: the PNG to write (atomically; the folder is created).
        curves: metric key (``covp``, ``ascp``, ``covc``, ``ascc``) -> (episodes, periods) float m^2, the
            value after each goal period.
        period: low-level steps per goal period (the x of period ``i`` is ``period * (i + 1)``).
        title: the figure's title (policy, split, episodes).

    Returns:
        The path written.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    for key, curve in curves.items():
        mean, half = mean_band(curve)
        steps = [period * (i + 1) for i in range(len(mean))]
        (line,) = ax.plot(steps, mean, label=NAMES.get(key, key))
        low = [m - h for m, h in zip(mean, half, strict=True)]
        high = [m + h for m, h in zip(mean, half, strict=True)]
        ax.fill_between(steps, low, high, color=line.get_color(), alpha=0.2, linewidth=0)
    ax.set_xlabel("low-level step")
    ax.set_ylabel("area, m^2 (mean over episodes)")
    episodes = len(next(iter(curves.values())))
    ax.set_title(f"{title}, {episodes} episodes (band: 95 % interval of the mean)", fontsize=10)
    ax.legend()
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write(path, lambda f: fig.savefig(f, format="png", dpi=110))
    plt.close(fig)
    return path
