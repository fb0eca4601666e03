"""``train recipe=sac``: a 2-batch smoke run, the loss's keys in a batch, resume, evaluate policy=sac."""

from __future__ import annotations

import json
import shutil

import pytest
import torch
from hydra import compose, initialize_config_module
from hydra.core.global_hydra import GlobalHydra

from sea_torchrl import evaluate, train
from sea_torchrl.config import to_config
from sea_torchrl.runs import STATE_FILE, TrainingInterrupted
from sea_torchrl.sac.buffer import open_replay_buffer
from sea_torchrl.sac.loop import Learner

TINY = (
    "env.num_envs=2", "env.num_scenes=1", "env.max_steps=50", "mapping.map_size=256", "mapping.local_size=64",
    "recipe.total_frames=16", "recipe.frames_per_batch=4", "recipe.init_random_frames=8",
    "recipe.checkpoint_every=8", "recipe.eval_episodes=2", "recipe.optim.batch_size=4",
    "recipe.progress=false", "recipe.policy.hidden=32",
)


def compose_sac(*overrides):
    GlobalHydra.instance().clear()
    with initialize_config_module("sea_torchrl.recipes", version_base="1.3"):
        return compose("train", overrides=["recipe=sac", *overrides])


def tiny(out_dir, *extra):
    return to_config(compose_sac(f"out_dir={out_dir}", *TINY, *extra))


@pytest.fixture(scope="module")
def finished(tmp_path_factory):
    out = tmp_path_factory.mktemp("sac")
    return out, train.run(tiny(out))


def test_the_default_recipe_is_sac_with_completion_and_paper_weights():
    cfg = to_config(compose_sac())
    assert cfg.recipe.name == "sac" and cfg.completion.enabled
    assert (cfg.reward.eta_c, cfg.reward.eta_asc, cfg.reward.eta_conf) == (0.6, 0.4, 0.4)


def test_a_tiny_run_writes_every_output(finished):
    out, result = finished
    assert (result["decisions"], result["updates"]) == (16, 4)  # (16 - 8 warm-up) x utd 0.5
    for name in ("config.yaml", STATE_FILE, "policy.pt", "learning_curve.png", "metrics.json", "report.md",
                 "eval/sac_val.json", "eval/random_val.json"):
        assert (out / name).is_file(), name
    metrics = json.loads((out / "metrics.json").read_text())
    for key in ("decisions", "updates", "wall_s"):
        assert key in metrics
    for policy in ("sac", "random"):
        assert set(metrics[policy]) == {"covp", "ascp", "covc", "ascc"}
        assert 0 <= metrics[policy]["ascp"] <= metrics[policy]["covp"]
    sac, random = (json.loads((out / f"eval/{p}_val.json").read_text()) for p in ("sac", "random"))
    assert sac.keys() == random.keys() and sac["config"]["episodes"] == random["config"]["episodes"] == 2
    assert sac["covp"]["episodes"] != [] and len(sac["covp"]["curve"]) == 2  # 50 steps = 2 periods
    scalars = out / "logs" / "sac" / "scalars"
    for name in ("train/loss_qvalue", "train/alpha", "train/entropy", "reward/r_cover", "reward/r_asc",
                 "reward/r_conf", "speed/decisions_per_s", "speed/updates_per_s", "episode/return"):
        assert (scalars / f"{name}.csv").is_file(), name


def test_a_finished_run_rerun_does_nothing(finished, capsys):
    out, result = finished
    before = (out / "metrics.json").read_text()
    again = train.run(tiny(out))
    assert again["decisions"] == 16 and "finished run" in capsys.readouterr().out
    assert (out / "metrics.json").read_text() == before


def test_every_key_the_loss_reads_is_in_a_sampled_batch(finished):
    out, _ = finished
    cfg = tiny(out)
    learner = Learner(cfg, cfg.recipe)
    state = torch.load(out / STATE_FILE, weights_only=True)
    rb = open_replay_buffer(out / "buffer", cfg.recipe.capacity, 4, resume=state["buffer"])
    batch = rb.sample()
    assert len(rb) == 16 and batch["features"].dtype == torch.float32
    for key in learner.loss.in_keys:
        assert key in batch.keys(True), key
    learner.update(batch)  # and the loss runs on it


