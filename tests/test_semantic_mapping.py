import math

import numpy as np
import pytest
import torch
from torchrl.envs import Compose, TransformedEnv
from torchrl.envs.utils import check_env_specs

from sea_torchrl.camera import Camera
from sea_torchrl.categories import CEILING, CLASS_INDEX, FLOOR, WALL
from sea_torchrl.config import EnvConfig, MappingConfig, RunConfig
from sea_torchrl.envs import make_env, make_low_level_env
from sea_torchrl.sim.env import IndoorExplorationEnv
from sea_torchrl.sim.segmentation import SegmentationNoise
from sea_torchrl.transforms import ExplorationMetrics, SemanticMapping, full_maps
from tests.conftest import ascii_scene

SMALL_MAP = 256
TABLE = CLASS_INDEX["table"]


def _mapped(scenes, n, start=None, noise=None, map_size=SMALL_MAP):
    env = IndoorExplorationEnv(scenes, num_envs=n, noise=noise or SegmentationNoise.exact(), start_pose=start)
    mapping = SemanticMapping(Camera(), scenes[0].resolution, map_size=map_size, local_size=64)
    return TransformedEnv(env, Compose(mapping, ExplorationMetrics())), mapping


def _cells_of(mapping, xs, y):
    """Full-map (row, col) of world points (x, y) for env 0."""
    origin = mapping.state.origin[0]
    return [
        (
            int(math.floor((y - origin[1]) / mapping.resolution + 1e-4)),
            int(math.floor((x - origin[0]) / mapping.resolution + 1e-4)),
        )
        for x in xs
    ]


@pytest.fixture
def corridor():
    """A 4.0 m x 1.6 m room; a table 0.6 m wide from x = 2.0 m to 2.6 m on the south half."""
    rows = ["#" * 42] + ["#" + "." * 40 + "#"] * 16 + ["#" * 42]
    rows = [list(r) for r in rows]
    for r in range(9, 16):  # south half in ASCII (first line = north)
        for c in range(20, 26):
            rows[r][c] = "T"
    return ascii_scene("\n".join("".join(r) for r in rows))


def test_wall_ahead_lands_on_its_cells_and_floor_between(corridor):
    # Agent at (2.1, 1.4) facing +x along the north half: the east wall's face (x = 4.1 m) is 2 m ahead.
    env, mapping = _mapped([corridor], 1, start=torch.tensor([2.1, 1.4, 0.0]))
    env.reset()
    labels = mapping.state.labels[0]
    ((r, c_face),) = _cells_of(mapping, [4.1], 1.4)
    assert labels[r, c_face] == WALL or labels[r, c_face - 1] == WALL  # the face, within one cell
    # The nearest floor the camera sees is 1.07 m ahead: the floor from there to the wall is floor.
    floor_cols = [c for (_, c) in _cells_of(mapping, np.arange(3.25, 4.0, 0.1), 1.4)]
    assert all(labels[r, c] == FLOOR for c in floor_cols)
    assert not (labels == CEILING).any()  # the ceiling is above the obstacle band: it never lands


def test_table_seen_from_the_side_is_labelled_table(corridor):
    # Facing +x along the south half from x = 0.3 m: the table's west face is at x = 2.0 m, 1.7 m ahead, and
    # the floor is visible from 1.07 m ahead.
    env, mapping = _mapped([corridor], 1, start=torch.tensor([0.3, 0.5, 0.0]))
    env.reset()
    labels = mapping.state.labels[0]
    ((r, c),) = _cells_of(mapping, [2.05], 0.5)
    assert labels[r, c] == TABLE
    between = [cc for (_, cc) in _cells_of(mapping, np.arange(1.45, 1.95, 0.1), 0.5)]
    assert all(labels[r, cc] == FLOOR for cc in between)
    assert not mapping.state.obstacle[0, r, between].any() and mapping.state.obstacle[0, r, c]


def test_exact_observations_label_what_the_ground_truth_says(corridor):
    env, mapping = _mapped([corridor], 2)
    td = env.rollout(20)
    labels, gt = mapping.state.labels, full_maps(env).ground_truth
    known = labels > 0
    wrong = known & (labels != gt)
    # The ray caster places a surface within one sample step (one cell) along the ray, so a label may land
    # one cell off its object, never further: every wrong cell has a cell of its label among its neighbours.
    padded = torch.nn.functional.pad(gt, (1, 1, 1, 1))
    h, w = gt.shape[1:]
    near = torch.zeros_like(wrong)
    for dr in range(3):
        for dc in range(3):
            near |= padded[:, dr : dr + h, dc : dc + w] == labels
    assert not (wrong & ~near).any()
    assert (known & ~wrong).sum() / known.sum() > 0.75
    assert torch.allclose(td["next", "ascp"][:, -1, 0], (known & ~wrong).sum((1, 2)).float() * 0.01)


