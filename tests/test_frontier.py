"""Heuristic explorers: frontier geometry on hand-made local maps, and a run in the closed loop."""

import math

import pytest
import torch
from tensordict import TensorDict

from sea_torchrl.geometry import goal_to_cell
from sea_torchrl.planning.controller import FMMController
from sea_torchrl.planning.frontier import (
    ConfidenceFrontier,
    NearestFrontier,
    RandomGoal,
    UtilityFrontier,
    _square_means,
    confidence_frontier_cell,
    disk_counts,
    frontier_mask,
    nearest_frontier_cell,
    utility_frontier_cell,
)
from tests.test_controller import mapped_env, one_thread  # noqa: F401 (autouse fixture)

RES = 0.1


def _td(explored, obstacle, agent):
    return TensorDict(m_explored=explored, m_obstacle=obstacle, agent_local_cell=agent,
                      batch_size=[explored.shape[0]])


def _random_maps(n, size=32, seed=0):
    """Rooms with box obstacles, explored around the agent (a disk of random radius, with holes)."""
    g = torch.Generator().manual_seed(seed)
    obstacle = torch.zeros(n, size, size, dtype=torch.bool)
    obstacle[:, [0, -1], :] = obstacle[:, :, [0, -1]] = True
    for _ in range(6):
        r, c = torch.randint(1, size - 6, (2, n), generator=g)
        h, w = torch.randint(1, 6, (2, n), generator=g)
        rows, cols = torch.arange(size)[None, :, None], torch.arange(size)[None, None, :]
        obstacle |= ((rows >= r[:, None, None]) & (rows < (r + h)[:, None, None])
                     & (cols >= c[:, None, None]) & (cols < (c + w)[:, None, None]))
    agent = torch.randint(3, size - 3, (n, 2), generator=g)
    obstacle[torch.arange(n), agent[:, 0], agent[:, 1]] = False
    radius = torch.randint(5, 14, (n,), generator=g).float()
    rows, cols = torch.arange(size)[None, :, None], torch.arange(size)[None, None, :]
    d2 = (rows - agent[:, 0, None, None]) ** 2 + (cols - agent[:, 1, None, None]) ** 2
    explored = (d2 <= radius[:, None, None] ** 2) & ~(torch.rand(n, size, size, generator=g) < 0.03)
    explored[torch.arange(n), agent[:, 0], agent[:, 1]] = True
    return explored, obstacle, agent


def test_frontier_mask_by_hand():
    explored = torch.zeros(1, 4, 5, dtype=torch.bool)
    explored[0, :, :3] = True
    explored[0, 1, 1] = False  # a hole: its explored neighbours are frontier cells too
    obstacle = torch.zeros_like(explored)
    obstacle[0, 3, 2] = True  # an obstacle on the edge is no frontier
    expected = [[0, 1, 1, 0, 0], [1, 0, 1, 0, 0], [0, 1, 1, 0, 0], [0, 0, 0, 0, 0]]
    assert frontier_mask(explored, obstacle)[0].int().tolist() == expected


def test_nearest_frontier_is_geodesic_not_euclidean():
    explored = torch.ones(1, 20, 20, dtype=torch.bool)
    obstacle = torch.zeros_like(explored)
    obstacle[0, :17, 11] = True  # a wall east of the agent, open only at rows 17-19
    explored[0, 6:15, 14:20] = False  # unknown behind it: its frontier is 5 cells away in a straight line
    explored[0, :, :2] = False  # unknown west: 6 cells away, in the open
    agent = torch.tensor([[10, 8]])
    cell, found = nearest_frontier_cell(explored, obstacle, agent)
    assert bool(found) and cell[0, 1] == 2  # the west frontier
    # Open the wall: the east frontier is now the closer one.
    cell, _ = nearest_frontier_cell(explored, torch.zeros_like(obstacle), agent)
    assert cell[0, 1] == 13


@pytest.mark.parametrize("explorer", ["nearest", "utility"])
def test_frontier_explorers_never_pick_an_explored_interior_cell(explorer):
    explored, obstacle, agent = _random_maps(24)
    module = (NearestFrontier(RES, agent_radius=0.1) if explorer == "nearest"
              else UtilityFrontier(RES, agent_radius=0.1, sensor_range=1.5, cluster_size=0.6))
    goal = module(_td(explored, obstacle, agent))["goal"]
    cell = goal_to_cell(goal, 32)
    frontier = frontier_mask(explored, obstacle)
    _, found = nearest_frontier_cell(explored, obstacle, agent, dilation=module.dilation)
    assert found.sum() >= 20  # the maps mostly have reachable frontiers...
    at = frontier[torch.arange(24), cell[:, 0], cell[:, 1]]
    assert at[found].all()  # ...and then the goal is one of them
    assert not obstacle[torch.arange(24), cell[:, 0], cell[:, 1]][found].any()


