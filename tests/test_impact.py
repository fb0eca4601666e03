"""``train recipe=impact``: the impact reward on hand-made views and visits, a 2-rollout smoke run, resume,
evaluate policy=impact."""

import json

import pytest
import torch
from hydra import compose, initialize_config_module
from hydra.core.global_hydra import GlobalHydra
from tensordict import TensorDict

from sea_torchrl import train
from sea_torchrl.baselines.impact import ImpactDynamics, ImpactReward, ImpactTracker, TransitionStore
from sea_torchrl.baselines.impact.learner import ImpactLearner
from sea_torchrl.baselines.impact.recipe import ImpactConfig, ImpactRecipe
from sea_torchrl.config import MappingConfig, to_config
from sea_torchrl.evaluate import EvaluateConfig, make_policy
from sea_torchrl.runs import TrainingInterrupted
from tests.test_semexp import TINY


def compose_impact(*overrides):
    GlobalHydra.instance().clear()
    with initialize_config_module("sea_torchrl.recipes", version_base="1.3"):
        return compose("train", overrides=["recipe=impact", *overrides])


class _Feature(torch.nn.Module):
    """A hand-made ``phi``: the mean depth level of the frame's left and right halves, times 10."""

    def features(self, frames):
        half = frames.shape[-1] // 2
        return torch.stack([frames[..., :half].mean((1, 2, 3)), frames[..., half:].mean((1, 2, 3))], -1) * 10


def _tracker_env_steps(tracker, depths, cells, actions):
    """Drive ``tracker``'s hooks by hand: a reset on the first view, then one step per later view; the
    ``impact_total`` after each, and the state."""
    state = tracker._allocate(TensorDict({}, [1]))
    td = TensorDict({"depth": depths[0], "agent_cell": cells[0]}, [1])
    tracker._write_reset(state, td, None)
    totals = [float(td["impact_total"])]
    for depth, cell, action in zip(depths[1:], cells[1:], actions, strict=True):
        nxt = TensorDict({"depth": depth, "agent_cell": cell}, [1])
        tracker._write_step(state, TensorDict({"action": action}, [1]), nxt)
        totals.append(float(nxt["impact_total"]))
    return totals, state


def test_the_impact_of_a_step_is_the_feature_change_over_the_root_of_the_visits():
    """Three views of 8 x 8 depth (frame 4, 5 m range): the left half goes from 0 to 2.5 m (feature 0 ->
    5) at a new cell (1 visit), then back while standing in the start cell again (its 2nd visit); a third
    step changes nothing. Impacts 5, 5 / sqrt(2), 0."""
    store = TransitionStore()
    tracker = ImpactTracker(_Feature(), store, resolution=0.05, map_size=100, cell_size=0.25, frame=4,
                            max_depth=5.0)
    flat, left = torch.zeros(1, 1, 8, 8), torch.zeros(1, 1, 8, 8)
    left[..., :4] = 2.5
    start, other = torch.tensor([[0, 0]]), torch.tensor([[10, 0]])  # 0.5 m apart: another 25 cm cell
    totals, state = _tracker_env_steps(tracker, [flat, left, flat, flat], [start, other, start, start],
                                       [torch.tensor([0]), torch.tensor([1]), torch.tensor([2])])
    steps = [b - a for a, b in zip(totals, totals[1:], strict=False)]
    torch.testing.assert_close(torch.tensor(steps), torch.tensor([5.0, 5.0 / 2**0.5, 0.0]))
    assert state.visits.sum() == 4 and state.visits[0, 0, 0] == 3  # the start cell: reset and two steps
    before, action, after = store.tensors()
    assert action.tolist() == [0, 1, 2] and torch.equal(before[1], after[0])


def test_the_period_reward_is_the_increase_of_the_total_times_the_coefficient():
    reward = ImpactReward(coeff=0.5)
    state = reward._allocate(TensorDict({}, [2]))
    reset = TensorDict({"impact_total": torch.tensor([[0.0], [1.0]])}, [2])
    reward._write_reset(state, reset, None)
    nxt = TensorDict({"impact_total": torch.tensor([[3.0], [1.0]])}, [2])
    reward._write_step(state, TensorDict({}, [2]), nxt)
    assert nxt["reward"][:, 0].tolist() == [1.5, 0.0] and torch.equal(nxt["r_impact"], nxt["reward"])


