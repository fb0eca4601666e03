"""``bench suite=scale``: collection decisions/s against the number of collector workers, and the learner.

Rows, all measured in this process with the ``recipe=sac`` pipeline (completion on, SEA reward) and a fixed
policy (a freshly initialised actor, its weights pushed to the workers after every batch as in training):

- ``in process``: the single ``Collector`` of ``workers=1`` with every thread this process has, and with one
  thread (the K = 1 every speedup is against: one worker's share of the machine);
- ``local`` K = 2, 4, ... up to the cores here: :func:`~sea_torchrl.sac.collectors.make_collector` with
  ``workers=K``, ``cpus_per_worker=1``, sync and async;
- ``ray`` K = 2, ...: the same through TorchRL's ``RayCollector`` on one local Ray instance (when Ray is
  installed);
- the learner's updates/s at the recipe's batch size and the decisions/s it absorbs at the recipe's ``utd``;
- the bytes a worker receives (the actor's weights, per batch) and sends back (the transitions, per decision).

Each row times ``batches`` batches after one warm-up batch (async: K times both, a batch being one worker's),
so worker start-up, the kernels' cache load and the completion nets' load are not counted; every worker
collects ``env.num_envs x periods`` decisions a batch (sync: a batch is K of those).
"""

from __future__ import annotations

import os
import sys
import tempfile
import time
from dataclasses import replace

import torch
from tensordict import TensorDictBase

from sea_torchrl.config import CompletionConfig, RunConfig
from sea_torchrl.sac.buffer import STORED_KEYS, open_replay_buffer
from sea_torchrl.sac.collectors import close_collector, collect_batches, make_collector, update_weights
from sea_torchrl.sac.loop import Learner
from sea_torchrl.sac.recipe import CollectorConfig, SACRecipe


def worker_counts(cores: int) -> list[int]:
    """1, 2, 4, ... up to ``cores`` (and ``cores`` itself).

    Examples:
        >>> worker_counts(2), worker_counts(6)
        ([1, 2], [1, 2, 4, 6])
    """
    ks, k = [], 1
    while k < cores:
        ks.append(k)
        k *= 2
    return [*ks, cores]


def collection_rate(
    cfg: RunConfig, recipe: SACRecipe, collector: CollectorConfig, periods: int, batches: int
) -> tuple[float, TensorDictBase]:
    """Decisions/s of ``batches`` batches after a warm-up one, and the last batch (flat)."""
    k, n = collector.workers, cfg.env.num_envs
    # async: a batch is one worker's, so K warm-up batches (about one per worker) and K times the batches
    warm, timed = (1, batches) if collector.sync or k == 1 else (k, batches * k)
    per_batch = n * periods * (k if collector.sync else 1)
    recipe = replace(
        recipe,
        collector=collector,
        frames_per_batch=per_batch,
        total_frames=per_batch * (warm + timed),
        init_random_frames=0,
    )
    learner = Learner(cfg, recipe)
    c = make_collector(cfg, recipe, learner.policy, 0)
    try:
        it = collect_batches(c)
        for _ in range(warm):
            data = next(it)
        start, got = time.perf_counter(), 0
        for data in it:
            got += data.numel()
            update_weights(c)
        rate = got / (time.perf_counter() - start)
    finally:
        close_collector(c)
    print(f"scale: {collector} {rate:.3f} decisions/s", file=sys.stderr, flush=True)  # progress of a long run
    return rate, data.reshape(-1)


def ingest_seconds(cfg: RunConfig, recipe: SACRecipe, data: TensorDictBase, reps: int = 3) -> float:
    """The driver's seconds per collected decision outside the learner: the policy features of the next
    observations and the replay buffer's ``extend`` (memmap, uint8 features), fastest of ``reps``."""
    learner = Learner(cfg, recipe)
    best = float("inf")
    with tempfile.TemporaryDirectory() as folder:
        rb = open_replay_buffer(folder, data.numel() * (reps + 1), recipe.optim.batch_size)
        for i in range(reps + 1):  # the first extend allocates the memmap files: not timed
            batch = data.clone()
            start = time.perf_counter()
            learner.features(batch["next"])
            rb.extend(batch.select(*STORED_KEYS))
            if i:
                best = min(best, time.perf_counter() - start)
    return best / data.numel()


