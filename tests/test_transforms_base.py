"""EnvTransform, the base of the stateful transforms: state per base env, the reset skeleton, flattening of
batched envs, the lookup of another transform, and the refusal outside an env."""

from __future__ import annotations

from dataclasses import dataclass

import pytest
import torch
from tensordict import TensorDict
from torch import nn
from torchrl.data import Unbounded
from torchrl.envs import Compose, SerialEnv, TransformedEnv

from sea_torchrl.sim.env import IndoorExplorationEnv
from sea_torchrl.sim.segmentation import SegmentationNoise
from sea_torchrl.transforms.base import EnvTransform, selected


@dataclass
class StartState:
    start: torch.Tensor  # (N, 3) float32, each env's pose at its last reset
    resets: torch.Tensor  # (N,) int64, how often each env was reset


class StartPose(EnvTransform):
    """Writes each env's start pose (``start``, (N, 3)) at every step; counts resets in its state."""

    def __init__(self) -> None:
        super().__init__(in_keys=["pose"], out_keys=["start"])

    def _allocate(self, td):
        n = td.batch_size[0]
        return StartState(torch.zeros(n, 3), torch.zeros(n, dtype=torch.int64))

    def _clear(self, state, envs):
        state.start[selected(envs)] = float("nan")

    def _write_reset(self, state, td, envs):
        rows = selected(envs)
        state.start[rows] = td.get("pose")[rows]
        state.resets[rows] += 1
        td.set("start", state.start.clone())

    def _write_step(self, state, td, next_td):
        next_td.set("start", state.start.clone())

    def transform_observation_spec(self, spec):
        spec["start"] = Unbounded(shape=(*spec.shape, 3), dtype=torch.float32, device=spec.device)
        return spec


class NeedsStartPose(StartPose):
    def _allocate(self, td):
        self.find(StartPose)
        return super()._allocate(td)


def _sim(scene, n=2, seed=0):
    return IndoorExplorationEnv([scene], num_envs=n, noise=SegmentationNoise.exact(), seed=seed)


def test_state_is_none_outside_an_env_and_before_the_first_reset(two_rooms):
    t = StartPose()
    assert t.state is None and t.maps is None
    compose = Compose(StartPose())
    assert compose.clone()[0].state is None  # a child of a Compose in no env: None, not ValueError
    env = TransformedEnv(_sim(two_rooms), compose)
    assert env.transform[0].state is None
    env.reset()
    assert env.transform[0].state.resets.tolist() == [1, 1]
    assert env.transform.clone()[0].state is None


def test_clones_share_the_state_of_their_env_only(two_rooms):
    env = TransformedEnv(_sim(two_rooms), Compose(StartPose(), NeedsStartPose()))
    env.rollout(2)
    parent = env.transform[1].parent  # TorchRL's parent env: clones of the transforms before, same base env
    assert parent.transform[0] is not env.transform[0] and parent.transform[0].state is env.transform[0].state
    other = TransformedEnv(_sim(two_rooms, seed=1), env.transform.clone())
    assert other.transform[0].state is None
    other.reset()
    assert other.transform[0].state is not env.transform[0].state
    assert env.transform[0].state.resets.tolist() == [1, 1]


def test_reset_masks_partial_and_all_false(two_rooms):
    env = TransformedEnv(_sim(two_rooms, n=3), StartPose())
    td = env.rand_step(env.reset())["next"]
    state = env.transform.state
    before = state.start.clone()
    # The transform's own reset (the simulator's all-False reset is the sim's tests' concern).
    out = env.transform._reset(td.clone().set("_reset", torch.zeros(3, 1, dtype=torch.bool)), td.clone())
    assert env.transform.state is state and torch.equal(state.start, before)  # all False: a no-op
    assert state.resets.tolist() == [1, 1, 1] and out["start"].shape == (3, 3)
    out = env.reset(td.clone().set("_reset", torch.tensor([[False], [True], [False]])))
    assert state.resets.tolist() == [1, 2, 1]
    assert torch.equal(state.start[[0, 2]], before[[0, 2]]) and torch.equal(out["start"][1], out["pose"][1])


def test_a_new_env_count_allocates_a_new_state(two_rooms):
    env = TransformedEnv(_sim(two_rooms, n=2), StartPose())
    td = env.reset()
    first = env.transform.state
    three = TensorDict({"pose": torch.zeros(3, 3)}, [3])
    env.transform._reset(TensorDict({"_reset": torch.tensor([[True], [False], [False]])}, [3]), three)
    assert env.transform.state is not first and env.transform.state.resets.tolist() == [1, 1, 1]
    assert torch.equal(first.start, td["pose"])


def test_batched_envs_are_flattened_for_the_hooks(two_rooms):
    env = TransformedEnv(SerialEnv(2, lambda: _sim(two_rooms, n=2)), StartPose())
    td = env.reset()
    assert td["start"].shape == (2, 2, 3) and env.transform.state.start.shape == (4, 3)
    assert torch.equal(td["start"], td["pose"])
    td = env.reset(td.set("_reset", torch.tensor([[[False], [True]], [[False], [False]]])))
    assert env.transform.state.resets.tolist() == [1, 2, 1, 1]  # env (0, 1) is flat env 1


def test_without_an_env_the_refusal_is_one_line(two_rooms):
    td = _sim(two_rooms).reset()
    message = (
        "StartPose keeps per-env state of an env's episodes: use it inside a TransformedEnv "
        "(env.append_transform(...))"
    )
    for call in (StartPose(), StartPose()._call, nn.Sequential(StartPose())):
        with pytest.raises(RuntimeError) as info:
            call(td)
        assert str(info.value) == message


def test_find_names_both_transforms(two_rooms):
    with pytest.raises(RuntimeError, match="^NeedsStartPose needs a StartPose before it in the same "
                                           "TransformedEnv$"):
        TransformedEnv(_sim(two_rooms), Compose(NeedsStartPose(), StartPose())).reset()
    env = TransformedEnv(_sim(two_rooms), StartPose())
    env.append_transform(NeedsStartPose())
    env.reset()
    assert env.transform[1].find(StartPose) is env.transform[0]
