"""Completion training pairs: explorers roll out on a split, storing ``(m_proj, truth, unseen)`` per period.

SEA trains its completion and confidence networks on pairs of a projected local map and the ground truth
under it (paper IV.A: SSCNav's set of 52.3k pairs). :func:`collect_pairs` makes such pairs in the simulator:
it runs :func:`~sea_torchrl.envs.make_env` on the houses of one split, each env and episode explored either
by :class:`~sea_torchrl.planning.frontier.NearestFrontier` or by
:class:`~sea_torchrl.planning.frontier.RandomGoal` (a seeded draw, recorded), and after every goal period
(and, optionally, at the reset observation) stores one pair per env:

=================  ==============  ===================================================================
key                per pair        meaning
=================  ==============  ===================================================================
``m_proj``         (M, M) uint8    the local projected crop the policy sees, 0 = unseen
``truth``          (M, M) uint8    ground truth at the same window; exterior and off-map cells are
                                   void (0), a real class the network may predict
``unseen``         (M, M) bool     ``m_proj == 0``, the cells the completion fills
``scene``          () int64        house index within the split (``<split>/<scene>``)
``episode``        () int64        episode number within this collection
``period``         () int64        goal periods done when the pair was taken (0 = reset observation)
``explorer``       () uint8        index into :data:`EXPLORERS`
``agent_local``    (2,) int64      the agent's ``row, col`` on the crop
``window``         (2,) int64      house-grid ``row, col`` of crop cell (0, 0) (rows along world y)
=================  ==============  ===================================================================

**On disk** a dataset is a folder::

    <dataset>/meta.json   split, seed, pairs, explorer mix, env config (noise included), generator version, M
    <dataset>/pairs/      a TensorDict.load_memmap folder: a .memmap file per key (and tensordict's meta.json)

Pairs are written straight into memory-mapped files, one goal period (``num_envs`` pairs) at a time, so a
collection never holds more than one batch in RAM (the paper's 52.3k pairs of 128 x 128 are 2.6 GB on disk).
The folder is built under a hidden name (``.<name>.partial``) and renamed into place only once complete, so
an interrupted collection never leaves a dataset that looks whole; the next collection clears the leftover.
:func:`load_pairs` reads a dataset back (memory-mapped, nothing loaded) after checking its keys, dtypes and
shapes against ``meta.json``. :func:`ensure_pairs` keeps datasets in a cache folder under a key of everything
they depend on, and collects only what is missing.

Examples:
    >>> import tempfile
    >>> from pathlib import Path
    >>> from sea_torchrl.config import EnvConfig, MappingConfig, RunConfig
    >>> cfg = RunConfig(env=EnvConfig(max_steps=25), mapping=MappingConfig(map_size=256, local_size=64))
    >>> path = collect_pairs(cfg, Path(tempfile.mkdtemp()) / "val", split="val", pairs=3, num_envs=2,
    ...                      num_scenes=1, progress=False)
    >>> pairs, meta = load_pairs(path)
    >>> pairs["m_proj"].shape, pairs["truth"].dtype, meta["split"], meta["pairs"]
    (torch.Size([3, 64, 64]), torch.uint8, 'val', 3)
    >>> bool((pairs["unseen"] == (pairs["m_proj"] == 0)).all())
    True
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import shutil
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import torch
from tensordict import TensorDict, TensorDictBase
from tqdm import tqdm

from sea_torchrl.config import RunConfig, check
from sea_torchrl.mapping import crop_at
from sea_torchrl.sim.scenes import SPLIT_SEEDS

#: Format tag of a pair dataset's ``meta.json``.
FORMAT = "sea_torchrl.completion_pairs"
#: Bumped whenever the stored layout or the collection procedure changes; part of the cache key.
DATA_VERSION = 1
#: Explorer names by the id stored in ``explorer``.
EXPLORERS: tuple[str, ...] = ("nearest_frontier", "random", "utility_frontier")
#: Seed offsets of the three random streams of a collection (the env uses ``seed`` itself): the explorer
#: draw, the random explorer's goals, the frontier explorer's fallback goals.
CHOICE_SEED, RANDOM_SEED, FALLBACK_SEED = 1, 2, 3
#: Seed step between train shards (:attr:`DataConfig.train_shards`): shard k collects with seed + k * this.
SHARD_SEED = 1009


def pair_fields(local_size: int) -> dict[str, tuple[torch.dtype, tuple[int, ...]]]:
    """Every stored key with its dtype and per-pair shape, for crops of ``local_size`` cells.

    Examples:
        >>> pair_fields(64)["truth"]
        (torch.uint8, (64, 64))
    """
    m = (local_size, local_size)
    return {
        "m_proj": (torch.uint8, m),
        "truth": (torch.uint8, m),
        "unseen": (torch.bool, m),
        "scene": (torch.int64, ()),
        "episode": (torch.int64, ()),
        "period": (torch.int64, ()),
        "explorer": (torch.uint8, ()),
        "agent_local": (torch.int64, (2,)),
        "window": (torch.int64, (2,)),
    }


@dataclass
class DataConfig:
    """The completion recipe's pairs: how many, from which houses, by which explorers, cached where."""

    train_pairs: int = 2048  # pairs collected on the train split (paper / SSCNav: 52.3k)
    val_pairs: int = 256  # pairs collected on the val split (metrics and the final report)
    train_scenes: int = 64  # houses 0..train_scenes-1 of the train split, walked in turn
    val_scenes: int = 16  # houses 0..val_scenes-1 of the val split
    test_pairs: int = 512  # pairs collected on the test split (only with recipe.test=true: the final report)
    test_scenes: int = 32  # houses 0..test_scenes-1 of the test split
    # train pairs collected as this many datasets of train_pairs / shards, seeds seed + SHARD_SEED * k
    # (separate processes can collect them at once; the recipe concatenates them)
    train_shards: int = 1
    num_envs: int = 16  # envs stepped as one batch while collecting (16: 1.6x cheaper per pair than 8)
    frontier_fraction: float = 0.5  # chance that an episode of an env uses nearest-frontier, else random
    utility_fraction: float = 0.0  # chance that it uses utility-frontier (TARE-like) instead (issue 15)
    # goal period lengths in low-level steps, one drawn per env and episode; [] = planner.goal_period alone
    period_choices: list[int] = field(default_factory=list)
    include_reset: bool = True  # also store the pair of the reset observation (period 0)
    seed: int = 0  # seed of the collection: starts, noise, explorer draws (independent of the nets' seed)
    cache_dir: str = "outputs/completion_data"  # datasets are kept here under a key, reused if they match

    def __post_init__(self) -> None:
        for name in ("train_pairs", "val_pairs", "train_scenes", "val_scenes", "num_envs", "test_pairs",
                     "test_scenes", "train_shards"):
            value = getattr(self, name)
            check(isinstance(value, int) and value >= 1, f"{name} must be an int >= 1; got {value!r}")
        for name, split in (("train_scenes", "train"), ("val_scenes", "val"), ("test_scenes", "test")):
            size = len(SPLIT_SEEDS[split])
            check(
                getattr(self, name) <= size,
                f"{name} must be <= {size} (houses in the {split} split); got {getattr(self, name)!r}",
            )
        check(
            0.0 <= self.frontier_fraction <= 1.0,
            f"frontier_fraction must lie in [0, 1]; got {self.frontier_fraction!r}",
        )
        check(
            0.0 <= self.utility_fraction <= 1.0 - self.frontier_fraction,
            f"utility_fraction must lie in [0, 1 - frontier_fraction]; got {self.utility_fraction!r}",
        )
        self.period_choices = [int(p) for p in self.period_choices]
        check(
            all(p >= 1 for p in self.period_choices),
            f"period_choices must be low-level step counts >= 1; got {self.period_choices!r}",
        )
        check(self.seed >= 0, f"seed must be >= 0; got {self.seed!r}")
        check(bool(self.cache_dir), "cache_dir must be a folder path; got ''")


