"""Structured configs: the one declaration of every hyperparameter, validated before any work starts.

Hydra composes ``recipes/*.yaml`` over these dataclasses; :func:`to_config` turns the composed tree into
checked objects and names the offending key when a value is out of range.

Examples:
    >>> from omegaconf import OmegaConf
    >>> cfg = OmegaConf.structured(RunConfig)
    >>> cfg.env.num_envs = 0
    >>> to_config(cfg)
    Traceback (most recent call last):
    ...
    sea_torchrl.config_errors.ConfigError: env.num_envs: got 0; allowed: an int >= 1
"""

from __future__ import annotations

from dataclasses import dataclass, field, is_dataclass
from typing import Any, Optional

from hydra.core.config_store import ConfigStore
from omegaconf import DictConfig, OmegaConf

from sea_torchrl.backend import BACKENDS
from sea_torchrl.camera import Camera
from sea_torchrl.config_errors import ConfigError
from sea_torchrl.mapping.evidence import DEFAULT_FUSION, FUSION_MODES
from sea_torchrl.mapping.projection import HeightBands
from sea_torchrl.mapping.view_quality import NEAR_RANGE
from sea_torchrl.planning.controller import GOAL_RADIUS_M, PERIOD, REACH_RADIUS_M, REPLAN_INTERVAL
from sea_torchrl.sim.scenes import SCENE_ORDERS, SPLIT_SEEDS, HouseSpec
from sea_torchrl.sim.segmentation import SegmentationNoise
from sea_torchrl.transforms.sea_reward import CONF_MODES

DEVICES = ("cpu", "cuda")


def check(ok: bool, message: str) -> None:
    """Raise ``ValueError(message)`` unless ``ok``: the single form of config checks."""
    if not ok:
        raise ValueError(message)


@dataclass
class EnvConfig:
    """The simulator: houses, camera, noise, motion."""

    num_envs: int = 4  # N, envs stepped as one batch
    split: str = "train"  # scene split: train, val or test (disjoint seed ranges)
    num_scenes: int = 8  # size of the scene pool drawn from the split (scenes 0..num_scenes-1)
    scene_order: str = "random"  # random: seeded draw per reset; cycle: a fixed walk through the pool
    scene_cache: str = ""  # directory caching generated scenes as .npz ("" = no cache)
    max_steps: int = 500  # episode length in low-level steps (paper: 500)
    forward_step: float = 0.25  # metres per MoveForward (Habitat default)
    turn_angle_deg: float = 30.0  # degrees per TurnLeft / TurnRight (Habitat default)
    # Bleed bytes of the label noise from a compiled copy of torch's CPU Mersenne Twister, which reads torch's
    # private generator state: the same numbers, a faster step (docs/rendering.md gives the figure).
    mt_kernel: bool = False
    camera: Camera = field(default_factory=Camera)
    house: HouseSpec = field(default_factory=HouseSpec)
    # Segmentation and depth noise: model=viewpoint (errors rise with range and obliquity, keyed by episode
    # seed and step) or model=uniform (the earlier results' model); knobs and units in docs/rendering.md.
    noise: SegmentationNoise = field(default_factory=SegmentationNoise)

    def __post_init__(self) -> None:
        check(
            isinstance(self.num_envs, int) and self.num_envs >= 1,
            f"num_envs must be an int >= 1; got {self.num_envs}",
        )
        check(self.split in SPLIT_SEEDS, f"split must be one of {tuple(SPLIT_SEEDS)}; got {self.split!r}")
        check(
            1 <= self.num_scenes <= len(SPLIT_SEEDS.get(self.split, ())),
            f"num_scenes must lie in [1, size of split {self.split!r}]; got {self.num_scenes}",
        )
        check(
            self.scene_order in SCENE_ORDERS,
            f"scene_order must be one of {SCENE_ORDERS}; got {self.scene_order!r}",
        )
        check(self.max_steps >= 1, f"max_steps must be >= 1; got {self.max_steps}")
        check(isinstance(self.mt_kernel, bool), f"mt_kernel must be true or false; got {self.mt_kernel!r}")
        check(self.forward_step > 0, f"forward_step must be > 0 metres; got {self.forward_step}")
        check(
            0 < self.turn_angle_deg < 180, f"turn_angle_deg must lie in (0, 180); got {self.turn_angle_deg}"
        )