@pytest.mark.parametrize("n", [1, 8])
def test_check_env_specs_on_the_factories(n):
    cfg = RunConfig(env=EnvConfig(num_envs=n, num_scenes=2), mapping=MappingConfig(map_size=SMALL_MAP * 2))
    check_env_specs(make_low_level_env(cfg), seed=0)
    check_env_specs(make_env(cfg), seed=0)  # with goal periods (ClosedLoopMultiAction)


def test_one_outer_step_is_one_goal_period():
    cfg = RunConfig(
        env=EnvConfig(num_envs=2, num_scenes=1, max_steps=60), mapping=MappingConfig(map_size=512)
    )
    env = make_env(cfg)
    td = env.reset()
    covp, counts, truncated = [], [], []
    for _ in range(3):
        td = env.step(td.set("goal", torch.tensor([[0.8, 0.0], [-0.5, 0.6]])))["next"]
        covp.append(td["covp"])
        counts.append(env.base_env.step_count.tolist())
        truncated.append(bool(td["truncated"].all()))
    assert counts == [[25, 25], [50, 50], [60, 60]]  # the third period ends with the episode
    assert truncated == [False, False, True]
    assert (covp[1] >= covp[0]).all() and (covp[0] > 0).all()


def test_partial_reset_clears_only_masked_envs(two_rooms):
    env, mapping = _mapped([two_rooms], 3)
    td = env.reset()
    for _ in range(4):
        td = env.step(td.set("action", torch.tensor([1, 1, 1])))["next"]
    before = mapping.state.labels.clone()
    mask = torch.tensor([False, True, False])
    env.reset(td.clone().set("_reset", mask[:, None]))
    assert torch.equal(mapping.state.labels[~mask], before[~mask])
    assert not mapping.state.visited[1].sum() > 1  # only the new start cell is visited
    assert mapping.state.labels[1].sum() > 0  # the reset frame is mapped


def test_clone_into_another_env_shares_no_map_state(two_rooms):
    env, mapping = _mapped([two_rooms], 2)
    other = TransformedEnv(
        IndoorExplorationEnv([two_rooms], num_envs=2, seed=1, noise=SegmentationNoise.exact()),
        env.transform.clone(),
    )
    env.rollout(3)
    snapshot = mapping.state.labels.clone()
    other.rollout(5)
    other_mapping = other.transform[0]
    assert other_mapping.state is not mapping.state
    assert torch.equal(mapping.state.labels, snapshot)


def test_transitions_carry_kilobytes_of_map():
    cfg = RunConfig(env=EnvConfig(num_envs=2, num_scenes=1))
    td = make_low_level_env(cfg).rollout(2)
    maps = td["next"].select("m_proj", "m_obstacle", "m_explored")
    per_env_step = sum(v.numel() * v.element_size() for v in maps.values()) / 4
    assert per_env_step <= 3 * 128 * 128  # uint8/bool crops: 48 KiB, never the 1280^2 full map


def test_bad_sizes_are_refused():
    with pytest.raises(ValueError, match="local_size"):
        SemanticMapping(Camera(), 0.05, map_size=64, local_size=128)


@pytest.mark.parametrize("map_size", [SMALL_MAP, 96])
def test_running_metrics_equal_an_exact_recount(two_rooms, map_size):
    # map_size=96 (3.6 m) makes frame windows cross the map border, where fused cells are listed twice.
    env, mapping = _mapped([two_rooms], 3, noise=SegmentationNoise(), map_size=map_size)
    metrics = env.transform[1]
    td = env.reset()
    actions = torch.randint(3, (25, 3), generator=torch.Generator().manual_seed(0))
    for a in actions:
        td = env.step(td.set("action", a))["next"]
    running = metrics.state.areas.clone()
    assert torch.allclose(running, metrics.exact_areas(torch.arange(3)), atol=1e-9)
    assert torch.equal(td["covp"][:, 0], running[:, 0].float()) and (running[:, 0] > 0).all()


def test_near_floor_marks_the_blind_floor_ahead_as_explored(corridor):
    start = torch.tensor([1.0, 1.4, 0.0])  # facing +x, nothing for 3 m
    explored = []
    for near in (False, True):
        env = IndoorExplorationEnv([corridor], num_envs=1, noise=SegmentationNoise.exact(), start_pose=start)
        mapping = SemanticMapping(
            Camera(), corridor.resolution, map_size=SMALL_MAP, local_size=64, near_floor=near
        )
        mapped = TransformedEnv(env, mapping)
        mapped.reset()
        explored.append(mapping.state.explored[0])
        ((r, c),) = _cells_of(mapping, [1.5], 1.4)  # 0.5 m ahead: nearer than the 1.08 m the image reaches
        assert bool(explored[-1][r, c]) == near
    assert (explored[1] >= explored[0]).all()  # only adds to what the images saw
    assert not (mapping.state.labels[0][explored[1] & ~explored[0]] > 0).any()  # explored, never labelled