#: The driver's network link the model assumes (10 Gb/s Ethernet), bytes/s: not measured here.
LINK_BYTES_PER_S = 10e9 / 8
#: Decisions each worker collects per batch in the model (its env.num_envs = 4 envs, one goal period).
MODEL_PER_WORKER_BATCH = 4


def contention(efficiency: float, k: int) -> float:
    """The contention ``sigma`` of ``eff(K) = 1 / (1 + sigma (K - 1))`` fitted to one measured efficiency.

    Examples:
        >>> round(contention(0.8, 2), 3), contention(1.1, 2)
        (0.25, 0.0)
    """
    return max(0.0, (1.0 / efficiency - 1.0) / (k - 1)) if k > 1 else 0.0


def modelled_rate(
    machines: int,
    cores: int,
    per_worker: float,
    sigma: float,
    learner: float,
    ingest: float,
    transition_bytes: float,
    weight_bytes: float,
    link: float = LINK_BYTES_PER_S,
) -> dict[str, float | str]:
    """Decisions/s of ``machines`` x ``cores`` one-core workers, sync and async, and the four ceilings.

    The ceilings, each in decisions/s: ``collection = machines x cores x per_worker / (1 + sigma (cores -
    1))`` (contention within a machine, none between machines); ``learner`` (what its updates absorb at the
    recipe's utd); ``driver = 1 / ingest``; ``network = link / (transition_bytes + weight_bytes /
    MODEL_PER_WORKER_BATCH)`` (transitions in, the weights out to every worker once per batch). A sync run
    does them one after another (the training loop collects, then learns), so its time per decision is the
    sum of theirs; an async run overlaps collection with the rest, so it runs at the smallest.

    Examples:
        >>> r = modelled_rate(2, 4, 1.0, 0.0, 8.0, 0.001, 1e4, 1e5, link=1e9)
        >>> r["collection"], round(r["sync"], 3), r["async"], r["limit"]
        (8.0, 3.984, 8.0, 'collection')
    """
    ceilings = {
        "collection": machines * cores * per_worker / (1 + sigma * (cores - 1)),
        "learner": learner,
        "driver": 1.0 / ingest,
        "network": link / (transition_bytes + weight_bytes / MODEL_PER_WORKER_BATCH),
    }
    limit = min(ceilings, key=ceilings.get)
    sync = 1.0 / sum(1.0 / v for v in ceilings.values())
    return {**ceilings, "workers": machines * cores, "sync": sync, "async": ceilings[limit], "limit": limit}


def learner_rate(cfg: RunConfig, recipe: SACRecipe, reps: int = 5) -> float:
    """Updates/s of the recipe's learner at its batch size (random features; the cost does not depend on
    the values)."""
    from sea_torchrl.benchmarks.train import random_batch, update_seconds
    from sea_torchrl.sac.features import map_channels

    p = recipe.policy
    batch = random_batch(map_channels(p.use_cmplt, p.use_conf), cfg.mapping.local_size // p.block,
                         recipe.optim.batch_size)
    return 1.0 / update_seconds(Learner(cfg, recipe), batch.to(recipe.device), reps)