# ------------------------------------------------------------------------------------------ functional core
def truth_crop(
    ground_truth: torch.Tensor, agent_cell: torch.Tensor, agent_local: torch.Tensor, size: int
) -> torch.Tensor:
    """The ground truth under each env's local crop: the window whose cell ``agent_local`` is ``agent_cell``.

    Args:
        ground_truth: (N, F, F) uint8, each env's ground truth in its full-map frame (void off the house).
        agent_cell: (N, 2) int64 ``row, col`` of the agent on the full map.
        agent_local: (N, 2) int64 ``row, col`` of the agent on the local crop.
        size: M, crop side in cells.

    Returns:
        (N, M, M) uint8; cells off the full map read void.

    Examples:
        >>> gt = torch.arange(16, dtype=torch.uint8).view(1, 4, 4)
        >>> truth_crop(gt, torch.tensor([[2, 2]]), torch.tensor([[1, 1]]), 2)
        tensor([[[ 5,  6],
                 [ 9, 10]]], dtype=torch.uint8)
    """
    return crop_at(ground_truth, agent_cell - agent_local, (size, size))


def draw_explorers(
    n: int, frontier_fraction: float, generator: torch.Generator, utility_fraction: float = 0.0
) -> torch.Tensor:
    """(n,) uint8 explorer ids (:data:`EXPLORERS`): 0 with probability ``frontier_fraction``, 2 with
    ``utility_fraction``, else 1 (one uniform draw per env: with ``utility_fraction = 0`` the draws of the
    two-explorer collections).

    Examples:
        >>> draw_explorers(4, 1.0, torch.Generator().manual_seed(0))
        tensor([0, 0, 0, 0], dtype=torch.uint8)
    """
    u = torch.rand(n, generator=generator)
    ids = (u >= frontier_fraction).to(torch.uint8)
    return torch.where((u >= frontier_fraction) & (u < frontier_fraction + utility_fraction), 2, ids).to(
        torch.uint8
    )


