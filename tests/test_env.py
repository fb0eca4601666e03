import math

import pytest
import torch
from torchrl.envs.utils import check_env_specs

from sea_torchrl.sim.env import IndoorExplorationEnv
from sea_torchrl.sim.motion import MOVE_FORWARD, is_navigable
from sea_torchrl.sim.segmentation import SegmentationNoise


def _env(scenes, n, noise=None, **kw):
    return IndoorExplorationEnv(scenes, num_envs=n, noise=noise or SegmentationNoise.exact(), **kw)


@pytest.mark.parametrize("n", [1, 8])
@pytest.mark.parametrize("noisy", [False, True])
def test_check_env_specs(two_rooms, walled_room, n, noisy):
    env = _env([two_rooms, walled_room], n, noise=SegmentationNoise() if noisy else SegmentationNoise.exact())
    check_env_specs(env, seed=0)


def _actions(steps, n, seed):
    return torch.randint(3, (steps, n), generator=torch.Generator().manual_seed(seed))


def _rollout(env, actions):
    td = env.reset()
    out = []
    for a in actions:
        td = env.step(td.set("action", a))["next"]
        out.append(td.select("depth", "semantic", "pose", "collision").clone())
    return torch.stack(out)


def test_seeded_rollouts_repeat_exactly(two_rooms, walled_room):
    acts = _actions(30, 4, 0)
    a = _rollout(_env([two_rooms, walled_room], 4, noise=SegmentationNoise(), seed=7), acts)
    b = _rollout(_env([two_rooms, walled_room], 4, noise=SegmentationNoise(), seed=7), acts)
    c = _rollout(_env([two_rooms, walled_room], 4, noise=SegmentationNoise(), seed=8), acts)
    assert (a == b).all()
    assert not torch.equal(a["pose"], c["pose"])


def test_backend_changes_nothing_but_speed(two_rooms, walled_room):
    # The CPU kernels and the torch ops draw the same noise and compute the same images.
    acts = _actions(20, 4, 1)
    scenes, noise = [two_rooms, walled_room], SegmentationNoise()
    fast = _rollout(_env(scenes, 4, noise=noise, seed=3), acts)
    ops = _rollout(_env(scenes, 4, noise=noise, seed=3, backend="torch"), acts)
    assert (fast == ops).all()
    # The compiled Mersenne Twister for the bleed bytes (opt-in) draws the same numbers too.
    assert (_rollout(_env(scenes, 4, noise=noise, seed=3, mt_kernel=True), acts) == ops).all()
    with pytest.raises(ValueError, match="backend must be one of"):
        _env([two_rooms], 1, backend="cuda")


def test_reseeding_restarts_the_same_episode(two_rooms):
    env = _env([two_rooms], 3, noise=SegmentationNoise())
    acts = _actions(10, 3, 1)
    env.set_seed(5)
    a = _rollout(env, acts)
    env.set_seed(5)
    b = _rollout(env, acts)
    assert (a == b).all()


def test_partial_reset_only_touches_masked_envs(two_rooms, walled_room):
    env = _env([two_rooms, walled_room], 4)
    td = env.reset()
    for a in _actions(5, 4, 2):
        td = env.step(td.set("action", a))["next"]
    before_pose, before_depth = td["pose"].clone(), td["depth"].clone()
    mask = torch.tensor([True, False, True, False])
    # TorchRL's contract: envs not reset keep the values of the tensordict passed in.
    out = env.reset(td.clone().set("_reset", mask[:, None]))
    assert torch.equal(out["pose"][~mask], before_pose[~mask])
    assert torch.equal(out["depth"][~mask], before_depth[~mask])
    assert torch.equal(env.step_count, torch.tensor([0, 5, 0, 5]))
    assert not torch.equal(out["pose"][mask], before_pose[mask])


def test_an_all_false_reset_mask_changes_nothing(two_rooms, walled_room):
    # A collector sends one whenever no env is done; nothing is drawn, rendered or restarted.
    env = _env([two_rooms, walled_room], 3, noise=SegmentationNoise())
    td = env.reset()
    for a in _actions(4, 3, 3):
        td = env.step(td.set("action", a))["next"]
    before = td.select("depth", "semantic", "pose").clone()
    rng, noise_rng = env._rng.get_state(), env._noise_rng.get_state()
    out = env.reset(td.clone().set("_reset", torch.zeros(3, 1, dtype=torch.bool)))
    assert (out.select("depth", "semantic", "pose") == before).all()
    assert torch.equal(env.step_count, torch.full((3,), 4))
    assert torch.equal(env._rng.get_state(), rng) and torch.equal(env._noise_rng.get_state(), noise_rng)
    td = env.step(out.set("action", torch.zeros(3, dtype=torch.long)))["next"]  # and stepping goes on
    assert torch.equal(env.step_count, torch.full((3,), 5))


