"""A seeded noise model standing in for a learned semantic segmenter.

SEA segments its RGB frames with ACNet (``paper/sea-paper.tex``, "Panoramic Segmented Local Map"), not with
ground-truth labels, so that the map it builds carries real segmentation noise. The simulator renders exact
labels; :func:`corrupt_observation` turns them into plausible segmenter output with four kinds of error,
each a knob of :class:`SegmentationNoise` that 0 switches off:

- *confusion*: a whole segment (every pixel of one class in a frame) gets the label of a similar class
  (:data:`SIMILAR_CLASS_GROUPS`), the typical error of a segmenter that finds an object but misnames it;
- *boundary*: labels bleed one pixel across segment edges;
- *flip*: salt-and-pepper pixels with a uniformly random class;
- *missing*: pixels left unsegmented (void);
- *region*: square patches of the image misread as one wrong class (a segmenter's confident mistake on a
  textured or badly lit patch: a stretch of floor read as ``objects``, a wall patch as ``picture``).
  This is the error that dominates what a learned segmenter gets wrong in the map: it is what the default
  calibrates (see :class:`SegmentationNoise`).

Depth can get multiplicative Gaussian noise as well (off by default: the paper uses Habitat's exact depth).
All randomness comes from the ``torch.Generator`` passed in; all knobs 0 returns the inputs unchanged.

Examples:
    >>> import torch
    >>> depth, semantic = torch.full((2, 1, 4, 4), 2.0), torch.full((2, 4, 4), 3, dtype=torch.uint8)
    >>> gen = torch.Generator().manual_seed(0)
    >>> d, s = corrupt_observation(depth, semantic, SegmentationNoise.exact(), gen)
    >>> d is depth and s is semantic
    True
    >>> d, s = corrupt_observation(depth, semantic, SegmentationNoise(flip_prob=1.0, confusion_prob=0.0,
    ...                            boundary_prob=0.0, missing_prob=0.0), gen)
    >>> bool(((s >= 1) & (s <= 40)).all()), s.dtype, d is depth
    (True, torch.uint8, True)
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import torch

from sea_torchrl.backend import check_backend, use_kernel
from sea_torchrl.categories import CLASS_INDEX, NUM_CLASSES

#: Groups of classes a segmenter mistakes for one another (one class may sit in several groups; a confused
#: segment takes a class drawn uniformly from the union of its groups). Chosen from the look-alikes among
#: the mpcat40 categories: same shape or role, same place in a room. Classes in no group (void, floor,
#: door, stairs, ceiling, fireplace, railing, gym_equipment) are never confused.
SIMILAR_CLASS_GROUPS: tuple[tuple[str, ...], ...] = (
    ("chair", "stool", "seating"),  # seats
    ("sofa", "seating", "bed", "cushion"),  # upholstered furniture
    ("table", "counter", "cabinet", "chest_of_drawers", "furniture"),  # flat-topped furniture
    ("shelving", "cabinet", "appliances"),  # tall storage and appliances
    ("picture", "mirror", "board_panel", "tv_monitor", "window"),  # flat rectangles on walls
    ("curtain", "blinds", "window"),  # window dressing
    ("sink", "toilet", "bathtub", "shower"),  # bathroom fixtures
    ("towel", "clothes", "cushion"),  # textiles
    ("objects", "misc", "clothes", "plant", "lighting"),  # clutter
    ("wall", "column", "beam"),  # structure
)


def _similar_classes() -> tuple[torch.Tensor, torch.Tensor]:
    """(41, G) int64 table of each class's look-alikes (padded with the class itself), (41,) their count."""
    similar = [set() for _ in range(NUM_CLASSES)]
    for group in SIMILAR_CLASS_GROUPS:
        members = [CLASS_INDEX[name] for name in group]
        for c in members:
            similar[c].update(m for m in members if m != c)
    width = max(len(s) for s in similar)
    table = torch.tensor([sorted(s) + [c] * (width - len(s)) for c, s in enumerate(similar)])
    return table, torch.tensor([len(s) for s in similar])


#: (41, G) int64: row ``c`` lists the classes ``c`` may be confused with (then repeats ``c``).
SIMILAR_TABLE, SIMILAR_COUNT = _similar_classes()


