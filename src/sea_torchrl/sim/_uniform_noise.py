"""The uniform segmentation noise (``SegmentationNoise(model="uniform")``, the model before issue 14): every
frame drawn from one ``torch.Generator``, in a fixed order, so a generator state gives one result.

Region misreads (square tiles on a randomly shifted grid, each misread with one probability as one class
drawn from 1..40), whole-segment confusions with look-alikes, boundary bleed, then per-pixel flips and misses
and multiplicative depth noise, whatever the range or the viewing angle. It stays so that the results
measured with it (``docs/results.md``) can be reproduced with ``env.noise.model=uniform``. The per-pixel
label work runs as torch ops or in the compiled kernel of ``sim/_segmentation_kernel.py`` (the twin
``sim.corrupt_labels``); :func:`random_words` draws the bleed's bytes, optionally with the compiled copy of
torch's Mersenne Twister (the twin ``sim.random_words``). Use it through
:func:`sea_torchrl.sim.segmentation.corrupt_observation`.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import torch

from sea_torchrl.backend import check_backend, use_kernel
from sea_torchrl.categories import NUM_CLASSES
from sea_torchrl.sim._noise_tables import SIMILAR_COUNT, SIMILAR_TABLE
from sea_torchrl.sim._viewpoint_noise import bleed_labels

if TYPE_CHECKING:
    from sea_torchrl.sim.segmentation import SegmentationNoise


def corrupt_uniform(
    depth: torch.Tensor, semantic: torch.Tensor, noise: SegmentationNoise, generator: torch.Generator,
    max_depth: float | None, backend: str, mt_kernel: bool,
) -> tuple[torch.Tensor, torch.Tensor]:
    """The uniform model's noisy ``(depth, semantic)`` (checked inputs; see ``corrupt_observation``):
    depth noise, then region misreads, confusions and bleed, then flips and misses."""
    if noise.depth_noise_std > 0:
        depth = _noisy_depth(depth, noise.depth_noise_std, generator, max_depth)
    labels = _corrupt_labels(semantic, noise, generator, backend, mt_kernel)
    if noise.flip_prob > 0 or noise.missing_prob > 0:
        if labels is semantic:  # the pixel knobs write in place: never into the caller's tensor
            labels = semantic.clone()
        flat = labels.view(-1)
        if noise.flip_prob > 0:
            where = bernoulli_positions(flat.numel(), noise.flip_prob, generator)
            random = torch.randint(1, NUM_CLASSES, (where.numel(),), generator=generator, device=flat.device)
            flat.index_copy_(0, where, random.to(torch.uint8))
        if noise.missing_prob > 0:
            flat.index_fill_(0, bernoulli_positions(flat.numel(), noise.missing_prob, generator), 0)
    return depth, labels


def _corrupt_labels(
    semantic: torch.Tensor, noise: SegmentationNoise, generator: torch.Generator, backend: str,
    mt_kernel: bool,
) -> torch.Tensor:
    """Region misreads, then confusions, then boundary bleed: draws first (in that order, from the one
    generator), then the per-pixel work with torch ops or, on a CPU, in the compiled kernel."""
    n = semantic.shape[0]
    regions = confusion = bleed = None
    if noise.region_prob > 0:
        regions = _draw_regions(semantic, noise.region_prob, noise.region_size, generator)
    if noise.confusion_prob > 0:
        confusion = _draw_confusion(n, noise.confusion_prob, generator, semantic.device)
    if noise.boundary_prob > 0:
        bleed = _draw_bleed(semantic, noise.boundary_prob, generator, backend, mt_kernel)
    if regions is None and confusion is None and bleed is None:
        return semantic
    args = (semantic, regions, confusion, bleed, noise.region_size)
    if not use_kernel(backend, semantic.device):
        return _corrupt_labels_torch(*args)
    from sea_torchrl.sim._segmentation_kernel import corrupt_labels_kernel  # noqa: PLC0415 - numba loads slowly

    return corrupt_labels_kernel(*args)


def _corrupt_labels_torch(
    semantic: torch.Tensor, regions: tuple[torch.Tensor, torch.Tensor] | None, confusion: torch.Tensor | None,
    bleed: tuple[torch.Tensor, torch.Tensor | None, int] | None, region_size: int,
) -> torch.Tensor:
    """The noisy labels of ``semantic`` (n, h, w) uint8 with torch ops (any device), from the draws of
    :func:`_draw_regions`, :func:`_draw_confusion` and :func:`_draw_bleed` (None: the stage is off)."""
    labels = semantic
    if regions is not None:
        labels = _misread_regions(labels, *regions, region_size)
    if confusion is not None:
        labels = _confuse(labels, confusion)
    if bleed is not None:
        labels = bleed_labels(labels, *bleed)
    return labels


def bernoulli_positions(n: int, p: float, generator: torch.Generator) -> torch.Tensor:
    """Sorted indices of the successes of ``n`` independent Bernoulli(p) trials, in O(n p) draws.

    The gaps between successes are geometric, so only about ``n p`` numbers are drawn (instead of one per
    trial: a CPU generator spends about 3 ns per number).

    Args:
        n: number of trials.
        p: success probability in [0, 1].
        generator: the source of randomness; the result lies on its device.

    Returns:
        (M,) int64 increasing indices in [0, n).

    Examples:
        >>> gen = torch.Generator().manual_seed(0)
        >>> hits = bernoulli_positions(100_000, 0.01, gen)
        >>> 800 < hits.numel() < 1200, bool((hits.diff() > 0).all()), int(hits.max()) < 100_000
        (True, True, True)
    """
    device = generator.device
    if p <= 0 or n == 0:
        return torch.empty(0, dtype=torch.int64, device=device)
    if p >= 1:
        return torch.arange(n, device=device)
    mean = n * p
    # Enough gaps to pass n with overwhelming probability (mean + 6 sd); the loop draws more if not.
    count = int(mean + 6 * math.sqrt(mean * (1 - p)) + 16)
    ends, reached = [], 0
    while reached < n:
        # Geometric gaps by inversion, ceil(log(u) / log(1 - p)) of float64 uniforms: on a CPU exactly the
        # numbers (and the generator state) of Tensor.geometric_, which draws the same uniforms one at a
        # time; 2.5x faster (tests/test_segmentation.py checks the two agree).
        uniform = torch.rand(count, dtype=torch.float64, device=device, generator=generator)
        gaps = uniform.log_().div_(math.log1p(-p)).ceil_().long()
        ends.append(torch.cumsum(gaps, 0) + reached)
        reached = int(ends[-1][-1])
    where = (ends[0] if len(ends) == 1 else torch.cat(ends)).sub_(1)
    # Increasing: the successes are a prefix (a cut is cheaper than a boolean mask).
    return where[: int(torch.searchsorted(where, n))]


def _noisy_depth(
    depth: torch.Tensor, std: float, generator: torch.Generator, max_depth: float | None
) -> torch.Tensor:
    """``depth * max(0, 1 + std * eps)``, eps ~ N(0, 1) per pixel; readings past ``max_depth`` become 0."""
    noisy = torch.randn(depth.shape, generator=generator, device=depth.device).mul_(std).add_(1.0)
    noisy.clamp_(min=0.0).mul_(depth)
    if max_depth is not None:
        noisy.masked_fill_(noisy > max_depth, 0.0)
    return noisy


def _draw_confusion(n: int, p: float, generator: torch.Generator, dev: torch.device) -> torch.Tensor:
    """(n, 41) uint8 per-frame class maps: each class with prob. ``p`` mapped to one of its look-alikes."""
    table, count = SIMILAR_TABLE.to(dev), SIMILAR_COUNT.to(dev)
    hit = torch.rand((n, NUM_CLASSES), generator=generator, device=dev) < p
    pick = (torch.rand((n, NUM_CLASSES), generator=generator, device=dev) * count).long()
    pick = pick.clamp_(max=table.shape[1] - 1)
    lookalike = torch.gather(table.expand(n, -1, -1), 2, pick[..., None])[..., 0]
    return torch.where(hit & (count > 0), lookalike, torch.arange(NUM_CLASSES, device=dev)).to(torch.uint8)


def _confuse(semantic: torch.Tensor, relabel: torch.Tensor) -> torch.Tensor:
    """Each frame's labels through its class map ``relabel`` (n, 41): a confused class, all its pixels."""
    n, dev = semantic.shape[0], semantic.device
    # Per-frame class maps applied with one flat lookup: frame i's map starts at i * 41.
    first = torch.arange(n, device=dev, dtype=torch.int32) * NUM_CLASSES
    index = semantic.to(torch.int32) + first[:, None, None]
    return relabel.view(-1).index_select(0, index.view(-1)).view(semantic.shape)