def make_pairs(
    obs: TensorDictBase,
    ground_truth: torch.Tensor,
    *,
    scene: torch.Tensor,
    episode: torch.Tensor,
    period: int,
    explorer: torch.Tensor,
    origin_cell: torch.Tensor,
) -> TensorDict:
    """One pair per env from an observation of :func:`~sea_torchrl.envs.make_env` (on the CPU).

    Args:
        obs: (N,) tensordict: ``m_proj`` (N, M, M) uint8; ``agent_cell``, ``agent_local_cell`` (N, 2) int64.
        ground_truth: (N, F, F) uint8 ground truth in each env's map frame.
        origin_cell: (N, 2) int64 house-grid ``row, col`` of each full map's cell (0, 0).
        scene, episode: (N,) int64.
        period: goal periods done.
        explorer: (N,) uint8 explorer ids.

    Returns:
        (N,) TensorDict with the keys of :func:`pair_fields`.
    """
    m_proj = obs.get("m_proj")
    n, size = m_proj.shape[0], m_proj.shape[-1]
    local, cell = obs.get("agent_local_cell"), obs.get("agent_cell")
    truth = truth_crop(ground_truth, cell, local, size)
    return TensorDict(
        m_proj=m_proj,
        truth=truth,
        unseen=m_proj == 0,
        scene=scene,
        episode=episode,
        period=torch.full((n,), period, dtype=torch.int64),
        explorer=explorer,
        agent_local=local,
        window=origin_cell.to(cell.device) + cell - local,
        batch_size=[n],
    ).to("cpu")


