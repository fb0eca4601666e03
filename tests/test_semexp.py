"""``train recipe=semexp``: a 2-rollout smoke run, GAE on a hand-made trajectory, evaluate policy=semexp."""

import json

import pytest
import torch
from hydra import compose, initialize_config_module
from hydra.core.global_hydra import GlobalHydra
from tensordict import TensorDict
from tensordict.nn import TensorDictModule
from torch import nn

from sea_torchrl import train
from sea_torchrl.baselines.semexp.loop import make_advantage
from sea_torchrl.baselines.semexp.recipe import PPOConfig
from sea_torchrl.config import to_config
from sea_torchrl.evaluate import EvaluateConfig

#: The smallest run: 2 envs x 2 periods per rollout, 2 rollouts (200 low-level steps), 2 val episodes.
TINY = (
    "env.num_envs=2", "env.num_scenes=1", "env.max_steps=50", "mapping.map_size=256", "mapping.local_size=64",
    "recipe.rollout=2", "recipe.total_frames=8", "recipe.eval_episodes=2", "recipe.policy.grid=32",
    "recipe.policy.hidden=32", "recipe.progress=false",
)


def compose_semexp(*overrides):
    GlobalHydra.instance().clear()
    with initialize_config_module("sea_torchrl.recipes", version_base="1.3"):
        return compose("train", overrides=["recipe=semexp", *overrides])


@pytest.fixture(scope="module")
def finished(tmp_path_factory):
    out = tmp_path_factory.mktemp("semexp")
    return out, train.run(to_config(compose_semexp(f"out_dir={out}", *TINY)))


def test_the_default_recipe_keeps_semexps_hyperparameters_and_trains_without_completion():
    cfg = to_config(compose_semexp())
    o = cfg.recipe.optim
    assert (o.lr, o.eps, o.gamma, o.lmbda, o.clip, o.epochs) == (2.5e-5, 1e-5, 0.99, 0.95, 0.2, 4)
    assert (o.entropy_coeff, o.critic_coeff, o.max_grad_norm, cfg.recipe.rollout) == (0.001, 0.5, 0.5, 20)
    assert not cfg.completion.enabled


def test_a_two_rollout_run_writes_its_outputs(finished):
    out, result = finished
    for name in ("config.yaml", "policy.pt", "state.pt", "metrics.json", "learning_curve.csv",
                 "eval/semexp_val.json"):
        assert (out / name).is_file(), name
    # 2 rollouts x 4 epochs x 2 minibatches; 4 decisions a rollout = one 2-period episode per env
    assert (result["decisions"], result["env_steps"], result["updates"]) == (8, 200, 16)
    rows = (out / "learning_curve.csv").read_text().splitlines()
    assert rows[0] == "env_steps,return,covp,ascp" and [r.split(",")[0] for r in rows[1:]] == ["100"] * 2 + [
        "200"] * 2
    score = json.loads((out / "eval/semexp_val.json").read_text())
    assert score["method"] == "semexp" and len(score["covp"]["episodes"]) == 2


def test_the_return_is_the_explored_area_gained_times_the_coefficient(finished):
    """An episode's return (RewardSum of ExploredAreaReward) is positive and bounded by the area seen:
    0.02 per m^2, and a 2-period episode cannot see more than the 9.6 m x 9.6 m full map."""
    out, _ = finished
    returns = [float(r.split(",")[1]) for r in (out / "learning_curve.csv").read_text().splitlines()[1:]]
    assert all(0 < r <= 0.02 * 9.6**2 for r in returns)


def test_a_finished_run_rerun_does_nothing(finished, capsys):
    out, result = finished
    again = train.run(to_config(compose_semexp(f"out_dir={out}", *TINY)))
    assert "nothing to do" in capsys.readouterr().out and again["updates"] == result["updates"]


def test_gae_matches_a_hand_computation():
    """Two envs, three steps, gamma 0.9, lambda 0.8. Env 0 is truncated at t = 2 (done, not terminated:
    bootstrapped from V(s3) = 2); env 1 terminates at t = 1 (no bootstrap, and the trace is cut there)."""
    value = TensorDictModule(nn.Identity(), in_keys=["v"], out_keys=["state_value"])
    gae = make_advantage(value, PPOConfig(gamma=0.9, lmbda=0.8))
    v = torch.tensor([[0.5, 1.0, 1.5], [1.0, 1.0, 1.0]])[..., None]
    v_next = torch.tensor([[1.0, 1.5, 2.0], [1.0, 1.0, 1.0]])[..., None]
    reward = torch.tensor([[1.0, 0.0, 2.0], [1.0, 1.0, 1.0]])[..., None]
    terminated = torch.tensor([[False, False, False], [False, True, False]])[..., None]
    done = torch.tensor([[False, False, True], [False, True, False]])[..., None]
    td = TensorDict({"v": v, "next": {"v": v_next, "reward": reward, "done": done, "terminated": terminated}},
                    [2, 3])
    gae(td)
    # env 0: deltas 1 + 0.9 - 0.5 = 1.4, 0 + 1.35 - 1 = 0.35, 2 + 1.8 - 1.5 = 2.3; A_t = delta_t + 0.72 A_t+1
    # env 1: deltas 0.9, 1 - 1 = 0 (terminated), 0.9; the trace stops at t = 1
    expected = torch.tensor([[1.4 + 0.72 * (0.35 + 0.72 * 2.3), 0.35 + 0.72 * 2.3, 2.3], [0.9, 0.0, 0.9]])
    torch.testing.assert_close(td["advantage"][..., 0], expected)
    torch.testing.assert_close(td["value_target"], td["advantage"] + v)


def test_evaluate_policy_semexp_repeats_the_recipes_evaluation(finished):
    from sea_torchrl.evaluate import run as evaluate

    out, _ = finished
    cfg = to_config(compose_semexp(f"out_dir={out}", *TINY))
    fields = {k: getattr(cfg, k) for k in ("seed", "device", "backend", "env", "mapping", "planner",
                                           "completion", "reward")}
    evaluate(EvaluateConfig(**fields, policy="semexp", checkpoint=str(out / "policy.pt"), split="val",
                            episodes=2, out_dir=str(out / "eval_again")))
    again = json.loads((out / "eval_again" / "semexp_val.json").read_text())
    saved = json.loads((out / "eval" / "semexp_val.json").read_text())
    assert again["covp"]["episodes"] == saved["covp"]["episodes"]


def test_evaluate_refuses_a_policy_file_of_another_recipe(tmp_path):
    bad = tmp_path / "policy.pt"
    torch.save({"format": "something else"}, bad)
    cfg = EvaluateConfig(policy="semexp", checkpoint=str(bad))
    from sea_torchrl.evaluate import make_policy

    with pytest.raises(ValueError, match="is not a SemExp policy"):
        make_policy(cfg, 0.0375)


@pytest.mark.parametrize(("override", "match"), [
    ("recipe.total_frames=10", "multiple of env.num_envs x rollout"),
    ("recipe.policy.grid=24", "multiple of 16"),
    ("recipe.optim.gamma=1.5", "recipe.optim.gamma: got 1.5"),
])
def test_bad_recipe_values_are_refused_before_work(override, match):
    with pytest.raises(ValueError, match=match):
        to_config(compose_semexp(override))


def test_the_examples_of_docs_baselines_md_run():
    import doctest
    from pathlib import Path

    text = (Path(__file__).parent.parent / "docs" / "baselines.md").read_text()
    test = doctest.DocTestParser().get_doctest(text, {}, "docs/baselines.md", None, 0)
    runner = doctest.DocTestRunner()
    runner.run(test)
    assert test.examples and runner.failures == 0
