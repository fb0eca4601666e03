"""``python -m sea_torchrl.evaluate policy=<name> split=val episodes=<k>``: fixed, seeded episodes of a split.

Every policy sees the same houses and starts: houses ``0..episodes-1`` of the split, walked in a fixed order
(``scene_order="cycle"``), starts drawn from the env's seed. Each episode runs ``env.max_steps`` low-level
steps (500: 20 goal periods of 25) through :func:`~sea_torchrl.envs.make_env`; the policy picks a goal per
period. It prints and writes (``out_dir``) a table of CovP and ASCP after the episode, mean and 95 %
confidence interval (normal approximation, ``1.96 * std / sqrt(k)``), and the mean curve every period, as
JSON and markdown; with ``completion.enabled=true`` also CovC and ASCC of the completed map M_cmplt.
``video=true`` writes, per batch, an MP4 of env 0 with one frame per goal period.
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import hydra
import torch
from hydra.core.config_store import ConfigStore
from omegaconf import DictConfig
from tqdm import tqdm

from sea_torchrl.config import RunConfig, check, to_config

POLICIES = ("random", "nearest_frontier", "utility_frontier", "confidence_frontier", "sac")
METRICS = ("covp", "ascp")
#: Reported too when ``completion.enabled``: the same metrics on the completed map M_cmplt.
COMPLETED_METRICS = ("covc", "ascc")
#: Table headers of the metrics.
NAMES = {"covp": "CovP", "ascp": "ASCP", "covc": "CovC", "ascc": "ASCC"}


def metrics_of(cfg: RunConfig) -> tuple[str, ...]:
    """The metric keys a run reports: CovP and ASCP, and CovC and ASCC when completion is enabled."""
    return METRICS + COMPLETED_METRICS if cfg.completion.enabled else METRICS


@dataclass
class EvaluateConfig(RunConfig):
    """``python -m sea_torchrl.evaluate``: which policy, which houses, where results go."""

    policy: str = "nearest_frontier"  # one of POLICIES
    split: str = "val"  # houses of this split (overrides env.split)
    episodes: int = 20  # houses 0..episodes-1 of the split, one episode each
    out_dir: str = "outputs/evaluate"  # JSON, markdown (and videos) go here
    video: bool = False  # write one MP4 per batch (env 0, a frame per goal period)
    checkpoint: str = ""  # policy=sac: the policy.pt a recipe=sac run wrote (its actor, deterministic)

    def __post_init__(self) -> None:
        super().__post_init__()
        check(self.policy in POLICIES, f"policy must be one of {POLICIES}; got {self.policy!r}")
        check(self.episodes >= 1, f"episodes must be >= 1; got {self.episodes}")
        check(
            self.policy != "confidence_frontier" or self.completion.enabled,
            "policy=confidence_frontier reads m_conf: it needs completion.enabled=true (without it, it is "
            "policy=nearest_frontier)",
        )
        check(
            (self.policy == "sac") == bool(self.checkpoint),
            f"checkpoint goes with policy=sac (checkpoint=<out_dir>/policy.pt), and only with it; got "
            f"policy={self.policy!r}, checkpoint={self.checkpoint!r}",
        )


ConfigStore.instance().store(name="evaluate_schema", node=EvaluateConfig)


def make_policy(cfg: EvaluateConfig, resolution: float):
    """The explorer module that writes ``goal`` for ``cfg.policy``."""
    from sea_torchrl.planning.frontier import ConfidenceFrontier, NearestFrontier, RandomGoal, UtilityFrontier

    agent = cfg.env.house.agent_radius
    if cfg.policy == "sac":
        return load_sac_policy(cfg)
    if cfg.policy == "random":
        return RandomGoal(seed=cfg.seed)
    if cfg.policy == "nearest_frontier":
        return NearestFrontier(resolution, agent_radius=agent, seed=cfg.seed, backend=cfg.backend)
    if cfg.policy == "confidence_frontier":
        return ConfidenceFrontier(resolution, agent_radius=agent, seed=cfg.seed, backend=cfg.backend)
    return UtilityFrontier(resolution, agent_radius=agent, seed=cfg.seed, backend=cfg.backend)


def load_sac_policy(cfg: EvaluateConfig):
    """The frozen SAC actor of ``cfg.checkpoint``, checked against this run's maps.

    Raises:
        ValueError: one line naming the file (see :func:`~sea_torchrl.sac.policy_io.load_policy`), or the
            policy reads ``m_cmplt`` / ``m_conf`` while ``completion.enabled`` is false.
    """
    from sea_torchrl.sac.policy_io import load_policy

    policy = load_policy(cfg.checkpoint, cfg.mapping.local_size, cfg.device)
    needs = policy.config.use_cmplt or policy.config.use_conf
    check(
        cfg.completion.enabled or not needs,
        f"{cfg.checkpoint} reads m_cmplt / m_conf: evaluate it with completion.enabled=true",
    )
    return policy


def run_episodes(cfg: EvaluateConfig) -> dict[str, torch.Tensor]:
    """Per-episode curves ``{metric: (episodes, periods) float32 m^2}`` after each goal period (the metrics of
    :func:`metrics_of`), and ``"start"``: (episodes, 3) the start poses (the same for every policy)."""
    from sea_torchrl.envs import make_env
    from sea_torchrl.viz import period_frame, write_video

    batch = min(cfg.env.num_envs, cfg.episodes)
    env_cfg = replace(cfg.env, split=cfg.split, num_scenes=cfg.episodes, scene_order="cycle")
    env = make_env(replace(cfg, env=env_cfg), num_envs=batch)
    policy = make_policy(cfg, env.base_env.scenes.resolution)
    periods = math.ceil(cfg.env.max_steps / cfg.planner.goal_period)
    metrics = metrics_of(cfg)
    curves = {m: [] for m in (*metrics, "start")}
    progress = tqdm(
        total=math.ceil(cfg.episodes / batch) * periods, desc=f"evaluate {cfg.policy}", unit="period"
    )
    for first in range(0, cfg.episodes, batch):
        td = env.reset()
        keep = min(batch, cfg.episodes - first)
        curves["start"].append(td["pose"][:keep].clone())
        frames, rows = [], {m: [] for m in metrics}
        for _ in range(periods):
            td = env.step(policy(td))["next"]
            for m in metrics:
                rows[m].append(td[m][:, 0].clone())
            if cfg.video:
                frames.append(period_frame(env, td))
            progress.update()
        for m in metrics:
            curves[m].append(torch.stack(rows[m], 1)[:keep])
        if cfg.video:
            write_video(Path(cfg.out_dir) / f"{cfg.policy}_episode_{first}.mp4", frames, fps=2)
    progress.close()
    return {m: torch.cat(c) for m, c in curves.items()}


def summarise(curves: dict[str, torch.Tensor]) -> dict:
    """Mean, 95 % interval half-width and the mean curve of each metric."""
    out = {}
    for m, c in curves.items():
        final = c[:, -1].double()
        half = 1.96 * float(final.std()) / math.sqrt(len(final)) if len(final) > 1 else float("nan")
        out[m] = {
            "mean": float(final.mean()),
            "ci95": half,
            "curve": c.double().mean(0).tolist(),
            "episodes": final.tolist(),
        }
    return out


def markdown(cfg: EvaluateConfig, summary: dict) -> str:
    metrics = [m for m in (*METRICS, *COMPLETED_METRICS) if m in summary]
    steps = [cfg.planner.goal_period * (i + 1) for i in range(len(summary["covp"]["curve"]))]
    cells = [f"{summary[m]['mean']:.2f} ± {summary[m]['ci95']:.2f}" for m in metrics]
    ratio = summary["ascp"]["mean"] / max(summary["covp"]["mean"], 1e-9)
    command = f"policy={cfg.policy} split={cfg.split} episodes={cfg.episodes} seed={cfg.seed}"
    if cfg.completion.enabled:
        command += f" completion.enabled=true completion.checkpoint={cfg.completion.checkpoint!r}"
    lines = [
        f"`python -m sea_torchrl.evaluate {command}`",
        "",
        "| policy | " + " | ".join(f"{NAMES[m]} m^2" for m in metrics) + " | ASCP / CovP |",
        "|---|" + "---:|" * (len(metrics) + 1),
        f"| {cfg.policy} | " + " | ".join(cells) + f" | {ratio:.3f} |",
        "",
        "| low-level step | " + " | ".join(str(s) for s in steps) + " |",
        "|---|" + "---:|" * len(steps),
    ]
    for m in metrics:
        lines.append(f"| {m} m^2 | " + " | ".join(f"{v:.1f}" for v in summary[m]["curve"]) + " |")
    return "\n".join(lines)


def run(cfg: EvaluateConfig) -> str:
    curves = run_episodes(cfg)
    summary = summarise({m: curves[m] for m in metrics_of(cfg)})
    table = markdown(cfg, summary)
    out = Path(cfg.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    (out / f"{cfg.policy}_{cfg.split}.json").write_text(
        json.dumps({"config": asdict(cfg), **summary}, indent=1)
    )
    (out / f"{cfg.policy}_{cfg.split}.md").write_text(table + "\n")
    return table


@hydra.main(config_path="pkg://sea_torchrl.recipes", config_name="evaluate", version_base="1.3")
def main(cfg: DictConfig) -> None:
    print(run(to_config(cfg)))


if __name__ == "__main__":
    main()
