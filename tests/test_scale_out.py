"""Scale-out of ``recipe=sac``: K collector workers (sync, async, Ray) give the right totals, forks are safe,
a SIGKILLed driver with workers resumes, and the config is refused in one line when it cannot work."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import pytest
import torch
from torchrl.envs import ParallelEnv, SerialEnv

from sea_torchrl import backend, train
from sea_torchrl.config import EnvConfig, MappingConfig, RunConfig
from sea_torchrl.envs import make_env
from sea_torchrl.runs import STATE_FILE, Timings
from sea_torchrl.sac import collectors
from sea_torchrl.sac.collectors import WorkerLost, make_collector, worker_seeds
from sea_torchrl.sac.loop import Learner, collect_and_learn
from tests.test_sac import TINY, tiny

TWO = ("recipe.collector.workers=2",)


def collect(tmp_path, *extra):
    """collect_and_learn of the tiny recipe (16 decisions, 4 updates), without the evaluation."""
    cfg = tiny(tmp_path, *extra)
    return cfg, collect_and_learn(cfg, cfg.recipe, tmp_path, Timings())


# sync is also what the SIGKILL test below runs (to the same totals): its own run is in the slow set
@pytest.mark.parametrize("sync", [pytest.param("true", marks=pytest.mark.slow), "false"])
def test_two_local_workers_collect_the_right_totals(tmp_path, sync):
    cfg, out = collect(tmp_path, *TWO, f"recipe.collector.sync={sync}")
    assert (out["decisions"], out["updates"]) == (16, 4)
    state = torch.load(tmp_path / STATE_FILE, weights_only=True)
    assert state["buffer"]["length"] == 16 and state["counters"]["done"]
    assert all(row["decisions"] <= 16 for row in out["history"])


def test_workers_are_seeded_apart_along_torchrls_chain():
    seeds = worker_seeds(5, 3)
    assert seeds[0] == 5 and len(set(seeds)) == 3
    assert worker_seeds(5, 2) == seeds[:2]  # worker i's seed does not depend on how many there are


def test_resume_after_sigkill_of_the_driver_with_two_workers(tmp_path, capsys):
    overrides = [*TINY, *TWO, f"out_dir={tmp_path}", "recipe=sac"]
    proc = subprocess.Popen(
        [sys.executable, "-m", "sea_torchrl.train", *overrides],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True,
    )
    try:
        deadline = time.monotonic() + 300
        while not (tmp_path / STATE_FILE).exists() and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.2)
        assert (tmp_path / STATE_FILE).exists(), "no checkpoint before the kill"
        os.kill(proc.pid, signal.SIGKILL)  # the driver only; its workers notice and exit
        proc.wait()
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    saved = torch.load(tmp_path / STATE_FILE, weights_only=True)["counters"]
    assert (saved["decisions"], saved["done"]) == (8, False)  # killed between two checkpoints
    result = train.run(tiny(tmp_path, *TWO))
    assert "resumed" in capsys.readouterr().out
    assert (result["decisions"], result["updates"]) == (16, 4)
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    assert (metrics["workers"], metrics["backend"]) == (2, "local") and metrics["decisions_per_s"] > 0


@pytest.mark.slow
def test_a_dead_worker_stops_the_run_in_one_line(tmp_path):
    cfg = tiny(tmp_path, *TWO)
    learner = Learner(cfg, cfg.recipe)
    collector = make_collector(cfg, cfg.recipe, learner.policy, 0)
    try:
        batches = collectors.collect_batches(collector)
        next(batches)
        collector.procs[1].kill()
        collector.procs[1].join()
        with pytest.raises(WorkerLost, match=r"^a collector worker died \(.*worker 1 exit code -9.*rerun"):
            next(batches)
    finally:
        collectors.close_collector(collector)


def tiny_env_cfg(kernel_backend: str = "auto") -> RunConfig:
    return RunConfig(env=EnvConfig(num_envs=1, num_scenes=1, max_steps=50), backend=kernel_backend,
                     mapping=MappingConfig(map_size=256, local_size=64))


def env_fn():
    """make_env of a tiny config, completion on (module level: a spawned worker unpickles it)."""
    from dataclasses import replace

    from sea_torchrl.config import CompletionConfig

    return make_env(replace(tiny_env_cfg(), completion=CompletionConfig(enabled=True)))


def goal_periods(env, periods: int = 1) -> torch.Tensor:
    td = env.reset()
    out = []
    for i in range(periods):
        td["goal"] = torch.full((*td.batch_size, 2), 0.5 * (-1) ** i)
        td = env.step(td)["next"]
        out.append(td["m_cmplt"].clone())
    return torch.stack(out)


def test_a_forked_parallel_env_over_make_env_after_the_kernels_works_and_agrees():
    serial = SerialEnv(2, env_fn)
    try:
        expected = goal_periods(serial)  # the kernels ran here: numba's OpenMP pool is up
    finally:
        serial.close()
    assert backend._omp_pool_pid == os.getpid()
    forked = ParallelEnv(2, env_fn, mp_start_method="fork")
    try:
        assert torch.equal(goal_periods(forked), expected)  # the children ran the torch ops
    finally:
        forked.close()


def test_forked_workers_with_the_kernel_backend_are_refused_before_the_fork(tmp_path, monkeypatch):
    cfg = tiny(tmp_path, *TWO, "backend=kernel")
    monkeypatch.setattr(backend, "_omp_pool_pid", os.getpid())  # as after a kernel ran here
    monkeypatch.setattr(collectors.mp, "get_start_method", lambda allow_none=False: "fork")
    with pytest.raises(RuntimeError, match=r"^backend 'kernel' cannot run in workers forked after"):
        make_collector(cfg, cfg.recipe, Learner(cfg, cfg.recipe).policy, 0)


@pytest.mark.parametrize(("override", "match"), [
    ("recipe.collector.workers=0", r"^recipe\.collector\.workers: got 0; allowed: an int >= 1$"),
    ("recipe.collector.backend=slurm",
     r"^recipe\.collector\.backend: got 'slurm'; allowed: one of \('local', 'ray'\)$"),
    ("recipe.collector.ray_address=auto",
     r"^recipe\.collector\.ray_address: got 'auto'; allowed: null unless backend is ray$"),
    ("recipe.collector.workers=3", r"^recipe\.frames_per_batch: got 4; allowed: a multiple of "),
    ("recipe.device=tpu", r"^recipe\.device: got 'tpu'; allowed: 'cpu' or 'cuda\[:K\]'$"),
])
def test_bad_collector_values_are_refused_in_one_line(tmp_path, override, match):
    with pytest.raises(ValueError, match=match):
        tiny(tmp_path, override)


def test_backend_ray_without_ray_names_the_extra(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "ray", None)  # import ray -> ImportError
    cfg = tiny(tmp_path, *TWO, "recipe.collector.backend=ray")
    with pytest.raises(ValueError, match=r"needs Ray: pip install -e '\.\[ray\]'"):
        make_collector(cfg, cfg.recipe, Learner(cfg, cfg.recipe).policy, 0)


@pytest.fixture
def local_ray():
    ray = pytest.importorskip("ray")
    ray.init(num_cpus=2, include_dashboard=False)
    yield ray
    ray.shutdown()


# Ray's tests start a local instance and two actors (a minute on 2 idle cores, several under load): slow,
# run by CI with the ray extra installed (.ci/run).
@pytest.mark.slow
@pytest.mark.parametrize("sync", ["true", "false"])
def test_two_ray_collectors_collect_the_right_totals(tmp_path, local_ray, sync):
    cfg, out = collect(tmp_path, *TWO, "recipe.collector.backend=ray", f"recipe.collector.sync={sync}")
    assert (out["decisions"], out["updates"]) == (16, 4)
    assert torch.load(tmp_path / STATE_FILE, weights_only=True)["buffer"]["length"] == 16
    assert local_ray.is_initialized()  # the test's instance is left to the test


@pytest.mark.slow
def test_a_ray_cluster_too_small_is_refused_before_any_actor(tmp_path, local_ray):
    cfg = tiny(tmp_path, "recipe.collector.workers=4", "recipe.frames_per_batch=8",
               "recipe.total_frames=16", "recipe.init_random_frames=8", "recipe.collector.backend=ray")
    with pytest.raises(ValueError, match=r"need 4 CPUs; the Ray cluster has 2"):
        make_collector(cfg, cfg.recipe, Learner(cfg, cfg.recipe).policy, 0)


@pytest.mark.slow
def test_a_dead_ray_actor_stops_the_run_in_one_line(tmp_path, local_ray):
    cfg = tiny(tmp_path, *TWO, "recipe.collector.backend=ray")
    collector = make_collector(cfg, cfg.recipe, Learner(cfg, cfg.recipe).policy, 0)
    try:
        batches = collectors.collect_batches(collector)
        next(batches)
        local_ray.kill(collector.remote_collectors[1], no_restart=True)
        with pytest.raises(WorkerLost, match=r"^a collector worker died \(\w*Actor"):
            next(batches)
    finally:
        collectors.close_collector(collector)


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs CUDA")
def test_a_cuda_learner_with_cpu_collectors(tmp_path):
    cfg, out = collect(tmp_path, "recipe.device=cuda", *TWO)
    assert (out["decisions"], out["updates"]) == (16, 4)
    assert next(out["actor"].parameters()).device.type == "cpu"