def test_batched_explorers_equal_one_map_at_a_time():
    explored, obstacle, agent = _random_maps(6, seed=3)
    for fn, kw in ((nearest_frontier_cell, dict(dilation=1, min_cells=3.0)),
                   (utility_frontier_cell, dict(dilation=1, min_cells=3.0, cluster=6, sensor_radius=9,
                                                cost_floor=5.0))):
        cells, found = fn(explored, obstacle, agent, **kw)
        for i in range(6):
            one, ok = fn(explored[i:i + 1], obstacle[i:i + 1], agent[i:i + 1], **kw)
            assert torch.equal(one[0], cells[i]) and bool(ok) == bool(found[i])


@pytest.mark.parametrize("explorer", [NearestFrontier, UtilityFrontier])
def test_explorers_choose_the_same_goals_on_both_backends(explorer):
    td = _td(*_random_maps(24, seed=5))
    goals = [explorer(RES, seed=1, backend=b)(td.clone())["goal"] for b in ("torch", "kernel")]
    assert torch.equal(goals[0], goals[1])
    with pytest.raises(ValueError, match="backend must be one of"):
        explorer(RES, backend="gpu")


def test_min_distance_skips_frontiers_beside_the_agent():
    explored = torch.ones(1, 20, 20, dtype=torch.bool)
    explored[0, 10, 11] = False  # an unknown cell right next to the agent
    explored[0, :, 18:] = False  # and unknown far east
    agent = torch.tensor([[10, 10]])
    near, _ = nearest_frontier_cell(explored, torch.zeros_like(explored), agent)
    far, _ = nearest_frontier_cell(explored, torch.zeros_like(explored), agent, min_cells=5.0)
    assert (near - agent).abs().max() <= 1 and far[0, 1] == 17


def test_utility_prefers_more_unknown_area_then_lower_cost():
    explored = torch.ones(2, 32, 32, dtype=torch.bool)
    explored[0, :, 24:] = False  # map 0: a large unknown area east, 15 cells away...
    explored[0, 15:17, 12:14] = False  # ...and a small pocket 4 cells away
    explored[1, :, :4] = explored[1, :, 28:] = False  # map 1: equal areas west and east
    agent = torch.tensor([[16, 8], [16, 12]])  # map 1: nearer the west one
    kw = dict(cluster=8, sensor_radius=10, cost_floor=10.0)
    cell, found = utility_frontier_cell(explored, torch.zeros_like(explored), agent, **kw)
    assert found.all() and cell[0, 1] == 23 and cell[1, 1] == 4
    near, _ = nearest_frontier_cell(explored, torch.zeros_like(explored), agent)
    assert 11 <= near[0, 1] <= 14  # the nearest frontier is the pocket's


def test_disk_counts_equal_brute_force():
    g = torch.Generator().manual_seed(1)
    mask = torch.rand(2, 13, 17, generator=g) < 0.4
    cells = torch.tensor([[[0, 0], [6, 8], [12, 16]], [[-2, 3], [5, 20], [7, 7]]])
    counts = disk_counts(mask, cells, 4)
    rows, cols = torch.arange(13)[:, None], torch.arange(17)[None, :]
    for n in range(2):
        for k in range(3):
            r, c = cells[n, k].tolist()
            inside = (rows - r) ** 2 + (cols - c) ** 2 <= 16
            assert counts[n, k] == (mask[n] & inside).sum()


def _two_frontiers(unsure: str):
    """A 21 x 21 map explored between columns 5 and 15, the agent at (10, 10): two frontiers 5 cells away,
    columns 5 and 15. The completed map is sure (m_conf 0.8) of the unknown cells of one side and unsure
    (0.2) of the ``unsure`` side's."""
    explored = torch.zeros(1, 21, 21, dtype=torch.bool)
    explored[0, :, 5:16] = True
    m_conf = torch.ones(1, 21, 21)
    m_conf[0, :, :5] = 0.2 if unsure == "west" else 0.8
    m_conf[0, :, 16:] = 0.2 if unsure == "east" else 0.8
    return explored, torch.zeros_like(explored), torch.tensor([[10, 10]]), m_conf


