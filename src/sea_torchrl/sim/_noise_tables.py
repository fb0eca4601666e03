"""Constants and tables the segmentation-noise models and their twins share (torch ops and CPU kernels).

- :data:`SIMILAR_CLASS_GROUPS` and its lookup tables: which classes a segmenter mistakes for one another;
- the counter-based hash (splitmix64's constants, the stream numbers): the viewpoint model draws every random
  number as ``mix(key + (counter + 1) * GOLDEN)`` on 64-bit words, so that a frame's noise depends only on
  its key (episode seed and step) and not on the batch it is drawn in;
- :data:`NORMAL_QUANTILES`: standard normal numbers indexed by 12 random bits (no transcendental function
  per number, so both backends get the same bits on any batch);
- :func:`blob_weights`: the bilinear weights of the viewpoint model's smooth random field.
"""

from __future__ import annotations

import functools
import statistics
from typing import NamedTuple

import numpy as np
import torch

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


def _signed(word: int) -> int:
    """The int64 with the bits of the 64-bit unsigned ``word`` (torch has no uint64 arithmetic)."""
    return word - 2**64 if word >= 2**63 else word


#: splitmix64 (Steele, Lea and Flood 2014, the seeder of xoshiro): the counter step (2**64 / golden ratio)
#: and the two multipliers of its output mix, as int64 words.
GOLDEN, MIX1, MIX2 = (_signed(w) for w in (0x9E3779B97F4A7C15, 0xBF58476D1CE4E5B9, 0x94D049BB133111EB))
#: The mix's right shifts (logical shifts: torch's ``>>`` on int64 is arithmetic, so it masks the top bits).
SHIFTS = (30, 27, 31)

#: Streams of a frame: each is keyed by ``hash(frame key, stream)`` and counted by grid node or pixel.
STREAM_FIELD, STREAM_CLASS, STREAM_PIXEL, STREAM_SIDE = 0, 1, 2, 3
#: Streams of an episode (the world-anchored part of the field, the same in every frame): keyed by
#: ``hash(mix(episode seed), stream)`` and counted by world patch (:class:`WorldFrames`).
STREAM_WORLD_FIELD, STREAM_WORLD_CLASS = 4, 5

#: Bits of a pixel's word: [52, 64) its depth noise's normal, [28, 52) its missing draw, [0, 8) its bleed
#: byte. Bits of a grid node's class word: [40, 64) the look-alike draw, [0, 16) which class.
NORMAL_SHIFT, MISSING_SHIFT, LOOKALIKE_SHIFT = 52, 28, 40
#: 2**24: the look-alike and missing draws are 24-bit integers, their probabilities counted in 2**-24.
UNIT_24 = 1 << 24


def _normal_quantiles(bits: int = 12) -> np.ndarray:
    """(2**bits,) float32: the standard normal's quantiles at the midpoints of 2**bits equal bins, scaled
    to unit variance (the tails past 3.6 sd are cut)."""
    n = 1 << bits
    quantiles = np.array([statistics.NormalDist().inv_cdf((k + 0.5) / n) for k in range(n)])
    return (quantiles / np.sqrt(np.mean(quantiles**2))).astype(np.float32)


#: (4096,) float32 standard normal numbers, indexed by the top 12 bits of a random word.
NORMAL_QUANTILES = _normal_quantiles()
NORMAL_QUANTILES_TORCH = torch.from_numpy(NORMAL_QUANTILES)

#: The ranges, metres, at which SegmentationNoise's misread knobs are stated (head-on at NEAR_M, FAR_M).
NEAR_M, FAR_M = 1.0, 5.0


