import json

import pytest
import torch

from sea_torchrl.config import CompletionConfig, EnvConfig, MappingConfig
from sea_torchrl.evaluate import EvaluateConfig, run, run_episodes, summarise
from sea_torchrl.models.checkpoint import save_completion_checkpoint
from sea_torchrl.models.resnet_fcn import CompletionNet, ConfidenceNet


def _cfg(tmp_path, policy):
    return EvaluateConfig(
        policy=policy,
        episodes=3,
        out_dir=str(tmp_path),
        split="val",
        env=EnvConfig(num_envs=2, max_steps=50, num_scenes=1),
        mapping=MappingConfig(map_size=512),
    )


def test_every_policy_sees_the_same_starts_and_curves_grow(tmp_path):
    random = run_episodes(_cfg(tmp_path, "random"))
    nearest = run_episodes(_cfg(tmp_path, "nearest_frontier"))
    assert torch.equal(random["start"], nearest["start"])  # both batches, the second after 50 steps
    assert nearest["covp"].shape == (3, 2)  # 3 episodes (batches of 2, the last cut), 50 / 25 periods
    assert (nearest["covp"][:, 1] >= nearest["covp"][:, 0]).all()
    assert (nearest["ascp"] <= nearest["covp"]).all()


def test_summary_and_files(tmp_path):
    table = run(_cfg(tmp_path, "random"))
    data = json.loads((tmp_path / "random_val.json").read_text())
    assert data["covp"]["mean"] == pytest.approx(sum(data["covp"]["episodes"]) / 3)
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


def test_bad_policy_is_refused():
    with pytest.raises(ValueError, match="policy must be one of"):
        EvaluateConfig(policy="oracle")
