"""Simulator throughput: natively batched env vs the same env as N single envs in a ``SerialEnv``.

Each configuration runs in a fresh spawned process, so its peak resident memory is its own.
"""

from __future__ import annotations

import multiprocessing as mp
import resource
import time

import torch

from sea_torchrl.config import RunConfig


def _random_actions(steps: int, n: int, seed: int) -> torch.Tensor:
    gen = torch.Generator().manual_seed(seed)
    return torch.randint(3, (steps, n), generator=gen)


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


def _measure(cfg: RunConfig, n: int, steps: int, serial: bool) -> dict:
    from torchrl.envs import SerialEnv

    from sea_torchrl.envs import make_sim_env
    from sea_torchrl.sim.scene import SceneTensors
    from sea_torchrl.sim.scenes import load_split

    torch.set_num_threads(max(1, torch.get_num_threads()))
    e = cfg.env
    scenes = load_split(e.split, e.num_scenes, e.house, cache_dir=e.scene_cache or None)
    pool = SceneTensors.stack(
        [s.with_agent(e.house.agent_radius, e.house.step_height) for s in scenes], cfg.device
    )
    if serial:
        env = SerialEnv(n, lambda: make_sim_env(cfg, num_envs=1, scenes=pool))
    else:
        env = make_sim_env(cfg, num_envs=n, scenes=pool)
    actions = _random_actions(steps, n, cfg.seed)
    if serial:
        actions = actions[..., None]  # SerialEnv stacks (1,)-batched sub-envs into (n, 1)
    sec = _time_steps(env, actions)
    env.close()
    peak_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    return {
        "n": n,
        "serial": serial,
        "ms_per_step": sec * 1e3,
        "env_steps_per_s": n / sec,
        "peak_rss_mb": peak_mb,
    }


def _child(queue, cfg, n, steps, serial) -> None:
    queue.put(_measure(cfg, n, steps, serial))


def measure_isolated(cfg: RunConfig, n: int, steps: int, serial: bool) -> dict:
    """:func:`_measure` in a fresh process (spawned, so torch state and memory start clean)."""
    ctx = mp.get_context("spawn")
    queue = ctx.Queue()
    proc = ctx.Process(target=_child, args=(queue, cfg, n, steps, serial))
    proc.start()
    result = queue.get()
    proc.join()
    return result


def run(
    cfg: RunConfig,
    sizes: tuple[int, ...] = (1, 16, 64, 256),
    steps: int = 60,
    serial_sizes: tuple[int, ...] = (16, 64),
) -> str:
    """Markdown table of batched env-steps/s at each N, and the SerialEnv ratio where measured."""
    cam = cfg.env.camera
    rows = [
        f"Simulator, random actions, {cam.image_width}x{cam.image_height} images, device={cfg.device}, "
        f"torch threads={torch.get_num_threads()}",
        "",
        "| N | ms/step | env-steps/s | peak RSS MB | SerialEnv env-steps/s | batched / serial |",
        "|---:|---:|---:|---:|---:|---:|",
    ]
    for n in sizes:
        batched = measure_isolated(cfg, n, steps, serial=False)
        serial_cell, ratio_cell = "", ""
        if n in serial_sizes:
            serial = measure_isolated(cfg, n, max(6, steps // 6), serial=True)
            serial_cell = f"{serial['env_steps_per_s']:.0f}"
            ratio_cell = f"{batched['env_steps_per_s'] / serial['env_steps_per_s']:.1f}x"
        rows.append(
            f"| {n} | {batched['ms_per_step']:.2f} | {batched['env_steps_per_s']:.0f} | "
            f"{batched['peak_rss_mb']:.0f} | {serial_cell} | {ratio_cell} |"
        )
    return "\n".join(rows)
