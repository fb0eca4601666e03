""":func:`~sea_torchrl.mapping.view_quality.view_quality` for one image row, compiled: the projection kernel's
per-pixel view quality, the same bytes as the torch ops give (``tests/test_twins.py``, through
``mapping.project_frame`` with ``near_range``).

The range and incidence cosine are :func:`sea_torchrl.camera_kernel.view_geometry_row`'s
(``view_geometry``'s float32 operations in their order); the quality's arithmetic follows in a branch-free
loop that the compiler vectorises.
"""

from __future__ import annotations

import numba
import numpy as np

from sea_torchrl.camera_kernel import view_geometry_row


@numba.njit(cache=True, inline="always", error_model="numpy")
def view_quality_row(depth, r, left, up, ray, slope_col, slope_row, near, rng, cos, out):  # pragma: no cover
    """``view_quality`` of image row ``r`` of one env's depth, into ``out``.

    Args:
        depth: (h, w) float32 metres, 0 = no reading; r: the row.
        left, up, ray: (w,), (h,), (h, w) float32 ray slopes and lengths; slope_col, slope_row: float32
            1 / fx and 1 / fy.
        near: float32 metres, the quality's ``near_range``.
        rng, cos: (w,) float32 work rows (the pixels' range and incidence cosine).
        out: (w,) uint8 out.
    """
    view_geometry_row(depth, r, left, up, ray, slope_col, slope_row, rng, cos)
    for c in range(out.shape[0]):
        quality = cos[c] * near / max(rng[c], near)
        out[c] = np.uint8(np.floor(quality * np.float32(255.0) + np.float32(0.5)))