# ------------------------------------------------------------------------------------------------ storage
class PairWriter:
    """Writes ``pairs`` pairs into memory-mapped files under a hidden folder, renamed into place when done.

    Args:
        path: the dataset folder to make; must not exist yet.
        pairs: P, total pairs.
        local_size: M.
    """

    def __init__(self, path: str | Path, pairs: int, local_size: int) -> None:
        self.path = Path(path)
        self.partial = self.path.parent / f".{self.path.name}.partial"
        if self.partial.exists():  # the leftover of an interrupted collection
            shutil.rmtree(self.partial)
        self.partial.mkdir(parents=True)
        template = TensorDict(
            {k: torch.zeros((), dtype=d).expand(pairs, *s) for k, (d, s) in pair_fields(local_size).items()},
            batch_size=[pairs],
        )
        self.data = template.memmap_like(prefix=self.partial / "pairs")  # empty files, nothing in RAM
        self.pairs, self.written = pairs, 0

    def write(self, chunk: TensorDictBase) -> int:
        """Append the first pairs of ``chunk`` that still fit; returns how many were written."""
        take = min(chunk.batch_size[0], self.pairs - self.written)
        self.data[self.written : self.written + take] = chunk[:take]
        self.written += take
        return take

    @property
    def full(self) -> bool:
        return self.written >= self.pairs

    def finish(self, meta: dict[str, Any]) -> Path:
        """Write ``meta.json``, then rename the folder into place (atomic on one file system)."""
        if not self.full:
            raise RuntimeError(f"{self.path}: only {self.written} of {self.pairs} pairs written")
        del self.data
        (self.partial / "meta.json").write_text(json.dumps(meta, indent=1))
        os.replace(self.partial, self.path)
        return self.path


def load_pairs(path: str | Path) -> tuple[TensorDict, dict[str, Any]]:
    """Read a dataset written by :func:`collect_pairs`: memory-mapped pairs and their ``meta.json``.

    Returns:
        ``(pairs, meta)``: pairs a (P,) TensorDict of memory-mapped tensors with the keys of
        :func:`pair_fields`, meta the dict of ``meta.json``.

    Raises:
        FileNotFoundError: no dataset folder, ``meta.json`` or ``pairs`` folder at ``path``.
        ValueError: not this format or version, or a key missing or of the wrong dtype or shape (naming the
            path, the key and what was expected).
    """
    path = Path(path)
    meta_file, pairs_dir = path / "meta.json", path / "pairs"
    if not path.is_dir():
        raise FileNotFoundError(
            f"no completion pair dataset at {path} (expected a folder made by collect_pairs)"
        )
    for need in (meta_file, pairs_dir):
        if not need.exists():
            raise FileNotFoundError(
                f"{path} is not a complete pair dataset: {need.name} is missing (expected meta.json and "
                "pairs/; an interrupted collection leaves neither: collect again)"
            )
    try:
        meta = json.loads(meta_file.read_text())
    except json.JSONDecodeError as err:
        raise ValueError(f"{meta_file} is not valid JSON: {err}") from None
    if not isinstance(meta, dict) or meta.get("format") != FORMAT:
        found = meta.get("format") if isinstance(meta, dict) else type(meta).__name__
        raise ValueError(f"{meta_file}: format is {found!r}, expected {FORMAT!r}")
    if meta.get("version") != DATA_VERSION:
        raise ValueError(f"{meta_file}: version is {meta.get('version')!r}, expected {DATA_VERSION}")
    try:
        pairs = TensorDict.load_memmap(pairs_dir)
    except Exception as err:  # tensordict raises several types for a broken folder
        raise ValueError(
            f"{pairs_dir} is not a TensorDict memmap folder: {type(err).__name__}: {err}"
        ) from None
    count, size = meta.get("pairs"), meta.get("local_size")
    for key, (dtype, shape) in pair_fields(size).items():
        if key not in pairs:
            raise ValueError(
                f"{pairs_dir}: key {key!r} is missing (expected {dtype}, per-pair shape {shape})"
            )
        t = pairs.get(key)
        if t.dtype != dtype or tuple(t.shape) != (count, *shape):
            raise ValueError(
                f"{pairs_dir}: key {key!r} is {t.dtype} {tuple(t.shape)}; expected {dtype} {(count, *shape)}"
            )
    return pairs, meta


# ----------------------------------------------------------------------------------------------- collection
def _collection_config(cfg: RunConfig, *, split: str, num_envs: int, num_scenes: int, seed: int) -> RunConfig:
    """The run config of a collection: the split's houses walked in turn, completion off (it reads m_proj)."""
    env = replace(cfg.env, split=split, num_envs=num_envs, num_scenes=num_scenes, scene_order="cycle")
    out = replace(cfg, env=env, seed=seed)
    if hasattr(out, "completion") and getattr(out.completion, "enabled", False):
        out = replace(out, completion=replace(out.completion, enabled=False))
    return out