def _draw_regions(
    semantic: torch.Tensor, p: float, size: int, generator: torch.Generator
) -> tuple[torch.Tensor, torch.Tensor]:
    """Per frame a grid offset (n, 2) int64 in [0, size) and the misread class of each tile (n, rows, cols)
    uint8, 0 where the tile is read right (each tile misread with prob. ``p`` as a class in 1..40)."""
    n, h, w = semantic.shape
    dev = semantic.device
    rows, cols = (h + size - 2) // size + 1, (w + size - 2) // size + 1  # tiles once the grid is shifted
    offset = torch.randint(size, (n, 2), generator=generator, device=dev)
    hit = torch.rand((n, rows, cols), generator=generator, device=dev) < p
    wrong = torch.randint(1, NUM_CLASSES, (n, rows, cols), generator=generator, device=dev)
    return offset, torch.where(hit, wrong, 0).to(torch.uint8)


def _tile_index(offset: torch.Tensor, size: int, h: int, w: int) -> tuple[torch.Tensor, torch.Tensor]:
    """The tile row of each pixel row (n, h) and tile column of each pixel column (n, w), int64."""
    dev = offset.device
    tile_row = (torch.arange(h, device=dev)[None, :] + offset[:, :1]) // size
    tile_col = (torch.arange(w, device=dev)[None, :] + offset[:, 1:]) // size
    return tile_row, tile_col


