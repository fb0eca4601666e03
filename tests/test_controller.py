"""FMMController and its helpers: windows, waypoints, driving hand-made scenes, ClosedLoopMultiAction."""

import math

import pytest
import torch
from tensordict import TensorDict
from torchrl.data import Bounded, Composite
from torchrl.envs import Compose, InitTracker, TransformedEnv
from torchrl.envs.transforms import ClosedLoopMultiAction
from torchrl.envs.utils import check_env_specs

from sea_torchrl.camera import Camera
from sea_torchrl.geometry import cell_to_goal
from sea_torchrl.planning.controller import (
    MOVING,
    REACHED,
    UNREACHABLE,
    FMMController,
    pending_changes,
)
from sea_torchrl.planning.dilate import dilate_disk, disk_offsets
from sea_torchrl.planning.fmm import fmm_distance
from sea_torchrl.planning.waypoints import (
    collision_cells,
    goal_set,
    heading_action,
    short_term_goal,
    waypoint_offsets,
)
from sea_torchrl.planning.windows import gather_window, or_window
from sea_torchrl.sim.env import IndoorExplorationEnv
from sea_torchrl.sim.motion import MOVE_FORWARD, TURN_LEFT, TURN_RIGHT, is_navigable
from sea_torchrl.sim.segmentation import SegmentationNoise
from sea_torchrl.transforms.semantic_mapping import SemanticMapping
from sea_torchrl.twins import TWINS
from tests.conftest import ascii_scene
from tests.twin_cases import CASES

FINE = 0.05  # metres per cell of the wall-gap scene


@pytest.fixture(autouse=True)
def one_thread():
    """One torch thread: on a CPU other jobs keep busy, two-thread ops in the sim and mapping can wait for
    their second thread and run these tests ten times slower (see docs/planner.md, "Busy CPUs")."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


def wall_gap_scene():
    """3.0 m x 2.0 m at 5 cm; a wall at x = 1.5 m from the south wall up to y = 1.4 m, a 0.6 m gap north."""
    rows = [["."] * 60 for _ in range(40)]  # row 0 = south
    for r in range(28):
        rows[r][29] = rows[r][30] = "#"
    body = ["#" + "".join(r) + "#" for r in rows[::-1]]  # ASCII: first line = north
    return ascii_scene("\n".join(["#" * 62, *body, "#" * 62]), resolution=FINE, agent_radius=0.1)


def mapped_env(scene, n, start, *, local_size=64, controller=None, steps=25, max_steps=500):
    """Sim + mapping + InitTracker, and ClosedLoopMultiAction(controller) when given: (env, base)."""
    base = IndoorExplorationEnv([scene], num_envs=n, noise=SegmentationNoise.exact(), start_pose=start,
                                max_steps=max_steps, seed=0)
    transforms = [SemanticMapping(Camera(), scene.resolution, map_size=256, local_size=local_size),
                  InitTracker()]
    if controller is not None:
        spec = Composite(goal=Bounded(-1.0, 1.0, shape=(n, 2)), shape=(n,))
        transforms.append(ClosedLoopMultiAction(controller, steps=steps, decision_spec=spec))
    return TransformedEnv(base, Compose(*transforms)), base


def goal_at(td, xy, resolution):
    """The continuous goal, on each env's current local crop, of world points ``xy`` (N, 2) metres."""
    shift = torch.floor(xy / resolution) - torch.floor(td["pose"][:, :2] / resolution)
    full = td["agent_cell"] + shift.flip(-1).long()
    local = full - (td["agent_cell"] - td["agent_local_cell"])
    return cell_to_goal(local, td["m_obstacle"].shape[-1])


def drive(scene, start, goal_xy, controller, steps, local_size=64):
    """Run ``controller`` on the mapped env towards world ``goal_xy`` (fixed for the whole run)."""
    env, base = mapped_env(scene, 1, start, local_size=local_size)
    td = env.reset()
    td["goal"] = goal_at(td, torch.as_tensor([goal_xy]), scene.resolution)
    poses, actions, statuses = [td["pose"][0].clone()], [], []
    for _ in range(steps):
        td = env.step(controller(td))
        actions.append(int(td["action"][0]))
        td = td["next"].set("goal", td["goal"])
        poses.append(td["pose"][0].clone())
        statuses.append(int(controller.status[0]))
    return torch.stack(poses), actions, statuses, base


def _navigable(base, poses):
    return is_navigable(base.scenes.navigable, torch.zeros(1, dtype=torch.long), poses[None, :, :2],
                        base.scenes.resolution)[0]