class BlobWeights(NamedTuple):
    """Bilinear interpolation along one image axis of ``length`` pixels from grid nodes ``size`` pixels
    apart: pixel ``k`` (centre at ``k + 0.5``) lies between nodes ``first[k]`` and ``first[k] + 1``."""

    first: np.ndarray  # (length,) int64, the node before each pixel
    before: np.ndarray  # (length,) float32, weight of node first[k], normalised (see blob_weights)
    after: np.ndarray  # (length,) float32, weight of node first[k] + 1
    nearest: np.ndarray  # (length,) int64, the node nearest each pixel
    nodes: int  # nodes along the axis


@functools.cache
def blob_weights(length: int, size: int) -> BlobWeights:
    """The :class:`BlobWeights` of an axis of ``length`` pixels under nodes ``size`` pixels apart.

    Each pair of weights is divided by its Euclidean norm, so that interpolating independent standard
    normals of the nodes along both axes gives a standard normal at every pixel (the norms of the two axes
    multiply): the field's blobs are smooth and its marginal is exact.

    Examples:
        >>> wts = blob_weights(8, 4)
        >>> wts.nodes, wts.first.tolist(), wts.nearest.tolist()
        (3, [0, 0, 0, 0, 1, 1, 1, 1], [0, 0, 1, 1, 1, 1, 2, 2])
        >>> bool(np.allclose(wts.before**2 + wts.after**2, 1.0))
        True
    """
    position = (np.arange(length) + 0.5) / size
    first = np.floor(position).astype(np.int64)
    frac = position - first
    norm = np.sqrt((1 - frac) ** 2 + frac**2)
    arrays = (first, ((1 - frac) / norm).astype(np.float32), (frac / norm).astype(np.float32),
              first + (frac >= 0.5))
    for a in arrays:
        a.setflags(write=False)
    return BlobWeights(*arrays, int(first[-1]) + 2)


class ViewpointKnobs(NamedTuple):
    """The viewpoint model's knobs as the twins use them (derived from a SegmentationNoise and the camera).

    A pixel's label is misread where the smooth standard-normal field is below
    ``z_near + slope_range * (range - NEAR_M) + slope_oblique * (1 - cos)`` (float32 arithmetic in that
    order): the probit of the misread probability. The field is the frame's blob field, or, with
    ``world_weight > 0``, ``world_weight * (normal of the pixel's world patch) + frame_weight * (blob
    field)``: a standard normal whose world part is the same in every view of the patch.
    """

    misread: bool  # misreads on
    z_near: float  # probit of the misread probability head-on at NEAR_M (a float32 value)
    slope_range: float  # its rise per metre of range (a float32 value)
    slope_oblique: float  # its rise from head-on (cos 1) to grazing (cos 0) (a float32 value)
    blob: int  # pixels between the field's grid nodes
    lookalike_max: int  # a misread takes a look-alike where its 24-bit draw is below this
    bleed_threshold: int  # a pixel bleeds where its byte is below this (0 none, 256 all)
    missing_max: int  # a pixel is left void where its 24-bit draw is below this
    depth_scale: float  # relative depth noise sd per metre of range (a float32 value; 0 = exact depth)
    max_depth: float  # noisy depths past it read 0, metres (inf: no cut)
    world_weight: float  # sqrt(persistence): the world patch normal's weight (float32; 0 = off)
    frame_weight: float  # sqrt(1 - persistence): weight of the frame's blob field (a float32 value)
    patch_inv: float  # 1 / the world patch's side, per metre (a float32 value)


class WorldFrames(NamedTuple):
    """Where each frame was taken, for the world-anchored part of the viewpoint model's field.

    A pixel's world patch is ``(floor(x * patch_inv), floor(y * patch_inv))`` of the world point its
    exact depth hits, ``x = (px + cos * forward) - sin * (forward * left)`` and
    ``y = (py + sin * forward) + cos * (forward * left)`` in float32 (``camera_to_world``'s order).
    """

    pose: torch.Tensor  # (n, 4) float32: the camera's x, y (metres), cos and sin of its heading
    keys: torch.Tensor  # (n, 2) int64: the episode's world-field and world-class keys
