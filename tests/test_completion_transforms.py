"""MapCompletion, ConfidenceEstimation, ConfidenceAwareFullMapper and the completed-map metrics, in envs."""

from __future__ import annotations

import pytest
import torch
from torchrl.envs import Compose, TransformedEnv
from torchrl.envs.utils import check_env_specs

from sea_torchrl.camera import Camera
from sea_torchrl.config import CompletionConfig, EnvConfig, MappingConfig, PlannerConfig, RunConfig
from sea_torchrl.envs import make_env
from sea_torchrl.mapping.metrics import accurate_semantic_coverage, coverage_area
from sea_torchrl.models.checkpoint import save_completion_checkpoint
from sea_torchrl.models.resnet_fcn import CompletionNet, ConfidenceNet, FCNSpec
from sea_torchrl.sim.env import IndoorExplorationEnv
from sea_torchrl.sim.scenes import load_split
from sea_torchrl.transforms import (
    CompletedMapMetrics,
    ConfidenceAwareFullMapper,
    ConfidenceEstimation,
    ExplorationMetrics,
    MapCompletion,
    SemanticMapping,
    completed_full_map,
    find_transform,
    full_maps,
)

#: A few channels per stage: the same layers as the default nets, a fraction of their cost on a CPU.
TINY = FCNSpec(4, (4, 4, 4, 4), (1, 1, 1, 1), (4, 4, 4, 4, 4), (1, 1, 1, 1, 1), False)
MAP, LOCAL = 256, 64


def _tiny_nets(seed=0):
    torch.manual_seed(seed)
    return CompletionNet(TINY), ConfidenceNet(TINY)


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory):
    path = tmp_path_factory.mktemp("ckpt") / "tiny.pt"
    return save_completion_checkpoint(path, *_tiny_nets(), {"recipe": "test"})


def _cfg(checkpoint, n):
    return RunConfig(
        env=EnvConfig(num_envs=n, num_scenes=1, max_steps=20),
        mapping=MappingConfig(map_size=MAP, local_size=LOCAL),
        planner=PlannerConfig(goal_period=5),
        completion=CompletionConfig(enabled=True, checkpoint=str(checkpoint)),
    )


@pytest.fixture(scope="module")
def stepped(checkpoint):
    """make_env with completion, N = 2, after three goal periods with fixed goals."""
    env = make_env(_cfg(checkpoint, 2))
    td = env.reset()
    for goal in ([0.8, 0.0], [0.0, 0.8], [-0.6, -0.6]):
        td = env.step(td.set("goal", torch.tensor([goal, goal[::-1]])))["next"]
    return env, td


@pytest.mark.parametrize("n", [1, 2])
def test_check_env_specs_with_completion(checkpoint, n):
    check_env_specs(make_env(_cfg(checkpoint, n)), seed=0)


def test_local_maps_keep_what_was_observed(stepped):
    _, td = stepped
    observed = td["m_proj"] > 0
    assert observed.any() and (~observed).any()
    assert torch.equal(td["m_cmplt"][observed], td["m_proj"][observed])
    assert td["m_conf"].dtype == torch.float32 and td["m_cmplt"].dtype == torch.uint8
    assert ((td["m_conf"] >= 0) & (td["m_conf"] <= 1)).all() and (td["m_conf"][observed] == 1).all()


def test_full_completed_map_equals_the_projected_map_where_known(stepped):
    env, _ = stepped
    labels = find_transform(env, SemanticMapping).state.labels
    completed = completed_full_map(full_maps(env))
    known = labels > 0
    assert torch.equal(completed[known], labels[known])
    assert (completed > 0).sum() >= known.sum()  # the guesses add cells (void guesses add none)


def test_completed_metrics_equal_a_recount_and_ascc_stays_below_covc(stepped):
    env, td = stepped
    mapping = find_transform(env, SemanticMapping)
    completed = completed_full_map(full_maps(env))
    truth = full_maps(env).ground_truth
    assert find_transform(env, ExplorationMetrics).state.ground_truth is truth
    assert not hasattr(find_transform(env, CompletedMapMetrics).state, "ground_truth")  # built once
    covc, ascc = td["covc"][:, 0], td["ascc"][:, 0]
    assert torch.isfinite(covc).all() and torch.isfinite(ascc).all() and (ascc <= covc).all()
    torch.testing.assert_close(covc, coverage_area(completed, mapping.resolution))
    torch.testing.assert_close(ascc, accurate_semantic_coverage(completed, truth, mapping.resolution))


