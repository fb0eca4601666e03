"""TorchRL's transform contract, for every transform of the package (the kind of checks TorchRL's own
transform tests make): in a TransformedEnv over the simulator, over a SerialEnv and a (spawned) ParallelEnv
of it, cloned, without an env, appended and inserted, with an all-False and a partial ``"_reset"``, under
``check_env_specs``, and under a Collector."""

from __future__ import annotations

import functools

import pytest
import torch
from tensordict import TensorDict
from torch import nn
from torchrl.collectors import Collector
from torchrl.envs import Compose, ParallelEnv, SerialEnv, TransformedEnv
from torchrl.envs.utils import check_env_specs

from sea_torchrl.camera import Camera
from sea_torchrl.config import CompletionConfig, EnvConfig, MappingConfig, PlannerConfig, RunConfig
from sea_torchrl.envs import make_env
from sea_torchrl.models.checkpoint import save_completion_checkpoint
from sea_torchrl.models.resnet_fcn import CompletionNet, ConfidenceNet, FCNSpec
from sea_torchrl.sim.env import IndoorExplorationEnv
from sea_torchrl.sim.scene import SceneTensors
from sea_torchrl.sim.segmentation import SegmentationNoise
from sea_torchrl.transforms import (
    CompletedMapMetrics,
    ConfidenceAwareFullMapper,
    ConfidenceEstimation,
    ExplorationMetrics,
    MapCompletion,
    SemanticMapping,
    full_maps,
)
from tests.conftest import ascii_scene

MAP, LOCAL = 256, 64
CAMERA = Camera(image_width=32, image_height=32)
ROOMS = "\n".join(["#" * 25] + ["#" + "." * 11 + "D" + "." * 11 + "#"] * 11 + ["#" * 25])
#: A few channels per stage: the layers of the default nets at a fraction of their cost.
TINY = FCNSpec(4, (4, 4, 4, 4), (1, 1, 1, 1), (4, 4, 4, 4, 4), (1, 1, 1, 1, 1), False)
#: Each transform after the ones it needs, in pipeline order.
ORDER = (SemanticMapping, ExplorationMetrics, MapCompletion, ConfidenceEstimation, ConfidenceAwareFullMapper,
         CompletedMapMetrics)
STATEFUL_ON_DATA = {MapCompletion}  # works without an env (stateless on a tensordict)


def scenes():
    return [ascii_scene(ROOMS)]


def sim(num_envs: int = 2, seed: int = 0, backend: str = "auto") -> IndoorExplorationEnv:
    """The simulator on a two-room scene, small images (module level: a spawned worker unpickles it)."""
    return IndoorExplorationEnv(scenes(), num_envs=num_envs, camera=CAMERA, noise=SegmentationNoise.exact(),
                                backend=backend, seed=seed)


def make(cls):
    """A new transform of class ``cls`` as the pipeline uses it."""
    torch.manual_seed(0)
    if cls is SemanticMapping:
        return SemanticMapping(CAMERA, 0.1, map_size=MAP, local_size=LOCAL)
    if cls is ExplorationMetrics:
        return ExplorationMetrics(scenes=SceneTensors.stack(scenes()))
    if cls is MapCompletion:
        return MapCompletion(CompletionNet(TINY))
    if cls is ConfidenceEstimation:
        return ConfidenceEstimation(ConfidenceNet(TINY))
    return cls()


def pipeline(last):
    """The transforms up to ``last`` (included), each after what it needs."""
    return [make(cls) for cls in ORDER[: ORDER.index(last) + 1]]


def out_keys(env) -> list[str]:
    return [k for t in env.transform.transforms for k in t.out_keys]


def step(env, td):
    return env.step(td.set("action", env.action_spec.rand()))["next"]


@pytest.mark.parametrize("cls", ORDER, ids=lambda c: c.__name__)
def test_in_an_env_over_the_simulator(cls):
    env = TransformedEnv(sim(), Compose(*pipeline(cls)))
    check_env_specs(env, seed=0)
    transform = env.transform[-1]
    td = step(env, env.reset())
    state = transform.state
    assert state is not None and set(out_keys(env)) <= set(td.keys())
    # An all-False "_reset" (collectors send it) is a no-op for the state; a partial one resets only env 1.
    snapshot = {k: v.clone() for k, v in vars(state).items() if isinstance(v, torch.Tensor)}
    env.reset(td.clone().set("_reset", torch.zeros(2, 1, dtype=torch.bool)))
    assert transform.state is state
    assert all(torch.equal(getattr(state, k), v) for k, v in snapshot.items())
    td = env.reset(td.clone().set("_reset", torch.tensor([[False], [True]])))
    assert transform.state is state and all(td[k].shape[0] == 2 for k in transform.out_keys)
    for name, before in snapshot.items():
        assert torch.equal(getattr(state, name)[0], before[0]), name  # env 0 untouched