# ------------------------------------------------------------------------------------------------- windows
def test_gather_window_equals_slicing():
    g = torch.Generator().manual_seed(0)
    src = torch.randint(0, 100, (5, 9, 11), generator=g)
    offset = torch.randint(-6, 8, (5, 2), generator=g)
    values, inside = gather_window(src, offset, (7, 6))
    for n in range(5):
        for i in range(7):
            for j in range(6):
                r, c = i + int(offset[n, 0]), j + int(offset[n, 1])
                ok = 0 <= r < 9 and 0 <= c < 11
                assert bool(inside[n, i, j]) == ok
                if ok:
                    assert values[n, i, j] == src[n, r, c]


@pytest.mark.parametrize("backend", ["torch", "kernel"])
def test_or_window_adds_the_on_grid_patch(backend):
    g = torch.Generator().manual_seed(3)
    src = torch.rand(6, 9, 11, generator=g) < 0.3
    offset = torch.randint(-8, 10, (6, 2), generator=g)
    dst = torch.rand(6, 7, 6, generator=g) < 0.2
    before = dst.clone()
    or_window(dst, src, offset, backend)
    window, inside = gather_window(src, offset, (7, 6))
    assert torch.equal(dst, before | (window & inside)) and (dst & ~before).any()


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_waypoint_twin_inputs_cover_found_and_not_found(seed):
    # The bit-identity walk (tests/test_twins.py) compares the two searches on these inputs: most agents
    # find a waypoint, some find none.
    args, _, _ = CASES["planning.lowest_reachable"](seed)
    _, value = next(t for t in TWINS if t.name == "planning.lowest_reachable").torch_impl(*args)
    assert torch.isfinite(value).sum() > len(value) // 2 and torch.isinf(value).any()


@pytest.mark.parametrize("backend", ["torch", "kernel"])
def test_pending_changes_flags_maps_that_lost_free_cells(backend):
    g = torch.Generator().manual_seed(4)
    plan_free = torch.rand(6, 40, 40, generator=g) < 0.9
    free = plan_free & (torch.rand(6, 40, 40, generator=g) < 0.99)
    free[2] = plan_free[2]  # a map without pending change
    field = torch.rand(6, 40, 40, generator=g) * 50
    pending, lowest = pending_changes(plan_free, free, field, backend)
    assert pending.tolist() == [True, True, False, True, True, True] and torch.isinf(lowest[2])
    assert lowest[0] == field[0][plan_free[0] & ~free[0]].min()


def test_backend_changes_nothing_in_goal_periods():
    from sea_torchrl.config import EnvConfig, RunConfig
    from sea_torchrl.envs import make_env
    from sea_torchrl.planning.frontier import NearestFrontier

    runs, states = [], []
    for backend in ("torch", "auto"):
        cfg = RunConfig(env=EnvConfig(num_envs=3, num_scenes=2, max_steps=50), backend=backend)
        env = make_env(cfg)
        policy = NearestFrontier(env.base_env.scenes.resolution, seed=0)
        env.set_seed(0)
        runs.append(env.rollout(3, policy, break_when_any_done=False))  # 75 steps, episodes end at 50
        loop = next(t for t in env.transform.transforms if isinstance(t, ClosedLoopMultiAction))
        states.append(loop.controller.state)
    assert (runs[0]["next", "covp"] > 0).all()
    for key in (("next", "pose"), "goal", ("next", "m_proj"), ("next", "m_obstacle"), ("next", "covp")):
        assert torch.equal(runs[0][key], runs[1][key]), key
    for name in ("obstacle", "collision", "raw", "free", "plan_free", "goal_mask", "field", "status"):
        assert torch.equal(getattr(states[0], name), getattr(states[1], name)), name


@pytest.mark.parametrize("radius", [0, 1, 2, 5])
def test_dilate_disk_equals_shifted_union(radius):
    mask = torch.rand(3, 23, 29, generator=torch.Generator().manual_seed(radius)) < 0.04
    expected = torch.zeros_like(mask)
    for dr, dc in disk_offsets(radius).tolist():
        shifted = torch.zeros_like(mask)
        shifted[:, max(dr, 0):23 + min(dr, 0), max(dc, 0):29 + min(dc, 0)] = \
            mask[:, max(-dr, 0):23 - max(dr, 0), max(-dc, 0):29 - max(dc, 0)]
        expected |= shifted
    assert torch.equal(dilate_disk(mask, radius), expected)


