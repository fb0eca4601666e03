"""Who collects for ``recipe=sac``: TorchRL's ``Collector`` built from ``recipe.collector`` (docs/scaling.md).

Only the ``Collector(...)`` arguments change with the scale; the training loop does not:

==========================  ==============================================================================
``workers=1`` (default)     ``Collector(env_fn, policy)`` in this process: today's run, number for number
``workers=K``               ``Collector([env_fn_0, ...], policy, num_collectors=K, sync=...)``: TorchRL's
                            ``MultiSyncCollector`` (``sync=true``) or ``MultiAsyncCollector``, K spawned
                            worker processes on this machine
``backend=ray``             ``Collector(..., backend="ray", num_collectors=K, backend_options=...)``:
                            TorchRL's ``RayCollector``, K Ray actors on a local instance or a cluster
==========================  ==============================================================================

Each worker builds its own :func:`~sea_torchrl.sac.loop.make_train_env` (``env.num_envs`` envs, completion
on: its nets are loaded once per worker) through :class:`WorkerEnv`, which first caps the worker's torch and
numba threads at ``cpus_per_worker`` (the kernels take torch's count, see
:func:`~sea_torchrl.backend.kernel_threads`) and seeds its torch RNG (TanhNormal samples, random goals). The
workers are seeded apart with ``collector.set_seed``, along TorchRL's seed chain (:func:`worker_seeds`).
Weights travel through the collector's own weight update: :func:`update_weights` after every batch of
learner steps (an atomic shared-memory scheme locally, so a worker never reads half an optimiser step; Ray's
own scheme on Ray). A worker that dies stops the run with :class:`WorkerLost` (one line; rerun the command
to resume from the last checkpoint), never a hang.

Workers are spawned, never forked: numba's OpenMP pool does not survive a fork (see
:mod:`sea_torchrl.backend`). TorchRL's collectors spawn unless the process set another start method; with
``fork`` set and ``backend=kernel``, :func:`make_collector` refuses before any fork
(:func:`~sea_torchrl.backend.check_fork_start`).

Examples:
    >>> worker_seeds(0, 1), len(set(worker_seeds(7, 4)))
    ([0], 4)
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

import torch
from tensordict import TensorDictBase
from torch import multiprocessing as mp
from torchrl._utils import seed_generator  # the chain EnvBase.set_seed / collector.set_seed follow
from torchrl.collectors import BaseCollector, Collector
from torchrl.envs import EnvBase

from sea_torchrl.backend import check_fork_start
from sea_torchrl.config import RunConfig
from sea_torchrl.sac.recipe import CollectorConfig, SACRecipe

#: Ray's figure of memory a collector actor reserves (TorchRL asks 2 GiB by default): one worker with 4
#: envs and the completion nets peaked under 1 GiB resident on this machine.
RAY_WORKER_MEMORY = 1024**3


class WorkerLost(RuntimeError):
    """A collector worker (process or Ray actor) died: the run stops; its last checkpoint is kept."""


def worker_seeds(seed: int, workers: int) -> list[int]:
    """The env seed of each worker: ``seed`` for the first, then TorchRL's seed chain (what
    ``collector.set_seed(seed)`` gives worker after worker)."""
    seeds = [seed]
    for _ in range(workers - 1):
        seeds.append(seed_generator(seeds[-1]))
    return seeds


@dataclass(frozen=True)
class WorkerEnv:
    """The picklable env factory of one worker: threads capped, torch RNG seeded, then ``make_train_env``.

    Args:
        cfg: the run config (its ``env``, ``mapping``, ``completion``, ...).
        seed: this worker's env seed (also its torch RNG's).
        threads: torch and numba threads of the worker (``recipe.collector.cpus_per_worker``).
    """

    cfg: RunConfig
    seed: int
    threads: int

    def __call__(self) -> EnvBase:
        from sea_torchrl.sac.loop import make_train_env  # noqa: PLC0415 - loop imports this module

        torch.set_num_threads(self.threads)
        torch.manual_seed(self.seed)
        return make_train_env(self.cfg, self.seed)


def make_collector(
    cfg: RunConfig, recipe: SACRecipe, policy: Any, decisions: int, ray_init: dict | None = None
) -> BaseCollector:
    """The collector of ``recipe.collector`` for the rest of a run that has collected ``decisions``.

    Args:
        cfg: the run config; envs are seeded ``cfg.seed + decisions`` (worker 0; the others along
            :func:`worker_seeds`), so a resumed run starts fresh episodes of its own.
        recipe: ``total_frames``, ``frames_per_batch``, ``init_random_frames`` and ``collector``.
        policy: the collecting policy (features -> actor), on ``cfg.device``.
        decisions: decisions already collected (0, or the resumed counter).
        ray_init: ``ray.init`` keyword arguments for ``backend=ray`` when this call starts Ray (tests pass
            ``{"num_cpus": 2}``); by default :func:`ray_init_config`.

    Raises:
        ValueError: ``backend=ray`` without Ray installed, or a Ray cluster with too few CPUs (one line).
    """
    c = recipe.collector
    seed = cfg.seed + decisions
    common = {
        "frames_per_batch": recipe.frames_per_batch,
        "total_frames": recipe.total_frames - decisions,
        "init_random_frames": max(0, recipe.init_random_frames - decisions),
        "device": cfg.device,
    }
    if c.workers == 1 and c.backend == "local":  # exactly the collector of a run without this module
        from sea_torchrl.sac.loop import make_train_env  # noqa: PLC0415 - loop imports this module

        return Collector(lambda: make_train_env(cfg, seed), policy, **common)
    env_fns = [WorkerEnv(cfg, s, c.cpus_per_worker) for s in worker_seeds(seed, c.workers)]
    if c.backend == "local":
        check_fork_start(mp.get_start_method(allow_none=True) or "spawn", cfg.backend)
        from torchrl.weight_update import SharedMemWeightSyncScheme  # noqa: PLC0415

        collector = Collector(
            env_fns,
            policy,
            num_collectors=c.workers,
            sync=c.sync,
            num_sub_threads=c.cpus_per_worker,
            weight_sync_schemes={"policy": SharedMemWeightSyncScheme(atomic=True)},
            **common,
        )
    else:
        started = start_ray(c, ray_init)
        collector = Collector(
            env_fns,
            policy,
            backend="ray",
            num_collectors=c.workers,
            sync=c.sync,
            backend_options={
                "remote_configs": {"num_cpus": c.cpus_per_worker, "memory": RAY_WORKER_MEMORY},
            },
            **common,
        )
        collector._sea_started_ray = started  # shut down by close_collector
    collector.set_seed(seed)
    update_weights(collector)  # Ray's actors get the driver's weights before the first batch
    return collector


def ray_init_config(c: CollectorConfig) -> dict[str, Any]:
    """``ray.init`` arguments of ``recipe.collector``: join ``ray_address``, or start a local instance with
    a CPU per ``cpus_per_worker`` of every worker (so the actors are always placed, never left pending)."""
    if c.ray_address is not None:
        return {"address": c.ray_address}
    return {"num_cpus": c.workers * c.cpus_per_worker, "include_dashboard": False}


def start_ray(c: CollectorConfig, ray_init: dict | None = None) -> bool:
    """Start or join Ray (unless this process already did) and check that it has the CPUs the workers
    ask for; whether this call started it."""
    try:
        import ray  # noqa: PLC0415 - an optional extra
    except ImportError:
        raise ValueError(
            "recipe.collector.backend=ray needs Ray: pip install -e '.[ray]' (the package's ray extra)"
        ) from None
    started = not ray.is_initialized()
    if started:
        ray.init(**(ray_init if ray_init is not None else ray_init_config(c)))
    need, have = c.workers * c.cpus_per_worker, ray.cluster_resources().get("CPU", 0)
    if have < need:
        if started:
            ray.shutdown()
        raise ValueError(
            f"recipe.collector: {c.workers} workers x cpus_per_worker {c.cpus_per_worker} need {need} CPUs; "
            f"the Ray cluster has {have:g} (add nodes with ray start --address=..., or ask fewer)"
        )
    return started


def collect_batches(collector: BaseCollector) -> Iterator[TensorDictBase]:
    """The collector's batches; a dead worker (a killed process, a lost Ray actor) raises :class:`WorkerLost`
    in one line instead of TorchRL's traceback or a wait."""
    iterator = iter(collector)
    while True:
        try:
            data = next(iterator)
        except StopIteration:
            return
        except Exception as err:
            _raise_if_lost(collector, err)
            raise
        yield data


