"""Workers started after the parent ran numba's OpenMP kernels: forked ones run the torch ops, spawned ones
the kernels; neither dies, and both give the parent's numbers."""

from __future__ import annotations

import logging
import os

import pytest
import torch
from torchrl.envs import ParallelEnv, SerialEnv

from sea_torchrl import backend
from sea_torchrl.camera import Camera
from sea_torchrl.sim.env import IndoorExplorationEnv
from sea_torchrl.sim.segmentation import SegmentationNoise
from tests.conftest import ascii_scene

ROOM = "\n".join(["#" * 12] + ["#" + "." * 10 + "#"] * 8 + ["#" * 12])


def make_env() -> IndoorExplorationEnv:
    """A tiny noisy env (module level, so that a spawned worker can unpickle it)."""
    camera = Camera(image_width=16, image_height=16)
    return IndoorExplorationEnv([ascii_scene(ROOM)], camera=camera, noise=SegmentationNoise(), seed=0)


def observations(env, steps: int = 3) -> torch.Tensor:
    """The semantic images of a reset and ``steps`` fixed steps, (steps + 1, K, 1, 16, 16) uint8."""
    td = env.reset()
    frames = [td["semantic"].clone()]
    for i in range(steps):
        td = env.step(td.set("action", torch.full(td.batch_size, i % 3)))["next"]
        frames.append(td["semantic"].clone())
    return torch.stack(frames)


def reference() -> torch.Tensor:
    """Two workers' frames from a SerialEnv in this process (the kernels run here)."""
    env = SerialEnv(2, make_env)
    try:
        return observations(env)
    finally:
        env.close()


def test_forked_workers_after_kernels_run_the_torch_ops_and_agree():
    expected = reference()  # the parent has started numba's OpenMP pool (GNU OpenMP does not survive fork)
    assert backend._omp_pool_pid == os.getpid()
    env = ParallelEnv(2, make_env, mp_start_method="fork")
    try:
        assert torch.equal(observations(env), expected)
    finally:
        env.close()


def test_spawned_workers_run_and_agree():
    expected = reference()
    env = ParallelEnv(1, make_env, mp_start_method="spawn")
    try:
        assert torch.equal(observations(env)[:, :1], expected[:, :1])
    finally:
        env.close()


def test_a_forked_child_refuses_the_kernel_backend_and_logs_once_for_auto(monkeypatch, caplog):
    # As in a child forked after its parent started the pool: the inherited pid is not this process's.
    monkeypatch.setattr(backend, "_omp_pool_pid", os.getpid() + 1)
    monkeypatch.setattr(backend, "_warned_fork", False)
    cpu = torch.device("cpu")
    with pytest.raises(RuntimeError, match="forked after its parent ran numba's OpenMP kernels"):
        backend.use_kernel("kernel", cpu)
    with caplog.at_level(logging.WARNING, logger="sea_torchrl.backend"):
        assert not backend.use_kernel("auto", cpu) and not backend.use_kernel("auto", cpu)
    assert len(caplog.records) == 1 and "start workers with spawn" in caplog.records[0].getMessage()