def test_transitions_carry_no_m_pred(stepped):
    env, td = stepped
    assert "m_pred" not in td.keys(True, True) and "m_pred" not in env.observation_spec.keys(True, True)
    assert find_transform(env, MapCompletion).m_pred.shape == (2, 41, LOCAL, LOCAL)  # kept in state instead


def test_partial_reset_clears_only_the_reset_env(checkpoint):
    env = make_env(_cfg(checkpoint, 2))
    td = env.reset()
    td = env.step(td.set("goal", torch.tensor([[0.8, 0.0], [0.0, -0.8]])))["next"]
    mapper, completion = find_transform(env, ConfidenceAwareFullMapper), find_transform(env, MapCompletion)
    guess, conf = mapper.state.guess.clone(), mapper.state.confidence.clone()
    m_pred = completion.m_pred.clone()
    td = env.reset(td.clone().set("_reset", torch.tensor([[False], [True]])))
    assert torch.equal(mapper.state.guess[0], guess[0]) and torch.equal(mapper.state.confidence[0], conf[0])
    assert torch.equal(completion.m_pred[0], m_pred[0])
    # Env 1 holds only its new start crop: nothing outside that window is covered.
    (r, c), size = (td["agent_cell"][1] - td["agent_local_cell"][1]).tolist(), LOCAL
    covered = mapper.state.confidence[1] > 0
    assert covered[r : r + size, c : c + size].all() and int(covered.sum()) == size * size
    assert not torch.equal(mapper.state.confidence[1], conf[1])


def _by_hand(scenes, seed, nets):
    completion, confidence = nets
    return TransformedEnv(
        IndoorExplorationEnv(scenes, num_envs=1, seed=seed),
        Compose(
            SemanticMapping(Camera(), scenes[0].resolution, map_size=MAP, local_size=LOCAL),
            ExplorationMetrics(),
            MapCompletion(completion),
            ConfidenceEstimation(confidence),
            ConfidenceAwareFullMapper(),
            CompletedMapMetrics(),
        ),
    )


def test_a_clone_in_another_env_shares_no_map_state():
    scenes = load_split("train", 1)
    env = _by_hand(scenes, 0, _tiny_nets())
    other = TransformedEnv(IndoorExplorationEnv(scenes, num_envs=1, seed=1), env.transform.clone())
    env.rollout(2)
    mine = find_transform(env, ConfidenceAwareFullMapper)
    theirs = find_transform(other, ConfidenceAwareFullMapper)
    assert mine.state is not None and theirs.state is None
    assert find_transform(other, MapCompletion).state is None
    assert find_transform(other, ConfidenceEstimation).state is None
    snapshot = mine.state.guess.clone()
    other.rollout(2)
    assert theirs.state is not mine.state and torch.equal(mine.state.guess, snapshot)


def test_misplaced_transforms_and_bad_options_are_refused():
    scenes = load_split("train", 1)
    mapping = SemanticMapping(Camera(), scenes[0].resolution, map_size=MAP, local_size=LOCAL)
    env = TransformedEnv(
        IndoorExplorationEnv(scenes, num_envs=1), Compose(mapping, ConfidenceEstimation(_tiny_nets()[1]))
    )
    with pytest.raises(RuntimeError, match="MapCompletion before it"):
        env.reset()
    with pytest.raises(TypeError, match="scenes must be a SceneTensors or a sequence of Scene; got str"):
        ExplorationMetrics(scenes="train")
    with pytest.raises(TypeError, match="nn.Module"):
        MapCompletion(lambda m: m)


def test_a_missing_checkpoint_fails_before_any_env_is_built(tmp_path):
    cfg = _cfg(tmp_path / "absent.pt", 1)
    with pytest.raises(FileNotFoundError, match="absent.pt"):
        make_env(cfg)
    cfg.mapping = MappingConfig(map_size=MAP, local_size=48)
    with pytest.raises(ValueError, match="local_size to be a multiple of 32.*got 48"):
        make_env(cfg)
