"""``recipe=impact``: the SemExp-style global policy and PPO of ``recipe=semexp``, rewarded by impact
(``recipes/recipe/impact.yaml``).

Every field of ``recipe=semexp`` applies (the policy, PPO, the rollout, the budget); ``recipe.impact.*``
adds the impact reward's. ``python -m sea_torchrl.train recipe=impact recipe.impact.coeff=0.05`` overrides
one.

Examples:
    >>> ImpactRecipe().impact.cell_size
    0.25
    >>> ImpactConfig(frame=30)
    Traceback (most recent call last):
    ...
    ValueError: impact.frame must be a multiple of 4 dividing the camera image (32 for 128 x 128); got 30
"""

from __future__ import annotations

from dataclasses import dataclass, field

from sea_torchrl.baselines.semexp.recipe import SemExpRecipe
from sea_torchrl.config import RunConfig, check


@dataclass
class ImpactConfig:
    """The impact reward and the training of its feature (:mod:`sea_torchrl.baselines.impact`)."""

    # reward units per unit of impact: a goal period's impact is about 5-20 (25 steps of about 1 / sqrt(N)),
    # so 0.01 gives rewards of the size of SemExp's 0.02 per m^2 (not the paper's: it used no FMM periods)
    coeff: float = 0.01
    cell_size: float = 0.25  # side of the visit-count cells, metres (Bigazzi et al.: the 25 cm grid count)
    frame: int = 32  # the depth frame phi reads is average-pooled to frame x frame
    features: int = 64  # size of phi
    lr: float = 1e-3  # Adam learning rate of phi and its inverse / forward heads
    batch_size: int = 256  # transitions per dynamics step; each rollout's transitions are used once
    forward_coeff: float = 1.0  # weight of the forward loss against the inverse loss

    def __post_init__(self) -> None:
        check(isinstance(self.frame, int) and self.frame >= 4 and self.frame % 4 == 0,
              f"impact.frame must be a multiple of 4 dividing the camera image (32 for 128 x 128); "
              f"got {self.frame!r}")
        for name in ("features", "batch_size"):
            value = getattr(self, name)
            check(isinstance(value, int) and value >= 1, f"impact.{name} must be an int >= 1; got {value!r}")
        for name in ("coeff", "cell_size", "lr"):
            check(getattr(self, name) > 0, f"impact.{name} must be > 0; got {getattr(self, name)!r}")
        check(self.forward_coeff >= 0, f"impact.forward_coeff must be >= 0; got {self.forward_coeff!r}")


@dataclass
class ImpactRecipe(SemExpRecipe):
    """``recipe=impact``: PPO of the SemExp-style global policy on the impact reward, then val."""

    RECIPE = "impact"

    name: str = "impact"
    impact: ImpactConfig = field(default_factory=ImpactConfig)

    def check_run(self, cfg: RunConfig) -> None:
        super().check_run(cfg)
        cam, frame = cfg.env.camera, self.impact.frame
        check(cam.image_height % frame == 0 and cam.image_width % frame == 0,
              f"recipe.impact.frame ({frame}) must divide the camera image "
              f"({cam.image_height} x {cam.image_width})")
