"""`FullMaps`: the one read-only handle on an env's full-size maps, and the functions that build the
derived full maps (M_cmplt, M_conf as floats) on demand.

The full maps, ``N x F x F`` per env (``F = map_size``, 1280 in the paper), never ride in a transition: each
lives in the buffers of the transform that owns it, and that transform publishes a view of it here, keyed
by the base env, when it allocates. Everything else (downstream transforms, metrics, pictures, tests)
reads them through :func:`full_maps` (or :attr:`EnvTransform.maps
<sea_torchrl.transforms.base.EnvTransform.maps>` inside a transform): no copy, no rebuild per call.

Examples:
    >>> import torch
    >>> labels = torch.tensor([[[0, 3, 0]]], dtype=torch.uint8)            # (N, F, F) = (1, 1, 3)
    >>> maps = FullMaps(labels=labels, guess=torch.tensor([[[2, 2, 0]]], dtype=torch.uint8),
    ...                 confidence_levels=torch.tensor([[[255, 1, 0]]], dtype=torch.uint8))
    >>> completed_full_map(maps)                                          # M_cmplt, a new tensor
    tensor([[[2, 3, 0]]], dtype=torch.uint8)
    >>> confidence_full_map(maps)                                         # M_conf in [0, 1]
    tensor([[[1., 0., 0.]]])
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import torch
from torchrl.envs import EnvBase, TransformedEnv

from sea_torchrl.mapping.confidence_fusion import completed_map, dequantize_confidence
from sea_torchrl.transforms._env_keyed import EnvKeyed

#: Envs handled together when full-map temporaries are made (placing ground truths, recounting, deriving
#: M_cmplt): a few full maps at a time whatever N (the gather indices alone are 8 bytes per cell, which for
#: 64 envs at once would be gigabytes).
FULL_MAP_CHUNK = 4


@dataclass(frozen=True)
class FullMaps:
    """Views of one env's full-size map buffers: read them, never write them (their owners mutate them in
    place at every step, so a handle stays current; it is replaced only when an owner reallocates).

    A field is None while no transform of the env provides it.

    Attributes:
        resolution: metres per cell (from :class:`~sea_torchrl.transforms.SemanticMapping`).
        origin: (N, 2) float32, world ``x, y`` metres of cell (0, 0)'s corner, whole cells (SemanticMapping).
        labels: (N, F, F) uint8, M_proj: the class of each cell, 0 = unknown (SemanticMapping).
        obstacle: (N, F, F) bool, seen as an obstacle (SemanticMapping).
        explored: (N, F, F) bool, seen at all (SemanticMapping).
        visited: (N, F, F) bool, cells the agent stood on (SemanticMapping).
        ground_truth: (N, F, F) uint8, each env's ground truth in its map frame, 0 = void / outside the house
            (:class:`~sea_torchrl.transforms.ExplorationMetrics`).
        guess: (N, F, F) uint8, the completed class of every cell a local map covered, 0 = none
            (:class:`~sea_torchrl.transforms.ConfidenceAwareFullMapper`); M_cmplt is
            :func:`completed_full_map`.
        confidence_levels: (N, F, F) uint8, M_conf as levels: 0 = never covered, else ``1 + round(254 c)``
            (ConfidenceAwareFullMapper); as floats: :func:`confidence_full_map`.
        gated_labels: (N, F, F) uint8, the paper's M_proj stitched under ``mask_conf`` (SEA III.D), from a
            ConfidenceAwareFullMapper with ``confidence_gate``; None without the gate.
    """

    resolution: float | None = None
    origin: torch.Tensor | None = None
    labels: torch.Tensor | None = None
    obstacle: torch.Tensor | None = None
    explored: torch.Tensor | None = None
    visited: torch.Tensor | None = None
    ground_truth: torch.Tensor | None = None
    guess: torch.Tensor | None = None
    confidence_levels: torch.Tensor | None = None
    gated_labels: torch.Tensor | None = None

    @property
    def projected(self) -> torch.Tensor | None:
        """The M_proj that M_cmplt is built on: ``gated_labels`` with the confidence gate, else ``labels``."""
        return self.labels if self.gated_labels is None else self.gated_labels


_PUBLISHED = EnvKeyed()


def publish(base_env: EnvBase, **fields) -> None:
    """Make ``fields`` of :class:`FullMaps` the current views of ``base_env``'s maps (for the owners)."""
    _PUBLISHED.set(base_env, replace(_PUBLISHED.get(base_env) or FullMaps(), **fields))


def full_maps(env: EnvBase) -> FullMaps | None:
    """The :class:`FullMaps` of ``env`` (a TransformedEnv or its base env); None before the first reset."""
    return _PUBLISHED.get(env.base_env if isinstance(env, TransformedEnv) else env)


def env_chunks(n: int, envs: torch.Tensor | None, device: torch.device) -> tuple[torch.Tensor, ...]:
    """``envs`` (all ``n`` when None) as index tensors of 1 to :data:`FULL_MAP_CHUNK` envs (none for none)."""
    idx = torch.arange(n, device=device) if envs is None else envs.to(device)
    return idx.split(FULL_MAP_CHUNK) if len(idx) else ()


def _derive(grid: torch.Tensor, envs: torch.Tensor | None, dtype: torch.dtype, make) -> torch.Tensor:
    """``make(chunk)`` for the ``envs`` of a (N, F, F) ``grid``, chunk by chunk, into one new tensor."""
    chunks = env_chunks(grid.shape[0], envs, grid.device)
    out = torch.empty((sum(len(c) for c in chunks), *grid.shape[1:]), dtype=dtype, device=grid.device)
    start = 0
    for chunk in chunks:
        out[start : start + len(chunk)] = make(chunk)
        start += len(chunk)
    return out


def completed_full_map(maps: FullMaps, envs: torch.Tensor | None = None) -> torch.Tensor:
    """M_cmplt of ``envs`` (all when None): M_proj where a label is known, the guess elsewhere.

    Built on demand, :data:`FULL_MAP_CHUNK` envs at a time, into one new (len(envs), F, F) uint8 tensor:
    call it where a full completed map is really needed (pictures, tests), not per step.
    """
    if maps.guess is None:
        raise ValueError("no completed map: the env has no ConfidenceAwareFullMapper")
    projected = maps.projected
    return _derive(projected, envs, torch.uint8, lambda c: completed_map(projected[c], maps.guess[c]))


def confidence_full_map(maps: FullMaps, envs: torch.Tensor | None = None) -> torch.Tensor:
    """M_conf of ``envs`` (all when None) as (len(envs), F, F) float32 in [0, 1], 0 where never covered.

    A new tensor of 4 bytes per cell (420 MB for 64 envs of 1280^2): build it where it is needed.
    """
    if maps.confidence_levels is None:
        raise ValueError("no confidence map: the env has no ConfidenceAwareFullMapper")
    levels = maps.confidence_levels
    return _derive(levels, envs, torch.float32, lambda c: dequantize_confidence(levels[c]))
