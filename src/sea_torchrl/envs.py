"""Env factories: the only place where the hydra config meets the library classes.

Examples:
    >>> from sea_torchrl.config import EnvConfig, RunConfig
    >>> cfg = RunConfig(env=EnvConfig(num_envs=2, num_scenes=1))
    >>> make_sim_env(cfg).batch_size
    torch.Size([2])
    >>> td = make_low_level_env(cfg).rollout(2)
    >>> td["next", "m_proj"].shape, td["next", "covp"].shape
    (torch.Size([2, 2, 128, 128]), torch.Size([2, 2, 1]))
    >>> env = make_env(cfg)                       # one outer step = one goal period of 25 low-level steps
    >>> td = env.rand_step(env.reset())
    >>> td["goal"].shape, int(env.base_env.step_count[0])
    (torch.Size([2, 2]), 25)
"""

from __future__ import annotations

from collections.abc import Sequence

from torch import nn
from torchrl.data import Bounded, Composite
from torchrl.envs import Compose, InitTracker, TransformedEnv
from torchrl.envs.transforms import ClosedLoopMultiAction

from sea_torchrl.config import RunConfig
from sea_torchrl.models.checkpoint import load_completion_checkpoint
from sea_torchrl.models.resnet_fcn import SIZE_MULTIPLE
from sea_torchrl.planning.controller import FMMController
from sea_torchrl.sim.env import IndoorExplorationEnv
from sea_torchrl.sim.scene import Scene
from sea_torchrl.sim.scenes import load_split
from sea_torchrl.transforms import (
    CompletedMapMetrics,
    ConfidenceAwareFullMapper,
    ConfidenceEstimation,
    ExplorationMetrics,
    MapCompletion,
    SemanticMapping,
)
from sea_torchrl.transforms.sea_reward import SEAReward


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
        backend=cfg.backend,
        mt_kernel=e.mt_kernel,
        seed=cfg.seed,
        device=cfg.device,
    )


def make_mapping(cfg: RunConfig, resolution: float, near_floor: bool = False) -> SemanticMapping:
    """The :class:`SemanticMapping` transform the config describes, on maps of ``resolution`` m per cell."""
    m = cfg.mapping
    return SemanticMapping(
        cfg.env.camera,
        resolution,
        map_size=m.map_size,
        local_size=m.local_size,
        bands=m.bands,
        near_floor=near_floor,
        backend=cfg.backend,
        fusion=m.fusion,
        near_range=m.near_range,
    )


def make_low_level_env(
    cfg: RunConfig,
    num_envs: int | None = None,
    scenes: Sequence[Scene] | None = None,
    near_floor: bool = False,
) -> TransformedEnv:
    """Simulator -> :class:`SemanticMapping` -> :class:`ExplorationMetrics`, stepped with low-level actions.

    Arguments as :func:`make_sim_env`; ``near_floor`` as :class:`SemanticMapping`'s.
    """
    sim = make_sim_env(cfg, num_envs, scenes)
    mapping = make_mapping(cfg, sim.scenes.resolution, near_floor)
    return TransformedEnv(sim, Compose(mapping, ExplorationMetrics(scenes=sim.scenes)))


def make_controller(cfg: RunConfig, resolution: float) -> FMMController:
    """The :class:`FMMController` the config describes, for maps of ``resolution`` metres per cell."""
    p, e = cfg.planner, cfg.env
    return FMMController(
        resolution,
        agent_radius=e.house.agent_radius,
        forward_step=e.forward_step,
        turn_angle_deg=e.turn_angle_deg,
        goal_radius=p.goal_radius,
        reach_radius=p.reach_radius,
        period=p.goal_period,
        replan_interval=p.replan_interval,
        backend=cfg.backend,
    )