@dataclass
class MappingConfig:
    """Semantic mapping: full and local map sizes and the height bands (cells are the houses' resolution)."""

    # F, full map cells per side (paper: 1280 cells x 0.0375 m = 48 m). Not env.house.map_size, the bound the
    # generator keeps houses within (part of the scene cache key), though both default to the paper's 1280:
    # tests map generated houses onto smaller full maps, where the map's border clamps the agent.
    map_size: int = HouseSpec.map_size
    local_size: int = 128  # M, local map cells per side around the agent (paper: 128 = 4.8 m)
    bands: HeightBands = field(default_factory=HeightBands)
    # How a new view of a cell changes its label: last (the newest wins), best_view (the best view so far,
    # by range and incidence), votes (quality-weighted votes for two classes); docs/mapping.md
    fusion: str = DEFAULT_FUSION
    near_range: float = NEAR_RANGE  # metres: views from this close rank by their incidence alone
    # SEA III.D literally (needs completion.enabled): observed cells keep the confidence net's m_conf, and
    # mask_conf gates the paper's M_proj and M_cmplt per goal period (docs/mapping.md, Confidence gate)
    confidence_gate: bool = False

    def __post_init__(self) -> None:
        check(
            isinstance(self.local_size, int) and 1 <= self.local_size <= self.map_size,
            f"need 1 <= local_size <= map_size; got local_size={self.local_size}, map_size={self.map_size}",
        )
        check(self.fusion in FUSION_MODES, f"fusion must be one of {FUSION_MODES}; got {self.fusion!r}")
        check(
            isinstance(self.near_range, int | float) and 0 < self.near_range < float("inf"),
            f"near_range must be a finite number of metres > 0; got {self.near_range!r}",
        )
        check(
            isinstance(self.confidence_gate, bool),
            f"confidence_gate must be true or false; got {self.confidence_gate!r}",
        )


@dataclass
class PlannerConfig:
    """Long-term goal periods and the FMM controller that turns a goal into low-level actions."""

    goal_period: int = PERIOD  # mu, low-level steps per long-term goal (paper: 25; one outer env step)
    # Controller calls between warm re-solves after relevant new obstacles (1 = at once, like a re-solve
    # every step); null = only when the agent is stuck. null: on val (nearest_frontier, 50 episodes) CovP was
    # 71.1 against 71.2 m^2 with 4, for 0.09 instead of 0.22 fmm_distance calls per step (docs/explorers.md).
    replan_interval: Optional[int] = REPLAN_INTERVAL  # noqa: UP045 (OmegaConf reads typing.Optional)
    goal_radius: float = GOAL_RADIUS_M  # metres, radius of the goal set around the chosen goal cell
    reach_radius: float = REACH_RADIUS_M  # metres from the goal set that count as reached

    def __post_init__(self) -> None:
        check(self.goal_period >= 1, f"goal_period must be >= 1; got {self.goal_period}")
        check(
            self.replan_interval is None
            or (isinstance(self.replan_interval, int) and self.replan_interval >= 1),
            f"replan_interval must be null or an int >= 1; got {self.replan_interval}",
        )
        check(
            self.goal_radius > 0 and self.reach_radius > 0,
            f"goal_radius and reach_radius must be > 0 metres; got {self.goal_radius}, {self.reach_radius}",
        )


@dataclass
class CompletionConfig:
    """Local map completion and confidence (SEA III.B) and the confidence-aware full mapper (III.D)."""

    enabled: bool = False  # make_env adds completion, confidence, the full mapper and CovC / ASCC
    checkpoint: str = ""  # .pt file of the completion + confidence nets; "" = the shipped default
    # decoding rule: a predicted cell whose confidence is below this is not written into M_cmplt (0 = all)
    min_confidence: float = 0.0

    def __post_init__(self) -> None:
        check(isinstance(self.enabled, bool), f"enabled must be true or false; got {self.enabled!r}")
        check(
            isinstance(self.min_confidence, (int, float))
            and not isinstance(self.min_confidence, bool)
            and 0.0 <= self.min_confidence <= 1.0,
            f"min_confidence must be a number in [0, 1]; got {self.min_confidence!r}",
        )
        check(
            isinstance(self.checkpoint, str) and (self.checkpoint == "" or self.checkpoint.endswith(".pt")),
            f"checkpoint must be '' (the shipped default) or a path ending in .pt; got {self.checkpoint!r}",
        )