def test_bad_inputs_are_refused():
    with pytest.raises(ValueError, match="resolution"):
        FMMController(0.0)
    with pytest.raises(ValueError, match="replan_interval"):
        FMMController(0.05, replan_interval=0)
    with pytest.raises(TypeError, match="radius"):
        dilate_disk(torch.zeros(1, 2, 2, dtype=torch.bool), 1.5)
    td = _synthetic(torch.zeros(2, 16, 16, dtype=torch.bool), goal=torch.zeros(2, 3))
    with pytest.raises(ValueError, match="goal"):
        FMMController(0.05)(td)


# ----------------------------------------------------------------------------------------------- geometry
def test_goal_set_keeps_free_disk_or_nearest_free_cell():
    free = torch.ones(2, 9, 9, dtype=torch.bool)
    free[:, :, :5] = False  # west part blocked
    mask = goal_set(free, torch.tensor([[4, 5], [4, 0]]), 1.5)
    assert mask[0].sum() == 9 - 3 and not (mask[0] & ~free[0]).any()  # the 3 x 3 disk minus blocked cells
    assert mask[1].nonzero().tolist() == [[4, 5]]  # deep in the obstacle: the nearest free cell


def test_waypoint_never_jumps_a_wall():
    # A one-cell wall with the goal right behind it: lower cells lie across the wall, but not in sight.
    free = torch.ones(1, 15, 15, dtype=torch.bool)
    free[0, 2:13, 7] = False
    goal = torch.zeros_like(free)
    goal[0, 7, 9] = True
    field = fmm_distance(free, goal)
    pos = torch.tensor([[7.5, 5.5]])
    waypoint, value = short_term_goal(field, free, ~free, pos, waypoint_offsets(4.0), 0.0)
    assert value < field[0, 7, 5]  # it descends...
    assert waypoint[0, 1] < 7  # ...on the agent's side of the wall
    # Without a wall it heads straight for the goal side.
    field = fmm_distance(torch.ones_like(free), goal)
    waypoint, _ = short_term_goal(field, torch.ones_like(free), ~torch.ones_like(free), pos,
                                  waypoint_offsets(4.0), 0.0)
    assert waypoint[0, 1] > 7


def test_heading_action_signs():
    pos = torch.zeros(4, 2)
    theta = torch.tensor([0.0, 0.0, math.pi / 2, math.pi / 2])
    # (row, col): row along world y (north), col along world x (east).
    target = torch.tensor([[1.0, 10.0], [10.0, 1.0], [10.0, -1.0], [0.0, 10.0]])
    assert heading_action(pos, target, theta, math.radians(30)).tolist() == [
        MOVE_FORWARD, TURN_LEFT, MOVE_FORWARD, TURN_RIGHT]


def test_collision_cells_lie_just_ahead():
    pos = torch.tensor([[20.5, 20.5], [20.5, 20.5]])
    theta = torch.tensor([0.0, math.pi / 2])  # east, north
    cells, valid = collision_cells(pos, theta, torch.tensor([0.25, 0.25]), agent_radius=0.18, resolution=0.05)
    east, north = cells[0][valid[0]], cells[1][valid[1]]
    assert (east[:, 1] >= 20 + 4).all() and (east[:, 1] <= 20 + 6).all()  # 0.20 to 0.30 m east
    assert (east[:, 0] - 20).abs().max() <= 3  # within the 0.25 m width
    assert (north[:, 0] >= 24).all() and (north[:, 1] - 20).abs().max() <= 3


# ----------------------------------------------------------------------------------- controller on its own
def _synthetic(obstacle, goal, pose=None, collision=None, agent=(8, 8), is_init=None):
    n = obstacle.shape[0]
    td = TensorDict(goal=goal, m_obstacle=obstacle, agent_local_cell=torch.tensor([agent] * n),
                    agent_cell=torch.tensor([[100 + agent[0], 100 + agent[1]]] * n),
                    pose=pose if pose is not None else torch.tensor([[0.42, 0.42, 0.0]] * n),
                    collision=collision if collision is not None else torch.zeros(n, 1, dtype=torch.bool),
                    batch_size=[n])
    if is_init is not None:
        td["is_init"] = is_init
    return td


def test_unreachable_goal_turns_in_place_without_oscillating():
    obstacle = torch.zeros(1, 16, 16, dtype=torch.bool)
    obstacle[0, 1:6, 10] = obstacle[0, 1:6, 15] = obstacle[0, 1, 10:16] = obstacle[0, 5, 10:16] = True
    ctl = FMMController(0.05, agent_radius=0.0, goal_radius=0.0, reach_radius=0.05)
    goal = cell_to_goal(torch.tensor([[3, 12]]), 16)  # inside the closed box
    actions = [int(ctl(_synthetic(obstacle, goal))["action"]) for _ in range(6)]
    assert actions == [TURN_LEFT] * 6 and int(ctl.status) == UNREACHABLE


