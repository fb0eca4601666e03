"""Episode files: shipped = regenerated, navigable starts, reset entries through make_env, episode goals."""

from __future__ import annotations

import pytest
import torch
from tensordict import TensorDict

from sea_torchrl.config import EnvConfig, MappingConfig, RunConfig
from sea_torchrl.envs import make_env
from sea_torchrl.episodes import (
    SPLIT_SIZES,
    EpisodeFile,
    EpisodesConfig,
    load_episode_file,
    make_episode_file,
    reset_tensordict,
    run,
    shipped_path,
)
from sea_torchrl.planning.frontier import NearestFrontier, RandomGoal
from sea_torchrl.sim.motion import is_navigable
from sea_torchrl.sim.scenes import split_scene


def test_the_shipped_val_file_is_what_the_writer_writes(tmp_path):
    path = run(EpisodesConfig(split="val", out=str(tmp_path / "val.json")))
    assert path.read_bytes() == shipped_path("val").read_bytes()


@pytest.mark.parametrize("split", ["train", "test"])
def test_the_shipped_files_begin_with_the_regenerated_episodes(split):
    # Episode i depends on its seed and house only: a prefix checks the generation; the slow test, all.
    prefix = make_episode_file(split, count=6)
    shipped = load_episode_file(split)
    assert prefix.episodes == shipped.episodes[:6] and prefix.house_key == shipped.house_key


@pytest.mark.slow
@pytest.mark.parametrize("split", ["train", "test"])
def test_the_shipped_files_are_the_regenerated_ones(split, tmp_path):
    path = run(EpisodesConfig(split=split, out=str(tmp_path / f"{split}.json")))
    assert path.read_bytes() == shipped_path(split).read_bytes()


@pytest.mark.parametrize("split", sorted(SPLIT_SIZES))
def test_each_split_cycles_over_its_houses_with_distinct_seeds(split):
    file = load_episode_file(split)
    count, houses = SPLIT_SIZES[split]
    assert file.name == f"{split}_v1" and len(file.episodes) == count
    assert [e.id for e in file.episodes] == [f"{split}-{i:04d}" for i in range(count)]
    assert [e.scene for e in file.episodes] == [i % houses for i in range(count)]
    assert len({e.seed for e in file.episodes}) == count
    assert len({e.start for e in file.episodes}) == count


def test_starts_are_navigable_in_their_houses():
    for episode in load_episode_file("val").episodes[:3]:
        house = torch.from_numpy(split_scene("val", episode.scene).navigable)[None]
        start = torch.tensor([[episode.start]], dtype=torch.float32)
        assert is_navigable(house, torch.zeros(1, dtype=torch.long), start[..., :2], 0.0375).item()
        assert -torch.pi <= start[0, 0, 2] < torch.pi


def test_a_file_round_trips_and_bad_files_are_refused_in_one_line(tmp_path):
    file = load_episode_file("test")
    assert EpisodeFile.from_json(file.to_json(), "here") == file
    with pytest.raises(ValueError, match="holds episodes of split 'test', not 'val'"):
        load_episode_file("val", shipped_path("test"))
    with pytest.raises(ValueError, match="no such episode file"):
        load_episode_file("val", tmp_path / "missing.json")
    bad = tmp_path / "bad.json"
    for text in ("{", '{"format": "other"}', file.to_json().replace('"seed": ', '"seed": -')):
        bad.write_text(text)
        with pytest.raises(ValueError, match="bad.json") as err:
            load_episode_file("test", bad)
        assert "\n" not in str(err.value)


@pytest.fixture(scope="module")
def env():
    cfg = RunConfig(env=EnvConfig(num_envs=3, split="val", num_scenes=4, max_steps=50),
                    mapping=MappingConfig(map_size=512))
    return make_env(cfg)


