"""The gymnasium faces of the goal-level pipeline: gymnasium's checker, the same numbers as make_env (and so
SEAReward) on the same seeds and goals, the vector env as K lone envs, autoreset, render, bad arguments."""

from __future__ import annotations

import copy
import re
import warnings
from dataclasses import replace
from pathlib import Path

import gymnasium
import numpy as np
import pytest
import torch
from gymnasium.utils.env_checker import check_env, data_equivalence

import sea_torchrl
from sea_torchrl.config import CompletionConfig, EnvConfig, MappingConfig, RewardConfig, RunConfig
from sea_torchrl.envs import make_env, make_sim_env
from sea_torchrl.geometry import goal_to_cell
from sea_torchrl.gym_goal import EpisodeStreams, SemanticExplorationGym
from sea_torchrl.transforms import full_maps
from sea_torchrl.viz import map_image, scene_box

GOALS = np.array([[0.6, -0.2], [-0.5, 0.7], [0.1, 0.9]], np.float32)
#: Not the defaults, so that a face ignoring config.reward would be caught.
REWARD = RewardConfig(eta_c=0.5, eta_asc=0.3, eta_conf=0.7, area_scale=0.5, conf_mode="gain")


def small(completion: bool = False, periods: int = 2, **env) -> RunConfig:
    """Two small houses on a 256-cell full map, a 64-cell local map, ``periods`` goal periods per episode."""
    return RunConfig(
        seed=11,
        env=EnvConfig(num_scenes=2, max_steps=25 * periods, **env),
        mapping=MappingConfig(map_size=256, local_size=64),
        completion=CompletionConfig(enabled=completion),
        reward=REWARD,
    )


def make(cfg: RunConfig, **kwargs):
    return gymnasium.make(sea_torchrl.GOAL_ENV_ID, config=cfg, **kwargs)


@pytest.mark.parametrize("completion", [False, True])
def test_single_env_passes_gymnasiums_checker(completion):
    env = make(small(completion), render_mode="rgb_array")
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the checker warns (never raises) on most of what it finds
        check_env(env.unwrapped)
    keys = set(env.observation_space.spaces)
    maps = {"m_cmplt", "m_conf"} if completion else set()
    assert keys == {"m_proj", "agent_local_cell", "pose"} | maps
    assert env.action_space == gymnasium.spaces.Box(-1.0, 1.0, (2,), np.float32)


@pytest.mark.parametrize("completion", [False, True])
def test_rewards_terms_and_metrics_are_make_envs_on_the_same_seed_and_goals(completion):
    cfg = small(completion, periods=3)
    env = make(cfg)
    obs, info = env.reset(seed=5)
    torchrl_env = make_env(replace(cfg, seed=5), num_envs=1)
    td = torchrl_env.reset()
    faces = [(obs, None, info)]
    tds = [td]
    for goal in GOALS:
        obs, reward, terminated, truncated, info = env.step(goal)
        faces.append((obs, reward, info))
        td = torchrl_env.step(td.set("goal", torch.from_numpy(goal)[None]))["next"]
        tds.append(td)
        assert not terminated and truncated == (len(tds) == 4)
    metrics = ("covp", "ascp") + (("covc", "ascc") if completion else ())
    for (obs, reward, info), td in zip(faces, tds, strict=True):
        for key, value in obs.items():
            np.testing.assert_array_equal(value, td[key][0].numpy(), err_msg=key)
        assert set(info) == {"r_cover", "r_asc", "r_conf", *metrics}
        for key, value in info.items():
            assert value == float(td[key][0, 0]), key
        if reward is not None:
            assert reward == float(td["reward"][0, 0])
    # An oracle of the terms from the metrics in info, with config.reward's weights.
    asc = "ascc" if completion else "ascp"
    for (_, _, before), (_, reward, after) in zip(faces[:-1], faces[1:], strict=True):
        r_cover = REWARD.eta_c * REWARD.area_scale * (after["covp"] - before["covp"])
        r_asc = REWARD.eta_asc * REWARD.asc_scale * REWARD.area_scale * (after[asc] - before[asc])
        assert after["r_cover"] == pytest.approx(r_cover, rel=1e-5, abs=1e-6)
        assert after["r_asc"] == pytest.approx(r_asc, rel=1e-5, abs=1e-6)
        assert reward == pytest.approx(after["r_cover"] + after["r_asc"] + after["r_conf"], abs=1e-6)
    confidence_terms = [info["r_conf"] for _, _, info in faces[1:]]
    if completion:
        assert any(term != 0.0 for term in confidence_terms)  # conf_mode gain reads m_conf
    else:
        assert confidence_terms == [0.0] * 3  # no m_conf: the confidence term is off


