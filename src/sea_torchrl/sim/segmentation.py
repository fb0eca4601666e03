"""A seeded noise model standing in for a learned semantic segmenter, and its config.

SEA segments its RGB frames with ACNet (``paper/sea-paper.tex``, "Panoramic Segmented Local Map"), not with
ground-truth labels, so that the map it builds carries real segmentation noise. The simulator renders exact
labels; :func:`corrupt_observation` turns them into plausible segmenter output, with the knobs of
:class:`SegmentationNoise` (``docs/rendering.md`` describes both models and their knobs):

- ``model="viewpoint"`` (the default): a pixel's label is misread with a probability that rises with the
  range and the obliquity of the surface it sees (from the renderer's exact depth,
  :func:`sea_torchrl.camera.view_geometry`), in blobs (a smooth random field thresholded against that
  probability), as a look-alike class (:data:`SIMILAR_CLASS_GROUPS`) more often than any other; labels
  bleed across segment edges, some pixels are left void, and depth noise grows with range. Every random
  number is a hash of the frame's episode seed, its step and a counter, so that a frame's noise does not
  depend on the batch it is drawn in (``episode_seed``, ``step``).
- ``model="uniform"``: the model before it (every 16-pixel tile of every frame misread with one
  probability as a uniform class, whole-segment confusions, bleed, flips, misses), drawn from one
  ``torch.Generator``; it stays so that results measured with it can be reproduced.

All knobs 0 (:meth:`SegmentationNoise.exact`) returns the inputs unchanged.

Examples:
    >>> import torch
    >>> from sea_torchrl.camera import Camera
    >>> camera = Camera(image_width=8, image_height=8)
    >>> depth, semantic = torch.full((2, 1, 8, 8), 2.0), torch.full((2, 8, 8), 3, dtype=torch.uint8)
    >>> d, s = corrupt_observation(depth, semantic, SegmentationNoise.exact())
    >>> d is depth and s is semantic
    True
    >>> seeds, steps, poses = torch.tensor([5, 6]), torch.tensor([0, 0]), torch.zeros(2, 3)
    >>> d, s = corrupt_observation(depth, semantic, SegmentationNoise(), camera=camera, episode_seed=seeds,
    ...                            step=steps, pose=poses)
    >>> bool(((s >= 0) & (s <= 40)).all()), s.dtype, d.shape
    (True, torch.uint8, torch.Size([2, 1, 8, 8]))
    >>> gen = torch.Generator().manual_seed(0)  # the uniform model draws from a generator
    >>> d, s = corrupt_observation(depth, semantic, SegmentationNoise(model="uniform", flip_prob=1.0,
    ...                            confusion_prob=0.0, boundary_prob=0.0, missing_prob=0.0), gen)
    >>> bool(((s >= 1) & (s <= 40)).all()), d is depth
    (True, True)
"""

from __future__ import annotations

import math
import statistics
from dataclasses import dataclass, fields

import numpy as np
import torch

from sea_torchrl.backend import check_backend, use_kernel
from sea_torchrl.camera import Camera
from sea_torchrl.sim._noise_tables import (
    FAR_M,
    NEAR_M,
    SIMILAR_CLASS_GROUPS,
    SIMILAR_COUNT,
    SIMILAR_TABLE,
    UNIT_24,
    ViewpointKnobs,
)
from sea_torchrl.sim._uniform_noise import bernoulli_positions, corrupt_uniform, random_words
from sea_torchrl.sim._viewpoint_noise import frame_keys, viewpoint_noise_torch, world_frames

#: The noise models of :class:`SegmentationNoise`.
NOISE_MODELS: tuple[str, ...] = ("viewpoint", "uniform")
#: The knobs that set how much noise each model adds (all 0: exact observations); a model ignores the other's,
#: ``boundary_prob`` and ``missing_prob`` serve both. ``blob_size``, ``lookalike_prob`` (viewpoint) and
#: ``region_size`` (uniform) shape the errors instead.
MODEL_KNOBS: dict[str, tuple[str, ...]] = {
    "viewpoint": ("misread_near", "misread_far", "misread_grazing", "boundary_prob", "missing_prob",
                  "depth_noise_far"),
    "uniform": ("confusion_prob", "boundary_prob", "flip_prob", "missing_prob", "depth_noise_std",
                "region_prob"),
}
_SIZES = ("blob_size", "region_size")  # int knobs, pixels
_LENGTHS = ("patch_size",)  # float knobs, metres, > 0
_MISREAD = ("misread_near", "misread_far", "misread_grazing")
_UNBOUNDED = ("depth_noise_far", "depth_noise_std")  # relative standard deviations, >= 0