@pytest.mark.parametrize(  # 96 cells: windows cross the border
    ("n", "map_size", "fusion"), [(1, SMALL_MAP, "best_view"), (3, 96, "votes"), (2, 96, "last")]
)
def test_kernel_backend_maps_as_the_torch_ops(n, map_size, fusion):
    # Generated houses with the default noise, near floor on, a partial reset midway: every output, the
    # map state and its evidence, the last fusion and the running metrics agree bit for bit.
    from sea_torchrl.sim.scenes import load_split

    scenes = load_split("train", 2)
    runs = []
    for backend in ("torch", "kernel"):
        mapping = SemanticMapping(Camera(), scenes[0].resolution, map_size=map_size, local_size=64,
                                  near_floor=True, backend=backend, fusion=fusion)
        sim = IndoorExplorationEnv(scenes, num_envs=n, seed=5)
        env = TransformedEnv(sim, Compose(mapping, ExplorationMetrics()))
        gen, steps = torch.Generator().manual_seed(0), []
        td = env.reset()
        steps.append(td.clone())
        for t in range(8):
            if t == 4:  # reset env 0 only
                td = env.reset(td.clone().set("_reset", (torch.arange(n) == 0)[:, None]))
                steps.append(td.clone())
            td = env.step(td.set("action", torch.randint(3, (n,), generator=gen)))
            steps.append(td["next"].clone())
            td = td["next"]
        frame, fused = mapping.state.last_update
        runs.append((steps, mapping.state, (frame.cells, frame.keys, frame.corner, *fused)))
    (torch_steps, torch_state, torch_last), (kernel_steps, kernel_state, kernel_last) = runs
    keys = ("m_proj", "m_obstacle", "m_explored", "agent_cell", "agent_local_cell", "covp", "ascp")
    for a, b in zip(torch_steps, kernel_steps, strict=True):
        assert all(torch.equal(a[k], b[k]) for k in keys)
    for name in ("labels", "obstacle", "explored", "visited", "origin"):
        assert torch.equal(getattr(torch_state, name), getattr(kernel_state, name))
    assert all(torch.equal(a, b) for a, b in zip(torch_state.grids(), kernel_state.grids(), strict=True))
    assert all(torch.equal(a, b) for a, b in zip(torch_last, kernel_last, strict=True))
    assert (kernel_steps[-1]["covp"] > 0).all()


def test_bad_backend_is_refused():
    with pytest.raises(ValueError, match="'cuda'"):
        SemanticMapping(Camera(), 0.05, backend="cuda")


def test_bad_fusion_options_are_refused_in_one_line():
    modes = r"\('last', 'best_view', 'votes'\)"
    with pytest.raises(ValueError, match=rf"^fusion must be one of {modes}; got 'vote'$"):
        SemanticMapping(Camera(), 0.05, fusion="vote")
    with pytest.raises(ValueError, match=r"^near_range must be a finite number of metres > 0; got -1.0$"):
        SemanticMapping(Camera(), 0.05, near_range=-1.0)


@pytest.mark.parametrize(("fusion", "maps"), [("last", 0), ("best_view", 2), ("votes", 4)])
def test_each_fusion_keeps_its_evidence_and_a_partial_reset_clears_it(two_rooms, fusion, maps):
    env = IndoorExplorationEnv([two_rooms], num_envs=3, noise=SegmentationNoise())
    mapping = SemanticMapping(Camera(), two_rooms.resolution, map_size=SMALL_MAP, local_size=64,
                              fusion=fusion)
    env = TransformedEnv(env, Compose(mapping, ExplorationMetrics()))
    td = env.reset()
    for _ in range(4):
        td = env.step(td.set("action", torch.tensor([1, 1, 1])))["next"]
    evidence = mapping.state.evidence
    assert (evidence is None) == (maps == 0)
    if evidence is None:
        return
    assert evidence.data.shape == (3, SMALL_MAP, SMALL_MAP, maps)
    assert int(evidence.views.max()) == 3  # turning 30 degrees a step, a 79 degree view holds a cell 3 frames
    assert torch.equal(evidence.views > 0, mapping.state.explored)  # every seen cell counts its views
    before = evidence.data.clone()
    mask = torch.tensor([False, True, False])
    env.reset(td.clone().set("_reset", mask[:, None]))
    assert torch.equal(evidence.data[~mask], before[~mask])
    assert int(evidence.views[1].max()) == 1  # the reset frame only


def test_last_fusion_lets_the_newest_non_void_label_win(two_rooms):
    # The rule of fusion="last", unchanged: each written cell takes the frame's label unless it is void.
    env = IndoorExplorationEnv([two_rooms], num_envs=2, noise=SegmentationNoise())
    mapping = SemanticMapping(Camera(), two_rooms.resolution, map_size=SMALL_MAP, local_size=64,
                              fusion="last")
    env = TransformedEnv(env, mapping)
    td = env.reset()
    for _ in range(3):
        td = env.step(td.set("action", torch.tensor([1, 2])))["next"]
        frame, fused = mapping.state.last_update
        assert frame.quality is None
        label = fused.after  # the cells written, in listing order, are all on this map
        seen = (frame.keys & 63).to(torch.uint8)
        assert torch.equal(label, torch.where(seen > 0, seen, fused.before))
        assert torch.equal(mapping.state.labels.view(-1)[fused.target], label)