def run(cfg: RunConfig, periods: int = 2, batches: int = 2, cores: int | None = None) -> str:
    """The suite's markdown report (module docstring); ``cores`` = ``os.cpu_count()`` unless given."""
    cores = cores or os.cpu_count() or 1
    cfg = replace(cfg, completion=CompletionConfig(enabled=True))
    recipe = SACRecipe()
    threads = torch.get_num_threads()
    rows: list[tuple[str, int, float]] = []
    rate_all, data = collection_rate(cfg, recipe, CollectorConfig(), periods, batches)
    per = data.bytes() / data.numel()
    rows.append((f"in process, {threads} threads", 1, rate_all))
    torch.set_num_threads(1)
    try:
        rate_one, _ = collection_rate(cfg, recipe, CollectorConfig(), periods, batches)
    finally:
        torch.set_num_threads(threads)
    rows.append(("in process, 1 thread (K = 1 baseline)", 1, rate_one))
    try:
        import ray
    except ImportError:
        backends = ["local"]
    else:
        backends = ["local", "ray"]
    for name in backends:
        if name == "ray":  # one local instance for every Ray row; each row places its own actors
            ray.init(num_cpus=cores, include_dashboard=False, log_to_driver=False)
        try:
            for sync in (True, False):
                for k in worker_counts(cores)[1:]:  # K = 1 is the in-process row
                    c = CollectorConfig(workers=k, sync=sync, backend=name)
                    rate, _ = collection_rate(cfg, recipe, c, periods, batches)
                    torch.set_num_threads(threads)  # MultiCollector lowers this process's threads
                    rows.append((f"{name}, {'sync' if sync else 'async'}", k, rate))
        finally:
            if name == "ray":
                ray.shutdown()
    updates = learner_rate(cfg, recipe)
    ingest = ingest_seconds(cfg, recipe, data)
    absorbed = updates / recipe.optim.utd
    weights = sum(p.numel() * p.element_size() for p in Learner(cfg, recipe).actor.parameters())
    lines = [
        f"### Collection against workers (N = {cfg.env.num_envs} envs per worker, completion on, "
        f"{cfg.mapping.local_size} x {cfg.mapping.local_size} local maps, {cores} cores, "
        f"load {os.getloadavg()[0]:.2f} at the end)",
        "",
        "| collector | K | decisions/s | speedup over K = 1 | efficiency |",
        "|---|---:|---:|---:|---:|",
    ]
    for label, k, rate in rows:
        lines.append(f"| {label} | {k} | {rate:.2f} | {rate / rate_one:.2f} | {rate / (k * rate_one):.2f} |")
    lines += [
        "",
        f"Learner (batch {recipe.optim.batch_size}, {threads} threads): {updates:.1f} updates/s, so at utd "
        f"{recipe.optim.utd} it absorbs {absorbed:.1f} decisions/s: collection is the limit below "
        f"K = {absorbed / rate_one:.1f} one-core workers, the learner above. The driver's own work per "
        f"decision (policy features of the next observation, replay extend): {ingest * 1e3:.1f} ms, a "
        f"ceiling of {1 / ingest:.0f} decisions/s.",
        "",
        f"Per worker: {weights / 1e6:.2f} MB of actor weights in at every update; "
        f"{per / 1e3:.1f} kB per decision back (the collected transition, before the replay buffer keeps "
        "its ~44 kB).",
    ]
    best_k, best_rate = max(((k, r) for label, k, r in rows if label.startswith("local")), default=(1, 0.0))
    sigma = contention(best_rate / (best_k * rate_one), best_k) if best_rate else 0.0
    lines += [
        "",
        f"Model (docs/scaling.md), fitted here: one-core worker {rate_one:.2f} decisions/s, contention sigma "
        f"{sigma:.3f} (from local K = {best_k}), learner {absorbed:.1f} decisions/s, driver "
        f"{1 / ingest:.0f}, a {LINK_BYTES_PER_S * 8 / 1e9:.0f} Gb/s link (assumed):",
        "",
        "| machines x cores | workers | collection | learner | driver | network | sync | async | limit |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---|",
    ]
    for machines in (1, 4, 16):
        m = modelled_rate(machines, 64, rate_one, sigma, absorbed, ingest, per, weights)
        lines.append(
            f"| {machines} x 64 | {m['workers']} | {m['collection']:.0f} | {m['learner']:.1f} | "
            f"{m['driver']:.0f} | {m['network']:.0f} | {m['sync']:.1f} | {m['async']:.1f} | {m['limit']} |"
        )
    if torch.cuda.is_available():
        gpu = learner_rate(cfg, replace(recipe, device="cuda"))
        lines += ["", f"Learner on cuda: {gpu:.1f} updates/s ({gpu / recipe.optim.utd:.1f} decisions/s)."]
    return "\n".join(lines)