@dataclass
class RewardConfig:
    """SEA's reward per goal period (III.C): ``eta_c dCovP + eta_asc asc_scale dASCC + eta_conf c(goal)``.

    Areas are scaled by ``area_scale`` (reward units per m^2) and the confidence term by ``conf_scale``, so
    that no term dwarfs the others; docs/sac.md gives each term's measured magnitude under random and
    frontier goals. The Table II ablations are overrides: ``reward.eta_c=0``, ``reward.eta_asc=0``,
    ``reward.eta_conf=0``, ``reward.conf_mode=confidence``.
    """

    eta_c: float = 0.6  # weight of the coverage term, dCovP (paper: 0.6)
    eta_asc: float = 0.4  # weight of the accurate-semantic-coverage term, dASCC (paper: 0.4)
    eta_conf: float = 0.4  # weight of the confidence term c(goal) (paper: 0.4)
    asc_scale: float = 2.0  # the paper's doubling of dASCC, explicit
    area_scale: float = 0.25  # reward units per m^2 of dCovP and dASCC (a frontier period adds about 4 m^2)
    # reward units per unit of c(goal) (in [0, 1]; [-1, 1] for gain): 3 lifts r_conf from about 0.06 to 0.2
    # per period, next to r_cover's 0.3-0.5 (measured: docs/sac.md, Scales)
    conf_scale: float = 3.0
    # c(goal) from m_conf over the goal's disk: uncertainty = 1 - conf before the period (the paper's text:
    # seek uncertain areas), confidence = conf before (the literal equation), gain = conf after - before, off
    conf_mode: str = "uncertainty"

    def __post_init__(self) -> None:
        for name in ("eta_c", "eta_asc", "eta_conf", "asc_scale", "area_scale", "conf_scale"):
            value = getattr(self, name)
            check(
                isinstance(value, int | float) and value >= 0 and value == value,
                f"{name} must be a number >= 0; got {value!r}",
            )
        check(self.conf_mode in CONF_MODES, f"conf_mode must be one of {CONF_MODES}; got {self.conf_mode!r}")


@dataclass
class RunConfig:
    """Root of every entry point's config: shared by train, evaluate, bench and viz."""

    seed: int = 0  # one seed, one result: scenes, starts, noise, networks
    device: str = "cpu"  # cpu or cuda (cuda:K also accepted)
    # Motion, renderer, label noise, mapping, controller and FMM sweeps: auto (their compiled CPU kernels on
    # a CPU, torch ops elsewhere), torch (ops only) or kernel. The same numbers either way: a speed switch.
    backend: str = "auto"
    env: EnvConfig = field(default_factory=EnvConfig)
    mapping: MappingConfig = field(default_factory=MappingConfig)
    planner: PlannerConfig = field(default_factory=PlannerConfig)
    completion: CompletionConfig = field(default_factory=CompletionConfig)
    reward: RewardConfig = field(default_factory=RewardConfig)

    def __post_init__(self) -> None:
        check(
            self.device.split(":")[0] in DEVICES, f"device must be 'cpu' or 'cuda[:K]'; got {self.device!r}"
        )
        check(self.seed >= 0, f"seed must be >= 0; got {self.seed}")
        check(self.backend in BACKENDS, f"backend must be one of {BACKENDS}; got {self.backend!r}")
        check(
            self.backend != "kernel" or self.device == "cpu",
            f"backend 'kernel' runs on a CPU only; got device {self.device!r} (use auto or torch)",
        )
        check(
            not self.mapping.confidence_gate or self.completion.enabled,
            "mapping.confidence_gate must be false without completion.enabled (it gates by the completion's "
            "confidence); got true",
        )


ConfigStore.instance().store(name="run_schema", node=RunConfig)


def _check_tree(node: DictConfig, path: str) -> None:
    """Build every dataclass node bottom-up so that an error names the deepest offending key."""
    for key in node:
        child = node._get_node(key)
        if isinstance(child, DictConfig) and OmegaConf.get_type(child) is not dict:
            _check_tree(child, f"{path}.{key}" if path else str(key))
    try:
        OmegaConf.to_object(node)
    except ValueError as err:
        if isinstance(err, ConfigError):
            raise
        raise ConfigError(path, str(err), list(node)) from None


def to_config(cfg: DictConfig | Any) -> Any:
    """Check a composed config and return it as dataclass objects.

    Raises:
        ConfigError: a ValueError in one line, naming the key path, the value and what is allowed.
    """
    if is_dataclass(cfg) and not isinstance(cfg, type):
        return cfg
    _check_tree(cfg, "")
    return OmegaConf.to_object(cfg)