def update_weights(collector: BaseCollector) -> None:
    """Push the driver's policy weights to every worker (a no-op for the single in-process collector,
    which runs the driver's own modules)."""
    try:
        collector.update_policy_weights_()
    except Exception as err:
        _raise_if_lost(collector, err)
        raise


def close_collector(collector: BaseCollector) -> None:
    """Shut the workers down (and the Ray instance :func:`make_collector` started)."""
    try:
        collector.shutdown()
    finally:
        if getattr(collector, "_sea_started_ray", False):
            import ray  # noqa: PLC0415

            ray.shutdown()


def _raise_if_lost(collector: BaseCollector, err: BaseException) -> None:
    """:class:`WorkerLost` from ``err`` when it means a worker died: one of the collector's worker processes
    has exited (whatever TorchRL then raised while cleaning up), or Ray reports a dead actor or worker."""
    dead = []
    for i, proc in enumerate(getattr(collector, "procs", ())):
        try:
            code = proc.exitcode
        except ValueError:  # closed by TorchRL's own check of its workers
            code = "closed"
        if code is not None:
            dead.append(f"worker {i} exit code {code}")
    name = type(err).__name__
    if not dead and not (type(err).__module__.startswith("ray") and ("Actor" in name or "Worker" in name)):
        return
    first = (str(err).strip().splitlines() or [""])[0][:160]
    what = ", ".join(dead) if dead else f"{name}: {first}"
    raise WorkerLost(
        f"a collector worker died ({what}); the run stopped: rerun the same command to resume from its last "
        "checkpoint"
    ) from err