@pytest.mark.parametrize("unsure", ["west", "east"])
def test_confidence_frontier_picks_the_less_confident_of_two_equidistant_frontiers(unsure):
    explored, obstacle, agent, m_conf = _two_frontiers(unsure)
    near, _ = nearest_frontier_cell(explored, obstacle, agent)
    assert near.tolist() == [[10, 5]]  # equal distances: nearest frontier takes the first cell, the west one
    # The mean of 1 - m_conf over the 5 x 5 square of each: 2 of its 5 columns unknown, so 2 * 0.8 / 5 =
    # 0.32 on the unsure side, 0.08 on the other; scores 5 - 2 * 0.32 = 4.36 against 4.84.
    cell, found = confidence_frontier_cell(explored, obstacle, agent, m_conf, weight=2.0, radius=2)
    assert bool(found) and cell.tolist() == [[10, 5 if unsure == "west" else 15]]
    # The module, with weight and radius in metres: the same cell's centre.
    module = ConfidenceFrontier(RES, agent_radius=0.0, min_distance=0.0, weight=0.2, radius=0.2)
    td = _td(explored, obstacle, agent).set("m_conf", m_conf)
    assert torch.equal(goal_to_cell(module(td)["goal"], 21), cell)


def test_confidence_frontier_trades_confidence_against_distance():
    explored, obstacle, _, m_conf = _two_frontiers("east")
    agent = torch.tensor([[10, 9]])  # now 4 cells from the west frontier, 6 from the east one
    # u east = 0.8 * 2 / 5 = 0.32 and u west = 0.2 * 2 / 5 = 0.08 over the 5-column square: east wins when
    # weight * (0.32 - 0.08) > 2 cells of extra path, i.e. weight > 8.33.
    for weight, col in ((8.0, 5), (9.0, 15)):
        cell, _ = confidence_frontier_cell(explored, obstacle, agent, m_conf, weight=weight, radius=2)
        assert cell[0, 1] == col, weight
    # weight 0 is nearest frontier, on random maps too.
    explored, obstacle, agent = _random_maps(12, seed=7)
    m_conf = torch.rand(explored.shape, generator=torch.Generator().manual_seed(2))
    zero = confidence_frontier_cell(explored, obstacle, agent, m_conf, weight=0.0, radius=3, dilation=1,
                                    min_cells=3.0)
    near = nearest_frontier_cell(explored, obstacle, agent, dilation=1, min_cells=3.0)
    assert torch.equal(zero[0], near[0]) and torch.equal(zero[1], near[1])


def test_confidence_frontier_on_random_maps_batched_backends_and_without_m_conf():
    explored, obstacle, agent = _random_maps(12, seed=8)
    m_conf = torch.rand(explored.shape, generator=torch.Generator().manual_seed(3))
    kw = dict(weight=6.0, radius=3, dilation=1, min_cells=3.0)
    cells, found = confidence_frontier_cell(explored, obstacle, agent, m_conf, **kw)
    assert found.sum() >= 10 and frontier_mask(explored, obstacle)[torch.arange(12), cells[:, 0],
                                                                        cells[:, 1]][found].all()
    for i in range(12):
        one, ok = confidence_frontier_cell(explored[i:i + 1], obstacle[i:i + 1], agent[i:i + 1],
                                           m_conf[i:i + 1], **kw)
        assert torch.equal(one[0], cells[i]) and bool(ok) == bool(found[i])
    td = _td(explored, obstacle, agent).set("m_conf", m_conf)
    goals = [ConfidenceFrontier(RES, seed=1, backend=b)(td.clone())["goal"] for b in ("torch", "kernel")]
    assert torch.equal(goals[0], goals[1])
    # Without m_conf (completion off) it is nearest frontier, fallback goals included.
    plain = ConfidenceFrontier(RES, seed=4)(td.exclude("m_conf"))["goal"]
    assert torch.equal(plain, NearestFrontier(RES, seed=4)(td.exclude("m_conf"))["goal"])


def test_square_means_equal_brute_force():
    values = torch.rand(2, 7, 9, generator=torch.Generator().manual_seed(4))
    means = _square_means(values, 2)
    for n in range(2):
        for r in range(7):
            for c in range(9):
                window = values[n, max(r - 2, 0):r + 3, max(c - 2, 0):c + 3].double()
                assert math.isclose(means[n, r, c], window.mean(), rel_tol=1e-12)


