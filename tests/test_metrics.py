"""Coverage metrics on hand-filled maps, and ground truth placed into the map frame."""

from __future__ import annotations

import pytest
import torch

from sea_torchrl.categories import FLOOR, WALL
from sea_torchrl.mapping import (
    accurate_semantic_coverage,
    coverage_area,
    coverage_deltas,
    ground_truth_in_map_frame,
    snap_origin,
)
from tests.twin_cases import CASES

# A 4 x 5 ground truth and two maps of it, rows listed south to north (row 0 = smallest y).
GT = torch.tensor(
    [
        [0, 1, 1, 1, 0],
        [0, 1, 2, 2, 1],
        [0, 1, 2, 5, 1],
        [0, 1, 1, 1, 0],
    ],
    dtype=torch.uint8,
)
PROJECTED = torch.tensor(
    [
        [0, 0, 1, 1, 0],  # 2 known, 2 right
        [0, 1, 2, 3, 0],  # 3 known, 2 right
        [7, 1, 2, 0, 0],  # 3 known (7 lies on void ground truth), 2 right
        [0, 0, 0, 0, 0],
    ],
    dtype=torch.uint8,
)
COMPLETED = torch.tensor(
    [
        [2, 1, 1, 1, 2],  # 5 known, 3 right (void cells never count as right)
        [2, 1, 2, 2, 1],  # 5 known, 4 right
        [2, 1, 2, 2, 1],  # 5 known, 3 right (5 predicted as 2)
        [2, 1, 1, 1, 2],  # 5 known, 3 right
    ],
    dtype=torch.uint8,
)


def test_coverage_and_accuracy_of_hand_filled_maps():
    maps = torch.stack([PROJECTED, COMPLETED])
    gt = torch.stack([GT, GT])
    cell = 0.05 * 0.05
    torch.testing.assert_close(coverage_area(maps, 0.05), torch.tensor([8 * cell, 20 * cell]))
    asc = accurate_semantic_coverage(maps, gt, 0.05)
    torch.testing.assert_close(asc, torch.tensor([6 * cell, 13 * cell]))
    assert coverage_area(maps, 0.05).dtype == torch.float32


def test_perfect_and_empty_maps():
    gt = GT[None]
    assert accurate_semantic_coverage(gt, gt, 1.0).item() == 14.0  # every non-void cell
    assert coverage_area(gt, 1.0).item() == 14.0
    empty = torch.zeros_like(gt)
    assert coverage_area(empty, 1.0).item() == 0.0
    assert accurate_semantic_coverage(empty, gt, 1.0).item() == 0.0


def test_full_map_area_is_exact():
    # The paper's full map: 1280 cells of 3.75 cm, 48 m x 48 m = 2304 m^2.
    full = torch.ones(1, 1280, 1280, dtype=torch.uint8)
    assert coverage_area(full, 0.0375).item() == pytest.approx(2304.0, rel=1e-6)


def test_metric_inputs_are_checked():
    with pytest.raises(ValueError, match="share one frame"):
        accurate_semantic_coverage(GT[None], GT[None, :3], 0.1)
    with pytest.raises(TypeError, match="integer class"):
        coverage_area(GT[None].float(), 0.1)
    with pytest.raises(ValueError, match=r"\(N, H, W\)"):
        coverage_area(GT, 0.1)
    with pytest.raises(ValueError, match="resolution"):
        coverage_area(GT[None], -1.0)


# --- ground truth in the map frame --------------------------------------------------------------------------

SCENE = torch.arange(1, 13, dtype=torch.uint8).view(1, 3, 4)  # scene cell (r, c) holds 1 + 4 r + c


def test_ground_truth_with_an_offset_and_partial_overlap():
    # Map corner at world (-0.2, 0.1), 0.1 m cells: map cell (r, c) is scene cell (r + 1, c - 2).
    gt = ground_truth_in_map_frame(SCENE, torch.tensor([[-0.2, 0.1]]), 0.1, 5)
    assert gt.dtype == torch.uint8
    assert gt[0].tolist() == [
        [0, 0, 5, 6, 7],
        [0, 0, 9, 10, 11],
        [0, 0, 0, 0, 0],
        [0, 0, 0, 0, 0],
        [0, 0, 0, 0, 0],
    ]


def test_ground_truth_inside_and_disjoint():
    inside = ground_truth_in_map_frame(SCENE, torch.tensor([[0.1, 0.1]]), 0.1, 2)
    assert inside[0].tolist() == [[6, 7], [10, 11]]
    beyond = ground_truth_in_map_frame(SCENE, torch.tensor([[1.0, 0.0]]), 0.1, 3)
    assert not beyond.any()


def test_ground_truth_of_a_padded_batch_uses_each_scenes_size():
    # Scene 1 is 2 x 2, padded to 3 x 4 with a non-void filler that must not leak in.
    scenes = torch.stack([SCENE[0], torch.full((3, 4), 40, dtype=torch.uint8)])
    scenes[1, :2, :2] = torch.tensor([[WALL, FLOOR], [FLOOR, WALL]])
    sizes = torch.tensor([[3, 4], [2, 2]])
    gt = ground_truth_in_map_frame(scenes, torch.zeros(2, 2), 0.5, 3, sizes=sizes)
    assert gt[0].tolist() == [[1, 2, 3], [5, 6, 7], [9, 10, 11]]
    assert gt[1].tolist() == [[WALL, FLOOR, 0], [FLOOR, WALL, 0], [0, 0, 0]]


def test_origin_must_be_snapped():
    with pytest.raises(ValueError, match="snap_origin"):
        ground_truth_in_map_frame(SCENE, torch.tensor([[0.04, 0.0]]), 0.1, 3)
    snapped = snap_origin(torch.tensor([[0.04, -0.26], [24.04, 23.99]]), 0.0375)
    torch.testing.assert_close(snapped, torch.tensor([[0.0375, -0.2625], [24.0375, 24.0]]))
    # A snapped paper-scale origin is accepted and shifts by whole cells: 641 columns, 640 rows.
    far = torch.zeros(1, 700, 700, dtype=torch.uint8)
    far[0, 640, 641], far[0, 641, 643] = WALL, FLOOR
    gt = ground_truth_in_map_frame(far, snapped[1:], 0.0375, 4)
    assert gt[0].nonzero().tolist() == [[0, 0], [1, 2]]


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_coverage_deltas_twin_cases_count_new_cells(seed):
    # The walk's inputs (tests/twin_cases.py) count real gains, so its identity means something.
    args, _, _ = CASES["mapping.coverage_deltas"](seed)
    known, _ = coverage_deltas(*args, backend="torch")
    assert (known > 0).any()


def test_coverage_deltas_refuses_lists_out_of_env_order_and_names_a_bad_backend():
    fused, truth, corner, window, _ = CASES["mapping.coverage_deltas"](1)[0]
    with pytest.raises(ValueError, match="env order"):
        coverage_deltas(fused._replace(target=fused.target.flip(0)), truth, corner, window, backend="kernel")
    with pytest.raises(ValueError, match="'numpy'"):
        coverage_deltas(fused, truth, corner, window, backend="numpy")
