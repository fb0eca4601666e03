""":func:`~sea_torchrl.camera.view_geometry` for one image row, compiled: the per-pixel range and incidence
cosine that the viewpoint noise kernel (``sim/_viewpoint_kernel.py``) and the mapping's view quality
(``mapping/_view_quality_kernel.py``) both read, the same float32 numbers as the torch ops give.

It repeats ``view_geometry``'s float32 operations in their order: central differences of the depth per unit
slope (one-sided where a neighbour is missing or off the image), the normal through a correctly rounded
square root (as :func:`~sea_torchrl.camera.sqrt32`), its cosine to the ray, the range. The per-pixel
helpers are branch-free (selects, not jumps) and the row's inner columns run in their own loop, so that the
compiler vectorises them.
"""

from __future__ import annotations

import numba
import numpy as np

_ZERO, _ONE, _TINY = np.float32(0.0), np.float32(1.0), np.float32(1e-12)


@numba.njit(cache=True, inline="always", error_model="numpy")
def slope_derivative(z, before, after, has_before, has_after, step):  # pragma: no cover - compiled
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
def pixel_view(z, p, q, left, up, ray):  # pragma: no cover - compiled
    """``(range, cos)`` float32 of a pixel of depth ``z`` (metres) with depth derivatives ``p``, ``q`` per
    unit slope, ray slopes ``left``, ``up`` and ray length ``ray``: both 0 where ``z`` is not > 0."""
    t = z + p * left
    t = t + q * up
    normal = np.sqrt(t * t + p * p + q * q)
    valid = z > _ZERO
    cos = min(z / max(normal * ray, _TINY), _ONE)
    return (z * ray if valid else _ZERO), (cos if valid else _ZERO)


@numba.njit(cache=True, inline="always", error_model="numpy")
def pixel_view_at(depth, r, c, left, up, ray, step_col, step_row):  # pragma: no cover - compiled
    """:func:`pixel_view` of pixel ``(r, c)`` of an (h, w) depth image, its neighbours read with bounds."""
    h, w = depth.shape
    z = depth[r, c]
    p = slope_derivative(z, depth[r, max(c - 1, 0)], depth[r, min(c + 1, w - 1)], c > 0, c < w - 1, step_col)
    q = slope_derivative(z, depth[max(r - 1, 0), c], depth[min(r + 1, h - 1), c], r > 0, r < h - 1, step_row)
    return pixel_view(z, p, q, left[c], up[r], ray[r, c])


@numba.njit(cache=True, inline="always", error_model="numpy")
def view_geometry_row(depth, r, left, up, ray, step_col, step_row, range_out, cos_out):  # pragma: no cover
    """``view_geometry`` of image row ``r`` of one frame's depth, into ``range_out`` and ``cos_out``.

    Args:
        depth: (h, w) float32 metres, 0 = no reading; r: the row.
        left, up, ray: (w,), (h,), (h, w) float32 ray slopes and lengths (``pixel_ray_slopes``,
            ``ray_lengths``); step_col, step_row: float32 ``1 / fx`` and ``1 / fy``.
        range_out, cos_out: (w,) float32 out, metres and cosines.
    """
    h, w = depth.shape
    here, above, below = depth[r], depth[max(r - 1, 0)], depth[min(r + 1, h - 1)]
    has_above, has_below = r > 0, r < h - 1
    b, lengths = up[r], ray[r]
    for c in range(1, w - 1):  # inner columns: both neighbours on the image
        z = here[c]
        p = slope_derivative(z, here[c - 1], here[c + 1], True, True, step_col)
        q = slope_derivative(z, above[c], below[c], has_above, has_below, step_row)
        range_out[c], cos_out[c] = pixel_view(z, p, q, left[c], b, lengths[c])
    for c in (0, w - 1):  # the edge columns (one and the same when w == 1)
        range_out[c], cos_out[c] = pixel_view_at(depth, r, c, left, up, ray, step_col, step_row)
