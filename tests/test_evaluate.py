import json

import pytest
import torch

from sea_torchrl.config import EnvConfig, MappingConfig
from sea_torchrl.evaluate import EvaluateConfig, run, run_episodes, summarise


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


def test_bad_policy_is_refused():
    with pytest.raises(ValueError, match="policy must be one of"):
        EvaluateConfig(policy="oracle")
