"""``python -m sea_torchrl.calibrate``: how much of the projected map is right, with exact and with noisy
observations (first pass of the noise calibration; the evaluate command takes over with real explorers).

It walks ``episodes`` seeded episodes of ``env.split`` (the same houses and starts for every noise setting)
with :class:`~sea_torchrl.planning.bounce.BouncePolicy` and reports CovP, ASCP and their ratio after ``steps``
steps, and which (label, truth) confusions lose the most area.
"""

from __future__ import annotations

import collections
from dataclasses import dataclass

import torch
from hydra.core.config_store import ConfigStore

from sea_torchrl.categories import CLASS_NAMES
from sea_torchrl.cli import command
from sea_torchrl.config import RunConfig, check
from sea_torchrl.sim.segmentation import SegmentationNoise


@dataclass
class CalibrateConfig(RunConfig):
    """``python -m sea_torchrl.calibrate``: episodes and length."""

    episodes: int = 8  # episodes (one env each, run as one batch), houses 0..episodes-1 of env.split
    steps: int = 300  # low-level steps per episode

    def __post_init__(self) -> None:
        super().__post_init__()
        check(self.episodes >= 1, f"episodes must be >= 1; got {self.episodes}")
        check(self.steps >= 1, f"steps must be >= 1; got {self.steps}")


ConfigStore.instance().store(name="calibrate_schema", node=CalibrateConfig)


def measure(cfg: CalibrateConfig, noise: SegmentationNoise) -> dict:
    """CovP, ASCP (m^2, mean over episodes) and the most costly confusions under ``noise``."""
    from dataclasses import replace

    from sea_torchrl.envs import make_low_level_env
    from sea_torchrl.planning.bounce import BouncePolicy
    from sea_torchrl.transforms import full_maps

    run_cfg = replace(cfg, env=replace(cfg.env, noise=noise, num_scenes=cfg.episodes, scene_order="cycle"))
    env = make_low_level_env(run_cfg, num_envs=cfg.episodes)
    td = env.reset()
    policy = BouncePolicy(cfg.episodes, torch.Generator().manual_seed(cfg.seed))
    for _ in range(cfg.steps):
        td = env.step(td.set("action", policy(td["collision"])))["next"]
    maps = full_maps(env)
    labels, truth = maps.labels, maps.ground_truth
    wrong = (labels > 0) & (labels != truth)
    pairs = collections.Counter(zip(labels[wrong].tolist(), truth[wrong].tolist(), strict=True))
    area = env.transform[0].resolution ** 2
    return {
        "covp": float(td["covp"].mean()),
        "ascp": float(td["ascp"].mean()),
        "confusions": [
            (CLASS_NAMES[a], CLASS_NAMES[b], n * area / cfg.episodes) for (a, b), n in pairs.most_common(5)
        ],
    }


def run(cfg: CalibrateConfig) -> str:
    rows = [
        f"{cfg.episodes} episodes of {cfg.steps} steps on {cfg.env.split}, bounce explorer, seed {cfg.seed}",
        "",
        "| observations | CovP m^2 | ASCP m^2 | ASCP / CovP | largest losses (label on truth, m^2/episode) |",
        "|---|---:|---:|---:|---|",
    ]
    for name, noise in (("exact", SegmentationNoise.exact()), ("configured noise", cfg.env.noise)):
        m = measure(cfg, noise)
        losses = ", ".join(f"{a} on {b} {x:.2f}" for a, b, x in m["confusions"])
        rows.append(
            f"| {name} | {m['covp']:.1f} | {m['ascp']:.1f} | {m['ascp'] / m['covp']:.3f} | {losses} |"
        )
    return "\n".join(rows)


@command("calibrate")
def main(cfg: CalibrateConfig) -> None:
    print(run(cfg))


if __name__ == "__main__":
    main()