def make_env(
    cfg: RunConfig, num_envs: int | None = None, scenes: Sequence[Scene] | None = None
) -> TransformedEnv:
    """The standard pipeline: one outer step is one long-term goal period.

    :func:`make_low_level_env`, then ``ClosedLoopMultiAction(FMMController, steps=goal_period)``: the outer
    action is ``goal`` (N, 2) in [-1, 1]^2 on the local map (``goal[..., 0]`` along columns / world x), the
    controller picks the low-level action at every inner step, mapping and metrics run at every inner step,
    and the outer transition carries the last inner observation. Episodes still end after
    ``env.max_steps`` low-level steps (500 = 20 periods of 25).

    With ``cfg.completion.enabled``, SEA's local and full mappers follow, once per goal period
    (:func:`add_completion`): ``m_cmplt`` and ``m_conf`` join the observation and ``covc`` / ``ascc`` the
    metrics. The checkpoint (``cfg.completion.checkpoint``, "" = the shipped default) is loaded before
    anything else is built, so a missing or bad file fails at once. Last comes :class:`SEAReward`
    (:func:`make_reward`): ``reward`` and its terms ``r_cover``, ``r_asc``, ``r_conf`` per goal period.
    """
    nets = None
    if cfg.completion.enabled:
        if cfg.mapping.local_size % SIZE_MULTIPLE:
            raise ValueError(
                f"completion.enabled needs mapping.local_size to be a multiple of {SIZE_MULTIPLE} (the "
                f"networks halve it five times); got {cfg.mapping.local_size}"
            )
        nets = load_completion_checkpoint(cfg.completion.checkpoint, device=cfg.device, fuse=True)[:2]
    low = make_low_level_env(cfg, num_envs, scenes, near_floor=True)  # the explorers need the near floor
    n = low.batch_size[0]
    decision = Composite(
        goal=Bounded(-1.0, 1.0, shape=(n, 2), device=low.device), shape=(n,), device=low.device
    )
    controller = make_controller(cfg, low.base_env.scenes.resolution)
    low.append_transform(InitTracker())
    low.append_transform(
        ClosedLoopMultiAction(controller, steps=cfg.planner.goal_period, decision_spec=decision)
    )
    if nets is not None:
        add_completion(
            low,
            *nets,
            confidence_gate=cfg.mapping.confidence_gate,
            min_confidence=cfg.completion.min_confidence,
            change_radius=completion_change_radius(cfg, low.base_env.scenes.resolution),
        )
    low.append_transform(make_reward(cfg, low.base_env.scenes.resolution))
    return low


def make_reward(cfg: RunConfig, resolution: float) -> SEAReward:
    """The :class:`SEAReward` of ``cfg.reward``, on maps of ``resolution`` m per cell.

    With completion, ``dASC`` is the change of ASCC and ``c(goal)`` reads ``m_conf``; without it there is
    no completed map and no confidence: ``dASC`` is the change of ASCP and the confidence term is off.
    """
    r = cfg.reward
    completion = cfg.completion.enabled
    return SEAReward(
        eta_c=r.eta_c,
        eta_asc=r.eta_asc,
        eta_conf=r.eta_conf,
        asc_scale=r.asc_scale,
        area_scale=r.area_scale,
        conf_scale=r.conf_scale,
        conf_mode=r.conf_mode if completion else "off",
        goal_radius=cfg.planner.goal_radius / resolution,
        asc_key="ascc" if completion else "ascp",
    )


def completion_change_radius(cfg: RunConfig, resolution: float) -> int:
    """Cells (Chebyshev) from the agent's start and end cells of a goal period within which the period can
    write: its travel (``goal_period`` forward steps) plus the mapping window's half side, plus one.

    :class:`CompletedMapMetrics` rescores only that box each period (issue 15: incremental CovC / ASCC).
    """
    import math

    from sea_torchrl.mapping.projection import window_size

    travel = math.ceil(cfg.planner.goal_period * cfg.env.forward_step / resolution)
    return travel + window_size(cfg.env.camera, resolution) // 2 + 1


def add_completion(
    env: TransformedEnv,
    completion: nn.Module,
    confidence: nn.Module,
    confidence_gate: bool = False,
    min_confidence: float = 0.0,
    change_radius: int | None = None,
) -> TransformedEnv:
    """Append SEA's local and full mappers (III.B, III.D) to ``env``, in place, and return it.

    :class:`MapCompletion` (``m_cmplt``), :class:`ConfidenceEstimation` (``m_conf``; it reads ``m_pred``
    from the completion transform's state), :class:`ConfidenceAwareFullMapper` (M_conf, M_cmplt) and
    :class:`CompletedMapMetrics` (``covc``, ``ascc``). Appended after ``ClosedLoopMultiAction``
    they run once per goal period.

    Args:
        env: a pipeline with :class:`SemanticMapping` and the projected :class:`ExplorationMetrics`.
        completion: ``m_proj -> m_pred`` logits network (e.g. from
            :func:`~sea_torchrl.models.checkpoint.load_completion_checkpoint`).
        confidence: ``(m_pred, m_proj) -> confidence logits`` network.
        confidence_gate: SEA III.D read literally (``mapping.confidence_gate``): observed cells keep the
            network's confidence and ``mask_conf`` gates the paper's M_proj, on which M_cmplt is built.
        min_confidence: the decoding threshold (``completion.min_confidence``): cells predicted below it
            are not written into M_cmplt.
        change_radius: :class:`CompletedMapMetrics`'s incremental box (:func:`completion_change_radius`);
            None recounts the full maps every period.
    """
    env.append_transform(MapCompletion(completion))
    env.append_transform(ConfidenceEstimation(confidence, trust_observed=not confidence_gate))
    env.append_transform(
        ConfidenceAwareFullMapper(confidence_gate=confidence_gate, min_confidence=min_confidence)
    )
    env.append_transform(CompletedMapMetrics(change_radius=change_radius))
    return env