@dataclass
class SegmentationNoise:
    """How far observations stray from the renderer's exact depth and labels (a structured-config node).

    Every knob of the chosen ``model`` set to 0 gives exact observations (:meth:`exact`).

    Args:
        model: ``viewpoint`` (errors that depend on how the surface is seen) or ``uniform`` (the model before
            it, kept to reproduce older results); each model reads only its own knobs (marked below).
        misread_near: viewpoint: probability that a labelled pixel is misread when its surface is 1 m away
            (``NEAR_M``, range along the ray) and seen head-on (cos of incidence 1), in (0, 1); 0 with the
            next two turns misreads off. The three defaults are calibrated on train (docs/results.md,
            "World v3": nearest frontier's ASCP / CovP 0.435 with best-view fusion and persistence 0.8).
        misread_far: viewpoint: the same at 5 m (``FAR_M``) head-on, in [misread_near, 1).
        misread_grazing: viewpoint: the same at 1 m seen at grazing incidence (cos 0), in [misread_near, 1).
            The probit of the probability is linear in range and in ``1 - cos`` through these three points:
            ``p = Phi(z_near + (range - 1 m) * (z_far - z_near) / 4 m + (1 - cos) * (z_grazing - z_near))``.
        blob_size: viewpoint: pixels between the nodes of the random field whose blobs are the misreads,
            an int >= 1 (a blob and its wrong class span about this many pixels).
        lookalike_prob: viewpoint: probability that a misread blob takes a look-alike of its true class
            (:data:`SIMILAR_CLASS_GROUPS`) where the class has one, in [0, 1]; otherwise, and for classes
            with none, one of the 39 other classes, uniformly. Void pixels stay void.
        persistence: viewpoint: how much of a surface's misread field is fixed to the surface rather than
            drawn anew per frame, in [0, 1]: the correlation of the field between two views of one world
            patch (0: every frame independent, as a segmenter run on unrelated images; 1: a patch seen
            twice under the same range and incidence is misread both times or neither). Where > 0 a patch's
            wrong class is fixed too. Only a closer or more head-on view (a lower misread threshold) can
            then read right what a farther view read wrong: repeated far views do not outvote the error.
        patch_size: viewpoint: side of the square world patches of the persistent field, metres, > 0.
        depth_noise_far: viewpoint: standard deviation of the relative depth error at 5 m; it grows in
            proportion to range: ``depth * max(0, 1 + depth_noise_far * range / 5 m * eps)``, >= 0.
        boundary_prob: both: per frame, labels bleed one pixel in one random direction (left, right, up or
            down): probability that a pixel takes the label of its neighbour on that side, in [0, 1],
            applied in steps of 1/256; only pixels on a semantic edge change.
        missing_prob: both: per pixel, probability of being left unsegmented (class 0, void), in [0, 1]
            (the viewpoint model counts it in steps of 2**-24).
        confusion_prob: uniform: per frame and per class present, probability that the whole segment of
            that class is labelled as a similar class (:data:`SIMILAR_CLASS_GROUPS`), in [0, 1].
        flip_prob: uniform: per pixel, probability of a uniformly random class in 1..40, in [0, 1].
        depth_noise_std: uniform: standard deviation of multiplicative Gaussian depth noise,
            ``depth * max(0, 1 + std * eps)``, >= 0 (0 depth stays 0).
        region_prob: uniform: per frame, the image is tiled into ``region_size`` pixel squares on a grid
            shifted by a random offset; each tile is misread with this probability, in [0, 1]: all its
            labelled (non-void) pixels take one class drawn uniformly from 1..40.
        region_size: uniform: side of the misread tiles, pixels, an int >= 1.

    The uniform model's defaults were calibrated on the ``val`` split (before the protocol reserved val for
    choosing); the viewpoint model's on ``train``, so that the nearest-frontier explorer ends its 500
    steps with ASCP / CovP near the paper's 0.44 (docs/results.md gives the figures and the commands).

    Examples:
        >>> SegmentationNoise.exact().is_exact, SegmentationNoise().is_exact
        (True, False)
        >>> SegmentationNoise(misread_near=0.0, misread_far=0.0, misread_grazing=0.0, boundary_prob=0.0,
        ...                   missing_prob=0.0, depth_noise_far=0.0).is_exact  # the uniform knobs are unread
        True
        >>> SegmentationNoise(flip_prob=1.5)
        Traceback (most recent call last):
        ...
        ValueError: SegmentationNoise.flip_prob must be a number in [0, 1]; got 1.5
    """

    # Not frozen: hydra uses this dataclass as a structured-config node, and frozen nodes refuse overrides.
    model: str = "viewpoint"
    misread_near: float = 0.15
    misread_far: float = 0.7
    misread_grazing: float = 0.7
    blob_size: int = 16
    lookalike_prob: float = 0.8
    persistence: float = 0.8
    patch_size: float = 0.25
    depth_noise_far: float = 0.008
    boundary_prob: float = 0.3
    missing_prob: float = 0.02
    confusion_prob: float = 0.1
    flip_prob: float = 0.01
    depth_noise_std: float = 0.0
    region_prob: float = 0.5
    region_size: int = 16

    def __post_init__(self) -> None:
        if self.model not in NOISE_MODELS:
            raise ValueError(f"SegmentationNoise.model must be one of {NOISE_MODELS}; got {self.model!r}")
        for name in _SIZES:
            size = getattr(self, name)
            if not (isinstance(size, int) and not isinstance(size, bool) and size >= 1):
                raise ValueError(f"SegmentationNoise.{name} must be an int >= 1 pixels; got {size!r}")
        for name in _LENGTHS:
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
                    and value > 0):
                raise ValueError(f"SegmentationNoise.{name} must be a finite number > 0 metres; "
                                 f"got {value!r}")
        for f in fields(self):
            if f.name in _SIZES or f.name in _LENGTHS or f.name == "model":
                continue
            value = getattr(self, f.name)
            upper = math.inf if f.name in _UNBOUNDED else 1.0
            allowed = "a finite number >= 0" if upper == math.inf else "a number in [0, 1]"
            number = isinstance(value, (int, float)) and not isinstance(value, bool)
            if not (number and math.isfinite(value) and 0.0 <= value <= upper):
                raise ValueError(f"SegmentationNoise.{f.name} must be {allowed}; got {value!r}")
        near, far, grazing = (getattr(self, name) for name in _MISREAD)
        if (near, far, grazing) != (0, 0, 0) and not (0 < near < 1 and far < 1 and grazing < 1):
            raise ValueError(f"SegmentationNoise.misread_near, misread_far and misread_grazing must all be 0 "
                             f"(no misreads) or all in (0, 1); got {near!r}, {far!r}, {grazing!r}")
        if far < near or grazing < near:
            raise ValueError(f"SegmentationNoise.misread_far and misread_grazing must be >= misread_near "
                             f"(errors rise with range and obliquity); got {far!r}, {grazing!r} < {near!r}")

    @classmethod
    def exact(cls) -> SegmentationNoise:
        """No noise at all: observations are the renderer's exact depth and labels (either model).

        Examples:
            >>> SegmentationNoise.exact().misread_near, SegmentationNoise.exact().flip_prob
            (0.0, 0.0)
        """
        shapes = (*_SIZES, *_LENGTHS, "model")
        return cls(**{f.name: 0.0 for f in fields(cls) if f.name not in shapes})

    @property
    def is_exact(self) -> bool:
        """True when every knob of the chosen model is 0 (the observations are the exact ones)."""
        return all(getattr(self, name) == 0 for name in MODEL_KNOBS[self.model])

    def viewpoint_knobs(self, max_depth: float | None = None) -> ViewpointKnobs:
        """The viewpoint model's knobs as its torch ops and kernel take them (probits, integer thresholds);
        ``max_depth`` (metres, None: no cut) turns noisy depths past it into 0.

        Examples:
            >>> k = SegmentationNoise().viewpoint_knobs()
            >>> round(k.z_near, 3), k.bleed_threshold, k.blob
            (-1.036, 77, 16)
        """
        probit = statistics.NormalDist().inv_cdf
        misread = self.misread_near > 0
        z_near, z_far, z_grazing = (probit(getattr(self, n)) if misread else 0.0 for n in _MISREAD)
        f32 = lambda x: float(np.float32(x))  # noqa: E731 - the twins compute in float32: exact constants
        return ViewpointKnobs(
            misread=misread, z_near=f32(z_near), slope_range=f32((z_far - z_near) / (FAR_M - NEAR_M)),
            slope_oblique=f32(z_grazing - z_near), blob=self.blob_size,
            lookalike_max=round(self.lookalike_prob * UNIT_24),
            bleed_threshold=round(self.boundary_prob * 256),
            missing_max=round(self.missing_prob * UNIT_24), depth_scale=f32(self.depth_noise_far / FAR_M),
            max_depth=math.inf if max_depth is None else float(max_depth),
            world_weight=f32(math.sqrt(self.persistence)),
            frame_weight=f32(math.sqrt(1.0 - self.persistence)),
            patch_inv=f32(1.0 / self.patch_size),
        )


