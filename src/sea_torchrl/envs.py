"""Env factories: the only place where the hydra config meets the library classes.

Examples:
    >>> from sea_torchrl.config import EnvConfig, RunConfig
    >>> cfg = RunConfig(env=EnvConfig(num_envs=2, num_scenes=1))
    >>> make_sim_env(cfg).batch_size
    torch.Size([2])
    >>> td = make_env(cfg).rollout(2)
    >>> td["next", "m_proj"].shape, td["next", "covp"].shape
    (torch.Size([2, 2, 128, 128]), torch.Size([2, 2, 1]))
"""

from __future__ import annotations

from collections.abc import Sequence

from torchrl.envs import Compose, TransformedEnv

from sea_torchrl.config import RunConfig
from sea_torchrl.sim.env import IndoorExplorationEnv
from sea_torchrl.sim.scene import Scene
from sea_torchrl.sim.scenes import load_split
from sea_torchrl.transforms.exploration_metrics import ExplorationMetrics
from sea_torchrl.transforms.semantic_mapping import SemanticMapping


def make_sim_env(
    cfg: RunConfig, num_envs: int | None = None, scenes: Sequence[Scene] | None = None
) -> IndoorExplorationEnv:
    """The simulator alone, on ``cfg.env.num_scenes`` generated houses of ``cfg.env.split``.

    Args:
        cfg: a checked run config (see :func:`sea_torchrl.config.to_config`).
        num_envs: overrides ``cfg.env.num_envs`` (benchmarks sweep it).
        scenes: the user's own scenes (e.g. from :func:`~sea_torchrl.sim.scene_io.load_scene`) instead of
            generated ones.
    """
    e = cfg.env
    if scenes is None:
        scenes = load_split(e.split, e.num_scenes, e.house, cache_dir=e.scene_cache or None)
    return IndoorExplorationEnv(
        scenes,
        num_envs=num_envs or e.num_envs,
        camera=e.camera,
        noise=e.noise,
        forward_step=e.forward_step,
        turn_angle_deg=e.turn_angle_deg,
        max_steps=e.max_steps,
        agent_radius=e.house.agent_radius,
        step_height=e.house.step_height,
        scene_order=e.scene_order,
        seed=cfg.seed,
        device=cfg.device,
    )


def make_mapping(cfg: RunConfig, resolution: float) -> SemanticMapping:
    """The :class:`SemanticMapping` transform the config describes, on maps of ``resolution`` m per cell."""
    m = cfg.mapping
    return SemanticMapping(
        cfg.env.camera, resolution, map_size=m.map_size, local_size=m.local_size, bands=m.bands
    )


def make_env(
    cfg: RunConfig, num_envs: int | None = None, scenes: Sequence[Scene] | None = None
) -> TransformedEnv:
    """The standard low-level pipeline: simulator -> :class:`SemanticMapping` -> :class:`ExplorationMetrics`.

    Arguments as :func:`make_sim_env`.
    """
    sim = make_sim_env(cfg, num_envs, scenes)
    return TransformedEnv(sim, Compose(make_mapping(cfg, sim.scenes.resolution), ExplorationMetrics()))
