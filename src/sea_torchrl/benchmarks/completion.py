"""Map completion and confidence: network time per goal period, and the pipeline with completion on vs off.

Two tables, each measured in one call:

- the completion and confidence nets on a batch of ``n`` local maps (one goal period's work for ``n`` envs:
  :class:`~sea_torchrl.transforms.map_completion.MapCompletion` and
  :class:`~sea_torchrl.transforms.confidence_estimation.ConfidenceEstimation` run once per period), for
  each preset, under ``torch.inference_mode``, fastest of ``repeats``;
- :func:`~sea_torchrl.envs.make_env` stepped with random goals for ``periods`` goal periods, completion off,
  then on (default preset and ``sscnav``), as low-level env-steps/s. The ``sscnav`` row uses randomly
  initialised nets saved to a temporary checkpoint: the time does not depend on the weights.
"""

from __future__ import annotations

import math
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import torch

from sea_torchrl.config import RunConfig


def _nets(preset: str, seed: int):
    """The recipe's seeded pair of ``preset`` (global RNG untouched), in eval mode."""
    from sea_torchrl.completion.trainer import ModelConfig, make_nets

    return tuple(net.eval() for net in make_nets(ModelConfig(preset=preset), seed, "cpu"))


def network_ms(preset: str, n: int, size: int, device: torch.device, repeats: int, seed: int = 0) -> dict:
    """ms of one completion + confidence pass on ``n`` random (n, size, size) maps, and parameter counts."""
    from sea_torchrl.models.resnet_fcn import count_parameters

    completion, confidence = (net.to(device) for net in _nets(preset, seed))
    gen = torch.Generator().manual_seed(seed)
    m_proj = torch.randint(0, 41, (n, size, size), generator=gen, dtype=torch.uint8).to(device)
    sync = torch.cuda.synchronize if device.type == "cuda" else (lambda: None)
    best = math.inf
    with torch.inference_mode():
        for _ in range(repeats + 1):  # the first pass warms up allocators and kernels
            start = time.perf_counter()
            m_pred = completion(m_proj)
            confidence(m_pred, m_proj)
            sync()
            best = min(best, time.perf_counter() - start)
    return {"ms": best * 1e3, "completion_params": count_parameters(completion),
            "confidence_params": count_parameters(confidence)}


def pipeline_steps_per_s(cfg: RunConfig, n: int, periods: int) -> float:
    """Low-level env-steps/s of ``make_env(cfg)`` over ``periods`` goal periods of random goals."""
    from sea_torchrl.envs import make_env
    from sea_torchrl.planning.frontier import RandomGoal

    env = make_env(cfg, num_envs=n)
    policy = RandomGoal(seed=cfg.seed)
    td = env.step(policy(env.reset()))["next"]  # warm-up period
    start = time.perf_counter()
    for _ in range(periods):
        td = env.step(policy(td))["next"]
    if env.device.type == "cuda":
        torch.cuda.synchronize()
    return n * periods * cfg.planner.goal_period / (time.perf_counter() - start)


def run(cfg: RunConfig, n: int = 16, periods: int = 3, repeats: int = 2) -> str:
    """Markdown tables: network ms per goal period per preset, and env-steps/s with completion off and on."""
    from sea_torchrl.models.checkpoint import save_completion_checkpoint

    device = torch.device(cfg.device)
    size = cfg.mapping.local_size
    lines = [
        f"Completion + confidence nets on {n} local maps of {size}x{size} (one goal period), "
        f"device={device}, torch threads={torch.get_num_threads()}, fastest of {repeats}",
        "",
        "| preset | completion params | confidence params | ms per goal period | ms per low-level step |",
        "|---|---:|---:|---:|---:|",
    ]
    for preset in ("default", "sscnav"):
        r = network_ms(preset, n, size, device, repeats, cfg.seed)
        lines.append(f"| {preset} | {r['completion_params']:,} | {r['confidence_params']:,} | "
                     f"{r['ms']:.1f} | {r['ms'] / cfg.planner.goal_period:.2f} |")
    lines += [
        "",
        f"make_env at N = {n}, random goals, {periods} goal periods of {cfg.planner.goal_period} steps "
        "after one warm-up period",
        "",
        "| completion | low-level env-steps/s | vs off |",
        "|---|---:|---:|",
    ]
    off = pipeline_steps_per_s(replace(cfg, completion=replace(cfg.completion, enabled=False)), n, periods)
    lines.append(f"| off | {off:.0f} | 1.00x |")
    with tempfile.TemporaryDirectory() as tmp:
        sscnav = Path(tmp) / "sscnav.pt"
        save_completion_checkpoint(sscnav, *_nets("sscnav", cfg.seed), meta={"recipe": "bench, random init"})
        for name, checkpoint in (("on, default preset (shipped checkpoint)", cfg.completion.checkpoint),
                                 ("on, sscnav preset", str(sscnav))):
            on_cfg = replace(cfg, completion=replace(cfg.completion, enabled=True, checkpoint=checkpoint))
            on = pipeline_steps_per_s(on_cfg, n, periods)
            lines.append(f"| {name} | {on:.0f} | {on / off:.2f}x |")
    return "\n".join(lines)
