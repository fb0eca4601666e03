"""``recipe=sac``: the structured config of SEA's SAC training (``recipes/recipe/sac.yaml``, ``sac_hour``).

Every hyperparameter is declared once here with a one-line doc and a check; ``python -m sea_torchrl.train
recipe=sac recipe.optim.lr=1e-4`` overrides one. The reward's weights are not here: they are the env's
(``reward.*``, :class:`~sea_torchrl.config.RewardConfig`), since ``evaluate`` and the gymnasium face
compute the same reward.

Examples:
    >>> SACRecipe(total_frames=100, frames_per_batch=16)
    Traceback (most recent call last):
    ...
    ValueError: total_frames (100) must be a multiple of frames_per_batch (16)
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Optional

from sea_torchrl.config import DEVICES, RunConfig, check
from sea_torchrl.runs import LOGGERS

#: The explorers ``eval_baselines`` may name (``evaluate``'s policies without learning).
EXPLORERS: tuple[str, ...] = ("random", "nearest_frontier", "utility_frontier")


def _positive_int(owner: object, *names: str, minimum: int = 1) -> None:
    for name in names:
        value = getattr(owner, name)
        check(
            isinstance(value, int) and value >= minimum, f"{name} must be an int >= {minimum}; got {value!r}"
        )


@dataclass
class PolicyConfig:
    """The actor's and critics' inputs and width (:mod:`sea_torchrl.sac.networks`)."""

    use_cmplt: bool = True  # m_cmplt is an input (Table II "w/o m_cmplt": false)
    use_conf: bool = True  # m_conf is an input (Table II "w/o m_conf": false)
    block: int = 8  # cells per side of a pooled block: 128 x 128 maps -> 16 x 16 class fractions
    hidden: int = 256  # width of each encoder's output layer

    def __post_init__(self) -> None:
        for name in ("use_cmplt", "use_conf"):
            check(
                isinstance(getattr(self, name), bool),
                f"{name} must be true or false; got {getattr(self, name)!r}",
            )
        _positive_int(self, "block", "hidden")


@dataclass
class OptimConfig:
    """SACLoss, Adam and the target networks (TorchRL's sota SAC defaults unless said)."""

    lr: float = 3e-4  # Adam learning rate of actor, critics and temperature
    batch_size: int = 64  # transitions per update
    utd: float = 0.5  # updates per collected decision, once the random warm-up is over
    gamma: float = 0.95  # discount per goal period (an episode is 20 periods: horizon about one episode)
    tau: float = 0.005  # SoftUpdate rate of the target critics (eps = 1 - tau)
    # Initial temperature (learned; target entropy "auto" = -2 for the 2-D goal). Not sota SAC's 1.0: a
    # period's reward is about 0.5-1 (docs/sac.md), so at 1.0 the entropy bonus matched the reward, and
    # 192 updates moved alpha only to 0.945 (the default run before this change).
    alpha_init: float = 0.1
    weight_decay: float = 0.0  # Adam L2 weight decay
    max_grad_norm: float = 10.0  # gradient norm clip per update (0 = none)

    def __post_init__(self) -> None:
        _positive_int(self, "batch_size")
        for name in ("lr", "alpha_init", "utd"):
            check(getattr(self, name) > 0, f"{name} must be > 0; got {getattr(self, name)!r}")
        check(0 < self.gamma < 1, f"gamma must lie in (0, 1); got {self.gamma!r}")
        check(0 < self.tau <= 1, f"tau must lie in (0, 1]; got {self.tau!r}")
        for name in ("weight_decay", "max_grad_norm"):
            check(getattr(self, name) >= 0, f"{name} must be >= 0; got {getattr(self, name)!r}")


@dataclass
class ReplayConfig:
    """The replay buffer (:mod:`sea_torchrl.sac.buffer`): memmap files in ``out_dir/buffer``."""

    capacity: int = 0  # transitions kept; 0 = total_frames (nothing is ever overwritten)
    prb: bool = False  # prioritized replay: refused (torchrl's compiled extension does not load here)

    def __post_init__(self) -> None:
        _positive_int(self, "capacity", minimum=0)
        check(
            self.prb is False,
            "prb must be false: prioritized replay needs torchrl's compiled extension, which does not load "
            "with this torch (SumSegmentTreeFp32 is not available)",
        )


#: Where ``recipe.collector.workers`` run: worker processes on this machine, or Ray actors.
COLLECTOR_BACKENDS: tuple[str, ...] = ("local", "ray")


@dataclass
class CollectorConfig:
    """Who collects (:mod:`sea_torchrl.sac.collectors`, docs/scaling.md): one TorchRL ``Collector`` in this
    process (``workers=1``), or ``workers`` of them in worker processes or Ray actors, each stepping its own
    ``env.num_envs`` envs; the learner, the replay buffer and the logger stay in this process."""

    workers: int = 1  # collector workers; 1 = today's single Collector in this process, no worker at all
    # workers > 1: true = MultiSyncCollector (a batch holds frames_per_batch / workers decisions of every
    # worker), false = MultiAsyncCollector (a batch is one worker's frames_per_batch, first come first served)
    sync: bool = True
    backend: str = "local"  # local (spawned worker processes here) or ray (Ray actors; pip install .[ray])
    # backend=ray: null starts a local Ray instance; auto or HOST:PORT joins a running cluster (ray start)
    ray_address: Optional[str] = None  # noqa: UP045 (OmegaConf reads typing.Optional)
    cpus_per_worker: int = 1  # cores per worker: its torch and numba threads, and its Ray num_cpus

    def __post_init__(self) -> None:
        _positive_int(self, "workers", "cpus_per_worker")
        check(isinstance(self.sync, bool), f"sync must be true or false; got {self.sync!r}")
        check(
            self.backend in COLLECTOR_BACKENDS,
            f"backend must be one of {COLLECTOR_BACKENDS}; got {self.backend!r}",
        )
        check(
            self.ray_address is None or (isinstance(self.ray_address, str) and self.ray_address != ""),
            f"ray_address must be null, auto or HOST:PORT; got {self.ray_address!r}",
        )
        check(
            self.ray_address is None or self.backend == "ray",
            f"ray_address must be null unless backend is ray; got {self.ray_address!r}",
        )


@dataclass
class SACRecipe:
    """``recipe=sac``: collect goal periods with TorchRL's Collector, learn with SACLoss, evaluate on val."""

    name: str = "sac"  # the recipe's file name under recipes/recipe/ (sac or sac_hour)
    total_frames: int = 480  # outer decisions (goal periods) collected over all envs
    frames_per_batch: int = 16  # decisions per collector batch (a multiple of env.num_envs)
    init_random_frames: int = 96  # decisions of uniformly random goals before the policy acts
    checkpoint_every: int = 160  # decisions between state.pt checkpoints (also at the end)
    eval_episodes: int = 6  # val episodes for the final evaluation of sac and of the baselines
    # explorers evaluated on the same val episodes, each compared with sac paired by episode (house, start)
    eval_baselines: list[str] = field(default_factory=lambda: ["random"])
    log_every: int = 1  # collector batches between logged losses
    logger: str = "csv"  # torchrl logger: csv, tensorboard, wandb, mlflow, or "" for none
    progress: bool = True  # tqdm bars
    stop_after: int = 0  # stop as if killed after this many decisions of this process (tests); 0 = never
    # the learner's device (networks, SACLoss, sampled batches); the envs and the collecting policy stay on
    # the run's ``device`` (cuda here with device=cpu: a GPU learner fed by CPU collectors)
    device: str = "cpu"
    collector: CollectorConfig = field(default_factory=CollectorConfig)
    policy: PolicyConfig = field(default_factory=PolicyConfig)
    optim: OptimConfig = field(default_factory=OptimConfig)
    replay: ReplayConfig = field(default_factory=ReplayConfig)

    def __post_init__(self) -> None:
        check(self.name in ("sac", "sac_hour"), f"name must be 'sac' or 'sac_hour'; got {self.name!r}")
        _positive_int(
            self, "total_frames", "frames_per_batch", "checkpoint_every", "eval_episodes", "log_every"
        )
        _positive_int(self, "init_random_frames", "stop_after", minimum=0)
        check(
            isinstance(self.device, str) and self.device.split(":")[0] in DEVICES,
            f"device must be 'cpu' or 'cuda[:K]'; got {self.device!r}",
        )
        check(self.logger in LOGGERS, f"logger must be one of {LOGGERS}; got {self.logger!r}")
        check(
            "random" in self.eval_baselines and set(self.eval_baselines) <= set(EXPLORERS),
            f"eval_baselines must include 'random' and name only {EXPLORERS}; got {self.eval_baselines}",
        )
        for name in ("total_frames", "init_random_frames", "checkpoint_every"):
            value = getattr(self, name)
            check(
                value % self.frames_per_batch == 0,
                f"{name} ({value}) must be a multiple of frames_per_batch ({self.frames_per_batch})",
            )
        check(
            self.init_random_frames < self.total_frames,
            f"init_random_frames ({self.init_random_frames}) must be < total_frames ({self.total_frames})",
        )

    def check_run(self, cfg: RunConfig) -> None:
        """Checks that involve the rest of the run config (called by ``TrainConfig``)."""
        n = cfg.env.num_envs
        check(
            self.frames_per_batch % n == 0,
            f"recipe.frames_per_batch ({self.frames_per_batch}) must be a multiple of env.num_envs ({n})",
        )
        k = self.collector.workers
        check(
            not (k > 1 and self.collector.sync) or self.frames_per_batch % (k * n) == 0,
            f"recipe.frames_per_batch ({self.frames_per_batch}) must be a multiple of "
            f"recipe.collector.workers x env.num_envs ({k} x {n}: each worker's share of a sync batch)",
        )
        check(
            cfg.completion.enabled or not (self.policy.use_cmplt or self.policy.use_conf),
            "recipe.policy.use_cmplt / use_conf need completion.enabled=true (the sac recipes turn it on)",
        )
        check(
            cfg.mapping.local_size % (4 * self.policy.block) == 0,
            f"mapping.local_size ({cfg.mapping.local_size}) must be a multiple of 4 x recipe.policy.block "
            f"({self.policy.block})",
        )

    @property
    def capacity(self) -> int:
        """Transitions the replay buffer keeps."""
        return self.replay.capacity or self.total_frames
