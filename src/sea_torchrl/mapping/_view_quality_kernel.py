""":func:`~sea_torchrl.mapping.view_quality.view_quality` for one image row, compiled: the projection kernel's
per-pixel view quality, the same bytes as the torch ops give (``tests/test_twins.py``, through
``mapping.project_frame`` with ``near_range``).

It repeats :func:`~sea_torchrl.camera.view_geometry`'s float32 operations in their order (central
differences of the depth per unit slope, the normal through a correctly rounded square root, as
:func:`~sea_torchrl.camera.sqrt32`, its cosine to the ray, the range), then the quality's; the ray tables
come from torch (``mapping._rays.view_tables``). The per-pixel helpers are branch-free (selects, not jumps)
and the image's inner columns run in their own loop, so that the compiler vectorises them.
"""

from __future__ import annotations

import numba
import numpy as np

_ZERO, _ONE, _TINY = np.float32(0.0), np.float32(1.0), np.float32(1e-12)


@numba.njit(cache=True, inline="always", error_model="numpy")
def _slope_derivative(z, before, after, has_before, has_after, step):  # pragma: no cover - compiled
    """``dz / d(slope)`` at one pixel from its two neighbours' depths, as ``camera._slope_derivative``:
    central over valid neighbours (depth > 0 and on the image), one-sided where one is missing, 0 where both
    are; the slope falls by ``step`` per pixel."""
    use_before = has_before & (before > _ZERO)
    use_after = has_after & (after > _ZERO)
    zb = before if use_before else z
    za = after if use_after else z
    pixels = np.float32(use_before) + np.float32(use_after)
    slope = (zb - za) / max(pixels * step, step)
    return slope if pixels > _ZERO else _ZERO


@numba.njit(cache=True, inline="always", error_model="numpy")
def _pixel_quality(z, p, q, left, up, ray, near):  # pragma: no cover - compiled
    """The stored quality (uint8) of a pixel of depth ``z`` with depth derivatives ``p``, ``q``."""
    t = z + p * left
    t = t + q * up
    normal = np.sqrt(t * t + p * p + q * q)
    valid = z > _ZERO
    cos = min(z / max(normal * ray, _TINY), _ONE)
    cos = cos if valid else _ZERO
    rng = z * ray if valid else _ZERO
    quality = cos * near / max(rng, near)
    return np.uint8(np.floor(quality * np.float32(255.0) + np.float32(0.5)))


@numba.njit(cache=True, inline="always", error_model="numpy")
def view_quality_row(depth, r, left, up, ray, slope_col, slope_row, near, out):  # pragma: no cover - compiled
    """``view_quality`` of image row ``r`` of one env's depth, into ``out``.

    Args:
        depth: (h, w) float32 metres, 0 = no reading; r: the row.
        left, up, ray: (w,), (h,), (h, w) float32 ray slopes and lengths; slope_col, slope_row: float32
            1 / fx and 1 / fy.
        near: float32 metres, the quality's ``near_range``.
        out: (w,) uint8 out.
    """
    h, w = depth.shape
    here, above, below = depth[r], depth[max(r - 1, 0)], depth[min(r + 1, h - 1)]
    has_above, has_below = r > 0, r < h - 1
    b, lengths = up[r], ray[r]
    for c in range(1, w - 1):  # inner columns: both neighbours on the image
        z = here[c]
        p = _slope_derivative(z, here[c - 1], here[c + 1], True, True, slope_col)
        q = _slope_derivative(z, above[c], below[c], has_above, has_below, slope_row)
        out[c] = _pixel_quality(z, p, q, left[c], b, lengths[c], near)
    for c in (0, w - 1):  # the edge columns (one and the same when w == 1)
        z = here[c]
        p = _slope_derivative(z, here[max(c - 1, 0)], here[min(c + 1, w - 1)], c > 0, c < w - 1, slope_col)
        q = _slope_derivative(z, above[c], below[c], has_above, has_below, slope_row)
        out[c] = _pixel_quality(z, p, q, left[c], b, lengths[c], near)
