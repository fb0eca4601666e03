"""How well each pixel sees its surface, in one byte: the view quality that evidence fusion ranks views by.

A pixel's quality is ``cos / max(range / near_range, 1)``: the cosine of the angle between its ray and the
surface normal (1 head-on, 0 grazing) over its range in units of ``near_range`` (views closer than
``near_range`` count as that close), from :func:`~sea_torchrl.camera.view_geometry` on the depth the mapper
observes. It lies in [0, 1] and is stored as ``round(255 * quality)``, uint8: 255 for a head-on view from
``near_range`` or closer, 51 head-on at 5 m with the default 1 m, 0 for a pixel without depth.

:func:`~sea_torchrl.mapping.projection.project_frame` (with ``near_range``) hands each observed cell the
quality of the pixel whose label it keeps, and :func:`~sea_torchrl.mapping.fusion.fuse_window` ranks a
cell's views by it (``fusion="best_view"``) or weighs its class votes by it (``fusion="votes"``).

Examples:
    >>> from sea_torchrl.camera import Camera
    >>> cam = Camera(image_width=4, image_height=4, hfov_deg=90.0)
    >>> wall = torch.full((1, 1, 4, 4), 2.0)                      # a frontal wall 2 m ahead
    >>> view_quality(wall, cam, near_range=1.0)[0, 1].tolist()    # row 1: left 0.75, 0.25, -0.25, -0.75
    [78, 113, 113, 78]
"""

from __future__ import annotations

import math

import torch

from sea_torchrl.camera import Camera, view_geometry

#: The largest stored quality: a head-on view from ``near_range`` or closer.
QUALITY_LEVELS = 255
#: Bits of a quality: the projection ranks a point by ``key << QUALITY_BITS | quality``.
QUALITY_BITS = 8
#: Default ``near_range``, metres: about the nearest floor the default camera sees (its blind distance, 0.9 m
#: for 0.88 m height and a 79 degree field of view), so floor views rank by range and incidence throughout.
NEAR_RANGE = 1.0


def check_near_range(near_range: float) -> None:
    """``near_range`` is a finite number of metres > 0."""
    if not (isinstance(near_range, (int, float)) and math.isfinite(near_range) and near_range > 0):
        raise ValueError(f"near_range must be a finite number of metres > 0; got {near_range!r}")


def view_quality(depth: torch.Tensor, camera: Camera, near_range: float) -> torch.Tensor:
    """Per-pixel view quality ``round(255 * cos / max(range / near_range, 1))`` (module docstring).

    Args:
        depth: (N, 1, h, w) float32 forward depth, metres, 0 = no reading; ``h, w`` the camera's.
        camera: the intrinsics.
        near_range: metres, > 0: views from this close or closer rank by their incidence alone.

    Returns:
        (N, h, w) uint8 in [0, 255], 0 where the depth has no reading (0, negative or NaN).
    """
    check_near_range(near_range)
    rng, cos = view_geometry(depth, camera)
    near = torch.tensor(near_range, dtype=torch.float32, device=depth.device)
    # float32 ops in this order (the projection kernel repeats them): cos * near / max(range, near).
    quality = cos.mul(near).div_(torch.maximum(rng, near))
    return quality.mul_(QUALITY_LEVELS).add_(0.5).floor_().to(torch.uint8)
