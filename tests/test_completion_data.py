"""Completion pairs: shapes and dtypes, the truth under the window, determinism, and refused datasets."""

import json
import shutil

import numpy as np
import pytest
import torch

from sea_torchrl.completion.data import (
    DataConfig,
    PairWriter,
    collect_pairs,
    ensure_pairs,
    load_pairs,
    pair_fields,
    truth_crop,
)
from sea_torchrl.config import EnvConfig, MappingConfig, RunConfig
from sea_torchrl.sim.scenes import load_split

M = 64


def tiny_run() -> RunConfig:
    return RunConfig(env=EnvConfig(num_envs=2, num_scenes=1, max_steps=50),
                     mapping=MappingConfig(map_size=256, local_size=M))


def tiny_data(cache_dir) -> DataConfig:
    # 2 envs x (reset + 2 periods) = 6 pairs per episode batch: 8 pairs end early in a second batch.
    return DataConfig(train_pairs=8, val_pairs=4, train_scenes=1, val_scenes=1, num_envs=2,
                      cache_dir=str(cache_dir))


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    # The session's shared cache: tests/test_train.py asks for the same pairs and reuses them.
    path = ensure_pairs(tiny_run(), tiny_data(tmp_path_factory.getbasetemp() / "completion_pairs"), "train",
                        progress=False)
    return path, *load_pairs(path)


def test_pairs_have_their_shapes_dtypes_and_records(dataset):
    path, pairs, meta = dataset
    assert pairs.batch_size == torch.Size([8])
    for key, (dtype, shape) in pair_fields(M).items():
        assert pairs[key].dtype == dtype and pairs[key].shape == (8, *shape), key
    assert torch.equal(pairs["unseen"], pairs["m_proj"] == 0)
    assert pairs["period"].tolist() == [0, 0, 1, 1, 2, 2, 0, 0]  # period by period, then the next batch
    assert pairs["episode"].tolist() == [0, 1, 0, 1, 0, 1, 2, 3]
    assert meta["split"] == "train" and meta["pairs"] == 8 and meta["local_size"] == M
    assert meta["env"]["noise"] == json.loads(json.dumps(meta["env"]["noise"]))  # the noise is recorded
    assert meta["env"]["noise"]["flip_prob"] == tiny_run().env.noise.flip_prob
    assert sum(meta["explorers"]["pairs"].values()) == 8
    assert meta["generator_version"] is not None
    assert 0.0 < meta["unseen_fraction"] < 1.0
    assert (pairs["agent_local"] >= 0).all() and (pairs["agent_local"] < M).all()


def test_truth_is_the_house_under_the_window_void_outside(dataset):
    _, pairs, meta = dataset
    house = load_split("train", 1)[0].semantic  # computed independently of the env's ground truth
    h, w = house.shape
    outside = 0
    for i in range(8):
        rows = pairs["window"][i, 0].item() + np.arange(M)
        cols = pairs["window"][i, 1].item() + np.arange(M)
        inside = ((rows >= 0) & (rows < h))[:, None] & ((cols >= 0) & (cols < w))[None, :]
        expected = np.zeros((M, M), dtype=np.uint8)
        r, c = np.broadcast_to(rows[:, None], (M, M)), np.broadcast_to(cols[None, :], (M, M))
        expected[inside] = house[r[inside], c[inside]]
        assert np.array_equal(pairs["truth"][i].numpy(), expected), i
        outside += int((expected == 0).sum())
    assert outside > 0  # some windows reach the exterior, kept void


def test_truth_crop_reads_void_off_the_map():
    gt = torch.full((1, 4, 4), 7, dtype=torch.uint8)
    crop = truth_crop(gt, torch.tensor([[0, 0]]), torch.tensor([[1, 1]]), 3)  # window from (-1, -1)
    assert crop[0, 0].tolist() == [0, 0, 0] and crop[0, 1].tolist() == [0, 7, 7]


def test_one_seed_one_dataset(dataset, tmp_path):
    path, pairs, meta = dataset
    again = collect_pairs(tiny_run(), tmp_path / "again", split="train", pairs=8, num_envs=2, num_scenes=1,
                          progress=False)
    pairs2, meta2 = load_pairs(again)
    assert meta2 == meta
    for key in pair_fields(M):
        assert torch.equal(pairs[key], pairs2[key]), key
    assert ensure_pairs(tiny_run(), tiny_data(path.parent), "train") == path  # cached: no new collection


def test_an_unfinished_collection_never_looks_complete(tmp_path):
    writer = PairWriter(tmp_path / "half", 4, 32)
    pairs = {k: torch.zeros((2, *s), dtype=d) for k, (d, s) in pair_fields(32).items()}
    from tensordict import TensorDict

    writer.write(TensorDict(pairs, batch_size=[2]))
    assert not (tmp_path / "half").exists()  # only the hidden partial folder
    with pytest.raises(FileNotFoundError, match="half"):
        load_pairs(tmp_path / "half")
    with pytest.raises(RuntimeError, match="2 of 4"):
        writer.finish({})


def test_load_pairs_names_what_is_wrong(dataset, tmp_path):
    path, pairs, meta = dataset
    with pytest.raises(FileNotFoundError, match="no completion pair dataset"):
        load_pairs(tmp_path / "nothing")
    no_meta = tmp_path / "no_meta"
    shutil.copytree(path, no_meta)
    (no_meta / "meta.json").unlink()
    with pytest.raises(FileNotFoundError, match="meta.json is missing"):
        load_pairs(no_meta)
    for name, broken, match in (
        ("dtype", pairs.clone().set("truth", pairs["truth"].long()), r"'truth' is torch.int64.*torch.uint8"),
        ("missing", pairs.exclude("unseen").clone(), r"key 'unseen' is missing"),
    ):
        folder = tmp_path / name
        folder.mkdir()
        broken.memmap_(prefix=folder / "pairs")
        (folder / "meta.json").write_text(json.dumps(meta))
        with pytest.raises(ValueError, match=match):
            load_pairs(folder)
    with pytest.raises(ValueError, match="train_pairs must be an int >= 1"):
        DataConfig(train_pairs=0)
