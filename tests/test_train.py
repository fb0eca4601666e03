"""``python -m sea_torchrl.train recipe=completion``: a tiny run, resuming an interrupt, refused configs."""

import json

import pytest
import torch
from hydra import compose, initialize_config_module
from hydra.core.global_hydra import GlobalHydra

from sea_torchrl import train
from sea_torchrl.config import to_config
from sea_torchrl.models.checkpoint import load_completion_checkpoint
from sea_torchrl.runs import STATE_FILE, TrainingInterrupted


def compose_train(*overrides):
    GlobalHydra.instance().clear()
    with initialize_config_module("sea_torchrl.recipes", version_base="1.3"):
        return compose("train", overrides=["recipe=completion", *overrides])


def tiny(tmp_path_factory, out_dir, *extra):
    """The smallest run: the pairs of tests/test_completion_data.py (same shared cache), 4 steps an epoch."""
    cache = tmp_path_factory.getbasetemp() / "completion_pairs"
    return to_config(compose_train(
        f"out_dir={out_dir}", "env.num_envs=2", "env.num_scenes=1", "env.max_steps=50",
        "mapping.map_size=256", "mapping.local_size=64", f"recipe.data.cache_dir={cache}",
        "recipe.data.train_pairs=8", "recipe.data.val_pairs=4", "recipe.data.train_scenes=1",
        "recipe.data.val_scenes=1", "recipe.data.num_envs=2", "recipe.optim.batch_size=2",
        "recipe.optim.completion_epochs=2",
        "recipe.optim.confidence_epochs=1", "recipe.checkpoint_every=2", "recipe.log_every=1",
        "recipe.progress=false", *extra,
    ))


@pytest.fixture(scope="module")
def finished(tmp_path_factory):
    out = tmp_path_factory.mktemp("run")
    return out, train.run(tiny(tmp_path_factory, out))


def test_a_tiny_run_writes_its_outputs(finished):
    out, result = finished
    assert result["steps"] == 12  # (2 + 1) epochs x 8 pairs / batches of 2
    for name in ("config.yaml", "completion.pt", "completion.json", "metrics.json", "report.md", STATE_FILE):
        assert (out / name).is_file(), name
    completion, confidence, meta = load_completion_checkpoint(out / "completion.pt")
    assert meta["recipe"] == "completion" and meta["seed"] == 0 and meta["data"]["train"]["pairs"] == 8
    assert set(meta["metrics"]["val_unseen_accuracy"]) == {"completion", "most_frequent", "nearest_label"}
    metrics = json.loads((out / "metrics.json").read_text())
    assert [h["phase"] for h in metrics["history"]] == ["completion", "completion", "confidence"]
    assert "| nearest observed label |" in (out / "report.md").read_text()
    assert "preset: unet8" in (out / "config.yaml").read_text()
    losses = (out / "logs" / "completion" / "scalars" / "train" / "completion_loss.csv").read_text()
    assert [int(r.split(",")[0]) for r in losses.splitlines()] == list(range(1, 9))


def test_an_interrupted_run_resumes_to_the_same_weights(finished, tmp_path_factory, tmp_path):
    out, _ = finished
    with pytest.raises(TrainingInterrupted):  # killed after step 5: step 5 was never saved (step 4 was)
        train.run(tiny(tmp_path_factory, tmp_path, "recipe.stop_after=5"))
    train.run(tiny(tmp_path_factory, tmp_path))
    a = torch.load(out / "completion.pt", weights_only=True)
    b = torch.load(tmp_path / "completion.pt", weights_only=True)
    for net in ("completion", "confidence"):
        for key, value in a[net].get("state_dict", {}).items():  # a v2 pair: the head is in completion
            assert torch.equal(value, b[net]["state_dict"][key]), (net, key)
    scalars = "logs/completion/scalars/train/completion_loss.csv"
    assert (tmp_path / scalars).read_text() == (out / scalars).read_text()  # no row twice, same values


def test_a_changed_config_does_not_resume_a_run(finished, tmp_path_factory):
    out, _ = finished
    with pytest.raises(ValueError, match=r"another config.*recipe\.optim\.lr"):
        train.run(tiny(tmp_path_factory, out, "recipe.optim.lr=0.5"))


@pytest.mark.parametrize(("override", "match"), [
    ("recipe.optim.batch_size=1", r"^recipe\.optim\.batch_size: got 1; allowed: an int >= 2 \(batch norm"),
    ("recipe.model.preset=huge", r"^recipe\.model\.preset: got 'huge'; allowed: one of \('default', 'ssc"),
    ("mapping.local_size=100", r"^mapping\.local_size: got 100; allowed: a multiple of 8"),
    ("recipe.data.frontier_fraction=2", r"^recipe\.data\.frontier_fraction: got 2\.0; allowed: in \[0, 1\]$"),
])
def test_bad_values_are_refused_naming_the_key(override, match):
    with pytest.raises(ValueError, match=match):
        to_config(compose_train(override))


def test_the_sscnav_preset_is_selectable():
    cfg = to_config(compose_train("recipe.model.preset=sscnav"))
    assert cfg.recipe.model.preset == "sscnav" and train.resolve_out_dir(cfg) == "outputs/train/completion"