@dataclass(frozen=True)
class SegmentationNoise:
    """How far observations stray from the renderer's exact depth and labels (a structured-config node).

    Every knob set to 0 gives exact observations (:meth:`exact`).

    Args:
        confusion_prob: per frame and per class present, probability that the whole segment of that class is
            labelled as a similar class (:data:`SIMILAR_CLASS_GROUPS`), in [0, 1].
        boundary_prob: per frame, labels bleed one pixel in one random direction (left, right, up or down):
            probability that a pixel takes the label of its neighbour on that side, in [0, 1], applied in
            steps of 1/256; only pixels on a semantic edge change.
        flip_prob: per pixel, probability of a uniformly random class in 1..40, in [0, 1].
        missing_prob: per pixel, probability of being left unsegmented (class 0, void), in [0, 1].
        depth_noise_std: standard deviation of multiplicative Gaussian depth noise,
            ``depth * max(0, 1 + std * eps)``, >= 0 (0 depth stays 0).
        region_prob: per frame, the image is tiled into ``region_size`` pixel squares on a grid shifted by
            a random offset; each tile is misread with this probability, in [0, 1]: all its labelled
            (non-void) pixels take one class drawn uniformly from 1..40.
        region_size: side of the misread tiles, pixels, an int >= 1.

    The defaults are calibrated so that the nearest-frontier explorer on the ``val`` split ends its 500
    steps with ASCP / CovP in the paper's band (0.44 with ACNet segmentation; docs/results.md gives the
    measured figure and the command): the region misreads carry most of it, the other knobs add the
    boundary and pixel errors a segmenter makes.

    Examples:
        >>> SegmentationNoise.exact().is_exact, SegmentationNoise().is_exact
        (True, False)
        >>> SegmentationNoise(flip_prob=1.5)
        Traceback (most recent call last):
        ...
        ValueError: SegmentationNoise.flip_prob must be a number in [0, 1]; got 1.5
    """

    confusion_prob: float = 0.1
    boundary_prob: float = 0.3
    flip_prob: float = 0.01
    missing_prob: float = 0.02
    depth_noise_std: float = 0.0
    region_prob: float = 0.5
    region_size: int = 16

    def __post_init__(self) -> None:
        size = self.region_size
        if not (isinstance(size, int) and not isinstance(size, bool) and size >= 1):
            raise ValueError(f"SegmentationNoise.region_size must be an int >= 1 pixels; got {size!r}")
        for f in fields(self):
            if f.name == "region_size":
                continue
            value = getattr(self, f.name)
            upper = math.inf if f.name == "depth_noise_std" else 1.0
            allowed = "a finite number >= 0" if upper == math.inf else "a number in [0, 1]"
            number = isinstance(value, (int, float)) and not isinstance(value, bool)
            if not (number and math.isfinite(value) and 0.0 <= value <= upper):
                raise ValueError(f"SegmentationNoise.{f.name} must be {allowed}; got {value!r}")

    @classmethod
    def exact(cls) -> SegmentationNoise:
        """No noise at all: observations are the renderer's exact depth and labels.

        Examples:
            >>> SegmentationNoise.exact().flip_prob
            0.0
        """
        return cls(**{f.name: 0.0 for f in fields(cls) if f.name != "region_size"})

    @property
    def is_exact(self) -> bool:
        """True when every knob is 0."""
        return all(getattr(self, f.name) == 0 for f in fields(self) if f.name != "region_size")


