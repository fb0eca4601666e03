"""SEAReward on a scripted env: exact terms per period, across partial resets, each conf_mode, bad values."""

from __future__ import annotations

import pytest
import torch
from tensordict import TensorDict
from torchrl.data import Bounded, Composite, Unbounded
from torchrl.envs import EnvBase, TransformedEnv
from torchrl.envs.utils import check_env_specs

from sea_torchrl.config import RewardConfig
from sea_torchrl.geometry import goal_disk
from sea_torchrl.transforms import SEAReward
from sea_torchrl.transforms.sea_reward import shifted_disk_mean

N, M = 3, 8


def covp_of(t: torch.Tensor, env: torch.Tensor) -> torch.Tensor:
    return 2.0 * t * t + env  # grows faster each period, differs per env


def ascc_of(t: torch.Tensor, env: torch.Tensor) -> torch.Tensor:
    return 1.5 * t + 0.25 * env


class ScriptedEnv(EnvBase):
    """Metrics as known functions of each env's period count ``t``; m_conf = 0.1 * (t + 1) everywhere, except
    column 0 which is 1; the agent walks one cell down the full map per period (its local cell stays)."""

    def __init__(self) -> None:
        super().__init__(batch_size=torch.Size([N]))
        self.t = torch.zeros(N)
        cell = Unbounded(shape=(N, 2), dtype=torch.int64)
        self.observation_spec = Composite(
            covp=Unbounded(shape=(N, 1)), ascc=Unbounded(shape=(N, 1)), m_conf=Unbounded(shape=(N, M, M)),
            agent_cell=cell, agent_local_cell=cell.clone(), shape=(N,),
        )
        self.action_spec = Composite(goal=Bounded(-1.0, 1.0, shape=(N, 2)), shape=(N,))
        self.reward_spec = Unbounded(shape=(N, 1))

    def _obs(self) -> TensorDict:
        env = torch.arange(N, dtype=torch.float32)
        conf = torch.full((N, M, M), 0.0) + (0.1 * (self.t + 1))[:, None, None]
        conf[:, :, 0] = 1.0
        local = torch.full((N, 2), M // 2, dtype=torch.int64)
        cell = local + torch.stack([self.t.long() * 1, torch.zeros(N, dtype=torch.int64)], -1) + 100
        return TensorDict({
            "covp": covp_of(self.t, env)[:, None], "ascc": ascc_of(self.t, env)[:, None], "m_conf": conf,
            "agent_cell": cell, "agent_local_cell": local,
        }, [N])

    def _reset(self, td):
        every = td is None or "_reset" not in td
        mask = torch.ones(N, dtype=torch.bool) if every else td["_reset"].reshape(N)
        self.t[mask] = 0
        out = self._obs()
        out.set("done", torch.zeros(N, 1, dtype=torch.bool))
        out.set("terminated", torch.zeros(N, 1, dtype=torch.bool))
        return out

    def _step(self, td):
        self.t += 1
        out = self._obs()
        out.set("reward", torch.zeros(N, 1))
        out.set("done", torch.zeros(N, 1, dtype=torch.bool))
        out.set("terminated", torch.zeros(N, 1, dtype=torch.bool))
        return out

    def _set_seed(self, seed):
        return seed


def make(conf_mode="uncertainty", **kw) -> TransformedEnv:
    reward = SEAReward(conf_mode=conf_mode, goal_radius=1.0, **kw)
    return TransformedEnv(ScriptedEnv(), reward)


def goals() -> torch.Tensor:
    g = torch.zeros(N, 2)
    g[0] = torch.tensor([-1.0, -1.0])  # cell (0, 0): the disk has column-0 cells (conf 1) and others
    g[1] = torch.tensor([0.0, 0.0])  # the centre
    g[2] = torch.tensor([0.9, 0.9])
    return g


def test_reward_terms_are_the_changes_over_each_period_across_a_partial_reset():
    env = make(eta_c=0.6, eta_asc=0.4, eta_conf=0.0, asc_scale=2.0, area_scale=0.5)
    td = env.reset()
    assert torch.equal(td["r_cover"], torch.zeros(N, 1))
    envs = torch.arange(N, dtype=torch.float32)
    t = torch.zeros(N)
    for period in range(5):
        td["goal"] = goals()
        out = env.step(td)["next"]
        prev_t, t = t.clone(), t + 1
        d_cov = covp_of(t, envs) - covp_of(prev_t, envs)
        d_asc = ascc_of(t, envs) - ascc_of(prev_t, envs)
        torch.testing.assert_close(out["r_cover"][:, 0], 0.6 * 0.5 * d_cov)
        torch.testing.assert_close(out["r_asc"][:, 0], 0.4 * 2.0 * 0.5 * d_asc)
        torch.testing.assert_close(out["reward"], out["r_cover"] + out["r_asc"] + out["r_conf"])
        td = out
        if period == 1:  # env 1 restarts its episode; the others go on
            td = td.clone().set("_reset", torch.tensor([[False], [True], [False]]))
            td = env.reset(td)
            t[1] = 0
            assert float(td["r_cover"][1]) == 0.0
        if period == 2:  # an all-False mask changes nothing
            td = env.reset(td.clone().set("_reset", torch.zeros(N, 1, dtype=torch.bool)))


def test_the_confidence_term_reads_the_goal_disk_in_each_mode():
    disk = goal_disk(goals(), M, 1.0)
    for mode in ("uncertainty", "confidence", "gain", "off"):
        env = make(mode, eta_c=0.0, eta_asc=0.0, eta_conf=0.5, conf_scale=2.0)
        td = env.reset()
        td["goal"] = goals()
        before = td["m_conf"].clone()
        out = env.step(td)["next"]
        mean_before = (before * disk).sum((1, 2)) / disk.sum((1, 2))
        expected = {
            "uncertainty": 1.0 - mean_before,
            "confidence": mean_before,
            # the window moved one row down: start cell (r, c) is end cell (r - 1, c); row -1 left the window
            "gain": shifted_disk_mean(out["m_conf"], before, disk, torch.tensor([[-1, 0]] * N)) - mean_before,
            "off": torch.zeros(N),
        }[mode]
        torch.testing.assert_close(out["r_conf"][:, 0], 0.5 * 2.0 * expected)
    # env 0's disk at cell (0, 0) with radius 1: (0,0), (1,0) have conf 1, (0,1) has 0.1 -> mean 0.7
    assert float(mean_before[0]) == pytest.approx(0.7)


def test_gain_counts_cells_that_left_the_window_as_unchanged():
    after = torch.full((1, 4, 4), 0.9)
    before = torch.full((1, 4, 4), 0.2)
    disk = torch.zeros(1, 4, 4, dtype=torch.bool)
    disk[0, 0, :2] = True  # row 0 of the start window is row -1 of the end window when shift = (-1, 0)
    assert float(shifted_disk_mean(after, before, disk, torch.tensor([[-1, 0]]))) == pytest.approx(0.2)
    assert float(shifted_disk_mean(after, before, disk, torch.tensor([[1, 0]]))) == pytest.approx(0.9)


def test_specs_pass_torchrl_check():
    check_env_specs(make())


@pytest.mark.parametrize(("kwargs", "match"), [
    ({"eta_c": -1.0}, "eta_c must be a number >= 0"),
    ({"conf_mode": "nope"}, r"conf_mode must be one of \('uncertainty', 'confidence', 'gain', 'off'\)"),
    ({"asc_key": "covc"}, "asc_key must be 'ascc' or 'ascp'"),
])
def test_bad_values_are_refused(kwargs, match):
    with pytest.raises(ValueError, match=match):
        SEAReward(**kwargs)


def test_reward_config_checks_its_values():
    with pytest.raises(ValueError, match="conf_mode must be one of"):
        RewardConfig(conf_mode="literal")
    with pytest.raises(ValueError, match="area_scale must be a number >= 0"):
        RewardConfig(area_scale=-0.1)