def test_the_dynamics_pass_learns_the_action_from_the_views_and_empties_the_store():
    """Views whose left or right half brightens by the action (0 none, 1 left, 2 right): after a few passes
    the inverse loss falls well below its start, ln 3."""
    g = torch.Generator().manual_seed(0)
    learner = ImpactLearner(ImpactRecipe(impact=ImpactConfig(frame=8, features=8, batch_size=64, lr=3e-3)))
    first = None
    for _ in range(30):
        before = torch.rand(256, 1, 8, 8, generator=g) * 0.5
        action = torch.randint(3, (256,), generator=g)
        after = before.clone()
        after[action == 1, ..., :4] += 0.5
        after[action == 2, ..., 4:] += 0.5
        learner.store.add(before, action, after)
        losses = learner.train_dynamics(g)
        first = losses["inverse"] if first is None else first
        assert len(learner.store) == 0
    assert first > 0.9 and losses["inverse"] < 0.3 * first


@pytest.fixture(scope="module")
def finished(tmp_path_factory):
    out = tmp_path_factory.mktemp("impact")
    return out, train.run(to_config(compose_impact(f"out_dir={out}", *TINY)))


def test_a_two_rollout_run_writes_its_outputs_with_the_impact_reward(finished):
    out, result = finished
    for name in ("config.yaml", "policy.pt", "state.pt", "metrics.json", "learning_curve.csv",
                 "eval/impact_val.json"):
        assert (out / name).is_file(), name
    assert (result["decisions"], result["env_steps"], result["updates"]) == (8, 200, 16)
    state = torch.load(out / "state.pt", weights_only=True)
    assert {"dynamics", "dynamics_optimizer"} <= set(state["learner"])
    returns = [float(r.split(",")[1]) for r in (out / "learning_curve.csv").read_text().splitlines()[1:]]
    assert all(r > 0 for r in returns)  # every step that moves the view has a positive impact
    score = json.loads((out / "eval/impact_val.json").read_text())
    assert score["method"] == "impact" and len(score["covp"]["episodes"]) == 2


def test_an_interrupted_run_resumes_to_the_same_result(finished, tmp_path):
    _, result = finished
    with pytest.raises(TrainingInterrupted):
        train.run(to_config(compose_impact(f"out_dir={tmp_path}", *TINY, "recipe.stop_after=4")))
    resumed = train.run(to_config(compose_impact(f"out_dir={tmp_path}", *TINY)))
    assert resumed["impact"] == result["impact"] and resumed["updates"] == result["updates"]


def test_evaluate_takes_an_impact_policy_only_as_impact(finished):
    out, _ = finished
    maps = MappingConfig(map_size=256, local_size=64)
    policy = make_policy(EvaluateConfig(policy="impact", checkpoint=str(out / "policy.pt"), mapping=maps),
                         0.0375)
    assert policy.recipe == "impact"
    with pytest.raises(ValueError, match="was trained by recipe=impact; evaluate it with policy=impact"):
        make_policy(EvaluateConfig(policy="semexp", checkpoint=str(out / "policy.pt"), mapping=maps), 0.0375)


@pytest.mark.parametrize(("override", "match"), [
    ("recipe.impact.frame=30", "multiple of 4"),
    ("recipe.impact.frame=48", "recipe.impact.frame: got 48; allowed: divide the camera image"),
    ("recipe.impact.coeff=0", "recipe.impact.coeff: got 0.0; allowed: > 0"),
])
def test_bad_impact_values_are_refused_before_work(override, match):
    with pytest.raises(ValueError, match=match):
        to_config(compose_impact(override))


def test_impact_dynamics_refuses_a_frame_the_convolutions_cannot_halve_twice():
    with pytest.raises(ValueError, match="multiple of 4"):
        ImpactDynamics(frame=6)