def corrupt_observation(
    depth: torch.Tensor,
    semantic: torch.Tensor,
    noise: SegmentationNoise,
    generator: torch.Generator | None = None,
    max_depth: float | None = None,
    backend: str = "auto",
    mt_kernel: bool = False,
    *,
    camera: Camera | None = None,
    episode_seed: torch.Tensor | None = None,
    step: torch.Tensor | None = None,
    pose: torch.Tensor | None = None,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Segmenter-like noise on a batch of rendered frames (see :class:`SegmentationNoise`).

    Batched over frames without Python loops over frames or pixels. The inputs are never modified: they
    are returned as they are where their noise is 0, as new tensors otherwise. The viewpoint model gives
    each frame the noise of its ``(episode_seed, step)``, whatever the other frames of the batch; the
    uniform model draws from ``generator``, so one generator state gives one result.

    Args:
        depth: (N, 1, h, w) float32 metres of forward distance, 0 = no reading (the renderer's exact depth:
            the viewpoint model reads range and incidence from it).
        semantic: (N, h, w) uint8 class indices in [0, 41).
        noise: the knobs.
        generator: uniform model: the source of all randomness, on the inputs' device (unused otherwise).
        max_depth: if given, noisy depths beyond it (metres) read 0, as out-of-range readings do.
        backend: one of :data:`~sea_torchrl.backend.BACKENDS`: the per-pixel work with torch ops or, on a
            CPU, in one compiled loop (the same numbers).
        mt_kernel: uniform model: draw the boundary bleed's random bytes, on a CPU and unless ``backend`` is
            ``torch``, with the compiled copy of torch's Mersenne Twister (see :func:`random_words`; the
            same bytes and generator state, faster).
        camera: viewpoint model: the intrinsics of the frames (``h, w`` its image size).
        episode_seed: viewpoint model: (N,) int64, the seed of each frame's episode.
        step: viewpoint model: (N,) int64, each frame's step in its episode (0 at reset).
        pose: viewpoint model with misreads and ``persistence > 0``: (N, 3) float32 ``(x, y, theta)`` of
            each frame's camera (metres, radians), to find the world patch each pixel sees.

    Returns:
        ``(depth, semantic)`` of the input shapes and dtypes.

    Examples:
        >>> cam = Camera(image_width=32, image_height=32)
        >>> semantic = torch.zeros(1, 32, 32, dtype=torch.uint8); semantic[:, :, 16:] = 5  # void | table
        >>> noise = SegmentationNoise(misread_near=0.9, misread_far=0.9, misread_grazing=0.9,
        ...                           lookalike_prob=1.0, boundary_prob=0.0, missing_prob=0.0)
        >>> _, s = corrupt_observation(torch.ones(1, 1, 32, 32), semantic, noise, camera=cam,
        ...                            episode_seed=torch.tensor([3]), step=torch.tensor([0]),
        ...                            pose=torch.zeros(1, 3))
        >>> sorted(s[0, :, :16].unique().tolist()), set(s[0, :, 16:].unique().tolist()) <= {5, 7, 13, 26, 36}
        ([0], True)
    """
    _check(depth, semantic, noise)
    if max_depth is not None and not max_depth > 0:
        raise ValueError(f"max_depth must be None or > 0 metres; got {max_depth}")
    check_backend(backend)
    if noise.is_exact:
        return depth, semantic
    if noise.model == "uniform":
        if not isinstance(generator, torch.Generator):
            raise TypeError(f"generator must be a torch.Generator; got {type(generator).__name__}")
        if depth.device.type != generator.device.type:
            raise ValueError(f"depth, semantic and generator must share a device; got {depth.device}, "
                             f"{generator.device}")
        return corrupt_uniform(depth, semantic, noise, generator, max_depth, backend, mt_kernel)
    episode_seed, step = _viewpoint_inputs(depth, camera, episode_seed, step)
    world = None
    if noise.persistence > 0 and noise.misread_near > 0:  # the persistent field: where each pixel looks
        n = depth.shape[0]
        if not (isinstance(pose, torch.Tensor) and pose.shape == (n, 3) and pose.is_floating_point()):
            raise ValueError(f"the viewpoint noise model with persistence > 0 needs pose=, a ({n}, 3) float "
                             f"tensor of the frames' camera poses; got "
                             f"{getattr(pose, 'dtype', type(pose))} {tuple(getattr(pose, 'shape', ()))}")
        world = world_frames(episode_seed, pose.to(depth.device))
    args = (depth, semantic, camera, frame_keys(episode_seed, step), noise.viewpoint_knobs(max_depth), world)
    if not use_kernel(backend, depth.device):
        return viewpoint_noise_torch(*args)
    from sea_torchrl.sim._viewpoint_kernel import viewpoint_noise_kernel  # noqa: PLC0415 - numba loads slowly

    return viewpoint_noise_kernel(*args)


def _viewpoint_inputs(
    depth: torch.Tensor, camera: Camera | None, episode_seed: torch.Tensor | None, step: torch.Tensor | None
) -> tuple[torch.Tensor, torch.Tensor]:
    """The checked ``(episode_seed, step)`` of the viewpoint model, on the frames' device."""
    n, _, h, w = depth.shape
    if not isinstance(camera, Camera) or (camera.image_height, camera.image_width) != (h, w):
        raise ValueError(f"the viewpoint noise model needs camera=, a Camera of the frames' {h} x {w} "
                         f"pixels; got {camera!r}")
    for name, value in (("episode_seed", episode_seed), ("step", step)):
        if not (isinstance(value, torch.Tensor) and value.dtype == torch.int64 and value.shape == (n,)):
            raise ValueError(f"the viewpoint noise model needs {name}=, a ({n},) int64 tensor; got "
                             f"{getattr(value, 'dtype', type(value))} {tuple(getattr(value, 'shape', ()))}")
    return episode_seed.to(depth.device), step.to(depth.device)


def _check(depth: torch.Tensor, semantic: torch.Tensor, noise: SegmentationNoise) -> None:
    if not isinstance(noise, SegmentationNoise):
        raise TypeError(f"noise must be a SegmentationNoise; got {type(noise).__name__}")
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
    if depth.device != semantic.device:
        raise ValueError(f"depth and semantic must share a device; got {depth.device}, {semantic.device}")


__all__ = ["NOISE_MODELS", "MODEL_KNOBS", "SegmentationNoise", "corrupt_observation", "bernoulli_positions",
           "random_words", "SIMILAR_CLASS_GROUPS", "SIMILAR_TABLE", "SIMILAR_COUNT"]