def _generator_version() -> int | None:
    from sea_torchrl.sim import house_spec

    return getattr(house_spec, "GENERATOR_VERSION", None)


def collection_meta(
    cfg: RunConfig,
    *,
    split: str,
    pairs: int,
    num_envs: int,
    num_scenes: int,
    frontier_fraction: float,
    include_reset: bool,
    seed: int,
    utility_fraction: float = 0.0,
    period_choices: tuple[int, ...] = (),
) -> dict[str, Any]:
    """Everything a dataset depends on, as JSON-ready values (its cache key hashes this)."""
    env = asdict(cfg.env)
    env.update(split=split, num_envs=num_envs, num_scenes=num_scenes, scene_order="cycle")
    env.pop("scene_cache", None)  # where scenes are cached changes nothing in them
    return {
        "format": FORMAT,
        "version": DATA_VERSION,
        "split": split,
        "seed": seed,
        "pairs": pairs,
        "local_size": cfg.mapping.local_size,
        "map_size": cfg.mapping.map_size,
        "num_envs": num_envs,
        "num_scenes": num_scenes,
        "include_reset": include_reset,
        "explorers": {"names": list(EXPLORERS), "frontier_fraction": frontier_fraction,
                      **({"utility_fraction": utility_fraction} if utility_fraction else {})},
        **({"period_choices": list(period_choices)} if period_choices else {}),
        "generator_version": _generator_version(),
        "device": cfg.device,
        "env": env,
        "mapping": asdict(cfg.mapping),
        "planner": asdict(cfg.planner),
    }


