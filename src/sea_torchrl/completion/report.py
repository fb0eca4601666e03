"""The completion recipe's val report: completion against two baselines, and the confidence net's AUROC, ECE.

:func:`score_pairs` runs the nets (and the baselines) over val pairs and accumulates confusion matrices and
the confidences of completed unseen cells; :func:`final_report` turns them into per-predictor accuracy and
IoUs, AUROC and calibration; :func:`summary` keeps the headline numbers for the checkpoint's sidecar and
:func:`markdown` writes ``report.md``. The metric definitions are in :mod:`sea_torchrl.completion.evaluation`.
"""

from __future__ import annotations

import math
from typing import Any

import torch
from tensordict import TensorDictBase
from tqdm import tqdm

from sea_torchrl.categories import CLASS_NAMES, NUM_CLASSES
from sea_torchrl.completion.baselines import most_frequent_fill, nearest_label_fill
from sea_torchrl.completion.evaluation import (
    auroc,
    completion_scores,
    confusion_matrix,
    expected_calibration_error,
    reliability,
)
from sea_torchrl.completion.house_stats import HouseCounts, bootstrap
from sea_torchrl.models.completion_ops import accuracy_target, complete, completion_loss, confidence_loss


@torch.no_grad()
def score_pairs(
    completion: torch.nn.Module,
    confidence: torch.nn.Module | None,
    pairs: TensorDictBase,
    *,
    batch_size: int,
    device: str | torch.device,
    class_counts: torch.Tensor | None = None,
    baselines: bool = False,
    progress: bool = False,
    exact_labels: bool = False,
) -> dict[str, Any]:
    """Run the nets (and, with ``baselines``, the two baselines) over ``pairs``; counts on the unseen cells.

    Both nets are put in eval mode for the pass and given back in the mode they had.

    Args:
        completion: the completion net.
        confidence: the confidence net, or None to skip confidence.
        pairs: (P,) with ``m_proj``, ``truth``, ``unseen`` (a memory-mapped dataset is read chunk by chunk).
        batch_size: pairs per forward pass.
        device: where the nets run.
        class_counts: (C,) train counts for the most-frequent baseline (required with ``baselines``).
        baselines: also score :func:`most_frequent_fill` and :func:`nearest_label_fill`.
        progress: show a tqdm bar.
        exact_labels: feed the true class on observed cells (the recipe's ``exact_labels`` diagnostic; the
            baselines read the same input).

    Returns:
        ``cm``: {predictor: (C, C) int64 confusion matrix on unseen cells}; ``loss``: completion loss per
        unseen cell; with confidence, ``conf`` (K,) float32 sigmoid confidences and ``correct`` (K,) bool on
        the unseen cells, and ``confidence_loss``; ``houses``, a :class:`HouseCounts` when the pairs carry
        ``scene`` (per-house confusion matrices and confidence histograms, for the bootstrap).
    """
    from sea_torchrl.completion.trainer import exact_inputs  # the recipe's diagnostic input, one definition

    if baselines and class_counts is None:
        raise ValueError("baselines need the train class_counts")
    nets = [n for n in (completion, confidence) if n is not None]
    modes = [n.training for n in nets]
    for n in nets:
        n.eval()
    names = ["completion", *(("most_frequent", "nearest_label") if baselines else ())]
    cm = {k: torch.zeros(NUM_CLASSES, NUM_CLASSES, dtype=torch.int64) for k in names}
    conf, correct = [], []
    loss_sum, conf_loss_sum, cells = 0.0, 0.0, 0
    total = pairs.batch_size[0]
    houses = HouseCounts() if "scene" in pairs else None
    shared = confidence is not None and getattr(confidence, "shares_trunk", False)
    for start in tqdm(
        range(0, total, batch_size), desc="evaluate", unit="batch", disable=not progress, leave=False
    ):
        part = pairs[start : start + batch_size]
        m_proj, truth, unseen = (part.get(k).to(device) for k in ("m_proj", "truth", "unseen"))
        if exact_labels:
            m_proj = exact_inputs(m_proj, truth)
        if shared:
            m_pred, logits = completion.forward_joint(m_proj)  # one trunk pass for both
        else:
            m_pred = completion(m_proj)
        n = int(unseen.sum())
        loss_sum += float(completion_loss(m_pred, m_proj, truth)) * n
        cells += n
        filled = {"completion": complete(m_proj, m_pred)}
        if baselines:
            filled["most_frequent"] = most_frequent_fill(m_proj, class_counts)
            filled["nearest_label"] = nearest_label_fill(m_proj.cpu()).to(device)
        for name, pred in filled.items():
            cm[name] += confusion_matrix(pred, truth, unseen)
            if houses is not None:
                houses.add_predictions(name, pred, truth, unseen, part.get("scene"))
        if confidence is not None:
            if not shared:
                logits = confidence(m_pred, m_proj)
            target = accuracy_target(m_pred, truth)
            conf_loss_sum += float(confidence_loss(logits, target, unseen)) * n
            sig = torch.sigmoid(logits)
            conf.append(sig[unseen].float().cpu())
            correct.append(target[unseen].cpu())
            if houses is not None:
                houses.add_confidence(sig, filled["completion"], truth, unseen, part.get("scene"))
    for n, mode in zip(nets, modes, strict=True):
        n.train(mode)
    out: dict[str, Any] = {"cm": cm, "loss": loss_sum / max(cells, 1), "cells": cells, "houses": houses}
    if confidence is not None:
        out["conf"] = torch.cat(conf) if conf else torch.zeros(0)
        out["correct"] = torch.cat(correct) if correct else torch.zeros(0, dtype=torch.bool)
        out["confidence_loss"] = conf_loss_sum / max(cells, 1)
    return out


