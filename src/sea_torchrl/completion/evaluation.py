"""Metrics of map completion and of its confidence, on the unseen cells: pure functions over tensors.

Completion (any predicted map against the truth, on the cells of a mask, normally ``m_proj == 0``):

- :func:`confusion_matrix`: ``(C, C)`` int64 counts, row = true class, column = predicted class; sums over
  batches, so a dataset is scored chunk by chunk.
- :func:`accuracy`: ``trace / total``, the fraction of masked cells whose predicted class is the true one.
- :func:`class_iou`: per class ``c``, ``TP / (TP + FP + FN)`` = ``cm[c, c] / (row c + column c - cm[c, c])``;
  NaN where the class is neither true nor predicted on any masked cell.
- :func:`mean_iou`: the mean of :func:`class_iou` over the classes *present*, those true on at least one
  masked cell (void included: exterior is a real class of the truth). A class only ever predicted is not
  averaged, but its cells still cost the true class its IoU.

Confidence (scores in [0, 1] for binary outcomes "the completed cell is right"):

- :func:`auroc`: the area under the ROC curve, computed exactly from ranks (Mann-Whitney U): the chance that
  a random right cell scores higher than a random wrong one, ties counting one half. Tied scores share
  their mid-rank; the sums are kept in integers, so the value is exact for any number of cells. NaN when
  there are no right or no wrong cells.
- :func:`expected_calibration_error`: 10 equal-width bins over [0, 1] (bin ``k`` holds scores in
  ``[k/10, (k+1)/10)``, the last also 1.0), ``sum_k n_k / n * |accuracy_k - mean score_k|`` (Guo et al.,
  2017); :func:`reliability` gives the per-bin numbers.

Examples:
    >>> import torch
    >>> truth = torch.tensor([[[1, 1, 2, 0]]], dtype=torch.uint8)
    >>> pred = torch.tensor([[[1, 2, 2, 0]]], dtype=torch.uint8)
    >>> cm = confusion_matrix(pred, truth, torch.ones(1, 1, 4, dtype=torch.bool), num_classes=3)
    >>> accuracy(cm), class_iou(cm).tolist(), mean_iou(cm)
    (0.75, [1.0, 0.5, 0.5], 0.6666666666666666)
    >>> auroc(torch.tensor([0.9, 0.4, 0.4, 0.1]), torch.tensor([True, True, False, False]))
    0.875
"""

from __future__ import annotations

import math

import torch

from sea_torchrl.categories import NUM_CLASSES

#: Bins of :func:`expected_calibration_error` (Guo et al., 2017: 10 equal-width bins).
ECE_BINS = 10


def _check_same(name: str, t: torch.Tensor, like: torch.Tensor, what: str) -> None:
    if tuple(t.shape) != tuple(like.shape):
        raise ValueError(f"{name} must have shape {tuple(like.shape)} like {what}; got {tuple(t.shape)}")


# --------------------------------------------------------------------------------------------- completion
def confusion_matrix(
    pred: torch.Tensor, truth: torch.Tensor, mask: torch.Tensor, num_classes: int = NUM_CLASSES
) -> torch.Tensor:
    """Counts of (true class, predicted class) over the cells of ``mask``.

    Args:
        pred: (B, M, M) integer predicted classes (e.g. uint8 completed maps).
        truth: (B, M, M) integer true classes in [0, num_classes).
        mask: (B, M, M) bool, the cells scored (e.g. ``m_proj == 0``).
        num_classes: C.

    Returns:
        (C, C) int64 on the CPU, ``[true, predicted]``.
    """
    _check_same("truth", truth, pred, "pred")
    _check_same("mask", mask, pred, "pred")
    if mask.dtype != torch.bool:
        raise TypeError(f"mask must be bool; got {mask.dtype}")
    t, p = truth[mask].long(), pred[mask].long()
    for name, v in (("truth", t), ("pred", p)):
        if v.numel() and not (int(v.min()) >= 0 and int(v.max()) < num_classes):
            raise ValueError(
                f"{name} holds classes outside [0, {num_classes}): {int(v.min())}..{int(v.max())}"
            )
    flat = torch.bincount(t * num_classes + p, minlength=num_classes * num_classes)
    return flat.view(num_classes, num_classes).cpu()


def accuracy(cm: torch.Tensor) -> float:
    """Fraction of counted cells predicted right (NaN with no cells).

    Examples:
        >>> accuracy(torch.tensor([[3, 1], [0, 4]]))
        0.875
    """
    total = int(cm.sum())
    return int(cm.trace()) / total if total else math.nan


def class_iou(cm: torch.Tensor) -> torch.Tensor:
    """(C,) float64 IoU per class, NaN where the class is neither true nor predicted.

    Examples:
        >>> class_iou(torch.tensor([[3, 1, 0], [0, 4, 0], [0, 0, 0]])).tolist()
        [0.75, 0.8, nan]
    """
    cm = cm.to(torch.float64)
    tp = cm.diagonal()
    union = cm.sum(0) + cm.sum(1) - tp
    return torch.where(union > 0, tp / union.clamp(min=1), math.nan)


