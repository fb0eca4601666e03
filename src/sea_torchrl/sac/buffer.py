"""The SAC replay buffer: TorchRL's ``TensorDictReplayBuffer`` on a ``LazyMemmapStorage`` in the run folder.

A transition stores only what ``SACLoss`` reads: the pooled map ``features`` of the observation and of the
next one, quantised to uint8 (:class:`QuantizeFeatures`: stored at ``extend``, restored to float32 at
``sample``), ``pose_features``, the ``goal`` and the next ``reward`` / ``done`` / ``terminated`` /
``truncated`` flags: about 44 kB at the default 84 x 16 x 16 features (:func:`transition_bytes`), against
about 100 kB for the three uint8 local maps of both observations and 42 MB for their float one-hots.

The memory-mapped files live in ``out_dir/buffer``, so a resumed run reopens them
(:func:`open_replay_buffer`) and restores the length and write cursor saved in ``state.pt``: transitions
written after that checkpoint are overwritten by the resumed run.

Examples:
    >>> import tempfile, torch
    >>> from tensordict import TensorDict
    >>> folder = tempfile.mkdtemp()
    >>> rb = open_replay_buffer(folder, capacity=8, batch_size=2, generator=torch.Generator().manual_seed(0))
    >>> data = TensorDict({"features": torch.full((3, 2, 4, 4), 0.5), "goal": torch.zeros(3, 2),
    ...                    "next": {"features": torch.ones(3, 2, 4, 4)}}, [3])
    >>> _ = rb.extend(data)
    >>> rb.storage["features"].dtype, len(rb)
    (torch.uint8, 3)
    >>> batch = rb.sample()
    >>> batch["features"].dtype, float(batch["next", "features"].max())
    (torch.float32, 1.0)
    >>> again = open_replay_buffer(folder, capacity=8, batch_size=2, resume=buffer_position(rb))
    >>> len(again), bool((again.storage["next", "features"][:3] == 255).all())
    (3, True)
"""

from __future__ import annotations

from pathlib import Path

import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import LazyMemmapStorage, TensorDictReplayBuffer
from torchrl.data.replay_buffers.samplers import RandomSampler
from torchrl.envs import Transform

#: What a stored transition holds (``SACLoss``'s in keys with the actor's and critics' inputs).
STORED_KEYS: tuple = (
    "features",
    "pose_features",
    "goal",
    ("next", "features"),
    ("next", "pose_features"),
    ("next", "reward"),
    ("next", "done"),
    ("next", "terminated"),
    ("next", "truncated"),
)
#: Levels of the uint8 features: a value ``f`` in [0, 1] is stored as ``round(255 f)``.
LEVELS = 255.0


class QuantizeFeatures(Transform):
    """Replay-buffer transform: ``features`` (root and next) float32 in [0, 1] <-> uint8 levels.

    ``inv`` (at ``extend``) stores ``round(255 f)``; ``forward`` (at ``sample``) restores ``q / 255``, so a
    sampled feature is within 1/510 of the collected one.
    """

    KEYS = ("features", ("next", "features"))

    def __init__(self) -> None:
        super().__init__(in_keys=[], out_keys=[])

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        for key in self.KEYS:
            value = tensordict.get(key, None)
            if value is not None and value.dtype == torch.uint8:
                tensordict.set(key, value.to(torch.float32) / LEVELS)
        return tensordict

    def _inv_call(self, tensordict: TensorDictBase) -> TensorDictBase:
        for key in self.KEYS:
            value = tensordict.get(key, None)
            if value is not None and value.is_floating_point():
                tensordict.set(key, (value.clamp(0, 1) * LEVELS).round().to(torch.uint8))
        return tensordict


def buffer_position(rb: TensorDictReplayBuffer) -> dict[str, int]:
    """The storage length and writer cursor of ``rb``, saved in ``state.pt`` to reopen it."""
    return {"length": len(rb), "cursor": int(rb._writer._cursor), "writes": int(rb._writer._write_count)}


def open_replay_buffer(
    folder: str | Path,
    capacity: int,
    batch_size: int,
    generator: torch.Generator | None = None,
    resume: dict[str, int] | None = None,
) -> TensorDictReplayBuffer:
    """A replay buffer whose memmap files live in ``folder``; with ``resume`` (:func:`buffer_position`),
    the files already there are reopened at that length and cursor.

    Args:
        folder: the storage folder (``out_dir/buffer``).
        capacity: transitions kept (the oldest are overwritten past it).
        batch_size: transitions per ``sample()``.
        generator: drives the sampler (seeded runs sample the same batches).
        resume: the saved position, or None for a new, empty buffer (files in ``folder`` are replaced).

    Raises:
        ValueError: ``resume`` is given but ``folder`` holds no storage of that length.
    """
    folder = Path(folder)
    storage = LazyMemmapStorage(capacity, scratch_dir=folder, existsok=True)
    rb = TensorDictReplayBuffer(
        storage=storage, sampler=RandomSampler(), batch_size=batch_size, generator=generator
    )
    rb.append_transform(QuantizeFeatures())
    if resume and resume["length"]:
        try:
            saved = TensorDict.load_memmap(folder)
        except Exception as err:  # a missing or torn meta.json, a missing memmap file
            raise ValueError(
                f"{folder} holds no replay buffer to resume ({type(err).__name__}: {err}); "
                "delete state.pt to start the run over"
            ) from None
        if saved.batch_size[0] != capacity or resume["length"] > capacity:
            raise ValueError(
                f"{folder} holds a buffer of {saved.batch_size[0]} transitions; this run keeps {capacity}"
            )
        storage._storage = saved
        storage.initialized = True
        storage._len = resume["length"]
        rb._writer._cursor = resume["cursor"]
        rb._writer._write_count = resume["writes"]
    return rb


def transition_bytes(rb: TensorDictReplayBuffer) -> int:
    """Bytes one stored transition takes in ``rb``'s storage."""
    return sum(v[0].numel() * v.element_size() for v in rb.storage._storage.values(True, True))
