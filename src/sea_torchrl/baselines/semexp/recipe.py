"""``recipe=semexp``: the structured config of the SemExp-style baseline (``recipes/recipe/semexp.yaml``).

Every hyperparameter is declared once here, with a one-line doc and a check; where SemExp (Chaplot et al.,
2020, ``arguments.py`` of devendrachaplot/Object-Goal-Navigation) has one, its value is the default and the
comment says so. ``python -m sea_torchrl.train recipe=semexp recipe.optim.lr=1e-4`` overrides one.

Examples:
    >>> SemExpRecipe(total_frames=90, rollout=20)
    Traceback (most recent call last):
    ...
    ValueError: total_frames (90) must be a multiple of env.num_envs x rollout (1 x 20 in the recipe alone)
"""

from __future__ import annotations

from dataclasses import dataclass, field

from sea_torchrl.config import RunConfig, check
from sea_torchrl.runs import LOGGERS


def _ints(owner: object, *names: str, minimum: int = 1) -> None:
    for name in names:
        value = getattr(owner, name)
        check(isinstance(value, int) and value >= minimum,
              f"{name} must be an int >= {minimum}; got {value!r}")


@dataclass
class SemExpPolicyConfig:
    """The global policy's input grid and width (:mod:`sea_torchrl.baselines.semexp.networks`)."""

    # G: side of every input channel; divides mapping.map_size and mapping.local_size, and by 16 (four
    # 2x max-pools). SemExp's is 240 (its local map); 64 keeps a CPU update cheap (docs/baselines.md)
    grid: int = 64
    hidden: int = 256  # SemExp: global_hidden_size 256

    def __post_init__(self) -> None:
        _ints(self, "grid", "hidden")
        check(self.grid % 16 == 0, f"grid must be a multiple of 16 (four 2x max-pools); got {self.grid}")


@dataclass
class PPOConfig:
    """ClipPPOLoss, GAE and Adam: SemExp's values (its PPO is ikostrikov's pytorch-a2c-ppo-acktr)."""

    lr: float = 2.5e-5  # SemExp: lr 2.5e-5
    eps: float = 1e-5  # Adam epsilon (SemExp: eps 1e-5)
    gamma: float = 0.99  # discount per goal period (SemExp: gamma 0.99)
    lmbda: float = 0.95  # GAE lambda (SemExp: tau 0.95, with use_gae)
    clip: float = 0.2  # PPO clip epsilon, also of the value (SemExp: clip_param 0.2, clipped value loss)
    epochs: int = 4  # passes over each rollout (SemExp: ppo_epoch 4)
    minibatches: int = 2  # minibatches per pass (SemExp: num_processes // 2 of its rollout)
    entropy_coeff: float = 0.001  # SemExp: entropy_coef 0.001
    critic_coeff: float = 0.5  # SemExp: value_loss_coef 0.5
    max_grad_norm: float = 0.5  # SemExp: max_grad_norm 0.5

    def __post_init__(self) -> None:
        _ints(self, "epochs", "minibatches")
        for name in ("lr", "eps", "clip"):
            check(getattr(self, name) > 0, f"{name} must be > 0; got {getattr(self, name)!r}")
        for name in ("gamma", "lmbda"):
            check(0 < getattr(self, name) <= 1, f"{name} must lie in (0, 1]; got {getattr(self, name)!r}")
        for name in ("entropy_coeff", "critic_coeff", "max_grad_norm"):
            check(getattr(self, name) >= 0, f"{name} must be >= 0; got {getattr(self, name)!r}")


@dataclass
class SemExpRecipe:
    """``recipe=semexp``: PPO of the SemExp-style global policy on the explored-area reward, then val."""

    name: str = "semexp"  # the recipe's file name under recipes/recipe/
    total_frames: int = 320  # outer decisions (goal periods) collected over all envs
    # decisions per env per PPO rollout (SemExp: num_global_steps 20, one episode of 20 goal periods)
    rollout: int = 20
    area_coeff: float = 0.02  # reward units per m^2 of newly explored area (SemExp: intrinsic_rew_coeff 0.02)
    checkpoint_every: int = 1  # rollouts between state.pt checkpoints (also at the end)
    eval_episodes: int = 6  # val episodes of the final evaluation
    logger: str = "csv"  # torchrl logger: csv, tensorboard, wandb, mlflow, or "" for none
    log_every: int = 1  # rollouts between logged losses (episodes are always logged)
    progress: bool = True  # tqdm bar
    stop_after: int = 0  # stop as if killed after this many decisions of this process (tests); 0 = never
    policy: SemExpPolicyConfig = field(default_factory=SemExpPolicyConfig)
    optim: PPOConfig = field(default_factory=PPOConfig)

    #: The recipe's name, which ``name`` must be (a subclass, such as ``recipe=impact``, has its own).
    RECIPE = "semexp"

    def __post_init__(self) -> None:
        check(self.name == self.RECIPE, f"name must be {self.RECIPE!r}; got {self.name!r}")
        _ints(self, "total_frames", "rollout", "checkpoint_every", "eval_episodes", "log_every")
        _ints(self, "stop_after", minimum=0)
        check(self.area_coeff > 0, f"area_coeff must be > 0; got {self.area_coeff!r}")
        check(self.logger in LOGGERS, f"logger must be one of {LOGGERS}; got {self.logger!r}")
        check(
            self.total_frames % self.rollout == 0,
            f"total_frames ({self.total_frames}) must be a multiple of env.num_envs x rollout "
            f"(1 x {self.rollout} in the recipe alone)",
        )

    def check_run(self, cfg: RunConfig) -> None:
        """Checks that involve the rest of the run config (called by ``TrainConfig``)."""
        n, g = cfg.env.num_envs, self.policy.grid
        check(
            self.total_frames % (n * self.rollout) == 0,
            f"recipe.total_frames ({self.total_frames}) must be a multiple of env.num_envs x recipe.rollout "
            f"({n} x {self.rollout})",
        )
        check(
            cfg.mapping.map_size % g == 0 and cfg.mapping.local_size % g == 0,
            f"recipe.policy.grid ({g}) must divide mapping.map_size ({cfg.mapping.map_size}) and "
            f"mapping.local_size ({cfg.mapping.local_size})",
        )
        check(
            (n * self.rollout) % self.optim.minibatches == 0,
            f"recipe.optim.minibatches ({self.optim.minibatches}) must divide a rollout's decisions "
            f"(env.num_envs x recipe.rollout = {n * self.rollout})",
        )

    def frames_per_batch(self, num_envs: int) -> int:
        """Decisions per rollout: every env's ``rollout`` decisions."""
        return num_envs * self.rollout