def test_collision_marks_cells_ahead_and_widens(two_rooms):
    # Facing the west wall 0.2 m away: a forward move is blocked.
    env, _ = mapped_env(two_rooms, 1, torch.tensor([0.3, 0.65, math.pi]))
    ctl = FMMController(two_rooms.resolution, agent_radius=0.1)
    td = env.reset().set("goal", torch.tensor([[-1.0, 0.0]]))
    td = ctl(td)
    marked = []
    for _ in range(2):
        td = env.step(td.set("action", torch.tensor([MOVE_FORWARD])))["next"].set("goal", td["goal"])
        assert bool(td["collision"])
        ctl(td)
        marked.append(ctl.state.collision[0].nonzero())
    pos = ctl._position(td["pose"], td["agent_cell"], ctl.state.corner)[0]
    assert len(marked[0]) > 0 and len(marked[1]) > len(marked[0])  # wider after the second bump
    assert (marked[1][:, 1] < pos[1]).all()  # all west of the agent, the way it faces
    assert not ctl.state.free[0][tuple(marked[1].T)].any()
    # A new episode forgets them.
    ctl(td.set("is_init", torch.ones(1, 1, dtype=torch.bool)))
    assert not ctl.state.collision.any()


def test_subset_calls_leave_the_buffers_alone():
    obstacle = torch.zeros(4, 16, 16, dtype=torch.bool)
    ctl = FMMController(0.05, agent_radius=0.0)
    ctl(_synthetic(obstacle, torch.full((4, 2), 0.5)))
    before = {k: v.clone() for k, v in vars(ctl.state).items()}
    action = ctl(_synthetic(obstacle[:2], torch.full((2, 2), -0.5)))["action"]
    assert action.shape == (2,)
    assert all(torch.equal(v, getattr(ctl.state, k)) for k, v in before.items())


def _bumped(ctl, n=3, **kw):
    """``ctl`` after two calls on a walled window, the second with blocked forward moves: collision marks."""
    obstacle = torch.zeros(n, 16, 16, dtype=torch.bool)
    obstacle[:, 4, :] = True
    ctl(_synthetic(obstacle, torch.full((n, 2), 0.5)))
    blocked = torch.ones(n, 1, dtype=torch.bool)
    return ctl(_synthetic(obstacle, torch.full((n, 2), 0.5), collision=blocked, **kw))


def test_all_false_resets_change_nothing():
    quiet, flagged = FMMController(0.05, agent_radius=0.0), FMMController(0.05, agent_radius=0.0)
    _bumped(quiet)
    _bumped(flagged, is_init=torch.zeros(3, 1, dtype=torch.bool))  # an all-False is_init: no env reset
    assert flagged.state.collision.any()
    before = {k: v.clone() for k, v in vars(flagged.state).items()}
    assert all(torch.equal(v, getattr(quiet.state, k)) for k, v in before.items())
    flagged.reset_state(torch.zeros(3, 1, dtype=torch.bool))  # an all-False "_reset" mask
    assert all(torch.equal(v, getattr(flagged.state, k)) for k, v in before.items())


def test_partial_reset_clears_only_its_envs():
    ctl = FMMController(0.05, agent_radius=0.0)
    _bumped(ctl)
    before = {k: v.clone() for k, v in vars(ctl.state).items()}
    ctl.reset_state(torch.tensor([False, True, False]))
    s = ctl.state
    assert not s.collision[1].any() and not s.obstacle[1].any() and s.period_step[1] == ctl.period
    for name in ("collision", "obstacle", "period_step", "field"):
        assert torch.equal(getattr(s, name)[0::2], before[name][0::2]), name
    with pytest.raises(ValueError, match="one flag per env"):
        ctl.reset_state(torch.ones(2, dtype=torch.bool))
    ctl.reset_state()
    assert ctl.state is None


# -------------------------------------------------------------------------------------------- in the scenes
def test_drives_around_a_wall_through_its_gap():
    scene = wall_gap_scene()
    ctl = FMMController(FINE, agent_radius=0.1, period=1000)
    goal = (2.5, 0.5)
    poses, _, statuses, base = drive(scene, torch.tensor([0.5, 0.5, 0.0]), goal, ctl, 120, local_size=96)
    assert _navigable(base, poses).all()
    dist = (poses[:, :2] - torch.tensor(goal)).norm(dim=-1)
    done = statuses.index(REACHED)  # reached within the bound
    assert dist[done + 1] <= ctl.goal_cells * FINE + ctl.reach_cells * FINE + 0.05
    # It crossed x = 1.5 m through the gap (y > 1.4 m), never through the wall.
    crossing = ((poses[:-1, 0] < 1.5) & (poses[1:, 0] >= 1.5)).nonzero().flatten()
    assert len(crossing) >= 1 and (poses[crossing, 1] > 1.4 + 0.1).all()
    assert (poses[-1, 0] > 1.6).item()


