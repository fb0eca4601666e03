""":func:`~sea_torchrl.mapping.view_quality.view_quality` for one image row, compiled: the projection kernel's
per-pixel view quality, the same bytes as the torch ops give (``tests/test_twins.py``, through
``mapping.project_frame`` with ``near_range``).

It repeats :func:`~sea_torchrl.camera.view_geometry`'s float32 operations in their order (central
differences of the depth per unit slope, the normal through a correctly rounded square root, as
:func:`~sea_torchrl.camera.sqrt32`, its cosine to the ray, the range), then the quality's; the ray tables
come from torch (``mapping._rays.view_tables``).
"""

from __future__ import annotations

import numba
import numpy as np


@numba.njit(cache=True, inline="always")
def _slope_derivative(z, before, after, has_before, has_after, step):  # pragma: no cover - compiled
    """``dz / d(slope)`` at one pixel from its two neighbours' depths, as ``camera._slope_derivative``:
    central over valid neighbours (depth > 0 and on the image), one-sided where one is missing, 0 where both
    are; the slope falls by ``step`` per pixel."""
    use_before = has_before and before > np.float32(0.0)
    use_after = has_after and after > np.float32(0.0)
    zb = before if use_before else z
    za = after if use_after else z
    pixels = np.float32(use_before) + np.float32(use_after)
    if pixels > np.float32(0.0):
        return (zb - za) / max(pixels * step, step)
    return np.float32(0.0)


@numba.njit(cache=True, inline="always")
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
    zero, one, tiny = np.float32(0.0), np.float32(1.0), np.float32(1e-12)
    here, above, below = depth[r], depth[max(r - 1, 0)], depth[min(r + 1, h - 1)]
    b, lengths = up[r], ray[r]
    for c in range(w):
        z = here[c]
        p = _slope_derivative(z, here[max(c - 1, 0)], here[min(c + 1, w - 1)], c > 0, c < w - 1, slope_col)
        q = _slope_derivative(z, above[c], below[c], r > 0, r < h - 1, slope_row)
        t = z + p * left[c]
        t = t + q * b
        normal = np.sqrt(t * t + p * p + q * q)
        valid = z > zero
        cos = min(z / max(normal * lengths[c], tiny), one) if valid else zero
        rng = z * lengths[c] if valid else zero
        quality = cos * near / max(rng, near)
        out[c] = np.uint8(np.floor(quality * np.float32(255.0) + np.float32(0.5)))
