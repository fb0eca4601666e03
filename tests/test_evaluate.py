import json
import re

import pytest
import torch

from sea_torchrl.config import CompletionConfig, EnvConfig, MappingConfig
from sea_torchrl.episodes import load_episode_file, shipped_path
from sea_torchrl.evaluate import TEST_LEDGER, EvaluateConfig, run, run_episodes, summarise
from sea_torchrl.models.checkpoint import save_completion_checkpoint
from sea_torchrl.models.resnet_fcn import CompletionNet, ConfidenceNet
from sea_torchrl.sac.policy_io import make_policy_modules, save_policy
from sea_torchrl.sac.recipe import PolicyConfig


def _cfg(tmp_path, policy, episodes=3, num_envs=2, **kw):
    return EvaluateConfig(
        policy=policy,
        episodes=episodes,
        out_dir=str(tmp_path),
        env=EnvConfig(num_envs=num_envs, max_steps=50, num_scenes=1),
        mapping=kw.pop("mapping", MappingConfig(map_size=512)),
        **kw,
    )


def test_every_policy_starts_at_the_episode_files_starts_and_curves_grow(tmp_path):
    random = run_episodes(_cfg(tmp_path, "random"))
    nearest = run_episodes(_cfg(tmp_path, "nearest_frontier"))
    starts = torch.tensor([e.start for e in load_episode_file("val").episodes[:3]])
    assert torch.equal(random["start"], starts) and torch.equal(nearest["start"], starts)
    assert nearest["covp"].shape == (3, 2)  # 3 episodes (batches of 2, the last cut), 50 / 25 periods
    assert (nearest["covp"][:, 1] >= nearest["covp"][:, 0]).all()
    assert (nearest["ascp"] <= nearest["covp"]).all()


@pytest.mark.parametrize("policy", ["nearest_frontier", "random"])
def test_an_episodes_result_does_not_depend_on_the_batch(tmp_path, policy):
    # 5 episodes: batches of 2, 2, 1 (a spare env) against 4, 1 (three spare envs).
    two = run_episodes(_cfg(tmp_path, policy, episodes=5, num_envs=2))
    four = run_episodes(_cfg(tmp_path, policy, episodes=5, num_envs=4))
    for m in ("covp", "ascp"):
        assert torch.equal(two[m], four[m]), m


def test_summary_and_files(tmp_path):
    table = run(_cfg(tmp_path, "random"))
    data = json.loads((tmp_path / "random_val.json").read_text())
    assert data["covp"]["mean"] == pytest.approx(sum(data["covp"]["episodes"]) / 3)
    assert data["method"] == "random" and data["training_seed"] is None and data["episode_file"] == "val_v1"
    assert data["episode_ids"] == ["val-0000", "val-0001", "val-0002"] and data["episode_scenes"] == [0, 1, 2]
    assert len(data["ascp"]["episodes"]) == len(data["episode_ids"]) and data["config"]["policy"] == "random"
    assert "| random |" in table and (tmp_path / "random_val.md").exists()
    s = summarise({"covp": torch.tensor([[1.0], [3.0]])})
    assert s["covp"]["mean"] == 2.0 and s["covp"]["ci95"] == pytest.approx(1.96)  # std sqrt(2) / sqrt(2)


def test_completion_adds_covc_and_ascc_to_the_table_curves_and_json(tmp_path):
    torch.manual_seed(0)
    checkpoint = save_completion_checkpoint(tmp_path / "nets.pt", CompletionNet(), ConfidenceNet(), {})
    cfg = _cfg(tmp_path, "random")
    cfg.episodes, cfg.completion = 2, CompletionConfig(enabled=True, checkpoint=str(checkpoint))
    table = run(cfg)
    data = json.loads((tmp_path / "random_val.json").read_text())
    for m in ("covp", "ascp", "covc", "ascc"):
        assert len(data[m]["curve"]) == 2 and len(data[m]["episodes"]) == 2
    assert all(a <= c for a, c in zip(data["ascc"]["episodes"], data["covc"]["episodes"], strict=True))
    assert "CovC m^2" in table and "ASCC m^2" in table and "| covc m^2 |" in table
    assert data["config"]["completion"]["enabled"] is True


