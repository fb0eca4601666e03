"""The completion recipe: pairs, then the completion net, then the confidence net, then the val report.

SEA III.B trains two ResNet FCNs on pairs of projected and ground-truth local maps: the completion network
(cross entropy of ``m_cmplt`` against ``m_gt``, which only the unseen cells can move:
:func:`~sea_torchrl.models.completion_ops.completion_loss`), then, with it frozen, the confidence network
(binary cross entropy against ``m_acc``, whether each completed unseen cell is right:
:func:`~sea_torchrl.models.completion_ops.confidence_loss`). :func:`run` reads top to bottom::

    collect   ensure_pairs(train), ensure_pairs(val)         reuse cached pairs or roll out explorers
    for phase in (completion, confidence):
        for epoch:
            train_epoch                                      Adam minibatches, checkpoint every K steps
            evaluate                                         val accuracy / AUROC, logged
    report    final_report (completion.report)               completion vs two baselines, AUROC, ECE
              save_completion_checkpoint, metrics.json, report.md

each phase timed (``metrics.json["timings"]``). Minibatches come from the memory-mapped train pairs in the
order of a permutation drawn per epoch from one seeded ``torch.Generator``, which also draws the
augmentation (one of the 8 symmetries of the square per batch; the maps are north-up and the houses
axis-aligned, so a rotated or mirrored pair is as plausible as the original). The networks are built from
``seed`` inside :func:`torch.random.fork_rng`, so the global RNG is left alone.

**Resume.** ``out_dir/state.pt`` holds both networks, both optimisers, the phase, epoch, position in the
epoch, step, the epoch's permutation and the generator's state. It is written atomically every
``checkpoint_every`` steps and at each epoch end; a run started on an ``out_dir`` with a ``state.pt``
continues from it (after checking that the config is the same), truncates the CSV logs to the saved step,
and ends with the same weights, bit for bit on CPU, as a run never interrupted.

Examples:
    >>> cfg = OptimConfig(batch_size=0)
    Traceback (most recent call last):
    ...
    ValueError: batch_size must be an int >= 2 (batch norm needs 2 maps); got 0
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import torch
from tensordict import TensorDictBase
from tqdm import tqdm

from sea_torchrl.completion.baselines import unseen_class_counts
from sea_torchrl.completion.data import DataConfig, ensure_pairs, load_pairs
from sea_torchrl.completion.evaluation import (
    auroc,
    completion_scores,
    expected_calibration_error,
)
from sea_torchrl.completion.report import final_report, finite, markdown, score_pairs, summary
from sea_torchrl.config import RunConfig, check
from sea_torchrl.models.completion_ops import accuracy_target, completion_loss, confidence_loss
from sea_torchrl.models.completion_v2 import V2_PRESETS, V2_SIZE_MULTIPLE, CompletionNetV2, TrunkConfidence
from sea_torchrl.models.resnet_fcn import PRESETS, SIZE_MULTIPLE, CompletionNet, ConfidenceNet
from sea_torchrl.runs import (
    LOGGERS,
    STATE_FILE,
    StopAfter,
    Timings,
    fingerprint,
    load_checkpoint,
    log_scalars,
    make_logger,
    save_checkpoint,
    write_json,
    write_text,
)

#: The two training phases, in order.
PHASES: tuple[str, str] = ("completion", "confidence")
#: Learning-rate schedules within each phase (:func:`learning_rate`).
SCHEDULES: tuple[str, ...] = ("cosine", "constant")
#: The final network pair inside a run folder (with its JSON sidecar).
CHECKPOINT_FILE = "completion.pt"
#: Answers to class imbalance (:func:`~sea_torchrl.models.completion_ops.completion_loss`): plain cross
#: entropy, class-weighted cross entropy, focal loss.
LOSSES: tuple[str, ...] = ("ce", "weighted", "focal")
#: Every preset the recipe can build: v1's ResNet FCN pair, v2's one-trunk net.
ALL_PRESETS: tuple[str, ...] = (*PRESETS, *V2_PRESETS)


@dataclass
class ModelConfig:
    """The two networks (:mod:`sea_torchrl.models.resnet_fcn`)."""

    # unet8 / unet8_wide: v2, one trunk with features at M/8 and a confidence head; default / sscnav: v1 pair
    preset: str = "unet8"
    with_proj: bool = True  # v1: the confidence net also reads the one-hot m_proj (SSCNav's 82 channels)
    # a completion checkpoint (.pt) of this preset whose weights start both nets, to fine-tune (with
    # recipe.optim.completion_epochs=0 only the confidence learns); "" = fresh nets from the seed
    init: str = ""

    def __post_init__(self) -> None:
        check(self.preset in ALL_PRESETS, f"preset must be one of {ALL_PRESETS}; got {self.preset!r}")
        check(isinstance(self.with_proj, bool), f"with_proj must be true or false; got {self.with_proj!r}")
        check(isinstance(self.init, str), f"init must be a checkpoint path or ''; got {self.init!r}")


@dataclass
class OptimConfig:
    """Adam on minibatches of train pairs, completion first, then confidence."""

    batch_size: int = 16  # pairs per minibatch (the last partial batch of an epoch is dropped)
    completion_epochs: int = 2  # passes over the train pairs for the completion net
    confidence_epochs: int = 2  # passes for the confidence net (completion frozen)
    lr: float = 2e-3  # Adam learning rate of the completion net
    confidence_lr: float = 5e-3  # Adam learning rate of the confidence net
    weight_decay: float = 0.0  # Adam L2 weight decay of both nets
    schedule: str = "cosine"  # learning rate over each phase: cosine (from lr down towards 0) or constant
    augment: bool = True  # apply one random symmetry of the square (rotation, mirror) per minibatch
    # train on one random crop x crop window of the maps per minibatch (0 = whole maps): the nets are fully
    # convolutional, a 64-cell crop costs a quarter of a 128-cell map; evaluation always sees whole maps
    crop: int = 0
    loss: str = "focal"  # class imbalance: ce (plain), weighted (class weights), focal (focal loss)
    weight_power: float = 0.5  # weighted: weight (median frequency / frequency)^power, clipped to [0.1, 10]
    focal_gamma: float = 2.0  # focal: the exponent gamma of (1 - p_truth)^gamma

    def __post_init__(self) -> None:
        check(self.loss in LOSSES, f"loss must be one of {LOSSES}; got {self.loss!r}")
        check(
            isinstance(self.crop, int) and self.crop >= 0 and self.crop % V2_SIZE_MULTIPLE == 0,
            f"crop must be 0 or a positive multiple of {V2_SIZE_MULTIPLE} (cells); got {self.crop!r}",
        )
        check(self.weight_power >= 0, f"weight_power must be >= 0; got {self.weight_power!r}")
        check(self.focal_gamma >= 0, f"focal_gamma must be >= 0; got {self.focal_gamma!r}")
        check(
            isinstance(self.batch_size, int) and self.batch_size >= 2,
            f"batch_size must be an int >= 2 (batch norm needs 2 maps); got {self.batch_size!r}",
        )
        for name in ("completion_epochs", "confidence_epochs"):
            value = getattr(self, name)
            check(isinstance(value, int) and value >= 0, f"{name} must be an int >= 0; got {value!r}")
        for name in ("lr", "confidence_lr"):
            value = getattr(self, name)
            check(value > 0, f"{name} must be > 0; got {value!r}")
        check(self.weight_decay >= 0, f"weight_decay must be >= 0; got {self.weight_decay!r}")
        check(self.schedule in SCHEDULES, f"schedule must be one of {SCHEDULES}; got {self.schedule!r}")


@dataclass
class CompletionRecipe:
    """``recipe=completion``: collect pairs if needed, train completion then confidence, report on val."""

    name: str = "completion"  # the recipe's name (= its file recipes/recipe/completion.yaml)
    data: DataConfig = field(default_factory=DataConfig)
    model: ModelConfig = field(default_factory=ModelConfig)
    optim: OptimConfig = field(default_factory=OptimConfig)
    eval_every: int = 1  # epochs between val evaluations while training (0 = only the final report)
    eval_batch_size: int = 32  # pairs per forward pass when evaluating
    checkpoint_every: int = 50  # optimiser steps between resumable checkpoints (also at every epoch end)
    logger: str = "csv"  # torchrl logger: csv, tensorboard, wandb, mlflow, or "" for none
    log_every: int = 10  # optimiser steps between logged training losses
    progress: bool = True  # show tqdm progress bars
    stop_after: int = 0  # stop as if killed after this many steps of this process (tests resume); 0 = never
    export: str = ""  # also save the final pair to this .pt path (e.g. the package's default); "" = no
    # diagnostic: feed the nets the true class on every observed cell (train and val) instead of the noisy
    # label; how much of the gap is input noise (issue 15)
    exact_labels: bool = False
    # also collect the test pairs (data.test_pairs from data.test_scenes houses) and report on them once,
    # in test_report.md and metrics.json's "test": the final figures, never for choosing
    test: bool = False

    def __post_init__(self) -> None:
        check(self.name == "completion", f"name must be 'completion' for this recipe; got {self.name!r}")
        for name in ("eval_every", "stop_after"):
            value = getattr(self, name)
            check(isinstance(value, int) and value >= 0, f"{name} must be an int >= 0; got {value!r}")
        for name in ("eval_batch_size", "checkpoint_every", "log_every"):
            value = getattr(self, name)
            check(isinstance(value, int) and value >= 1, f"{name} must be an int >= 1; got {value!r}")
        check(self.logger in LOGGERS, f"logger must be one of {LOGGERS}; got {self.logger!r}")
        check(
            isinstance(self.exact_labels, bool),
            f"exact_labels must be true or false; got {self.exact_labels!r}",
        )
        check(
            self.export == "" or self.export.endswith(".pt"),
            f"export must be '' or a path ending in .pt; got {self.export!r}",
        )
        check(
            self.data.train_pairs >= self.optim.batch_size,
            f"data.train_pairs must be >= optim.batch_size ({self.optim.batch_size}); "
            f"got {self.data.train_pairs}",
        )

    def check_run(self, cfg: RunConfig) -> None:
        """Checks that involve the rest of the run config (called by ``TrainConfig``)."""
        m = cfg.mapping.local_size
        multiple = V2_SIZE_MULTIPLE if self.model.preset in V2_PRESETS else SIZE_MULTIPLE
        check(
            m % multiple == 0,
            f"mapping.local_size must be a multiple of {multiple} for the {self.model.preset} nets; got {m}",
        )


# ------------------------------------------------------------------------------------------ functional core
def symmetry(maps: tuple[torch.Tensor, ...], rotations: int, mirror: bool) -> tuple[torch.Tensor, ...]:
    """Rotate each (B, M, M) map by ``rotations`` quarter turns, then mirror its columns if ``mirror``.

    Examples:
        >>> m = torch.tensor([[[1, 2], [3, 4]]])
        >>> symmetry((m,), 1, False)[0]
        tensor([[[2, 4],
                 [1, 3]]])
    """
    out = tuple(torch.rot90(m, rotations, dims=(-2, -1)) for m in maps)
    return tuple(m.flip(-1) for m in out) if mirror else out


def random_crop(
    maps: tuple[torch.Tensor, ...], size: int, generator: torch.Generator
) -> tuple[torch.Tensor, ...]:
    """The same random ``size x size`` window of each (B, M, M) map (one corner per minibatch).

    Examples:
        >>> m = torch.arange(16).view(1, 4, 4)
        >>> random_crop((m,), 2, torch.Generator().manual_seed(0))[0].shape
        torch.Size([1, 2, 2])
    """
    m = maps[0].shape[-1]
    r, c = (int(v) for v in torch.randint(m - size + 1, (2,), generator=generator))
    return tuple(x[..., r : r + size, c : c + size] for x in maps)


def draw_symmetry(generator: torch.Generator) -> tuple[int, bool]:
    """One of the 8 symmetries of the square, uniformly: (quarter turns, mirror)."""
    k = int(torch.randint(8, (1,), generator=generator))
    return k % 4, k >= 4


def learning_rate(base: float, step: int, total: int, schedule: str) -> float:
    """The learning rate of a phase's ``step``-th update (0-based) out of ``total``.

    ``cosine``: ``base * (1 + cos(pi * step / total)) / 2``, from ``base`` down towards 0 (Loshchilov and
    Hutter's SGDR without restarts); ``constant``: ``base``. A function of the step alone, so a resumed run
    needs no scheduler state.

    Examples:
        >>> [round(learning_rate(1.0, s, 4, "cosine"), 3) for s in range(4)]
        [1.0, 0.854, 0.5, 0.146]
    """
    if schedule == "constant":
        return base
    return base * 0.5 * (1.0 + math.cos(math.pi * step / max(total, 1)))


def exact_inputs(m_proj: torch.Tensor, truth: torch.Tensor) -> torch.Tensor:
    """The exact-label diagnostic's input: the true class on every observed cell of ``m_proj`` (the noisy
    label kept where the truth is void, so the unseen mask is unchanged).

    Examples:
        >>> u8 = torch.uint8
        >>> exact_inputs(torch.tensor([[[0, 5, 5]]], dtype=u8), torch.tensor([[[2, 3, 0]]], dtype=u8))
        tensor([[[0, 3, 5]]], dtype=torch.uint8)
    """
    return torch.where((m_proj != 0) & (truth != 0), truth, m_proj)


def class_weights(counts: torch.Tensor, power: float) -> torch.Tensor:
    """(C,) float32 weights ``(median present frequency / frequency)^power`` clipped to [0.1, 10]; classes
    absent from ``counts`` get weight 1 (they never appear as a target).

    Args:
        counts: (C,) int64 unseen-cell class counts of the train truth.
        power: 0 gives all ones (plain cross entropy); 0.5 the square root of median-frequency balancing
            (Eigen and Fergus, 2015: power 1).

    Examples:
        >>> class_weights(torch.tensor([100, 25, 0, 4]), 0.5)
        tensor([0.5000, 1.0000, 1.0000, 2.5000])
    """
    present = counts > 0
    freq = counts.double() / counts.sum().clamp(min=1)
    median = freq[present].median() if bool(present.any()) else torch.tensor(1.0, dtype=torch.float64)
    w = torch.where(present, (median / freq.clamp(min=1e-12)) ** power, 1.0)
    return w.clamp(0.1, 10.0).float()


def completion_step(
    completion: torch.nn.Module,
    optimizer: torch.optim.Optimizer,
    m_proj: torch.Tensor,
    truth: torch.Tensor,
    weight: torch.Tensor | None = None,
    gamma: float = 0.0,
) -> float:
    """One Adam step of the completion net on a minibatch; returns the loss (nats per unseen cell).

    Args:
        m_proj, truth: (B, M, M) uint8 on the net's device.
        weight, gamma: :func:`~sea_torchrl.models.completion_ops.completion_loss`'s imbalance options.
    """
    loss = completion_loss(completion(m_proj), m_proj, truth, weight=weight, gamma=gamma)
    optimizer.zero_grad(set_to_none=True)
    loss.backward()
    optimizer.step()
    return float(loss.detach())


def confidence_step(
    completion: CompletionNet,
    confidence: ConfidenceNet,
    optimizer: torch.optim.Optimizer,
    m_proj: torch.Tensor,
    truth: torch.Tensor,
) -> float:
    """One Adam step of the confidence net (completion frozen, in eval mode); returns the loss (nats/cell).

    With a shared trunk (:class:`~sea_torchrl.models.completion_v2.TrunkConfidence`) only the head learns:
    it reads detached trunk features, and the trunk's parameters have ``requires_grad`` off.
    """
    if getattr(confidence, "shares_trunk", False):
        m_pred, logits = completion.forward_joint(m_proj)
    else:
        with torch.no_grad():
            m_pred = completion(m_proj)
        logits = confidence(m_pred, m_proj)
    loss = confidence_loss(logits, accuracy_target(m_pred, truth), m_proj == 0)
    optimizer.zero_grad(set_to_none=True)
    loss.backward()
    optimizer.step()
    return float(loss.detach())


@dataclass
class TrainState:
    """Where a run stands: phase (index into :data:`PHASES`), epoch and position in it, total steps."""

    phase: int = 0
    epoch: int = 0
    position: int = 0  # minibatches of this epoch done
    step: int = 0  # optimiser steps done over the run
    perm: torch.Tensor | None = None  # (P,) int64, this epoch's order; None between epochs
    done: bool = False  # both phases trained
    history: list = field(default_factory=list)  # per evaluated epoch: phase, epoch, step, val metrics


def make_nets(
    model: ModelConfig, seed: int, device: str | torch.device
) -> tuple[CompletionNet, ConfidenceNet]:
    """Both nets, initialised from ``seed`` without touching the global RNG.

    A v2 preset gives a :class:`CompletionNetV2` and its :class:`TrunkConfidence` (no weights of its own).
    """
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        if model.preset in V2_PRESETS:
            completion = CompletionNetV2(model.preset).to(device)
            return completion, TrunkConfidence(completion)
        completion = CompletionNet(model.preset)
        confidence = ConfidenceNet(model.preset, with_proj=model.with_proj)
    return completion.to(device), confidence.to(device)


def start_from(path: str, completion: torch.nn.Module, confidence: torch.nn.Module, preset: str) -> None:
    """Load the weights of the completion checkpoint at ``path`` into the recipe's fresh nets (in place).

    Raises:
        ValueError: one line naming the file: unreadable (the loader's message), or its nets are not those
            of ``preset`` (another architecture or size).
    """
    from sea_torchrl.models.checkpoint import load_completion_checkpoint

    saved_completion, saved_confidence, _ = load_completion_checkpoint(path, fuse=False)
    pairs = [(completion, saved_completion)]
    if not getattr(confidence, "shares_trunk", False):  # a v2 trunk holds its confidence head
        pairs.append((confidence, saved_confidence))
    for net, saved in pairs:
        try:
            if type(net) is not type(saved):
                raise RuntimeError(f"a {type(saved).__name__}, not a {type(net).__name__}")
            net.load_state_dict(saved.state_dict())
        except RuntimeError as err:
            raise ValueError(f"recipe.model.init: {path} does not hold nets of preset {preset!r} "
                             f"({str(err).splitlines()[0]})") from None


def trainable(
    completion: torch.nn.Module, confidence: torch.nn.Module, phase: str
) -> list[torch.nn.Parameter]:
    """The parameters a phase's optimiser moves (a shared trunk's head only in the confidence phase)."""
    if getattr(confidence, "shares_trunk", False):
        return completion.trunk_parameters() if phase == "completion" else list(completion.conf.parameters())
    return list((completion if phase == "completion" else confidence).parameters())


def save_state(
    path: Path,
    state: TrainState,
    nets: dict[str, torch.nn.Module],
    optimizers: dict[str, torch.optim.Optimizer],
    generator: torch.Generator,
    fingerprint: str,
) -> None:
    """Write the resumable state atomically (:func:`~sea_torchrl.runs.save_checkpoint`)."""
    payload = {
        "state": {k: v for k, v in asdict(state).items() if k != "perm"},
        "perm": state.perm,
        "generator": generator.get_state(),
        "nets": {k: n.state_dict() for k, n in nets.items()},
        "optimizers": {k: o.state_dict() for k, o in optimizers.items()},
    }
    save_checkpoint(path, payload, fingerprint)


def load_state(
    path: Path,
    nets: dict[str, torch.nn.Module],
    optimizers: dict[str, torch.optim.Optimizer],
    generator: torch.Generator,
    fingerprint: str,
) -> TrainState:
    """Restore what :func:`save_state` wrote into ``nets``, ``optimizers`` and ``generator``.

    Raises:
        ValueError: the file is unreadable, or was written by a run of another config (naming the keys).
    """
    payload = load_checkpoint(path, fingerprint)
    for k, n in nets.items():
        n.load_state_dict(payload["nets"][k])
    for k, o in optimizers.items():
        o.load_state_dict(payload["optimizers"][k])
    generator.set_state(payload["generator"])
    return TrainState(**payload["state"], perm=payload["perm"])


#: Config keys of this recipe that change how a run is watched or stored, not what it computes (ignored
#: when resuming; :data:`~sea_torchrl.runs.RUN_LOCATION_KEYS` are ignored too).
NON_RESULT_KEYS = (
    "recipe.eval_batch_size",
    "recipe.data.cache_dir",
    "recipe.export",
    "completion.enabled",  # the pipeline's use of a checkpoint: collection turns it off, training ignores it
    "completion.checkpoint",
    "completion.min_confidence",
    "recipe.test",  # the test report reads the trained nets; it changes nothing they learn
)


# ----------------------------------------------------------------------------------------------- training
@dataclass
class Trainer:
    """What :func:`train_epoch` needs: the nets, optimisers, generator, data, and where to save."""

    nets: dict[str, torch.nn.Module]
    optimizers: dict[str, torch.optim.Optimizer]
    generator: torch.Generator
    train: TensorDictBase
    recipe: CompletionRecipe
    device: str
    state_path: Path
    fingerprint: str
    logger: Any = None
    bar: Any = None
    stop: StopAfter | None = None
    weight: torch.Tensor | None = None  # class weights of the weighted loss, None otherwise

    def save(self, state: TrainState) -> None:
        save_state(self.state_path, state, self.nets, self.optimizers, self.generator, self.fingerprint)


def train_epoch(t: Trainer, state: TrainState) -> list[float]:
    """Finish the current epoch of the current phase from ``state.position``; returns the step losses.

    Checkpoints every ``checkpoint_every`` steps within the epoch; at its end ``state`` points at the next
    epoch and the caller saves it (after evaluating). ``stop_after`` raises
    :class:`~sea_torchrl.runs.TrainingInterrupted` after a step, saving nothing more.
    """
    r = t.recipe
    phase, b = PHASES[state.phase], r.optim.batch_size
    pairs = t.train.batch_size[0]
    steps = pairs // b
    epochs = (r.optim.completion_epochs, r.optim.confidence_epochs)[state.phase]
    base = r.optim.lr if phase == "completion" else r.optim.confidence_lr
    optimizer = t.optimizers[phase]
    if state.perm is None:
        state.perm = torch.randperm(pairs, generator=t.generator)
    completion, confidence = t.nets["completion"], t.nets["confidence"]
    shared = getattr(confidence, "shares_trunk", False)
    if phase == "completion":
        completion.train().requires_grad_(True)
    else:
        completion.eval().requires_grad_(False)
        confidence.train()
        if shared:
            completion.conf.requires_grad_(True)
    losses, window = [], []
    for i in range(state.position, steps):
        batch = t.train[state.perm[i * b : (i + 1) * b]]
        maps = tuple(batch.get(k).to(t.device) for k in ("m_proj", "truth"))
        if r.exact_labels:
            maps = (exact_inputs(*maps), maps[1])
        if r.optim.augment:
            maps = symmetry(maps, *draw_symmetry(t.generator))
        if r.optim.crop and r.optim.crop < maps[0].shape[-1]:
            maps = random_crop(maps, r.optim.crop, t.generator)
        m_proj, truth = (m.contiguous() for m in maps)
        lr = learning_rate(base, state.epoch * steps + i, epochs * steps, r.optim.schedule)
        for group in optimizer.param_groups:
            group["lr"] = lr
        if phase == "completion":
            gamma = r.optim.focal_gamma if r.optim.loss == "focal" else 0.0
            loss = completion_step(completion, optimizer, m_proj, truth, t.weight, gamma)
        else:
            loss = confidence_step(completion, confidence, optimizer, m_proj, truth)
        state.position, state.step = i + 1, state.step + 1
        losses.append(loss)
        window.append(loss)
        if state.step % r.log_every == 0:
            values = {f"train/{phase}_loss": sum(window) / len(window), f"train/{phase}_lr": lr}
            log_scalars(t.logger, values, state.step)
            window = []
        if t.bar is not None:
            t.bar.update()
            t.bar.set_postfix_str(f"{phase} loss {loss:.3f}")
        if state.position < steps and state.step % r.checkpoint_every == 0:
            t.save(state)
        if t.stop is not None:
            t.stop.step()
    state.epoch, state.position, state.perm = state.epoch + 1, 0, None
    return losses


def evaluate(t: Trainer, val: TensorDictBase, phase: str, step: int) -> dict[str, float]:
    """Val metrics while training: completion accuracy and loss; in the confidence phase AUROC and ECE too."""
    confidence = t.nets["confidence"] if phase == "confidence" else None
    s = score_pairs(
        t.nets["completion"], confidence, val, batch_size=t.recipe.eval_batch_size, device=t.device,
        exact_labels=t.recipe.exact_labels,
    )
    cm = s["cm"]["completion"]
    out = {"val/completion_accuracy": completion_scores(cm)["accuracy"], "val/completion_loss": s["loss"]}
    if confidence is not None:
        out.update(
            {
                "val/confidence_auroc": auroc(s["conf"], s["correct"]),
                "val/confidence_ece": expected_calibration_error(s["conf"], s["correct"]),
                "val/confidence_loss": s["confidence_loss"],
            }
        )
    log_scalars(t.logger, out, step)
    return out


def run(cfg: RunConfig, recipe: CompletionRecipe, out_dir: str | Path) -> dict[str, Any]:
    """The whole recipe (module docstring): returns the final metrics, also in ``out_dir/metrics.json``.

    Args:
        cfg: the checked run config (seed, device, env incl. noise, mapping, planner).
        recipe: the completion recipe's settings.
        out_dir: the run folder; a ``state.pt`` there is resumed.

    Raises:
        TrainingInterrupted: ``recipe.stop_after`` was reached.
        ValueError: ``state.pt`` belongs to a run of another config.
    """
    recipe.check_run(cfg)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    timings = Timings()
    r = recipe
    with timings("collect"):
        train_paths = [
            ensure_pairs(cfg, r.data, "train", progress=r.progress, shard=k)
            for k in range(r.data.train_shards)
        ]
        val_path = ensure_pairs(cfg, r.data, "val", progress=r.progress)
    shards = [load_pairs(p) for p in train_paths]
    train_path, train_meta = train_paths[0], shards[0][1]
    if len(shards) == 1:
        train = shards[0][0].select("m_proj", "truth", "unseen")
    else:  # in memory: 3 bytes per cell, 50 kB per 128 x 128 pair
        train = torch.cat([s.select("m_proj", "truth", "unseen").to_tensordict() for s, _ in shards], 0)
        parts = [{"path": str(p), **m} for p, (_, m) in zip(train_paths, shards, strict=True)]
        train_meta = {**train_meta, "pairs": train.batch_size[0], "shards": parts}
    val, val_meta = load_pairs(val_path)
    completion, confidence = make_nets(r.model, cfg.seed, cfg.device)
    if r.model.init:
        start_from(r.model.init, completion, confidence, r.model.preset)
    nets = {"completion": completion, "confidence": confidence}
    optimizers = {
        "completion": torch.optim.Adam(
            trainable(completion, confidence, "completion"), lr=r.optim.lr, weight_decay=r.optim.weight_decay
        ),
        "confidence": torch.optim.Adam(
            trainable(completion, confidence, "confidence"),
            lr=r.optim.confidence_lr,
            weight_decay=r.optim.weight_decay,
        ),
    }
    class_counts = unseen_class_counts(train)
    weight = None
    if r.optim.loss == "weighted":
        weight = class_weights(class_counts, r.optim.weight_power).to(cfg.device)
    generator = torch.Generator().manual_seed(cfg.seed)
    config = {**asdict(cfg), "recipe": asdict(r), "out_dir": str(out)}
    state_path, fp = out / STATE_FILE, fingerprint(config, NON_RESULT_KEYS)
    resumed = state_path.exists()
    state = load_state(state_path, nets, optimizers, generator, fp) if resumed else TrainState()
    logger = make_logger(r.logger, out, r.name, state.step if resumed else None)
    epochs = (r.optim.completion_epochs, r.optim.confidence_epochs)
    total = sum(epochs) * (train.batch_size[0] // r.optim.batch_size)
    bar = tqdm(total=total, initial=state.step, desc="train", unit="step", disable=not r.progress)
    stop = StopAfter(r.stop_after)
    t = Trainer(nets, optimizers, generator, train, r, cfg.device, state_path, fp, logger, bar, stop, weight)
    try:
        while not state.done:
            if state.epoch >= epochs[state.phase]:
                state.phase, state.epoch = state.phase + 1, 0
                state.done = state.phase >= len(PHASES)
                t.save(state)
                continue
            phase, epoch = PHASES[state.phase], state.epoch
            with timings(f"train_epoch_{phase}"):
                losses = train_epoch(t, state)
            if r.eval_every and (epoch + 1) % r.eval_every == 0:
                with timings("evaluate"):
                    metrics = evaluate(t, val, phase, state.step)
                loss = sum(losses) / max(len(losses), 1)
                entry = {"phase": phase, "epoch": epoch, "step": state.step, **metrics, "train_loss": loss}
                state.history.append(finite(entry))
            with timings("checkpoint"):
                t.save(state)
    finally:
        bar.close()
    with timings("report"):
        scored = score_pairs(
            completion,
            confidence,
            val,
            batch_size=r.eval_batch_size,
            device=cfg.device,
            class_counts=class_counts,
            baselines=True,
            progress=r.progress,
            exact_labels=r.exact_labels,
        )
        report = final_report(scored, class_counts, cfg.env.house.resolution)
    with timings("log"):
        headline = summary(report)
        log_scalars(
            logger,
            {
                f"final/{k}_{p}": v
                for k, d in headline.items()
                if isinstance(d, dict) and k != "bootstrap"
                for p, v in d.items()
            },
            state.step,
        )
        log_scalars(
            logger,
            {
                "final/confidence_auroc": headline["confidence_auroc"],
                "final/confidence_ece": headline["confidence_ece"],
            },
            state.step,
        )
        data = {"train": {"path": str(train_path), **train_meta}, "val": {"path": str(val_path), **val_meta}}
        meta = {
            "recipe": r.name,
            "seed": cfg.seed,
            "steps": state.step,
            "data": data,
            "metrics": headline,
            "config": finite(config),
        }
        from sea_torchrl.models.checkpoint import save_completion_checkpoint

        for path in (out / CHECKPOINT_FILE, *([Path(r.export)] if r.export else [])):
            save_completion_checkpoint(path, completion, confidence, finite(meta))
    result = {
        "recipe": r.name,
        "seed": cfg.seed,
        "steps": state.step,
        "checkpoint": str(out / CHECKPOINT_FILE),
        "data": {k: {"path": v["path"], "pairs": v["pairs"]} for k, v in data.items()},
        "summary": headline,
        "val": report,
        "history": state.history,
        "timings": timings.summary(),
    }
    write_json(out / "metrics.json", result)
    write_text(out / "report.md", markdown(report, title=f"recipe={r.name} seed={cfg.seed}: {out}",
                                           timings=result["timings"]))
    from sea_torchrl.completion.plots import report_png

    houses = report["bootstrap"]["houses"] if report.get("bootstrap") else val_meta["num_scenes"]
    title = f"val: {val_meta['pairs']} pairs, {houses} houses: {out.name}"
    report_png(report, out / "reliability.png", title)
    if r.test:
        result["test"] = score_test_split(cfg, r, completion, confidence, class_counts, out)
        write_json(out / "metrics.json", result)
    return result


def score_test_split(
    cfg: RunConfig,
    recipe: CompletionRecipe,
    completion: torch.nn.Module,
    confidence: torch.nn.Module,
    class_counts: torch.Tensor,
    out: Path,
) -> dict[str, Any]:
    """Score the trained pair once on the test pairs (collected if needed): ``out/test_report.md``."""
    path = ensure_pairs(cfg, recipe.data, "test", progress=recipe.progress)
    test, meta = load_pairs(path)
    scored = score_pairs(
        completion, confidence, test, batch_size=recipe.eval_batch_size, device=cfg.device,
        class_counts=class_counts, baselines=True, progress=recipe.progress, exact_labels=recipe.exact_labels,
    )
    report = final_report(scored, class_counts, cfg.env.house.resolution)
    title = f"TEST pairs ({meta['pairs']} from {meta['num_scenes']} test houses), recipe={recipe.name}: {out}"
    write_text(out / "test_report.md", markdown(report, title=title, timings={}))
    from sea_torchrl.completion.plots import report_png

    title = f"TEST: {meta['pairs']} pairs, {meta['num_scenes']} houses"
    report_png(report, out / "test_reliability.png", title)
    return {"path": str(path), "pairs": meta["pairs"], "summary": summary(report), "report": report}
