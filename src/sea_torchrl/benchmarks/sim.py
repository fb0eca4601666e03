"""Env throughput: natively batched simulator vs the same env as N single envs in a ``SerialEnv``, and the
mapping pipeline vs the simulator alone.

Each configuration runs in a fresh spawned process, so its peak resident memory is its own.
"""

from __future__ import annotations

import multiprocessing as mp
import resource
import time
from dataclasses import replace

import torch

from sea_torchrl.config import RunConfig

#: What can be timed: the simulator, the simulator as N single envs in a SerialEnv, the simulator with
#: SemanticMapping, and with SemanticMapping and ExplorationMetrics (make_env's pipeline).
PIPELINES = ("sim", "serial", "mapping", "metrics")


def _time_steps(env, actions: torch.Tensor) -> float:
    """Seconds per env.step over the given (T, N) actions, after one warm-up step."""
    td = env.reset()
    td = env.step(td.set("action", actions[0].view(env.batch_size).to(env.device)))["next"]
    start = time.perf_counter()
    for a in actions[1:]:
        td = env.step(td.set("action", a.view(env.batch_size).to(env.device)))["next"]
    if env.device.type == "cuda":
        torch.cuda.synchronize()
    return (time.perf_counter() - start) / (len(actions) - 1)


def _build(cfg: RunConfig, n: int, pipeline: str):
    from torchrl.envs import Compose, SerialEnv, TransformedEnv

    from sea_torchrl.envs import make_mapping, make_sim_env
    from sea_torchrl.sim.scene import SceneTensors
    from sea_torchrl.sim.scenes import load_split
    from sea_torchrl.transforms.exploration_metrics import ExplorationMetrics

    e = cfg.env
    scenes = load_split(e.split, e.num_scenes, e.house, cache_dir=e.scene_cache or None)
    agent = (e.house.agent_radius, e.house.step_height)
    pool = SceneTensors.stack([s.with_agent(*agent) for s in scenes], cfg.device)  # shared by serial envs
    if pipeline == "serial":
        return SerialEnv(n, lambda: make_sim_env(cfg, num_envs=1, scenes=pool))
    sim = make_sim_env(cfg, num_envs=n, scenes=pool)
    if pipeline == "sim":
        return sim
    transforms = [make_mapping(cfg, pool.resolution)]
    if pipeline == "metrics":
        transforms.append(ExplorationMetrics())
    return TransformedEnv(sim, Compose(*transforms))


def _measure(cfg: RunConfig, n: int, steps: int, pipeline: str) -> dict:
    env = _build(cfg, n, pipeline)
    actions = torch.randint(3, (steps, n), generator=torch.Generator().manual_seed(cfg.seed))
    if pipeline == "serial":
        actions = actions[..., None]  # SerialEnv stacks (1,)-batched sub-envs into (n, 1)
    sec = _time_steps(env, actions)
    env.close()
    peak_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    return {"ms_per_step": sec * 1e3, "env_steps_per_s": n / sec, "peak_rss_mb": peak_mb}


def _child(queue, cfg, n, steps, pipeline) -> None:
    queue.put(_measure(cfg, n, steps, pipeline))


def measure_isolated(cfg: RunConfig, n: int, steps: int, pipeline: str) -> dict:
    """Time ``pipeline`` at batch size ``n`` in a fresh spawned process (clean torch state and memory)."""
    if pipeline not in PIPELINES:
        raise ValueError(f"pipeline must be one of {PIPELINES}; got {pipeline!r}")
    ctx = mp.get_context("spawn")
    queue = ctx.Queue()
    proc = ctx.Process(target=_child, args=(queue, cfg, n, steps, pipeline))
    proc.start()
    result = queue.get()
    proc.join()
    return result


def _header(cfg: RunConfig, what: str) -> list[str]:
    cam = cfg.env.camera
    return [f"{what}, random actions, {cam.image_width}x{cam.image_height} images, device={cfg.device}, "
            f"torch threads={torch.get_num_threads()}", ""]


def run(cfg: RunConfig, sizes: tuple[int, ...] = (1, 16, 64, 256), steps: int = 60,
        serial_sizes: tuple[int, ...] = (16, 64)) -> str:
    """Markdown table of batched env-steps/s at each N, against the same env with ``backend=torch``
    (render and noise as torch ops, the previous version; the same observations), and the SerialEnv ratio
    where measured."""
    rows = _header(cfg, f"Simulator (backend={cfg.backend})") + [
        "| N | ms/step | env-steps/s | peak RSS MB | torch ops env-steps/s | vs torch ops | "
        "SerialEnv env-steps/s | batched / serial |",
        "|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    ops_cfg = replace(cfg, backend="torch")
    for n in sizes:
        batched = measure_isolated(cfg, n, steps, "sim")
        ops = measure_isolated(ops_cfg, n, steps, "sim")
        serial_cell, ratio_cell = "", ""
        if n in serial_sizes:
            serial = measure_isolated(cfg, n, max(6, steps // 6), "serial")
            serial_cell = f"{serial['env_steps_per_s']:.0f}"
            ratio_cell = f"{batched['env_steps_per_s'] / serial['env_steps_per_s']:.1f}x"
        rows.append(
            f"| {n} | {batched['ms_per_step']:.2f} | {batched['env_steps_per_s']:.0f} | "
            f"{batched['peak_rss_mb']:.0f} | {ops['env_steps_per_s']:.0f} | "
            f"{batched['env_steps_per_s'] / ops['env_steps_per_s']:.2f}x | {serial_cell} | {ratio_cell} |"
        )
    return "\n".join(rows)


def run_mapping(cfg: RunConfig, sizes: tuple[int, ...] = (16, 64), steps: int = 40) -> str:
    """Markdown table: sim + SemanticMapping (+ ExplorationMetrics) against the sim alone, same command."""
    rows = _header(cfg, "Mapping pipeline") + [
        "| N | sim env-steps/s | + mapping env-steps/s | mapping adds | + metrics env-steps/s | "
        "peak RSS MB (all) |",
        "|---:|---:|---:|---:|---:|---:|",
    ]
    for n in sizes:
        sim = measure_isolated(cfg, n, steps, "sim")
        mapping = measure_isolated(cfg, n, steps, "mapping")
        metrics = measure_isolated(cfg, n, steps, "metrics")
        extra = mapping["ms_per_step"] / sim["ms_per_step"] - 1
        rows.append(
            f"| {n} | {sim['env_steps_per_s']:.0f} | {mapping['env_steps_per_s']:.0f} | {100 * extra:.0f}% | "
            f"{metrics['env_steps_per_s']:.0f} | {metrics['peak_rss_mb']:.0f} |"
        )
    return "\n".join(rows)