def test_one_run_per_training_seed_with_the_checkpoints_recipe_as_method(tmp_path):
    policy = PolicyConfig(use_cmplt=False, use_conf=False, block=8, hidden=16)
    for seed in (0, 1):
        torch.manual_seed(seed)
        _, actor = make_policy_modules(policy, 64)
        (tmp_path / f"seed{seed}").mkdir()
        save_policy(tmp_path / f"seed{seed}" / "policy.pt", actor, policy, 64, recipe="sac_tiny", seed=seed)
    pattern = str(tmp_path / "seed{seed}" / "policy.pt")
    cfg = _cfg(tmp_path, "sac", episodes=2, checkpoint=pattern, seeds=[0, 1],
               mapping=MappingConfig(map_size=256, local_size=64))
    run(cfg)
    runs = [json.loads((tmp_path / f"sac_tiny_val_seed{s}.json").read_text()) for s in (0, 1)]
    for seed, data in enumerate(runs):
        assert (data["method"], data["training_seed"]) == ("sac_tiny", seed)
        assert data["config"]["checkpoint"] == str(tmp_path / f"seed{seed}" / "policy.pt")
        assert data["episode_ids"] == ["val-0000", "val-0001"]
    (tmp_path / "seed7").mkdir()
    (tmp_path / "seed7" / "policy.pt").write_bytes((tmp_path / "seed1" / "policy.pt").read_bytes())
    with pytest.raises(ValueError, match="seed7/policy.pt was trained with seed 1, not 7"):
        run(_cfg(tmp_path, "sac", episodes=1, checkpoint=pattern, seeds=[7],
                 mapping=MappingConfig(map_size=256, local_size=64)))


SEEDS_GO_WITH = r"seeds=\[...\] goes with a checkpoint"


@pytest.mark.parametrize(("overrides", "match"), [
    ({"policy": "oracle"}, "policy must be one of"),
    ({"policy": "sac", "checkpoint": "a/policy.pt", "seeds": [0, 1]}, SEEDS_GO_WITH),
    ({"policy": "sac", "checkpoint": "seed{seed}/policy.pt"}, SEEDS_GO_WITH),
    ({"seeds": [0]}, SEEDS_GO_WITH),
    ({"policy": "sac", "checkpoint": "s{seed}/p.pt", "seeds": [1, 1]}, "seeds must be distinct ints >= 0"),
    ({"split": "test"}, "split=test is kept for final tables: it needs final=true"),
    ({"final": True}, "final=true goes with split=test only; got split=val"),
])
def test_bad_settings_are_refused(overrides, match):
    with pytest.raises(ValueError, match=match):
        EvaluateConfig(**overrides)


def test_bad_episode_counts_and_files_are_refused(tmp_path):
    with pytest.raises(ValueError, match=r"episodes must be <= 100 \(the episodes of val_v1\); got 101"):
        run(_cfg(tmp_path, "random", episodes=101))
    with pytest.raises(ValueError, match="holds episodes of split 'train', not 'val'"):
        run(_cfg(tmp_path, "random", episode_file=str(shipped_path("train"))))
    cfg = _cfg(tmp_path, "random")
    cfg.env.house.max_area = 90.0
    with pytest.raises(ValueError, match="val_v1's starts were drawn in houses of another env.house"):
        run(cfg)


def test_the_test_split_runs_with_final_and_is_logged(tmp_path):
    cfg = _cfg(tmp_path, "random", episodes=1, split="test", final=True)
    cfg.env.max_steps = 25
    run(cfg)
    run(cfg)
    data = json.loads((tmp_path / "random_test.json").read_text())
    assert data["episode_ids"] == ["test-0000"] and data["episode_file"] == "test_v1"
    lines = (tmp_path / TEST_LEDGER).read_text().splitlines()
    assert len(lines) == 2  # appended, one line per run
    time, command, commit, config = lines[0].split("\t")
    assert re.fullmatch(r"\d{4}-\d\d-\d\dT\d\d:\d\d:\d\dZ", time)
    assert command == "python -m sea_torchrl.evaluate policy=random split=test episodes=1 seed=0 final=true"
    assert re.fullmatch(r"commit (\S+)", commit) and re.fullmatch(r"config [0-9a-f]{16}", config)