def test_reset_entries_reach_the_sim_through_make_env_and_only_with_set_state(env):
    episodes = load_episode_file("val").episodes[1:4]
    entries = reset_tensordict(episodes)
    td = env.reset(entries.clone(), set_state=True)
    assert td["scene_idx"].tolist() == [1, 2, 3]
    assert torch.equal(td["pose"], entries["start_pose"])
    assert torch.equal(td["start_pose"], entries["start_pose"])
    assert td["episode_seed"].tolist() == [e.seed for e in episodes]
    assert env.base_env.episode_seed.tolist() == [e.seed for e in episodes]
    # A plain reset ignores them (TorchRL's set_state convention): an old state does not replay.
    again = env.reset(td.clone())
    assert not torch.equal(again["pose"], entries["start_pose"])
    assert again["episode_seed"].tolist() != [e.seed for e in episodes]
    # A partial reset reads the entries of the reset envs only; absent entries are drawn.
    partial = TensorDict({"_reset": torch.tensor([[False], [True], [False]]),
                          "start_pose": entries["start_pose"].roll(1, 0),
                          "scene_idx": torch.tensor([9, 1, 9])}, [3])
    out = env.reset(partial, set_state=True)
    assert torch.equal(out["pose"][1], entries["start_pose"][0]) and out["scene_idx"][1] == 1
    sim = env.base_env  # the others are as they were (TorchRL leaves them out of a partial reset's output)
    assert torch.equal(sim.pose[[0, 2]], again["pose"][[0, 2]])
    assert torch.equal(sim.scene_idx[[0, 2]], again["scene_idx"][[0, 2]])
    assert sim.episode_seed[1] not in (again["episode_seed"][1], episodes[0].seed)


@pytest.mark.parametrize(("entry", "value", "match"), [
    ("scene_idx", torch.tensor([0, 1, 9]), r"'scene_idx' must lie in \[0, 4\)"),
    ("scene_idx", torch.tensor([0, 1, 2], dtype=torch.int32), r"'scene_idx' must be a \(3,\) int64 tensor"),
    ("start_pose", torch.zeros(3, 3), r"'start_pose' of envs \[0, 1, 2\] is not navigable"),
    ("start_pose", torch.zeros(3, 2), r"'start_pose' must be a \(3, 3\) float32 tensor"),
])
def test_bad_reset_entries_are_refused_in_one_line(env, entry, value, match):
    with pytest.raises(ValueError, match=match) as err:
        env.reset(TensorDict({entry: value}, [3]), set_state=True)
    assert "\n" not in str(err.value)


def _goal_td(seeds, init):
    n = len(seeds)
    explored = torch.ones(n, 16, 16, dtype=torch.bool)  # nothing left to explore: the random fallback
    return TensorDict(m_explored=explored, m_obstacle=torch.zeros_like(explored),
                      agent_local_cell=torch.full((n, 2), 8), episode_seed=torch.tensor(seeds),
                      is_init=torch.full((n, 1), init), batch_size=[n])


@pytest.mark.parametrize("explorer", [lambda: RandomGoal(seed=3), lambda: NearestFrontier(0.05, seed=3)])
def test_random_goals_follow_the_episode_not_the_batch(explorer):
    alone, batch = explorer(), explorer()
    goals_alone = [alone(_goal_td([11], init))["goal"][0] for init in (True, False, False)]
    goals_batch = [batch(_goal_td([5, 11, 7], init))["goal"] for init in (True, False, False)]
    assert all(torch.equal(a, b[1]) for a, b in zip(goals_alone, goals_batch, strict=True))
    assert not torch.equal(goals_batch[0][0], goals_batch[0][2]) and not torch.equal(*goals_alone[:2])
    # A new episode (is_init, or another episode seed) restarts its env's stream; the other envs go on.
    restarted = batch(_goal_td([5, 11, 7], True))["goal"]
    assert torch.equal(restarted, goals_batch[0])
    moved = batch(_goal_td([5, 11, 12], False))["goal"]
    assert torch.equal(moved[:2], goals_batch[1][:2])
    assert torch.equal(explorer()(_goal_td([12], True))["goal"][0], moved[2])
    assert not torch.equal(RandomGoal(seed=4)(_goal_td([11], True))["goal"][0], goals_alone[0])
