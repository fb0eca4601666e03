"""The goal convention and the goal's disk (sea_torchrl.geometry), on hand-made maps."""

import pytest
import torch

from sea_torchrl.geometry import cell_to_goal, goal_disk, goal_disk_mean, goal_to_cell, squared_cell_distances


def test_goal_axes_and_round_trip():
    m = 8
    # goal[..., 0] runs along columns (world x), goal[..., 1] along rows (world y).
    assert goal_to_cell(torch.tensor([1.0, -1.0]), m).tolist() == [0, m - 1]
    assert goal_to_cell(torch.tensor([-1.0, 0.999]), m).tolist() == [m - 1, 0]
    assert goal_to_cell(torch.tensor([5.0, -5.0]), m).tolist() == [0, m - 1]  # clamped
    cells = torch.cartesian_prod(torch.arange(m), torch.arange(m))
    assert torch.equal(goal_to_cell(cell_to_goal(cells, m), m), cells)


def test_squared_cell_distances_off_the_grid():
    d2 = squared_cell_distances(torch.tensor([[-1, 2]]), (2, 3))
    assert d2.tolist() == [[[5, 2, 1], [8, 5, 4]]] and d2.dtype == torch.int64


def test_goal_disk_is_the_cells_within_the_radius_of_the_goal_cell():
    goal = cell_to_goal(torch.tensor([[2, 3], [0, 0]]), 6)
    disk = goal_disk(goal, 6, 1.5)
    assert disk[0].nonzero().tolist() == [[r, c] for r in (1, 2, 3) for c in (2, 3, 4)]  # the 3 x 3 block
    assert disk[1].nonzero().tolist() == [[0, 0], [0, 1], [1, 0], [1, 1]]  # clipped at the corner
    assert goal_disk(goal, 6, 0.0).sum((1, 2)).tolist() == [1, 1]  # radius 0: the goal cell alone


def test_goal_disk_mean_on_a_hand_made_map():
    # Rows 0..4 of a 5 x 5 map hold 0, 1, 2, 3, 4; the goal at the centre cell (2, 2), radius 1: the cross
    # (1, 2), (2, 1), (2, 2), (2, 3), (3, 2), mean (1 + 2 + 2 + 2 + 3) / 5 = 2.
    local = torch.arange(5.0)[:, None].expand(5, 5)[None].repeat(2, 1, 1)
    local[1, 2, 2] = 7.0  # the centre alone moves the mean by 5 / 5
    goal = cell_to_goal(torch.tensor([[2, 2], [2, 2]]), 5)
    assert goal_disk_mean(local, goal, 1.0).tolist() == [2.0, 3.0]
    occupied = torch.zeros(1, 5, 5, dtype=torch.uint8)
    occupied[0, :, 3:] = 1  # the east two columns: the disk of radius 1 at (2, 3) has 4 of its 5 cells there
    mean = goal_disk_mean(occupied, cell_to_goal(torch.tensor([[2, 3]]), 5), 1.0)
    assert mean.dtype == torch.float32 and mean.tolist() == pytest.approx([0.8])


def test_goal_disk_refuses_bad_input():
    with pytest.raises(ValueError, match="local_map must be"):
        goal_disk_mean(torch.zeros(1, 4, 5), torch.zeros(1, 2), 1.0)
    with pytest.raises(ValueError, match="goal must be"):
        goal_disk_mean(torch.zeros(2, 4, 4), torch.zeros(1, 2), 1.0)
    with pytest.raises(ValueError, match="radius"):
        goal_disk(torch.zeros(1, 2), 4, -1.0)