def test_confidence_frontier_refuses_bad_input():
    explored, obstacle, agent, m_conf = _two_frontiers("west")
    with pytest.raises(ValueError, match="m_conf must be"):
        confidence_frontier_cell(explored, obstacle, agent, m_conf[:, :5], weight=1.0, radius=1)
    with pytest.raises(ValueError, match="weight must be"):
        confidence_frontier_cell(explored, obstacle, agent, m_conf, weight=-1.0, radius=1)
    with pytest.raises(ValueError, match="radius must be"):
        ConfidenceFrontier(RES, radius=-0.1)


def test_fallback_and_random_goals_are_seeded():
    explored = torch.ones(3, 16, 16, dtype=torch.bool)  # nothing left to explore
    td = _td(explored, torch.zeros_like(explored), torch.full((3, 2), 8))
    goals = [NearestFrontier(RES, seed=s)(td.clone())["goal"] for s in (0, 0, 1)]
    assert torch.equal(goals[0], goals[1]) and not torch.equal(goals[0], goals[2])
    assert (goals[0].abs() <= 1).all()
    random = RandomGoal(seed=5)
    first = random(td.clone())["goal"]
    random.set_seed(5)
    assert torch.equal(random(td.clone())["goal"], first) and first.shape == (3, 2)


def test_bad_maps_are_refused():
    with pytest.raises(TypeError, match="explored"):
        frontier_mask(torch.zeros(1, 4, 4), torch.zeros(1, 4, 4, dtype=torch.bool))
    with pytest.raises(ValueError, match="sensor_range"):
        UtilityFrontier(RES, sensor_range=0.0)
    explored = torch.zeros(1, 4, 5, dtype=torch.bool)
    with pytest.raises(ValueError, match="m_explored"):
        NearestFrontier(RES)(_td(explored, explored, torch.zeros(1, 2, dtype=torch.long)))


def test_nearest_frontier_explores_in_the_closed_loop(two_rooms):
    """Explorer -> goal -> ClosedLoopMultiAction(FMMController): every goal is a frontier cell of the map the
    explorer saw, and the explored area grows period after period."""
    ctl = FMMController(two_rooms.resolution, agent_radius=0.0)
    env, _ = mapped_env(two_rooms, 2, torch.tensor([[0.5, 0.65, 0.0], [2.0, 1.0, math.pi]]), controller=ctl)
    explorer = NearestFrontier(two_rooms.resolution, agent_radius=0.0)
    td = env.reset()
    area = [td["m_explored"].flatten(1).sum(1)]
    for _ in range(3):
        td = explorer(td)
        cell = goal_to_cell(td["goal"], 64)
        frontier = frontier_mask(td["m_explored"], td["m_obstacle"])
        assert frontier[torch.arange(2), cell[:, 0], cell[:, 1]].all()
        td = env.step(td)["next"]
        area.append(td["m_explored"].flatten(1).sum(1))
    assert (area[-1] > area[0]).all()


def test_evaluate_runs_confidence_frontier_with_completion_and_refuses_it_without(tmp_path, monkeypatch):
    from sea_torchrl.config import CompletionConfig, EnvConfig, MappingConfig
    from sea_torchrl.evaluate import EvaluateConfig, make_policy, run_episodes
    from sea_torchrl.planning import frontier

    calls, scored = [], frontier.confidence_frontier_cell
    monkeypatch.setattr(frontier, "confidence_frontier_cell",
                        lambda *a, **k: calls.append(1) or scored(*a, **k))

    with pytest.raises(ValueError, match="needs completion.enabled=true"):
        EvaluateConfig(policy="confidence_frontier")
    cfg = EvaluateConfig(policy="confidence_frontier", episodes=1, out_dir=str(tmp_path),
                         env=EnvConfig(num_envs=1, max_steps=50, num_scenes=1),
                         mapping=MappingConfig(map_size=512), completion=CompletionConfig(enabled=True))
    assert isinstance(make_policy(cfg, RES), ConfidenceFrontier)
    curves = run_episodes(cfg)
    assert curves["covc"].shape == (1, 2) and (curves["covp"][:, 1] >= curves["covp"][:, 0]).all()
    assert len(calls) == 2  # m_conf reached the explorer at both periods: it is an observation there