def finite(value: Any) -> Any:
    """NaN and infinities as None, recursively (JSON and checkpoint meta hold finite numbers only)."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: finite(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [finite(v) for v in value]
    return value


def final_report(
    scored: dict[str, Any], class_counts: torch.Tensor, resolution: float = 0.0375
) -> dict[str, Any]:
    """The val metrics of :func:`score_pairs` with baselines: per predictor accuracy, IoUs; AUROC, ECE; and,
    when the pairs carried houses, ``bootstrap``: every figure with its 95 % interval over houses
    (:func:`~sea_torchrl.completion.house_stats.bootstrap`; ``resolution`` m per cell for the areas)."""
    conf, correct = scored["conf"], scored["correct"]
    top = int(torch.argmax(class_counts))
    houses = scored.get("houses")
    boot = bootstrap(houses, resolution) if houses is not None and houses.pairs.sum() > 0 else None
    return finite(
        {
            "bootstrap": boot,
            "unseen_cells": scored["cells"],
            "completion_loss": scored["loss"],
            "predictors": {k: completion_scores(cm) for k, cm in scored["cm"].items()},
            "most_frequent_class": CLASS_NAMES[top],
            "confidence": {
                "auroc": auroc(conf, correct),
                "ece": expected_calibration_error(conf, correct),
                "loss": scored["confidence_loss"],
                "accuracy_of_completed_cells": float(correct.float().mean()) if correct.numel() else math.nan,
                "reliability": reliability(conf, correct),
            },
        }
    )


#: Classes of the building itself; every other non-void class counts as furniture (issue 15's "non-zero
#: IoU for at least six furniture classes").
STRUCTURE: frozenset[str] = frozenset(
    ("void", "wall", "floor", "door", "window", "stairs", "ceiling", "column", "beam", "railing")
)


def furniture_with_iou(class_iou: list[float | None]) -> list[str]:
    """Names of the furniture classes (not :data:`STRUCTURE`) whose IoU is above 0."""
    return [n for n, v in zip(CLASS_NAMES, class_iou, strict=True) if n not in STRUCTURE and v]


def summary(report: dict[str, Any]) -> dict[str, Any]:
    """The headline numbers of :func:`final_report` (for the checkpoint's meta)."""
    p = report["predictors"]
    out = {
        "val_unseen_accuracy": {k: v["accuracy"] for k, v in p.items()},
        "val_mean_iou": {k: v["mean_iou"] for k, v in p.items()},
        "confidence_auroc": report["confidence"]["auroc"],
        "confidence_ece": report["confidence"]["ece"],
        "furniture_classes_with_iou": furniture_with_iou(p["completion"]["class_iou"]),
    }
    b = report.get("bootstrap")
    if b:
        out["bootstrap"] = {
            "houses": b["houses"],
            "auroc": b["auroc"],
            "accuracy_gap": b["accuracy_gap"],
            "best_trivial": b["best_trivial"],
        }
    return out


def markdown(report: dict[str, Any], *, title: str, timings: dict[str, Any]) -> str:
    """``report.md``: the predictor table, confidence, per-class IoU and timings."""
    p, c = report["predictors"], report["confidence"]

    def num(v: float | None, f: str = ".3f") -> str:
        return "-" if v is None else format(v, f)

    label = {
        "completion": "completion net",
        "most_frequent": f"most frequent ({report['most_frequent_class']})",
        "nearest_label": "nearest observed label",
    }
    lines = [
        f"# {title}",
        "",
        f"Unseen cells scored: {report['unseen_cells']}",
        "",
        "| predictor | unseen-cell accuracy | mean IoU |",
        "|---|---:|---:|",
    ]
    lines += [f"| {label.get(k, k)} | {num(v['accuracy'])} | {num(v['mean_iou'])} |" for k, v in p.items()]
    lines += [
        "",
        f"Confidence: AUROC {num(c['auroc'])}, ECE {num(c['ece'])} (10 equal-width bins), "
        f"completed unseen cells right: {num(c['accuracy_of_completed_cells'])}",
        "",
        "| class | " + " | ".join(label.get(k, k) for k in p) + " |",
        "|---|" + "---:|" * len(p),
    ]
    present = p["completion"]["present"]
    for i, name in enumerate(CLASS_NAMES):
        if present[i]:
            lines.append(f"| {name} | " + " | ".join(num(v["class_iou"][i]) for v in p.values()) + " |")
    b = report.get("bootstrap")
    if b:
        iv = lambda d, f=".3f": f"{num(d['value'], f)} [{num(d['low'], f)}, {num(d['high'], f)}]"  # noqa: E731
        lines += [
            "",
            f"Bootstrap over {b['houses']} houses ({b['resamples']} resamples), value [95 % interval]:",
            "",
            f"- confidence AUROC (binned, 1000 bins): {iv(b['auroc'])}",
        ]
        for k, d in b["accuracy"].items():
            lines.append(f"- unseen-cell accuracy, {label.get(k, k)}: {iv(d)}")
        if b["accuracy_gap"]:
            gap = iv(b["accuracy_gap"])
            lines.append(f"- completion minus best trivial fill ({b['best_trivial']}): {gap}")
        lines += ["", "| class | completion IoU [95 %] |", "|---|---:|"]
        ci = b["iou"]["completion"]
        for i, name in enumerate(CLASS_NAMES):
            if present[i]:
                one = {k: ci[k][i] for k in ("value", "low", "high")}
                lines.append(f"| {name} | {iv(one)} |")
        lines += [
            "",
            "Decoding threshold: non-void unseen cells written, precision and area per pair",
            "",
            "| min_confidence | precision [95 %] | m^2 per pair [95 %] |",
            "|---:|---:|---:|",
        ]
        for j, t in enumerate(b["thresholds"]):
            pr = {k: b["precision"][k][j] for k in ("value", "low", "high")}
            ar = {k: b["area_per_pair"][k][j] for k in ("value", "low", "high")}
            lines.append(f"| {t:.2f} | {iv(pr)} | {iv(ar, '.2f')} |")
    lines += ["", "| phase | seconds | calls |", "|---|---:|---:|"]
    lines += [f"| {k} | {v['seconds']:.1f} | {v['calls']} |" for k, v in timings.items()]
    return "\n".join(lines) + "\n"