@pytest.mark.parametrize("cls", ORDER, ids=lambda c: c.__name__)
def test_cloned_appended_and_inserted(cls):
    first, *rest = pipeline(cls)[::-1]  # the transform under test, and those before it (reversed)
    env = TransformedEnv(sim(), Compose(*rest[::-1]))
    env.append_transform(first)
    env.rollout(2)
    clone = first.clone()
    assert clone.state is None and first.state is not None
    other = TransformedEnv(sim(seed=1), Compose(*[t.clone() for t in rest[::-1]]))
    other.insert_transform(len(rest), clone)  # inserted at its place: the end
    check_env_specs(other, seed=1)
    assert clone.state is not first.state
    if cls is not SemanticMapping:  # inserted before its inputs: it says what it needs
        wrong = TransformedEnv(sim(), Compose(*[t.clone() for t in rest[::-1]]))
        wrong.insert_transform(0, make(cls))
        with pytest.raises(RuntimeError, match=f"^{cls.__name__} needs .* before it in the same Transformed"):
            wrong.reset()


@pytest.mark.parametrize("cls", ORDER, ids=lambda c: c.__name__)
def test_without_an_env(cls):
    td = TensorDict({"m_proj": torch.randint(41, (3, LOCAL, LOCAL), dtype=torch.uint8)}, [3])
    transform = make(cls)
    assert transform.state is None and transform.maps is None
    if cls in STATEFUL_ON_DATA:
        out = nn.Sequential(transform)(td)
        observed = td["m_proj"] > 0
        assert torch.equal(out["m_cmplt"][observed], td["m_proj"][observed])
        return
    message = (rf"^{cls.__name__} keeps per-env state of an env's episodes: use it inside a TransformedEnv "
               r"\(env.append_transform\(...\)\)$")
    for call in (transform, nn.Sequential(transform), transform._call):
        with pytest.raises(RuntimeError, match=message):
            call(td)


def _batched_checks(env, k: int, n: int, all_false_reset: bool = True) -> None:
    check_env_specs(env, seed=0)
    td = step(env, env.reset())
    assert td["m_conf"].shape == (k, n, LOCAL, LOCAL) and td["covc"].shape == (k, n, 1)
    maps = full_maps(env)
    assert maps.labels.shape == (k * n, MAP, MAP) and maps.guess.shape == (k * n, MAP, MAP)
    # The flat env i is batch index (i // n, i % n): its running CovP is the one written there.
    assert torch.equal(td["covp"].reshape(-1), env.transform[1].state.areas[:, 0].float())
    labels = maps.labels.clone()
    mask = torch.zeros(k, n, 1, dtype=torch.bool)
    if all_false_reset:
        env.reset(td.clone().set("_reset", mask))
        assert torch.equal(maps.labels, labels)
    mask[0, -1] = True  # batch index (0, n - 1) is flat env n - 1
    env.reset(td.clone().set("_reset", mask))
    others = [i for i in range(k * n) if i != n - 1]
    assert torch.equal(maps.labels[others], labels[others])
    assert not torch.equal(maps.labels[n - 1], labels[n - 1])


def test_every_transform_over_a_serial_env():
    env = TransformedEnv(SerialEnv(2, functools.partial(sim, 2)), Compose(*pipeline(CompletedMapMetrics)))
    try:
        _batched_checks(env, 2, 2)
    finally:
        env.close()


def test_every_transform_over_a_spawned_parallel_env():
    # Workers on torch ops: no numba compile per spawned process (the kernels give the same observations).
    # One worker of two envs (batch [1, 2]): the start of a spawned process is most of this test's time.
    workers = ParallelEnv(1, functools.partial(sim, 2, backend="torch"), mp_start_method="spawn")
    env = TransformedEnv(workers, Compose(*pipeline(CompletedMapMetrics)))
    try:
        # TorchRL 0.15's ParallelEnv itself fails on an all-False "_reset" (no worker to wait for: IndexError
        # in ParallelEnv._reset); the transforms' side of it is checked over the SerialEnv above.
        _batched_checks(env, 1, 2, all_false_reset=False)
    finally:
        env.close()


def test_metrics_over_a_batched_env_need_the_scene_pool():
    env = TransformedEnv(SerialEnv(2, functools.partial(sim, 1)),
                         Compose(make(SemanticMapping), ExplorationMetrics()))
    try:
        with pytest.raises(RuntimeError, match="ExplorationMetrics over a SerialEnv needs scenes="):
            env.reset()
    finally:
        env.close()


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory):
    torch.manual_seed(0)
    path = tmp_path_factory.mktemp("ckpt") / "tiny.pt"
    return save_completion_checkpoint(path, CompletionNet(TINY), ConfidenceNet(TINY), {"recipe": "test"})


def test_a_collector_over_make_env(checkpoint):
    cfg = RunConfig(
        env=EnvConfig(num_envs=2, num_scenes=1, max_steps=10, camera=CAMERA),
        mapping=MappingConfig(map_size=MAP, local_size=LOCAL),
        planner=PlannerConfig(goal_period=5),
        completion=CompletionConfig(enabled=True, checkpoint=str(checkpoint)),
    )
    collector = Collector(functools.partial(make_env, cfg), policy=None, frames_per_batch=4, total_frames=8)
    try:
        batches = list(collector)
    finally:
        collector.shutdown()
    assert len(batches) == 2 and batches[0].batch_size == (2, 2)
    done = batches[1]["next", "done"]
    assert done.any()  # episodes of two periods: the collector's partial resets happened
    for key in ("covp", "ascp", "covc", "ascc", "m_cmplt", "m_conf"):
        assert key in batches[1]["next"]