def test_an_all_false_step_mask_moves_and_renders_nothing(two_rooms):
    env = _env([two_rooms], 2, start_pose=torch.tensor([0.6, 0.6, 0.0]))
    td = env.reset()
    before = td.select("depth", "semantic", "pose").clone()
    td.set("action", torch.full((2,), MOVE_FORWARD)).set("_step", torch.zeros(2, dtype=torch.bool))
    nxt = env.step(td)["next"]
    assert (nxt.select("depth", "semantic", "pose") == before).all()
    assert torch.equal(env.step_count, torch.zeros(2, dtype=torch.long)) and not nxt["collision"].any()


def test_partial_step_only_moves_masked_envs(two_rooms):
    start = torch.tensor([0.6, 0.6, 0.0])
    env = _env([two_rooms], 2, start_pose=start)
    td = env.reset()
    td.set("action", torch.full((2,), MOVE_FORWARD))
    td.set("_step", torch.tensor([True, False]))
    nxt = env.step(td)["next"]
    assert torch.allclose(nxt["pose"][0], torch.tensor([0.85, 0.6, 0.0]))
    assert torch.equal(nxt["pose"][1], start)
    assert torch.equal(env.step_count, torch.tensor([1, 0]))


def test_truncation_after_max_steps(two_rooms):
    env = _env([two_rooms], 2, max_steps=4)
    td = env.rollout(10, break_when_any_done=True)
    assert td.shape == (2, 4)
    assert td["next", "truncated"][:, -1].all() and not td["next", "truncated"][:, :-1].any()
    assert not td["next", "terminated"].any()


def test_agents_stay_navigable_and_collide_at_walls(walled_room):
    env = _env([walled_room], 6, start_pose=torch.tensor([1.5, 1.0, 0.0]))
    td = env.reset()
    hit = torch.zeros(6, dtype=torch.bool)
    for a in _actions(80, 6, 3):
        a[:3] = MOVE_FORWARD  # three agents drive straight into the wall at x = 2 m
        td = env.step(td.set("action", a))["next"]
        hit |= td["collision"][:, 0]
        assert (td["pose"][:, 0] < 2.0).all()
        assert is_navigable(env.scenes.navigable, env.scene_idx, td["pose"][:, None, :2], 0.1).all()
    assert hit[:3].all()


def test_cycle_order_walks_the_pool(two_rooms, walled_room):
    env = _env([two_rooms, walled_room, two_rooms], 2, scene_order="cycle")
    env.reset()
    assert env.scene_idx.tolist() == [0, 1]
    env.reset()
    assert env.scene_idx.tolist() == [2, 0]


def test_ground_truth_is_the_scene_grid(two_rooms):
    env = _env([two_rooms], 2)
    env.reset()
    gt = env.ground_truth_semantic()
    assert gt.shape == (2, *two_rooms.shape) and torch.equal(gt[1], torch.from_numpy(two_rooms.semantic))


def test_first_observation_matches_a_fresh_render(two_rooms):
    env = _env([two_rooms], 1, start_pose=torch.tensor([0.6, 0.6, math.pi / 2]))
    td = env.reset()
    depth, semantic = env._caster(env.scenes, env.scene_idx, env.pose)
    assert torch.equal(td["depth"], depth) and torch.equal(td["semantic"], semantic)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"num_envs": 0}, "num_envs"),
        ({"scene_order": "sorted"}, "scene_order"),
        ({"start_pose": [0.05, 0.05, 0.0]}, "not navigable"),
        ({"start_pose": [[0.6, 0.6, 0.0]] * 3}, "start_pose must have shape"),
        ({"forward_step": -1.0}, "forward_step"),
    ],
)
def test_bad_arguments_are_refused(two_rooms, kwargs, match):
    kwargs = {"num_envs": 2, **kwargs}
    with pytest.raises(ValueError, match=match):
        IndoorExplorationEnv([two_rooms], **kwargs)


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs CUDA")
def test_cuda_matches_cpu_without_noise(two_rooms):
    acts = _actions(10, 2, 4)
    cpu = _rollout(_env([two_rooms], 2, seed=3), acts)
    gpu = _rollout(_env([two_rooms], 2, seed=3, device="cuda"), acts.cuda())
    assert torch.equal(cpu["pose"], gpu["pose"].cpu()) and torch.equal(cpu["semantic"], gpu["semantic"].cpu())
