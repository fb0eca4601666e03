"""Completion and confidence metrics: exact values on hand-made maps, AUROC against a pair count."""

import math
from itertools import product

import pytest
import torch

from sea_torchrl.completion.evaluation import (
    accuracy,
    auroc,
    class_iou,
    completion_scores,
    confusion_matrix,
    expected_calibration_error,
    mean_iou,
    reliability,
)


def test_accuracy_and_iou_on_unseen_cells_only():
    truth = torch.tensor([[[0, 0, 1, 1], [2, 2, 2, 3]]], dtype=torch.uint8)
    pred = torch.tensor([[[0, 1, 1, 1], [2, 2, 1, 0]]], dtype=torch.uint8)
    unseen = torch.tensor([[[True, True, True, False], [True, True, True, False]]])  # column 3 observed
    cm = confusion_matrix(pred, truth, unseen, num_classes=5)
    assert cm.sum() == 6 and cm[0, 0] == 1 and cm[0, 1] == 1 and cm[1, 1] == 1 and cm[2, 1] == 1
    assert accuracy(cm) == pytest.approx(4 / 6)
    # void: TP 1, FN 1, FP 0 -> 1/2; class 1: TP 1, FP 2 -> 1/3; class 2: TP 2, FN 1 -> 2/3; 3, 4 absent.
    iou = class_iou(cm)
    assert iou[:3].tolist() == pytest.approx([1 / 2, 1 / 3, 2 / 3])
    assert math.isnan(iou[3]) and math.isnan(iou[4])
    assert mean_iou(cm) == pytest.approx((1 / 2 + 1 / 3 + 2 / 3) / 3)
    s = completion_scores(cm)
    assert s["class_iou"][3] is None and s["present"][:4] == [True, True, True, False] and s["cells"] == 6


def test_a_class_only_predicted_is_not_averaged():
    cm = torch.tensor([[2, 2], [0, 0]])  # class 1 never true, predicted twice
    assert class_iou(cm).tolist() == [0.5, 0.0] and mean_iou(cm) == 0.5
    assert math.isnan(accuracy(torch.zeros(2, 2, dtype=torch.long)))


def brute_auroc(scores, labels):
    pos = [s for s, y in zip(scores.tolist(), labels.tolist(), strict=True) if y]
    neg = [s for s, y in zip(scores.tolist(), labels.tolist(), strict=True) if not y]
    wins = sum(1.0 if p > n else 0.5 if p == n else 0.0 for p, n in product(pos, neg))
    return wins / (len(pos) * len(neg))


def test_auroc_equals_the_pair_count_with_ties():
    gen = torch.Generator().manual_seed(0)
    for _ in range(5):
        labels = torch.rand(300, generator=gen) < 0.4
        scores = (torch.rand(300, generator=gen) * 0.5 + 0.4 * labels).mul(10).round().div(10)  # many ties
        assert auroc(scores, labels) == pytest.approx(brute_auroc(scores, labels), abs=1e-12)
    assert auroc(torch.tensor([0.1, 0.9]), torch.tensor([False, True])) == 1.0
    assert auroc(torch.tensor([0.9, 0.1]), torch.tensor([False, True])) == 0.0
    assert math.isnan(auroc(torch.tensor([0.3, 0.4]), torch.tensor([True, True])))


def test_ece_by_hand():
    conf = torch.tensor([0.0, 0.1, 0.19, 0.5, 0.55, 0.99, 1.0])
    correct = torch.tensor([False, True, False, True, True, True, False])
    r = reliability(conf, correct)
    # Bins: 0: [0.0]; 1: [0.1, 0.19] (0.1 opens bin 1); 5: [0.5, 0.55]; 9: [0.99, 1.0] (1.0 joins bin 9).
    assert r["count"] == [1, 2, 0, 0, 0, 2, 0, 0, 0, 2]
    assert math.isnan(r["accuracy"][2])
    by_hand = (1 * abs(0 - 0.0) + 2 * abs(0.5 - 0.145) + 2 * abs(1 - 0.525) + 2 * abs(0.5 - 0.995)) / 7
    assert expected_calibration_error(conf, correct) == pytest.approx(by_hand)
    assert expected_calibration_error(torch.tensor([1.0, 1.0]), torch.tensor([True, True])) == 0.0
    with pytest.raises(ValueError, match=r"conf must lie in \[0, 1\]"):
        reliability(torch.tensor([1.5]), torch.tensor([True]))