def collect_pairs(
    cfg: RunConfig,
    path: str | Path,
    *,
    split: str,
    pairs: int,
    num_envs: int = DataConfig.num_envs,
    num_scenes: int = DataConfig.val_scenes,
    frontier_fraction: float = DataConfig.frontier_fraction,
    include_reset: bool = DataConfig.include_reset,
    seed: int = DataConfig.seed,
    progress: bool = True,
    utility_fraction: float = 0.0,
    period_choices: tuple[int, ...] = (),
) -> Path:
    """Roll out mixed explorers on ``split`` and store ``pairs`` pairs at ``path`` (see the module docstring).

    Episodes run in batches of ``num_envs`` envs through :func:`~sea_torchrl.envs.make_env` (``cfg``'s env,
    mapping and planner; ``env.max_steps`` low-level steps, ``ceil(max_steps / goal_period)`` periods), on
    houses ``0..num_scenes-1`` of the split walked in turn. At each reset every env draws its explorer:
    nearest-frontier with probability ``frontier_fraction``, else random goals. Pairs are taken period by
    period (all envs of a period, then the next) until ``pairs`` are stored; the last batch may stop early.
    One ``seed`` gives the same dataset bit for bit on CPU.

    Args (the defaults are :class:`DataConfig`'s):
        cfg: a checked run config; ``cfg.env.noise`` is the segmentation noise of the maps.
        path: the dataset folder to make; must not exist.
        split: train, val or test.
        pairs: P >= 1.
        num_envs: envs stepped as one batch.
        num_scenes: size of the house pool (default: ``DataConfig.val_scenes``).
        frontier_fraction: in [0, 1].
        include_reset: also store the reset observation's pair (period 0).
        seed: env seed (starts, noise); the explorer draw and the goals use ``seed`` plus
            :data:`CHOICE_SEED`, :data:`RANDOM_SEED`, :data:`FALLBACK_SEED`.
        progress: show a tqdm bar.
        utility_fraction: chance of :class:`~sea_torchrl.planning.frontier.UtilityFrontier` per episode.
        period_choices: goal periods in low-level steps; each env draws one per episode (uniformly, from
            the choice stream) and picks a new goal and stores a pair at the end of each of its periods.
            The pipeline steps at their greatest common divisor; ``()``: ``cfg.planner.goal_period``.

    Returns:
        ``path``.

    Raises:
        FileExistsError: ``path`` exists.
        ValueError: ``pairs``, ``num_envs`` or ``frontier_fraction`` out of range.
    """
    from sea_torchrl.envs import make_env
    from sea_torchrl.planning.frontier import NearestFrontier, RandomGoal, UtilityFrontier
    from sea_torchrl.transforms import full_maps

    path = Path(path)
    if path.exists():
        raise FileExistsError(f"{path} exists: collect_pairs makes a new dataset folder")
    for name, value in (("pairs", pairs), ("num_envs", num_envs), ("num_scenes", num_scenes)):
        if not (isinstance(value, int) and value >= 1):
            raise ValueError(f"{name} must be an int >= 1; got {value!r}")
    if not 0.0 <= frontier_fraction <= 1.0:
        raise ValueError(f"frontier_fraction must lie in [0, 1]; got {frontier_fraction!r}")
    run_cfg = _collection_config(cfg, split=split, num_envs=num_envs, num_scenes=num_scenes, seed=seed)
    choices = torch.tensor(list(period_choices) or [cfg.planner.goal_period])
    base = math.gcd(*choices.tolist())
    if period_choices:
        run_cfg = replace(run_cfg, planner=replace(run_cfg.planner, goal_period=base))
    meta = collection_meta(
        cfg,
        split=split,
        pairs=pairs,
        num_envs=num_envs,
        num_scenes=num_scenes,
        frontier_fraction=frontier_fraction,
        include_reset=include_reset,
        seed=seed,
        utility_fraction=utility_fraction,
        period_choices=tuple(period_choices),
    )
    env = make_env(run_cfg)
    resolution, agent = env.base_env.scenes.resolution, cfg.env.house.agent_radius
    frontier = NearestFrontier(resolution, agent_radius=agent, seed=seed + FALLBACK_SEED, backend=cfg.backend)
    random = RandomGoal(seed=seed + RANDOM_SEED)
    utility = UtilityFrontier(resolution, agent_radius=agent, seed=seed + FALLBACK_SEED, backend=cfg.backend)
    choice = torch.Generator().manual_seed(seed + CHOICE_SEED)
    steps = math.ceil(cfg.env.max_steps / base)  # outer steps of the pipeline per episode
    periods = math.ceil(cfg.env.max_steps / cfg.planner.goal_period)
    writer = PairWriter(path.parent / path.name, pairs, cfg.mapping.local_size)
    bar = tqdm(total=pairs, desc=f"pairs {split}", unit="pair", disable=not progress)
    counts = torch.zeros(len(EXPLORERS), dtype=torch.int64)
    unseen_cells, episodes = 0, 0
    try:
        while not writer.full:
            td = env.reset()
            explorer = draw_explorers(num_envs, frontier_fraction, choice, utility_fraction)
            ratio = (choices // base)[torch.randint(len(choices), (num_envs,), generator=choice)]
            if not period_choices:  # the two-explorer collections' draws, unchanged
                ratio = torch.ones(num_envs, dtype=torch.int64)
            info = dict(
                scene=env.base_env.scene_idx.cpu().clone(),
                episode=torch.arange(episodes, episodes + num_envs),
                explorer=explorer,
            )
            episodes += num_envs
            # Map origins are whole cells (x, y metres): the house-grid (row, col) of map cell (0, 0).
            info["origin_cell"] = torch.round(full_maps(env).origin / resolution).long().flip(-1)
            goal = torch.zeros(num_envs, 2, device=td.device)
            for step in range(0, steps + 1):
                due = (step % ratio) == 0  # envs whose period ends now (all at the reset)
                if step > 0:
                    start = ((step - 1) % ratio) == 0  # envs whose period starts at this outer step
                    if bool(start.any()):
                        new = _goals(td, explorer, frontier, random, utility)
                        goal = torch.where(start.to(td.device)[:, None], new, goal)
                    td.set("goal", goal.clone())
                    td = env.step(td)["next"]
                if step == 0 and not include_reset:
                    continue
                if not bool(due.any()):
                    continue
                period = step // ratio
                chunk = make_pairs(td, full_maps(env).ground_truth, period=0, **info)
                chunk.set("period", period)
                chunk = chunk[due]
                take = writer.write(chunk)
                counts += torch.bincount(chunk["explorer"][:take].long(), minlength=len(EXPLORERS))
                unseen_cells += int(chunk["unseen"][:take].sum())
                bar.update(take)
                if writer.full:
                    break
    finally:
        bar.close()
        env.close()
    size = cfg.mapping.local_size
    meta["explorers"]["pairs"] = dict(zip(EXPLORERS, counts.tolist(), strict=True))
    meta["episodes"] = episodes
    meta["periods_per_episode"] = periods  # at cfg.planner.goal_period
    meta["unseen_fraction"] = unseen_cells / (pairs * size * size)
    return writer.finish(meta)


def _goals(td: TensorDictBase, explorer: torch.Tensor, frontier, random, utility) -> torch.Tensor:
    """(N, 2) goals: each env's explorer's (:data:`EXPLORERS` ids), each explorer run on the whole batch."""
    ids = explorer.to(td.device)[:, None]
    goal = random(td)["goal"].clone()
    if bool((ids == 0).any()):
        goal = torch.where(ids == 0, frontier(td)["goal"].clone(), goal)
    if bool((ids == 2).any()):
        goal = torch.where(ids == 2, utility(td)["goal"].clone(), goal)
    return goal


def dataset_key(meta: dict[str, Any]) -> str:
    """A short hash of :func:`collection_meta`: equal keys, equal datasets.

    Examples:
        >>> dataset_key({"split": "val"}) == dataset_key({"split": "val"}), len(dataset_key({}))
        (True, 12)
    """
    return hashlib.sha256(json.dumps(meta, sort_keys=True).encode()).hexdigest()[:12]


def shard_sizes(pairs: int, shards: int) -> list[int]:
    """Pairs per shard: ``pairs // shards``, the first ``pairs % shards`` one more.

    Examples:
        >>> shard_sizes(10, 3)
        [4, 3, 3]
    """
    return [pairs // shards + (k < pairs % shards) for k in range(shards)]


def ensure_pairs(
    cfg: RunConfig, data: DataConfig, split: str, progress: bool = True, shard: int = 0
) -> Path:
    """The dataset of ``split`` (train, val or test) that ``data`` describes: reused if cached, else made.

    Datasets live at ``<data.cache_dir>/<split>-<pairs>-<key>``, ``key`` hashing :func:`collection_meta` (the
    env, mapping and planner config with the noise, the generator version, the collection settings), so a
    changed noise model or house generator never reuses stale pairs. ``shard`` k < ``data.train_shards``
    picks one train shard (its share of the pairs, seed ``data.seed + k * SHARD_SEED``).
    """
    if split not in ("train", "val", "test"):
        raise ValueError(f"split must be 'train', 'val' or 'test'; got {split!r}")
    if not 0 <= shard < (data.train_shards if split == "train" else 1):
        top = data.train_shards if split == "train" else 1
        raise ValueError(f"shard must lie in [0, {top}); got {shard}")
    pairs = {"train": data.train_pairs, "val": data.val_pairs, "test": data.test_pairs}[split]
    scenes = {"train": data.train_scenes, "val": data.val_scenes, "test": data.test_scenes}[split]
    if split == "train":
        pairs = shard_sizes(pairs, data.train_shards)[shard]
    kw = dict(
        split=split,
        pairs=pairs,
        num_envs=data.num_envs,
        num_scenes=scenes,
        frontier_fraction=data.frontier_fraction,
        include_reset=data.include_reset,
        seed=data.seed + shard * SHARD_SEED,
        utility_fraction=data.utility_fraction,
        period_choices=tuple(data.period_choices),
    )
    path = Path(data.cache_dir) / f"{split}-{pairs}-{dataset_key(collection_meta(cfg, **kw))}"
    if (path / "meta.json").exists():
        return path
    path.parent.mkdir(parents=True, exist_ok=True)
    return collect_pairs(cfg, path, progress=progress, **kw)