def test_drives_through_the_doorway_of_two_rooms(two_rooms):
    # two_rooms' door is 0.3 m, 3 cells of 0.1 m, for a 0.2 m agent: projection rounding maps a cell of wall
    # into each side of it, and inflating the remaining cell would close it. Plan without inflation.
    ctl = FMMController(two_rooms.resolution, agent_radius=0.0, period=1000)
    goal = (1.9, 0.65)
    poses, _, statuses, base = drive(two_rooms, torch.tensor([0.5, 0.65, math.pi / 2]), goal, ctl, 60)
    assert _navigable(base, poses).all()
    assert REACHED in statuses
    assert poses[-1, 0] > 1.3  # in the east room: x > the middle wall's 1.3 m


def test_goal_on_an_obstacle_still_makes_progress():
    scene = wall_gap_scene()
    ctl = FMMController(FINE, agent_radius=0.1, period=1000)
    goal = (3.07, 1.0)  # inside the east outer wall
    poses, _, statuses, base = drive(scene, torch.tensor([0.5, 0.5, 0.0]), goal, ctl, 120, local_size=96)
    dist = (poses[:, :2] - torch.tensor(goal)).norm(dim=-1)
    assert _navigable(base, poses).all()
    assert dist[-1] < dist[0] - 1.5 and REACHED in statuses


def test_reached_goal_turns_in_place_for_the_rest_of_the_period(two_rooms):
    ctl = FMMController(two_rooms.resolution, agent_radius=0.0, period=1000)
    poses, actions, statuses, _ = drive(two_rooms, torch.tensor([0.5, 0.65, 0.0]), (0.9, 0.65), ctl, 20)
    done = statuses.index(REACHED)
    assert set(actions[done:]) == {TURN_LEFT} and set(statuses[done:]) == {REACHED}
    assert torch.allclose(poses[done + 1:, :2], poses[done + 1, :2])


class _ColdEveryStep(FMMController):
    """Reference: a cold solve on the current map at every step (SemExp)."""

    def _replan(self, s, waypoint_value, stuck, cold):
        s.field.copy_(fmm_distance(s.free, s.goal_mask))
        s.plan_free.copy_(s.free)
        return True


def test_pending_changes_give_the_waypoints_of_a_solve_every_step():
    scene = wall_gap_scene()
    start, goal = torch.tensor([0.5, 0.5, 0.0]), (2.5, 0.5)
    warm = FMMController(FINE, agent_radius=0.1, period=1000, replan_interval=1)
    cold = _ColdEveryStep(FINE, agent_radius=0.1, period=1000)
    poses_w, actions_w, _, _ = drive(scene, start, goal, warm, 40, local_size=96)
    poses_c, actions_c, _, _ = drive(scene, start, goal, cold, 40, local_size=96)
    assert actions_w == actions_c and torch.equal(poses_w, poses_c)
    assert warm.stats["solves"] < 40  # ...with fewer solves


# ---------------------------------------------------------------------------------- ClosedLoopMultiAction
@pytest.mark.parametrize("n", [1, 4])
def test_check_env_specs_in_closed_loop(two_rooms, n):
    ctl = FMMController(two_rooms.resolution, agent_radius=0.0)
    env, _ = mapped_env(two_rooms, n, None, controller=ctl, max_steps=60)
    check_env_specs(env, seed=0)


def test_outer_step_is_a_goal_period(two_rooms):
    ctl = FMMController(two_rooms.resolution, agent_radius=0.0)
    env, base = mapped_env(two_rooms, 2, torch.tensor([0.5, 0.65, 0.0]), controller=ctl)
    td = env.reset()
    for period in range(2):
        td = env.step(td.set("goal", torch.tensor([[0.5, 0.0], [-0.5, 0.5]])))["next"]
        assert base.step_count.tolist() == [25 * (period + 1)] * 2
        assert ctl.stats["calls"] == 25 * (period + 1)
        assert (ctl.state.period_step == 25).all()  # one goal held for the whole period
    assert ctl.stats["solves"] < ctl.stats["calls"]
    assert set(ctl.status.tolist()) <= {MOVING, REACHED, UNREACHABLE}