def corrupt_observation(
    depth: torch.Tensor,
    semantic: torch.Tensor,
    noise: SegmentationNoise,
    generator: torch.Generator,
    max_depth: float | None = None,
    backend: str = "auto",
    mt_kernel: bool = False,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Segmenter-like noise on a batch of rendered frames (see :class:`SegmentationNoise`).

    Batched over frames without Python loops over frames or pixels; the same generator state gives the
    same output. The inputs are never modified: they are returned as they are where their noise is 0, as
    new tensors otherwise. Cost on a CPU grows with ``(flip_prob + missing_prob)`` times the pixel count
    (sparse draws), plus one dense pass per enabled confusion, boundary or depth knob.

    Args:
        depth: (N, 1, h, w) float32 metres of forward distance, 0 = no reading.
        semantic: (N, h, w) uint8 class indices in [0, 41).
        noise: the knobs.
        generator: the source of all randomness, on the inputs' device.
        max_depth: if given, noisy depths beyond it (metres) read 0, as out-of-range readings do.
        backend: one of :data:`~sea_torchrl.backend.BACKENDS`: the per-pixel label work with torch ops
            or, on a CPU, in one compiled loop (the same labels).
        mt_kernel: draw the boundary bleed's random bytes, on a CPU and unless ``backend`` is ``torch``,
            with the compiled copy of torch's Mersenne Twister (see :func:`random_words`; the same bytes
            and generator state, faster).

    Returns:
        ``(depth, semantic)`` of the input shapes and dtypes.

    Examples:
        >>> gen = torch.Generator().manual_seed(1)
        >>> semantic = torch.zeros(1, 8, 8, dtype=torch.uint8); semantic[:, :, 4:] = 5  # void | table
        >>> _, s = corrupt_observation(torch.ones(1, 1, 8, 8), semantic, SegmentationNoise(
        ...     confusion_prob=1.0, boundary_prob=0.0, flip_prob=0.0, missing_prob=0.0), gen)
        >>> sorted(s.unique().tolist())[0], int(s[0, 0, 7]) in (7, 13, 26, 36)  # void stays; a look-alike
        (0, True)
    """
    _check(depth, semantic, noise, generator)
    if max_depth is not None and not max_depth > 0:
        raise ValueError(f"max_depth must be None or > 0 metres; got {max_depth}")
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
        labels = _bleed(labels, *bleed)
    return labels


def _check(
    depth: torch.Tensor, semantic: torch.Tensor, noise: SegmentationNoise, generator: torch.Generator
) -> None:
    if not isinstance(noise, SegmentationNoise):
        raise TypeError(f"noise must be a SegmentationNoise; got {type(noise).__name__}")
    if not isinstance(generator, torch.Generator):
        raise TypeError(f"generator must be a torch.Generator; got {type(generator).__name__}")
    if not (isinstance(depth, torch.Tensor) and depth.dtype == torch.float32 and depth.ndim == 4
            and depth.shape[1] == 1):
        raise TypeError(f"depth must be a (N, 1, h, w) float32 tensor; got "
                        f"{getattr(depth, 'dtype', type(depth))} {tuple(getattr(depth, 'shape', ()))}")
    expected = (depth.shape[0], *depth.shape[2:])
    if not (isinstance(semantic, torch.Tensor) and semantic.dtype == torch.uint8
            and tuple(semantic.shape) == expected):
        raise TypeError(f"semantic must be a {expected} uint8 tensor; got "
                        f"{getattr(semantic, 'dtype', type(semantic))} "
                        f"{tuple(getattr(semantic, 'shape', ()))}")
    if depth.device != semantic.device or depth.device.type != generator.device.type:
        raise ValueError(f"depth, semantic and generator must share a device; got {depth.device}, "
                         f"{semantic.device}, {generator.device}")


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


def _bleed(
    semantic: torch.Tensor, side: torch.Tensor, random: torch.Tensor | None, threshold: int
) -> torch.Tensor:
    """Each pixel whose byte is below ``threshold`` takes its neighbour's label on its frame's ``side``."""
    n, h, w = semantic.shape
    dev = semantic.device
    # The four neighbour images (the image edge repeats itself): from the left, right, above, below.
    shifted = torch.empty((4, n, h, w), dtype=torch.uint8, device=dev)
    shifted[0, :, :, 1:], shifted[0, :, :, 0] = semantic[:, :, :-1], semantic[:, :, 0]
    shifted[1, :, :, :-1], shifted[1, :, :, -1] = semantic[:, :, 1:], semantic[:, :, -1]
    shifted[2, :, 1:], shifted[2, :, 0] = semantic[:, :-1], semantic[:, 0]
    shifted[3, :, :-1], shifted[3, :, -1] = semantic[:, 1:], semantic[:, -1]
    neighbour = shifted.view(4 * n, h, w).index_select(0, side * n + torch.arange(n, device=dev))
    if random is None:
        return neighbour
    take = (random < threshold).view(torch.uint8).neg_()  # 0x00 or 0xff
    # Branch-free select (torch.where is slow on random masks): semantic ^ ((semantic ^ neighbour) & take).
    return neighbour.bitwise_xor_(semantic).bitwise_and_(take).bitwise_xor_(semantic)


__all__ = ["SegmentationNoise", "corrupt_observation", "bernoulli_positions", "random_words",
           "SIMILAR_CLASS_GROUPS", "SIMILAR_TABLE", "SIMILAR_COUNT"]
