"""fmm_distance vs the scikit-fmm oracle (SemExp's convention, order=1); batches, warm starts, errors."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from sea_torchrl.benchmarks.fmm import add_obstacles, indoor_maps, skfmm_distance
from sea_torchrl.planning.fmm import fmm_distance

pytest.importorskip("skfmm")


def assert_matches_oracle(free: torch.Tensor, goal: torch.Tensor, got: torch.Tensor, rtol: float) -> None:
    """``inf`` exactly where scikit-fmm masks, and within ``rtol`` (relative, floor 1 cell) elsewhere.

    The planner needs 1 %; float32 against skfmm's float64 reaches 1e-5, which the tests ask for.
    """
    ref = skfmm_distance(free, goal)
    got = got.numpy()
    assert got.dtype == np.float32
    np.testing.assert_array_equal(np.isinf(got), np.isinf(ref))
    fin = np.isfinite(ref)
    rel = np.abs(got[fin] - ref[fin]) / np.maximum(ref[fin], 1.0)
    assert rel.max(initial=0.0) <= rtol


def perfect_maze(cells: int, seed: int) -> np.ndarray:
    """(2 * cells + 1)^2 bool grid of a perfect maze (one path between any two cells), depth-first carved."""
    rng = np.random.default_rng(seed)
    grid = np.zeros((2 * cells + 1, 2 * cells + 1), bool)
    seen = np.zeros((cells, cells), bool)
    stack = [(0, 0)]
    seen[0, 0] = True
    grid[1, 1] = True
    while stack:
        r, c = stack[-1]
        options = [(r + dr, c + dc) for dr, dc in ((1, 0), (-1, 0), (0, 1), (0, -1))
                   if 0 <= r + dr < cells and 0 <= c + dc < cells and not seen[r + dr, c + dc]]
        if not options:
            stack.pop()
            continue
        nr, nc = options[rng.integers(len(options))]
        seen[nr, nc] = True
        grid[2 * nr + 1, 2 * nc + 1] = grid[r + nr + 1, c + nc + 1] = True
        stack.append((nr, nc))
    return grid


def one_goal(shape: tuple[int, ...], *cells: tuple[int, ...]) -> torch.Tensor:
    goal = torch.zeros(shape, dtype=torch.bool)
    for cell in cells:
        goal[cell] = True
    return goal


def test_open_grid_values_are_the_upwind_scheme():
    free = torch.ones(1, 3, 3, dtype=torch.bool)
    d = fmm_distance(free, one_goal((1, 3, 3), (0, 0, 0)))[0]

    def quad(a: float, b: float) -> float:
        return min(a, b) + 1 if abs(a - b) >= 1 else (a + b + math.sqrt(2 - (a - b) ** 2)) / 2

    assert d[0, 0] == 0 and d[0, 1] == d[1, 0] == 1.0 and d[0, 2] == 2.0  # one-sided: min(a, b) + 1
    assert d[1, 1].item() == pytest.approx(quad(1, 1), abs=1e-6)
    assert d[1, 2].item() == pytest.approx(quad(quad(1, 1), 2), abs=1e-6)
    assert d[2, 2].item() == pytest.approx(quad(quad(quad(1, 1), 2), quad(quad(1, 1), 2)), abs=1e-6)


def test_indoor_maps_match_skfmm():
    free, goal = indoor_maps(6, size=96, goal_distance=30.0, seed=1)
    assert_matches_oracle(free, goal, fmm_distance(free, goal), rtol=1e-5)


def test_mazes_match_skfmm():
    free = torch.from_numpy(np.stack([perfect_maze(12, seed) for seed in range(3)]))
    goal = one_goal(free.shape, (0, 1, 1), (1, 23, 23), (2, 11, 13))
    assert_matches_oracle(free, goal, fmm_distance(free, goal), rtol=1e-5)


def test_one_cell_gaps_pockets_several_goals_and_border_goals():
    free = torch.ones(4, 40, 50, dtype=torch.bool)
    free[0, :, 20] = False
    free[0, 7, 20] = free[0, 31, 20] = True  # one-cell doors in a wall
    free[1, 10:20, 10:20] = False
    free[1, 12:18, 12:18] = True  # a sealed pocket: inf inside
    free[2, 5:35, 25] = False
    free[3, :, ::7] = False
    free[3, ::9, ::7] = True  # a comb of walls with one-cell gaps
    goal = one_goal(free.shape, (0, 20, 2), (1, 0, 0), (1, 39, 49), (2, 0, 25), (2, 39, 25), (2, 20, 49),
                    (3, 0, 3), (3, 39, 47))
    d = fmm_distance(free, goal)
    assert_matches_oracle(free, goal, d, rtol=1e-5)
    assert torch.isinf(d[1, 12:18, 12:18]).all()


@pytest.mark.parametrize("shape", [(3, 1, 1), (3, 1, 7), (3, 9, 1), (8, 13, 31), (8, 29, 6)])
def test_random_grids_of_any_shape_match_skfmm(shape):
    gen = torch.Generator().manual_seed(sum(shape))
    free = torch.rand(shape, generator=gen) > 0.3
    goal = torch.rand(shape, generator=gen) < 4 / (shape[1] * shape[2])
    goal[0] = False
    goal[1, 0, 0] = True
    assert_matches_oracle(free, goal, fmm_distance(free, goal), rtol=1e-5)


def test_goal_on_an_obstacle_is_a_source_and_a_map_without_goal_is_all_inf():
    free = torch.ones(2, 10, 10, dtype=torch.bool)
    free[0, 5, :] = False
    goal = one_goal(free.shape, (0, 5, 5))  # on the wall, as SemExp's traversible_ma[goal] = 0 allows
    d = fmm_distance(free, goal)
    assert_matches_oracle(free, goal, d, rtol=1e-5)
    assert d[0, 5, 5] == 0 and torch.isinf(d[0, 5, 4]) and d[0, 4, 5] == 1 and d[0, 6, 5] == 1
    assert torch.isinf(d[1]).all()


def test_batch_equals_each_map_alone():
    free, goal = indoor_maps(5, size=64, goal_distance=20.0, seed=2)
    free[3] = False  # a map with no free cell: only its goal cell
    batch = fmm_distance(free, goal)
    for k in range(5):
        alone = fmm_distance(free[k:k + 1], goal[k:k + 1])[0]
        torch.testing.assert_close(batch[k], alone, rtol=1e-6, atol=1e-6)
    assert torch.isinf(batch[3]).sum() == 64 * 64 - 1


def test_bbox_and_tol_switches():
    free, goal = indoor_maps(3, size=64, goal_distance=20.0, seed=3)
    exact = fmm_distance(free, goal)
    torch.testing.assert_close(fmm_distance(free, goal, bbox=False), exact, rtol=1e-6, atol=1e-6)
    loose = fmm_distance(free, goal, tol=1e-3)
    assert torch.equal(torch.isinf(loose), torch.isinf(exact))
    fin = torch.isfinite(exact)
    excess = (loose - exact)[fin]
    assert (excess >= -1e-5).all() and (excess / exact[fin].clamp_min(1)).max() < 1e-2


def test_max_sweeps_gives_an_upper_bound():
    free = torch.from_numpy(perfect_maze(8, seed=4))[None]
    goal = one_goal(free.shape, (0, 1, 1))
    exact = fmm_distance(free, goal)
    capped = fmm_distance(free, goal, max_sweeps=3)
    assert (capped >= exact).all() and torch.isinf(capped).sum() > torch.isinf(exact).sum()
    none = fmm_distance(free, goal, max_sweeps=0)
    assert none[0, 1, 1] == 0 and torch.isinf(none).sum() == free.numel() - 1


@pytest.mark.parametrize("case", ["scattered", "door_closed", "freed", "goal_moved"])
def test_warm_start_equals_cold(case):
    free, goal = indoor_maps(4, size=80, goal_distance=25.0, seed=5)
    old = fmm_distance(free, goal)
    new_free, new_goal = free.clone(), goal
    if case == "scattered":
        new_free = add_obstacles(free, goal, cells=6, maps=3, seed=6)
    elif case == "door_closed":  # a whole wall: the far side becomes unreachable
        new_free[:, :, 40] = False
    elif case == "freed":  # obstacles cleared and a few added at once
        new_free = add_obstacles(free, goal, cells=3, seed=7)
        new_free[:, 20:40, 20:40] = True
    else:  # the same init, another goal: those maps solve cold
        new_goal = goal.roll(5, dims=2) & free
        new_goal[2] = goal[2]
    warm = fmm_distance(new_free, new_goal, init=old)
    cold = fmm_distance(new_free, new_goal)
    assert torch.equal(torch.isinf(warm), torch.isinf(cold))
    torch.testing.assert_close(warm, cold, rtol=1e-5, atol=1e-5)
    assert_matches_oracle(new_free, new_goal, warm, rtol=1e-5)


def test_warm_start_without_change_returns_the_field():
    free, goal = indoor_maps(3, size=48, goal_distance=15.0, seed=8)
    old = fmm_distance(free, goal)
    assert torch.equal(fmm_distance(free, goal, init=old), old)


def test_bad_inputs_raise_clear_errors():
    free = torch.ones(2, 8, 8, dtype=torch.bool)
    goal = one_goal(free.shape, (0, 1, 1), (1, 2, 2))
    with pytest.raises(TypeError, match="traversible must be a bool"):
        fmm_distance(free.float(), goal)
    with pytest.raises(TypeError, match="goal_mask must be a bool"):
        fmm_distance(free, goal.numpy())
    with pytest.raises(ValueError, match=r"goal_mask has shape \(2, 8, 7\)"):
        fmm_distance(free, goal[:, :, :7])
    with pytest.raises(ValueError, match=r"\(N, H, W\)"):
        fmm_distance(free[0], goal[0])
    with pytest.raises(TypeError, match="init must be float32"):
        fmm_distance(free, goal, init=torch.zeros(2, 8, 8, dtype=torch.float64))
    with pytest.raises(ValueError, match="init must be >= 0"):
        fmm_distance(free, goal, init=torch.full((2, 8, 8), math.nan))
    with pytest.raises(ValueError, match="max_sweeps"):
        fmm_distance(free, goal, max_sweeps=-1)
    with pytest.raises(ValueError, match="tol"):
        fmm_distance(free, goal, tol=-0.1)
    with pytest.raises(ValueError, match="backend must be one of .* got 'numba'"):
        fmm_distance(free, goal, backend="numba")


def kernel_cases() -> list[tuple[torch.Tensor, torch.Tensor, dict]]:
    """(free, goal, fmm_distance kwargs) covering the kernel's code paths: 1, 9 and 17 maps (one or two
    chunks of maps), cold and warm, mazes, odd shapes, the bbox, tol and max_sweeps switches."""
    free, goal = indoor_maps(17, size=72, goal_distance=25.0, seed=11)
    maze = torch.from_numpy(np.stack([perfect_maze(8, seed) for seed in range(9)]))
    gen = torch.Generator().manual_seed(12)
    thin = torch.rand(9, 5, 23, generator=gen) > 0.3
    return [
        (free, goal, {}),
        (free[:1], goal[:1], {"bbox": False}),
        (add_obstacles(free, goal, cells=6, maps=9, seed=13), goal, {"init": fmm_distance(free, goal)}),
        (maze, one_goal(maze.shape, *[(k, 1, 1) for k in range(9)]), {}),
        (maze, one_goal(maze.shape, *[(k, 15, 15) for k in range(9)]), {"max_sweeps": 3}),
        (thin, one_goal(thin.shape, *[(k, k % 5, 2 * k) for k in range(9)]), {"tol": 0.05}),
    ]


def test_kernel_equals_torch_ops_bit_for_bit():
    cases = kernel_cases()
    threads = torch.get_num_threads()
    try:
        for count in (1, 2):  # one chunk of maps per thread: the chunks change nothing
            torch.set_num_threads(count)
            for free, goal, kwargs in cases:
                ops = fmm_distance(free, goal, backend="torch", **kwargs)
                assert torch.equal(fmm_distance(free, goal, backend="kernel", **kwargs), ops), kwargs
            assert torch.get_num_threads() == count  # the kernel leaves torch's thread count alone
    finally:
        torch.set_num_threads(threads)


@pytest.mark.gpu
@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs CUDA")
def test_cuda_matches_cpu():
    free, goal = indoor_maps(4, size=64, goal_distance=20.0, seed=9)
    cpu = fmm_distance(free, goal)
    gpu = fmm_distance(free.cuda(), goal.cuda())
    torch.testing.assert_close(gpu.cpu(), cpu, rtol=1e-5, atol=1e-5)
    moved = add_obstacles(free, goal, cells=5, seed=10)
    warm = fmm_distance(moved.cuda(), goal.cuda(), init=gpu)
    torch.testing.assert_close(warm.cpu(), fmm_distance(moved, goal), rtol=1e-5, atol=1e-5)


@pytest.mark.slow
def test_benchmark_maps_and_a_large_maze_match_skfmm():
    free, goal = indoor_maps(64)
    old = fmm_distance(free, goal)
    assert_matches_oracle(free, goal, old, rtol=1e-5)
    moved = add_obstacles(free, goal, cells=5)
    assert_matches_oracle(moved, goal, fmm_distance(moved, goal, init=old), rtol=1e-5)
    maze = torch.from_numpy(perfect_maze(40, seed=11))[None]
    maze_goal = one_goal(maze.shape, (0, 1, 1))
    assert_matches_oracle(maze, maze_goal, fmm_distance(maze, maze_goal), rtol=1e-5)