def present_classes(cm: torch.Tensor) -> torch.Tensor:
    """(C,) bool: classes true on at least one counted cell."""
    return cm.sum(1) > 0


def mean_iou(cm: torch.Tensor) -> float:
    """Mean :func:`class_iou` over the :func:`present_classes` (NaN with none).

    Examples:
        >>> mean_iou(torch.tensor([[3, 1, 0], [0, 4, 0], [0, 0, 0]]))     # (0.75 + 0.8) / 2
        0.775
    """
    present = present_classes(cm)
    return float(class_iou(cm)[present].mean()) if bool(present.any()) else math.nan


def completion_scores(cm: torch.Tensor) -> dict:
    """Accuracy, mean IoU and per-class IoU (None for NaN) of one confusion matrix, JSON-ready."""
    iou = class_iou(cm)
    return {
        "accuracy": accuracy(cm),
        "mean_iou": mean_iou(cm),
        "class_iou": [None if math.isnan(v) else v for v in iou.tolist()],
        "present": present_classes(cm).tolist(),
        "cells": int(cm.sum()),
    }


# --------------------------------------------------------------------------------------------- confidence
def auroc(scores: torch.Tensor, labels: torch.Tensor) -> float:
    """Exact area under the ROC curve of ``scores`` for ``labels`` (Mann-Whitney U with mid-ranks).

    Args:
        scores: (K,) float, higher = more likely positive.
        labels: (K,) bool, the positives.

    Returns:
        ``P(score_pos > score_neg) + P(score_pos == score_neg) / 2`` over all positive-negative pairs; NaN
        without positives or negatives.

    Examples:
        >>> auroc(torch.tensor([0.2, 0.2]), torch.tensor([True, False]))        # a tie counts one half
        0.5
    """
    scores, labels = scores.reshape(-1), labels.reshape(-1)
    _check_same("labels", labels, scores, "scores")
    if labels.dtype != torch.bool:
        raise TypeError(f"labels must be bool; got {labels.dtype}")
    n_pos = int(labels.sum())
    n_neg = labels.numel() - n_pos
    if n_pos == 0 or n_neg == 0:
        return math.nan
    order = torch.argsort(scores.to(torch.float64).cpu())
    sorted_scores, sorted_pos = scores.cpu()[order], labels.cpu()[order]
    _, group, count = torch.unique_consecutive(sorted_scores, return_inverse=True, return_counts=True)
    start = torch.cumsum(count, 0) - count  # 0-based position of each tie group
    twice_midrank = 2 * start + count + 1  # mid-rank of a group, doubled: an integer
    pos_per_group = torch.zeros_like(count).index_add_(0, group, sorted_pos.to(count.dtype))
    twice_rank_sum = int((pos_per_group * twice_midrank).sum())
    twice_u = twice_rank_sum - n_pos * (n_pos + 1)
    return twice_u / (2 * n_pos * n_neg)


def reliability(conf: torch.Tensor, correct: torch.Tensor, bins: int = ECE_BINS) -> dict[str, list]:
    """Per equal-width bin of ``conf``: cell count, accuracy and mean confidence (NaN for empty bins).

    Args:
        conf: (K,) float in [0, 1].
        correct: (K,) bool.
        bins: number of bins over [0, 1]; bin ``k`` is ``[k/bins, (k+1)/bins)``, the last includes 1.
    """
    conf, correct = conf.reshape(-1).to(torch.float64).cpu(), correct.reshape(-1).cpu()
    _check_same("correct", correct, conf, "conf")
    if conf.numel() and not (float(conf.min()) >= 0.0 and float(conf.max()) <= 1.0):
        raise ValueError(f"conf must lie in [0, 1]; got {float(conf.min())}..{float(conf.max())}")
    idx = (conf * bins).floor().long().clamp(0, bins - 1)
    count = torch.bincount(idx, minlength=bins).to(torch.float64)
    hits = torch.bincount(idx, weights=correct.to(torch.float64), minlength=bins)
    total = torch.bincount(idx, weights=conf, minlength=bins)
    nonempty = count > 0
    acc = torch.where(nonempty, hits / count.clamp(min=1), math.nan)
    mean = torch.where(nonempty, total / count.clamp(min=1), math.nan)
    return {"count": count.long().tolist(), "accuracy": acc.tolist(), "confidence": mean.tolist()}


def expected_calibration_error(conf: torch.Tensor, correct: torch.Tensor, bins: int = ECE_BINS) -> float:
    """``sum over bins of n_k / n * |accuracy_k - mean confidence_k|`` (:func:`reliability`); NaN if empty.

    Examples:
        >>> conf = torch.tensor([0.05, 0.15, 0.95, 1.0]); correct = torch.tensor([False, True, True, True])
        >>> round(expected_calibration_error(conf, correct), 6)  # bins 0, 1, 9: (0.05 + 0.85 + 2 * 0.025) / 4
        0.2375
    """
    r = reliability(conf, correct, bins)
    n = sum(r["count"])
    if n == 0:
        return math.nan
    return sum(
        c / n * abs(a - m)
        for c, a, m in zip(r["count"], r["accuracy"], r["confidence"], strict=True)
        if c > 0
    )
