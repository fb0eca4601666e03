"""Viewpoint-dependent perception: the env's episode seeds that key the noise."""

from __future__ import annotations

import pytest
import torch
from tensordict import TensorDict

from sea_torchrl.sim.env import IndoorExplorationEnv
from sea_torchrl.sim.segmentation import SegmentationNoise


def test_episode_seeds_are_drawn_per_reset_or_taken_from_the_reset_entry(two_rooms):
    env = IndoorExplorationEnv([two_rooms], num_envs=3, noise=SegmentationNoise.exact(), seed=4)
    env.reset()
    first = env.episode_seed.clone()
    assert first.dtype == torch.int64 and first.shape == (3,) and len(set(first.tolist())) == 3
    again = IndoorExplorationEnv([two_rooms], num_envs=3, noise=SegmentationNoise.exact(), seed=4)
    again.reset()
    assert torch.equal(again.episode_seed, first)  # one env seed, one sequence of episode seeds
    # A partial reset draws new seeds for the reset envs only.
    env.reset(TensorDict({"_reset": torch.tensor([[False], [True], [False]])}, [3]))
    assert env.episode_seed[[0, 2]].tolist() == first[[0, 2]].tolist() and env.episode_seed[1] != first[1]
    # The reset entry sets them (for the reset envs only); an all-False mask changes nothing.
    given = torch.tensor([7, -2**63, 2**63 - 1])
    env.reset(TensorDict({"_reset": torch.tensor([True, True, False]), "episode_seed": given}, [3]))
    assert env.episode_seed[:2].tolist() == given[:2].tolist() and env.episode_seed[2] == first[2]
    state = env._episode_rng.get_state()
    env.reset(TensorDict({"_reset": torch.zeros(3, dtype=torch.bool), "episode_seed": given + 1}, [3]))
    assert env.episode_seed[:2].tolist() == given[:2].tolist()
    assert torch.equal(env._episode_rng.get_state(), state)


def test_episode_seeds_leave_the_scene_and_start_draws_as_they_were(two_rooms, walled_room):
    # The seeds come from a generator of their own: given or drawn, the scenes and starts are the same.
    scenes, exact = [two_rooms, walled_room], SegmentationNoise.exact()
    drawn = IndoorExplorationEnv(scenes, num_envs=4, noise=exact, seed=2)
    drawn.reset()
    given = IndoorExplorationEnv(scenes, num_envs=4, noise=exact, seed=2)
    given.reset(TensorDict({"episode_seed": torch.arange(4)}, [4]))
    assert torch.equal(given._rng.get_state(), drawn._rng.get_state())
    assert torch.equal(given.pose, drawn.pose) and torch.equal(given.scene_idx, drawn.scene_idx)
    assert given.episode_seed.tolist() == [0, 1, 2, 3]


@pytest.mark.parametrize("bad", [torch.arange(3, dtype=torch.int32), torch.arange(2), [1, 2, 3]])
def test_a_bad_episode_seed_entry_is_refused(two_rooms, bad):
    env = IndoorExplorationEnv([two_rooms], num_envs=3, noise=SegmentationNoise.exact(), seed=0)
    with pytest.raises(ValueError, match="'episode_seed' must be a \\(3,\\) int64 tensor"):
        env._set_episode_seeds({"episode_seed": bad}, torch.arange(3))