@pytest.mark.parametrize("order", ["random", "cycle"])
def test_episode_streams_draw_what_a_lone_simulator_draws(order):
    cfg = small(scene_order=order)
    lone = [make_sim_env(replace(cfg, seed=s), num_envs=1) for s in (3, 4)]
    streams = EpisodeStreams(lone[0])
    streams.seed([3, 4])
    for _ in range(3):  # three episodes of each env
        drawn = streams.draw()
        for i, sim in enumerate(lone):
            sim.reset()
            assert int(drawn["scene_idx"][i]) == int(sim.scene_idx[0])
            assert torch.equal(drawn["start_pose"][i], sim.episode_start[0])
            assert int(drawn["episode_seed"][i]) == int(sim.episode_seed[0])


def run_vector(cfg: RunConfig, seed, steps: int):
    envs = gymnasium.make_vec(sea_torchrl.GOAL_ENV_ID, num_envs=2, config=cfg)
    obs, info = envs.reset(seed=seed)
    out = [(obs, np.zeros(2), np.zeros(2, bool), info)]
    for t in range(steps):
        obs, reward, terminated, truncated, info = envs.step(np.stack([GOALS[t % 3], GOALS[(t + 1) % 3]]))
        assert not terminated.any()
        assert envs.observation_space.contains(obs)
        out.append((obs, reward, truncated, info))
    return envs, out


def run_single(cfg: RunConfig, seed: int, env_index: int, steps: int):
    env = make(cfg)
    obs, info = env.reset(seed=seed)
    out = [(obs, 0.0, False, info)]
    for t in range(steps):
        if out[-1][2]:  # truncated: what the vector env's next-step autoreset gives
            obs, info = env.reset()
            out.append((obs, 0.0, False, {**info}))
            continue
        obs, reward, _, truncated, info = env.step(GOALS[(t + env_index) % 3])
        out.append((obs, reward, truncated, info))
    return out


def test_the_vector_env_is_one_batched_pipeline_equal_to_lone_envs_seeded_seed_plus_i():
    cfg = small()
    envs, vector = run_vector(cfg, 7, steps=4)  # 2 periods, the autoreset step, a period of episode 2
    assert type(envs).__name__ == "SemanticExplorationVectorGym"  # not K copies in a SyncVectorEnv
    assert envs.unwrapped.pipeline.env.batch_size == torch.Size([2])
    assert [v[2].tolist() for v in vector] == [[False] * 2, [False] * 2, [True] * 2, [False] * 2, [False] * 2]
    assert vector[3][1].tolist() == [0.0, 0.0]  # the reset step
    for i in range(2):
        single = run_single(cfg, 7 + i, i, steps=4)
        for (obs, reward, truncated, info), lone in zip(vector, single, strict=True):
            assert data_equivalence({k: v[i] for k, v in obs.items()}, lone[0], exact=True)
            assert (reward[i], truncated[i]) == lone[1:3]
            assert {k: float(v[i]) for k, v in info.items() if not k.startswith("_")} == lone[3]
    # A list of seeds seeds the envs one by one.
    _, listed = run_vector(cfg, [7, 8], steps=1)
    assert data_equivalence(listed, vector[:2], exact=True)


def test_the_vector_env_with_completion_equals_lone_envs_to_rounding():
    cfg = small(completion=True)
    _, vector = run_vector(cfg, 2, steps=2)
    single = run_single(cfg, 3, 1, steps=2)
    for (obs, reward, _, info), (s_obs, s_reward, _, s_info) in zip(vector, single, strict=True):
        np.testing.assert_array_equal(obs["m_proj"][1], s_obs["m_proj"])
        assert (obs["m_cmplt"][1] != s_obs["m_cmplt"]).mean() < 1e-3  # the nets' sums: batch-dependent order
        np.testing.assert_allclose(obs["m_conf"][1], s_obs["m_conf"], atol=1e-4)
        assert reward[1] == pytest.approx(s_reward, abs=1e-4)
        for key, value in s_info.items():
            assert float(info[key][1]) == pytest.approx(value, abs=1e-3), key


