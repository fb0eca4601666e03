"""Per-house counts of the completion report and their bootstrap over houses (95 % intervals).

The val and test figures of issue 15 come with a 95 % bootstrap interval over houses: a house is the unit
that varies (pairs of one house are correlated). :class:`HouseCounts` accumulates, per house, the confusion
matrices of every predictor on the unseen cells and histograms of the confidence of the completed unseen
cells (:data:`BINS` equal bins over [0, 1]): right and wrong cells for the AUROC, and cells whose completed
class is not void (what the completed map would cover) and right ones among them for the precision of the
completed area at each decoding threshold. :func:`bootstrap` resamples houses with replacement (one seeded
generator) and reports each figure's point estimate on all houses with the 2.5 and 97.5 percentiles.

The AUROC here is the binned one (ties within a bin of width 1/1000 count one half): within 1e-3 of the
exact :func:`~sea_torchrl.completion.evaluation.auroc` for any scores, and what the interval is built on.

Examples:
    >>> hist_pos = torch.tensor([[0, 1, 3]]); hist_neg = torch.tensor([[2, 1, 0]])   # bins 0, 1, 2
    >>> float(binned_auroc(hist_pos.double(), hist_neg.double())[0])   # (1 * (2 + 0.5) + 3 * 3) / 12
    0.9583333333333334
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import torch

from sea_torchrl.categories import NUM_CLASSES

#: Confidence histogram bins over [0, 1].
BINS = 1000
#: Decoding thresholds at which the precision of the completed area is reported.
THRESHOLDS: tuple[float, ...] = tuple(round(0.05 * k, 2) for k in range(20))
#: Bootstrap resamples.
RESAMPLES = 1000


@dataclass
class HouseCounts:
    """Per-house accumulators (houses 0..H-1 of the split; grown on demand).

    Attributes:
        cm: predictor -> (H, C, C) int64 confusion matrices on unseen cells, ``[house, true, predicted]``.
        right, wrong: (H, BINS) int64 histograms of the confidence of right / wrong completed unseen cells.
        cover, cover_right: (H, BINS) int64 the same for unseen cells completed with a non-void class, and
            those of them that are right (the precision of completed area).
        pairs: (H,) int64 pairs per house.
    """

    cm: dict[str, torch.Tensor] = field(default_factory=dict)
    right: torch.Tensor = field(default_factory=lambda: torch.zeros(0, BINS, dtype=torch.int64))
    wrong: torch.Tensor = field(default_factory=lambda: torch.zeros(0, BINS, dtype=torch.int64))
    cover: torch.Tensor = field(default_factory=lambda: torch.zeros(0, BINS, dtype=torch.int64))
    cover_right: torch.Tensor = field(default_factory=lambda: torch.zeros(0, BINS, dtype=torch.int64))
    pairs: torch.Tensor = field(default_factory=lambda: torch.zeros(0, dtype=torch.int64))

    def _grow(self, houses: int) -> None:
        h = self.pairs.shape[0]
        if houses <= h:
            return
        pad = houses - h
        for name in ("right", "wrong", "cover", "cover_right"):
            setattr(self, name, torch.cat((getattr(self, name), torch.zeros(pad, BINS, dtype=torch.int64))))
        self.pairs = torch.cat((self.pairs, torch.zeros(pad, dtype=torch.int64)))
        for k, v in self.cm.items():
            self.cm[k] = torch.cat((v, torch.zeros(pad, *v.shape[1:], dtype=torch.int64)))

    def add_predictions(
        self, name: str, pred: torch.Tensor, truth: torch.Tensor, unseen: torch.Tensor, scene: torch.Tensor
    ) -> None:
        """Count (B, M, M) ``pred`` against ``truth`` on ``unseen``, per house ``scene`` (B,) int64."""
        c = NUM_CLASSES
        self._grow(int(scene.max()) + 1)
        if name not in self.cm:
            self.cm[name] = torch.zeros(self.pairs.shape[0], c, c, dtype=torch.int64)
        house = scene.to(pred.device)[:, None, None].expand_as(pred)[unseen].long()
        key = (house * c + truth[unseen].long()) * c + pred[unseen].long()
        h = self.pairs.shape[0]
        self.cm[name] += torch.bincount(key, minlength=h * c * c).view(h, c, c).cpu()

    def add_confidence(
        self,
        conf: torch.Tensor,
        pred: torch.Tensor,
        truth: torch.Tensor,
        unseen: torch.Tensor,
        scene: torch.Tensor,
    ) -> None:
        """Histogram the (B, M, M) confidence of the completed unseen cells per house."""
        self._grow(int(scene.max()) + 1)
        h = self.pairs.shape[0]
        self.pairs += torch.bincount(scene.cpu().long(), minlength=h)
        house = scene.to(conf.device)[:, None, None].expand_as(pred)[unseen].long()
        b = (conf[unseen].float() * BINS).floor().long().clamp(0, BINS - 1)
        key = house * BINS + b
        right = pred[unseen] == truth[unseen]
        covered = pred[unseen] != 0
        groups = (("right", right), ("wrong", ~right), ("cover", covered), ("cover_right", covered & right))
        for name, sel in groups:
            counts = torch.bincount(key[sel], minlength=h * BINS).view(h, BINS).cpu()
            setattr(self, name, getattr(self, name) + counts)


def binned_auroc(right: torch.Tensor, wrong: torch.Tensor) -> torch.Tensor:
    """AUROC from (R, BINS) float histograms of right and wrong cells, ties within a bin counting one half.

    Returns:
        (R,) float64 (NaN where a row has no right or no wrong cell).
    """
    below = torch.cumsum(wrong, dim=-1) - wrong  # wrong cells in lower bins
    num = (right * (below + 0.5 * wrong)).sum(-1)
    den = right.sum(-1) * wrong.sum(-1)
    return torch.where(den > 0, num / den.clamp(min=1e-300), math.nan)


def _interval(samples: torch.Tensor) -> list[float | None]:
    """[2.5, 97.5] percentiles of (R, ...) samples along dim 0, NaN-aware, as lists."""
    lo = torch.nanquantile(samples, 0.025, dim=0)
    hi = torch.nanquantile(samples, 0.975, dim=0)
    return [lo.tolist(), hi.tolist()]


def _figures(
    weights: torch.Tensor, counts: HouseCounts, resolution: float
) -> dict[str, torch.Tensor]:
    """Every reported figure for (R, H) house weights (multiplicities): (R, ...) float64 tensors."""
    w = weights.double()
    out: dict[str, torch.Tensor] = {}
    right, wrong = w @ counts.right.double(), w @ counts.wrong.double()
    out["auroc"] = binned_auroc(right, wrong)
    for name, cm in counts.cm.items():
        agg = (w @ cm.flatten(1).double()).view(-1, NUM_CLASSES, NUM_CLASSES)
        tp = agg.diagonal(dim1=1, dim2=2)
        total = agg.sum((1, 2))
        out[f"accuracy/{name}"] = tp.sum(1) / total.clamp(min=1)
        union = agg.sum(1) + agg.sum(2) - tp
        out[f"iou/{name}"] = torch.where(union > 0, tp / union.clamp(min=1), math.nan)
    # Precision and area of the completed (non-void) unseen cells written at each threshold.
    cover, cover_right = w @ counts.cover.double(), w @ counts.cover_right.double()
    pairs = w @ counts.pairs.double()
    at = torch.tensor([round(t * BINS) for t in THRESHOLDS])
    tail = lambda h: torch.flip(torch.cumsum(torch.flip(h, [-1]), -1), [-1])  # noqa: E731  cells >= bin
    written, written_right = tail(cover)[:, at], tail(cover_right)[:, at]
    out["precision"] = torch.where(written > 0, written_right / written.clamp(min=1), math.nan)
    out["area_per_pair"] = written * resolution**2 / pairs.clamp(min=1)[:, None]
    return out


def bootstrap(
    counts: HouseCounts, resolution: float, resamples: int = RESAMPLES, seed: int = 0
) -> dict[str, Any]:
    """Point estimates on all houses and 95 % bootstrap intervals over houses, JSON-ready.

    Returns:
        ``houses``; ``auroc``; per predictor ``accuracy`` and per-class ``iou`` (lists over classes);
        ``accuracy_gap`` (completion minus the best trivial predictor); ``thresholds`` with the
        ``precision`` and ``area_per_pair`` (m^2 of non-void unseen cells written per pair) at each. Each
        figure is ``{"value": ..., "low": ..., "high": ...}``.
    """
    houses = int((counts.pairs > 0).sum())
    used = counts.pairs > 0
    full = used.double()[None]
    gen = torch.Generator().manual_seed(seed)
    idx = torch.nonzero(used).flatten()
    draws = idx[torch.randint(len(idx), (resamples, len(idx)), generator=gen)]
    weights = torch.zeros(resamples, counts.pairs.shape[0], dtype=torch.float64)
    weights.scatter_add_(1, draws, torch.ones_like(draws, dtype=torch.float64))
    point, boot = _figures(full, counts, resolution), _figures(weights, counts, resolution)
    trivial = [k for k in counts.cm if k != "completion"]
    if trivial and "completion" in counts.cm:
        best = max(trivial, key=lambda k: float(point[f"accuracy/{k}"][0]))
        for d in (point, boot):
            d["accuracy_gap"] = d["accuracy/completion"] - d[f"accuracy/{best}"]
    else:
        best = None

    def fig(name: str) -> dict[str, Any]:
        lo, hi = _interval(boot[name])
        value = point[name][0].tolist()
        clean = lambda v: None if isinstance(v, float) and math.isnan(v) else v  # noqa: E731
        if isinstance(value, list):
            return {"value": [clean(v) for v in value], "low": [clean(v) for v in lo],
                    "high": [clean(v) for v in hi]}
        return {"value": clean(value), "low": clean(lo), "high": clean(hi)}

    return {
        "houses": houses,
        "resamples": resamples,
        "auroc": fig("auroc"),
        "accuracy": {k: fig(f"accuracy/{k}") for k in counts.cm},
        "iou": {k: fig(f"iou/{k}") for k in counts.cm},
        "best_trivial": best,
        "accuracy_gap": fig("accuracy_gap") if best else None,
        "thresholds": list(THRESHOLDS),
        "precision": fig("precision"),
        "area_per_pair": fig("area_per_pair"),
    }


def episode_precision(result: dict[str, Any], resamples: int = RESAMPLES, seed: int = 0) -> dict[str, Any]:
    """Precision of completed area in episodes, ``sum(ASCC - ASCP) / sum(CovC - CovP)``, with CovC - CovP
    and ASCC - ASCP per episode (means), each with a 95 % bootstrap interval over houses.

    Args:
        result: an ``evaluate`` JSON with completion on (``covp``, ``ascp``, ``covc``, ``ascc`` each with
            per-episode ``episodes`` finals, and ``episode_scenes``).

    Examples:
        >>> r = {"episode_scenes": [0, 1], "covp": {"episodes": [10.0, 20.0]},
        ...      "ascp": {"episodes": [4.0, 9.0]}, "covc": {"episodes": [14.0, 26.0]},
        ...      "ascc": {"episodes": [6.0, 12.0]}}
        >>> episode_precision(r, resamples=10)["precision"]["value"]      # (2 + 3) / (4 + 6)
        0.5
    """
    get = lambda k: torch.tensor(result[k]["episodes"], dtype=torch.float64)  # noqa: E731
    gain_cov, gain_asc = get("covc") - get("covp"), get("ascc") - get("ascp")
    scenes = torch.tensor(result["episode_scenes"])
    houses, inverse = torch.unique(scenes, return_inverse=True)
    h = len(houses)
    per = lambda v: torch.zeros(h, dtype=torch.float64).index_add_(0, inverse, v)  # noqa: E731
    cov, asc, count = per(gain_cov), per(gain_asc), per(torch.ones_like(gain_cov))
    gen = torch.Generator().manual_seed(seed)
    draws = torch.randint(h, (resamples, h), generator=gen)
    ones = torch.ones_like(draws, dtype=torch.float64)
    w = torch.zeros(resamples, h, dtype=torch.float64).scatter_add_(1, draws, ones)
    full = torch.ones(1, h, dtype=torch.float64)

    def figs(weights: torch.Tensor) -> dict[str, torch.Tensor]:
        n = weights @ count
        return {"precision": (weights @ asc) / (weights @ cov), "covc_minus_covp": (weights @ cov) / n,
                "ascc_minus_ascp": (weights @ asc) / n}

    point, boot = figs(full), figs(w)
    out: dict[str, Any] = {"episodes": len(gain_cov), "houses": h}
    for k in point:
        lo, hi = torch.nanquantile(boot[k], 0.025).item(), torch.nanquantile(boot[k], 0.975).item()
        out[k] = {"value": point[k].item(), "low": lo, "high": hi}
    for k in ("covp", "ascp", "covc", "ascc"):
        out[k] = float(get(k).mean())
    return out


if __name__ == "__main__":  # python -m sea_torchrl.completion.house_stats <evaluate json>...
    import json
    import sys

    for name in sys.argv[1:]:
        with open(name) as f:
            print(name, json.dumps(episode_precision(json.load(f)), indent=1))