def test_an_interrupted_run_resumes_to_the_same_totals(tmp_path, capsys):
    with pytest.raises(TrainingInterrupted):  # killed after 12 decisions: the checkpoint at 8 survives
        train.run(tiny(tmp_path, "recipe.stop_after=12"))
    state = torch.load(tmp_path / STATE_FILE, weights_only=True)
    assert state["counters"]["decisions"] == 8 and state["buffer"]["length"] == 8
    result = train.run(tiny(tmp_path))
    assert "resumed" in capsys.readouterr().out
    assert (result["decisions"], result["updates"]) == (16, 4)
    state = torch.load(tmp_path / STATE_FILE, weights_only=True)
    assert state["buffer"]["length"] == 16 and state["counters"]["done"]


def test_a_state_of_another_config_is_refused(finished, tmp_path):
    out, _ = finished
    shutil.copy(out / STATE_FILE, tmp_path / STATE_FILE)
    with pytest.raises(ValueError, match=r"another config \(differs at \['recipe\.optim\.lr'\]\)"):
        train.run(tiny(tmp_path, "recipe.optim.lr=0.5"))


def evaluate_cfg(out, *extra):
    GlobalHydra.instance().clear()
    with initialize_config_module("sea_torchrl.recipes", version_base="1.3"):
        return to_config(compose("evaluate", overrides=[
            "policy=sac", f"checkpoint={out / 'policy.pt'}", "split=val", "episodes=2", "env.num_envs=2",
            "env.max_steps=50", "mapping.map_size=256", "mapping.local_size=64", "completion.enabled=true",
            f"out_dir={out / 'eval_again'}", *extra,
        ]))


def test_evaluate_policy_sac_repeats_the_recipes_evaluation(finished):
    out, _ = finished
    evaluate.run(evaluate_cfg(out))
    again = json.loads((out / "eval_again" / "sac_val.json").read_text())
    saved = json.loads((out / "eval" / "sac_val.json").read_text())
    for m in ("covp", "ascp", "covc", "ascc"):
        assert again[m]["episodes"] == saved[m]["episodes"], m


def test_evaluate_refuses_a_bad_policy_file_in_one_line(finished, tmp_path):
    out, _ = finished
    bad = tmp_path / "policy.pt"
    bad.write_bytes(b"not a checkpoint")
    with pytest.raises(ValueError, match="is not a readable policy file") as err:
        evaluate.run(evaluate_cfg(tmp_path))
    assert "\n" not in str(err.value) and "weights_only" not in str(err.value)
    with pytest.raises(ValueError, match="trained on 64 x 64 local maps"):
        evaluate.run(evaluate_cfg(out, "mapping.local_size=128"))
    with pytest.raises(ValueError, match="evaluate it with completion.enabled=true"):
        evaluate.run(evaluate_cfg(out, "completion.enabled=false"))
    with pytest.raises(ValueError, match="checkpoint goes with policy=sac"):
        evaluate_cfg(out, "policy=random")


@pytest.mark.parametrize(("override", "match"), [
    ("recipe.replay.prb=true", r"^recipe\.replay\.prb: must be false: prioritized replay needs torchrl's"),
    ("recipe.frames_per_batch=3",
     r"^recipe\.total_frames: got 16; allowed: a multiple of frames_per_batch \(3\)$"),
    ("recipe.optim.gamma=1.5", r"^recipe\.optim\.gamma: got 1\.5; allowed: in \(0, 1\)$"),
    ("recipe.policy.block=5",
     r"^mapping\.local_size: got 64; allowed: a multiple of 4 x recipe\.policy\.block \(5\)$"),
])
def test_bad_recipe_values_are_refused_before_work(tmp_path, override, match):
    with pytest.raises(ValueError, match=match):
        tiny(tmp_path, override)
    assert not (tmp_path / STATE_FILE).exists()
