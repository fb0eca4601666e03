import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env, data_equivalence

import sea_torchrl
from sea_torchrl.config import EnvConfig

SMALL = EnvConfig(num_scenes=2)


def test_single_env_passes_gymnasiums_checker():
    env = gymnasium.make(sea_torchrl.ENV_ID, config=SMALL)
    check_env(env.unwrapped)


def test_vector_env_is_one_batched_simulator():
    envs = gymnasium.make_vec(sea_torchrl.ENV_ID, num_envs=4, config=SMALL)
    assert type(envs).__name__ == "IndoorExplorationVectorGym"  # not N copies in a SyncVectorEnv
    obs, _ = envs.reset(seed=3)
    assert envs.observation_space.contains(obs)
    rng = np.random.default_rng(0)
    for _ in range(5):
        obs, reward, terminated, truncated, _ = envs.step(rng.integers(0, 3, 4))
        assert envs.observation_space.contains(obs)
        assert reward.shape == terminated.shape == truncated.shape == (4,)


def test_vector_env_is_deterministic_per_seed():
    def run(seed):
        envs = gymnasium.make_vec(sea_torchrl.ENV_ID, num_envs=3, config=SMALL)
        obs = [envs.reset(seed=seed)[0]]
        for a in np.random.default_rng(1).integers(0, 3, (6, 3)):
            obs.append(envs.step(a)[0])
        return obs

    assert data_equivalence(run(4), run(4), exact=True)
    assert not data_equivalence(run(4), run(5))


def test_vector_env_autoresets_on_the_next_step():
    envs = gymnasium.make_vec(sea_torchrl.ENV_ID, num_envs=2, config=EnvConfig(num_scenes=2, max_steps=3))
    envs.reset(seed=0)
    truncs = [envs.step(np.array([1, 1]))[3] for _ in range(3)]
    assert not truncs[0].any() and not truncs[1].any() and truncs[2].all()
    obs, reward, terminated, truncated, _ = envs.step(np.array([0, 0]))  # the reset step ignores actions
    assert not truncated.any() and not terminated.any()
    assert envs.unwrapped._env.step_count.tolist() == [0, 0]


def test_bad_action_is_refused():
    env = gymnasium.make(sea_torchrl.ENV_ID, config=SMALL)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action"):
        env.unwrapped.step(7)
