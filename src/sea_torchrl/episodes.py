"""Episode files: the fixed, versioned list of episodes of each split that ``evaluate`` walks.

An :class:`Episode` is an id (``"val-0007"``), a house (``scene``: house ``scene`` of the split, as
:func:`~sea_torchrl.sim.scenes.split_scene` builds it), a start pose ``(x, y, theta)`` (metres, radians: a
navigable cell's centre and a heading, drawn by the env's start sampler) and a ``seed``, the episode seed
that keys the observation noise and the explorers' random goals. Episode ``i`` of a split is in house
``i mod houses`` (:data:`SPLIT_SIZES`), so the first ``houses`` episodes visit distinct houses.

Resetting envs to episodes, ``env.reset(reset_tensordict(episodes), set_state=True)``, makes each episode's
result independent of the batch size, of the batch order and of the policy. The files ship inside the package
as ``assets/episodes/<split>_v<VERSION>.json``; :func:`make_episode_file` regenerates them deterministically
(a test checks the shipped files equal it), and ``python -m sea_torchrl.episodes split=val [out=PATH]``
writes one (for other houses, ``env.house.*`` overrides, to ``out``).

Examples:
    >>> val = load_episode_file("val")
    >>> val.name, len(val.episodes), val.episodes[7].id, val.episodes[57].scene
    ('val_v1', 100, 'val-0007', 7)
    >>> td = reset_tensordict(val.episodes[:2])
    >>> td["scene_idx"].tolist(), td["start_pose"].shape, td["episode_seed"].dtype
    ([0, 1], torch.Size([2, 3]), torch.int64)
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
from hydra.core.config_store import ConfigStore
from tensordict import TensorDict

from sea_torchrl.cli import command
from sea_torchrl.config import RunConfig, check
from sea_torchrl.runs import write_text
from sea_torchrl.sim.motion import NavigableSampler
from sea_torchrl.sim.scenes import SPLIT_SEEDS, HouseSpec, split_scene

#: Version of the shipped files; a change to how episodes are drawn makes a new version (new file names).
VERSION = 1
#: Per split, ``(episodes, houses)``: episode ``i`` is in house ``i mod houses``. Val and test: 100 episodes,
#: two starts in each of 50 houses (the issue's 50 val episodes are one per house); train: 200 in 100 houses.
SPLIT_SIZES: dict[str, tuple[int, int]] = {"train": (200, 100), "val": (100, 50), "test": (100, 50)}
#: Where the shipped files live.
EPISODE_DIR = Path(__file__).parent / "assets" / "episodes"
#: Format tag of an episode file.
FORMAT = "sea_torchrl.episodes/1"
#: Episode seeds lie in ``[0, SEED_RANGE)``.
SEED_RANGE = 2**31


@dataclass(frozen=True)
class Episode:
    """One episode of a split.

    Args:
        id: ``"<split>-<index:04d>"``, the key that pairs results of different runs.
        scene: house index in the split (:func:`~sea_torchrl.sim.scenes.split_scene`).
        start: ``(x, y, theta)`` float32 values, metres and radians in the world frame.
        seed: the episode seed, an int in ``[0, SEED_RANGE)``.
    """

    id: str
    scene: int
    start: tuple[float, float, float]
    seed: int


@dataclass(frozen=True)
class EpisodeFile:
    """A split's episode list with what it was made for.

    Args:
        split: train, val or test.
        version: :data:`VERSION` of the shipped files.
        house_key: :attr:`~sea_torchrl.sim.house_spec.HouseSpec.key` of the houses the starts were drawn in
            (the starts are navigable in those houses only).
        episodes: the episodes, in order.
    """

    split: str
    version: int
    house_key: str
    episodes: tuple[Episode, ...] = field(repr=False)

    @property
    def name(self) -> str:
        """``"<split>_v<version>"``, as the JSON of ``evaluate`` records it."""
        return f"{self.split}_v{self.version}"

    def to_json(self) -> str:
        """The file's text: one line per episode, so that a diff shows which episodes changed."""
        head = {"format": FORMAT, "split": self.split, "version": self.version, "house_key": self.house_key}
        rows = ",\n".join(
            "  " + json.dumps({"id": e.id, "scene": e.scene, "start": list(e.start), "seed": e.seed})
            for e in self.episodes
        )
        return json.dumps(head)[:-1] + ', "episodes": [\n' + rows + "\n]}\n"

    @classmethod
    def from_json(cls, text: str, source: str) -> EpisodeFile:
        """Parse :meth:`to_json`'s text.

        Raises:
            ValueError: one line naming ``source`` and what is wrong.
        """
        try:
            data = json.loads(text)
            if data.get("format") != FORMAT:
                raise ValueError(f"not an episode file (expected format {FORMAT!r})")
            episodes = tuple(
                Episode(str(e["id"]), int(e["scene"]), tuple(float(v) for v in e["start"]), int(e["seed"]))
                for e in data["episodes"]
            )
            file = cls(str(data["split"]), int(data["version"]), str(data["house_key"]), episodes)
        except (json.JSONDecodeError, KeyError, TypeError, AttributeError, ValueError) as err:
            raise ValueError(f"{source} is not a readable episode file ({err})") from None
        bad = [e.id for e in episodes if len(e.start) != 3 or e.scene < 0 or not 0 <= e.seed < SEED_RANGE]
        if file.split not in SPLIT_SEEDS or bad or len({e.id for e in episodes}) != len(episodes):
            raise ValueError(f"{source}: bad split {file.split!r}, bad episodes {bad[:3]} or repeated ids")
        return file