def _misread_regions(
    semantic: torch.Tensor, offset: torch.Tensor, tile: torch.Tensor, size: int
) -> torch.Tensor:
    """Labelled pixels of a misread tile take its class (tiles of ``size`` pixels, grids shifted by
    ``offset``)."""
    n, h, w = semantic.shape
    rows, cols = tile.shape[1:]
    # Pixel -> tile by index arithmetic: one gather from the flat (n, rows, cols) tile labels.
    tile_row, tile_col = _tile_index(offset, size, h, w)
    base = torch.arange(n, device=semantic.device)[:, None] * (rows * cols) + tile_row * cols  # (n, h)
    index = base[:, :, None] + tile_col[:, None, :]  # (n, h, w)
    misread = tile.view(-1)[index.view(-1)].view(n, h, w)
    return torch.where((misread > 0) & (semantic > 0), misread, semantic)


def _draw_bleed(
    semantic: torch.Tensor, p: float, generator: torch.Generator, backend: str, mt_kernel: bool
) -> tuple[torch.Tensor, torch.Tensor | None, int]:
    """Per frame one direction (n,) int64 (0 from the left, 1 right, 2 above, 3 below), one random byte per
    pixel (n, h, w) uint8 (None when every pixel bleeds) and the threshold (p in steps of 1/256) below
    which a pixel takes its neighbour's label. ``backend`` and ``mt_kernel`` pick how :func:`random_words`
    draws the bytes (the same bytes either way)."""
    n, h, w = semantic.shape
    side = torch.randint(4, (n,), generator=generator, device=semantic.device)
    threshold = round(p * 256)
    if threshold >= 256:
        return side, None, 256
    # Random bytes drawn as int64 words (8 pixels per generator call).
    words = random_words(-(-semantic.numel() // 8), generator, backend, mt_kernel)
    return side, words.view(torch.uint8)[: semantic.numel()].view(n, h, w), threshold


def random_words(
    count: int, generator: torch.Generator, backend: str = "auto", mt_kernel: bool = False
) -> torch.Tensor:
    """(count,) int64 ``torch.empty(count).random_(-2**63, 2**63 - 1, generator=generator)`` on the
    generator's device: one 64-bit draw per word, and the generator left in the state that call leaves.

    On a CPU the words are drawn from the full 64-bit range, which is faster: for a from-to range torch
    takes every draw modulo the range (2**64 - 1 here), which costs more than the draw. Both consume one
    64-bit number per word, so the generator ends in the same state, and the words differ only in their top
    bit, except the draw 2**64 - 1, mapped back. Other devices run the from-to call.

    With ``mt_kernel`` (on a CPU, unless ``backend`` is ``torch``) the words come from a compiled copy of
    torch's Mersenne Twister run on the generator's state (``sim/_torch_random_kernel.py``), 3-4x faster
    than torch's serial per-word loop. It reads and writes ATen's private state layout, so it checks itself
    against torch once per process and falls back to torch's call (one warning) if it does not reproduce it.

    Args:
        count: number of words, >= 0.
        generator: the source of randomness; the words lie on its device.
        backend: one of :data:`~sea_torchrl.backend.BACKENDS`.
        mt_kernel: allow the compiled Mersenne Twister (the same words either way).

    Examples:
        >>> a, b, c = (torch.Generator().manual_seed(3) for _ in range(3))
        >>> words = random_words(1000, a)
        >>> torch.equal(words, torch.empty(1000, dtype=torch.int64).random_(-2**63, 2**63 - 1, generator=b))
        True
        >>> fast = random_words(1000, c, mt_kernel=True)  # the compiled Mersenne Twister
        >>> torch.equal(fast, words), torch.equal(a.get_state(), c.get_state())
        (True, True)
    """
    check_backend(backend)
    if mt_kernel and use_kernel(backend, generator.device):
        from sea_torchrl.sim import _torch_random_kernel as mt  # noqa: PLC0415 - numba loads slowly

        words = mt.int64_words(count, generator) if mt.available() else None
        if words is not None:  # None: a generator state it does not know (nothing drawn)
            return words
    return _random_words_torch(count, generator)


def _random_words_torch(count: int, generator: torch.Generator) -> torch.Tensor:
    """:func:`random_words` with torch's own generator calls."""
    words = torch.empty(count, dtype=torch.int64, device=generator.device)
    if generator.device.type != "cpu":
        return words.random_(-(2**63), 2**63 - 1, generator=generator)
    words.random_(-(2**63), None, generator=generator).bitwise_xor_(-(2**63))
    return words.masked_fill_(words == 2**63 - 1, -(2**63))