def test_the_vector_env_is_deterministic_per_seed():
    cfg = small()
    envs, a = run_vector(cfg, 4, steps=2)
    snapshot = copy.deepcopy(a)
    envs.step(GOALS[:2])  # the arrays handed out before are the caller's: no later step writes into them
    assert data_equivalence(a, snapshot, exact=True)
    _, b = run_vector(cfg, 4, steps=2)
    _, c = run_vector(cfg, 5, steps=2)
    assert data_equivalence(a, b, exact=True)
    assert not data_equivalence(a, c)


def test_render_is_vizs_map_with_the_agent_and_the_last_goal():
    env = make(small(), render_mode="rgb_array")
    env.reset(seed=1)
    pipeline = env.unwrapped.pipeline
    green = np.array([20, 170, 40], np.uint8)
    assert not (env.render() == green).all(-1).any()  # no goal yet
    before = pipeline.td.clone()
    env.step(GOALS[0])
    picture = env.render()
    maps, td = full_maps(pipeline.env), pipeline.td
    corner = before["agent_cell"][0] - before["agent_local_cell"][0]
    goal = goal_to_cell(torch.from_numpy(GOALS[0]), 64) + corner
    agent = [*td["agent_cell"][0].tolist(), float(td["pose"][0, 2])]
    truth = maps.ground_truth[0].numpy()
    expected = map_image(maps.labels[0].numpy(), scene_box(truth), agent=np.array(agent), goal=goal.numpy())
    np.testing.assert_array_equal(picture, expected)
    assert (picture == green).all(-1).any()


def test_bad_arguments_are_refused_in_one_line():
    with pytest.raises(TypeError, match="config must be a RunConfig, an EnvConfig or None; got str"):
        make("small")
    with pytest.raises(TypeError, match="scenes must hold Scene objects only; got int"):
        gymnasium.make(sea_torchrl.GOAL_ENV_ID, scenes=[1])
    with pytest.raises(ValueError, match="render_mode must be None or 'rgb_array'; got 'ansi'"):
        SemanticExplorationGym(render_mode="ansi")  # gymnasium.make wraps rgb_array for 'human'
    with pytest.raises(ValueError, match="num_envs must be an int >= 1; got 0"):
        gymnasium.make_vec(sea_torchrl.GOAL_ENV_ID, num_envs=0)
    env = make(EnvConfig(num_scenes=1)).unwrapped  # an EnvConfig is the env part of the defaults
    assert env.pipeline.config.env.num_scenes == 1 and env.observation_space["m_proj"].shape == (128, 128)
    env.reset(seed=0)
    for goal in ([0.1, 0.2, 0.3], [np.nan, 0.0], [1.5, 0.0], "north"):
        with pytest.raises(ValueError, match=r"goal must be \(2,\) numbers in \[-1, 1\]; got"):
            env.step(goal)
    envs = gymnasium.make_vec(sea_torchrl.GOAL_ENV_ID, num_envs=2, config=small())
    with pytest.raises(ValueError, match="seed must be None, an int or a list of 2 ints; got"):
        envs.reset(seed=[1, 2, 3])
    envs.reset(seed=0)
    with pytest.raises(ValueError, match=r"goal must be \(2, 2\) numbers in \[-1, 1\]"):
        envs.step(np.zeros((3, 2)))


def docs_blocks() -> list[str]:
    """The python blocks of docs/gymnasium.md."""
    text = (Path(__file__).parent.parent / "docs" / "gymnasium.md").read_text()
    return re.findall(r"```python\n(.*?)```", text, re.DOTALL)


@pytest.mark.slow
def test_the_docs_first_example_runs():
    exec(compile(docs_blocks()[0], "docs/gymnasium.md", "exec"), {})


@pytest.mark.slow
def test_the_docs_sb3_example_runs(capsys):
    pytest.importorskip("stable_baselines3")
    (block,) = [b for b in docs_blocks() if "stable_baselines3" in b]
    for long, short in (
        ("EnvConfig(num_scenes=2)", "EnvConfig(num_scenes=1, max_steps=100)"),  # 4 goal periods an episode
        ("total_timesteps=300", "total_timesteps=24"),
        ("learning_starts=100", "learning_starts=8"),
        ("batch_size=64", "batch_size=4"),
    ):
        assert long in block, long  # the example changed: update this test with it
        block = block.replace(long, short)
    exec(compile(block, "docs/gymnasium.md", "exec"), {})
    assert re.fullmatch(r"CovP [\d.]+ m\^2, ASCC [\d.]+ m\^2 after one episode\n", capsys.readouterr().out)