def make_episode_file(split: str, spec: HouseSpec | None = None, count: int | None = None) -> EpisodeFile:
    """The episodes of ``split`` (:data:`SPLIT_SIZES`), drawn deterministically in houses of ``spec``.

    The seeds come from one ``numpy`` generator keyed by the version and the split; each episode's start is
    the env's start draw (:meth:`~sea_torchrl.sim.motion.NavigableSampler.sample_poses`) from a
    ``torch.Generator`` seeded by the episode's seed, in its house's navigable map for ``spec``'s agent.

    Args:
        split: train, val or test.
        spec: the houses (None: ``HouseSpec()``, the shipped files' houses).
        count: only the first ``count`` episodes (the same as the whole list's first ones); None: all.
    """
    if split not in SPLIT_SIZES:
        raise ValueError(f"split must be one of {tuple(SPLIT_SIZES)}; got {split!r}")
    spec = HouseSpec() if spec is None else spec
    size, houses = SPLIT_SIZES[split]
    seeds = np.random.default_rng([VERSION, SPLIT_SEEDS[split].start]).integers(SEED_RANGE, size=size)
    samplers = {}
    episodes = []
    for i, seed in enumerate(seeds[:count].tolist()):
        scene = i % houses
        if scene not in samplers:
            house = split_scene(split, scene, spec).with_agent(spec.agent_radius, spec.step_height)
            samplers[scene] = (NavigableSampler(torch.from_numpy(house.navigable)[None]), house.resolution)
        sampler, resolution = samplers[scene]
        pose = sampler.sample_poses(torch.zeros(1, dtype=torch.long), torch.Generator().manual_seed(seed),
                                    resolution)[0]
        episodes.append(Episode(f"{split}-{i:04d}", scene, tuple(pose.tolist()), seed))
    return EpisodeFile(split, VERSION, spec.key, tuple(episodes))


def shipped_path(split: str) -> Path:
    """The shipped file of ``split``: ``assets/episodes/<split>_v<VERSION>.json`` inside the package."""
    return EPISODE_DIR / f"{split}_v{VERSION}.json"


def load_episode_file(split: str, path: str | Path = "") -> EpisodeFile:
    """The episode file at ``path`` ("" = the shipped file of ``split``), checked to be of ``split``.

    Raises:
        ValueError: one line naming the file: missing, unreadable, or of another split.
    """
    if split not in SPLIT_SIZES:
        raise ValueError(f"split must be one of {tuple(SPLIT_SIZES)}; got {split!r}")
    path = Path(path) if path else shipped_path(split)
    if not path.is_file():
        raise ValueError(f"{path}: no such episode file (python -m sea_torchrl.episodes split={split} "
                         "writes one)")
    file = EpisodeFile.from_json(path.read_text(), str(path))
    if file.split != split:
        raise ValueError(f"{path} holds episodes of split {file.split!r}, not {split!r}")
    return file


def reset_tensordict(episodes: Sequence[Episode], device: torch.device | str = "cpu") -> TensorDict:
    """The reset entries that start envs ``0..len(episodes)-1`` at ``episodes``: ``scene_idx`` (B,) int64,
    ``start_pose`` (B, 3) float32, ``episode_seed`` (B,) int64; pass with ``set_state=True``."""
    return TensorDict(
        scene_idx=torch.tensor([e.scene for e in episodes], dtype=torch.int64),
        start_pose=torch.tensor([e.start for e in episodes], dtype=torch.float32),
        episode_seed=torch.tensor([e.seed for e in episodes], dtype=torch.int64),
        batch_size=[len(episodes)],
        device=device,
    )


@dataclass
class EpisodesConfig(RunConfig):
    """``python -m sea_torchrl.episodes``: write a split's episode file."""

    split: str = "val"  # the split whose episodes are written (train, val or test)
    out: str = ""  # the file written; "" = the shipped assets/episodes/<split>_v1.json of the package

    def __post_init__(self) -> None:
        super().__post_init__()
        check(self.split in SPLIT_SIZES, f"split must be one of {tuple(SPLIT_SIZES)}; got {self.split!r}")


ConfigStore.instance().store(name="episodes_schema", node=EpisodesConfig)


def run(cfg: EpisodesConfig) -> Path:
    """Write the episode file of ``cfg.split`` for the houses of ``cfg.env.house``; returns its path."""
    file = make_episode_file(cfg.split, cfg.env.house)
    return write_text(Path(cfg.out) if cfg.out else shipped_path(cfg.split), file.to_json())


@command("episodes")
def main(cfg: EpisodesConfig) -> None:
    print(run(cfg))


if __name__ == "__main__":
    main()
