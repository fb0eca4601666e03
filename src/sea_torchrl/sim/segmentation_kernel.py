"""The label noise's CPU kernel: region misreads, segment confusions and boundary bleed, one frame at a time.

:func:`~sea_torchrl.sim.segmentation.corrupt_observation` draws every random number with torch (so the
stream, and the result, is the same on every path) and applies them per pixel either with torch ops (any
device) or, on a CPU, with this compiled loop, which reads each label once and writes it once instead of
building several full-size intermediate images. The two give identical labels (tested).

For pixel ``p`` let ``f(p)`` be its label after the region misread (a misread tile over a labelled pixel)
and the confusion (``relabel``); the output is ``f(neighbour(p))`` where the boundary draw took the
neighbour, else ``f(p)``, exactly the composition of ``_misread_regions``, ``_confuse`` and ``_bleed``.

A thread takes whole frames (a frame's 16 kB of labels stay in its cache between the passes), reads
each pixel's tile from a per-frame table of tile rows by pixel columns, and runs the bleed over the frame
as one flat array shifted by one pixel (left, right) or one row (above, below), then mends the image
edge, which is its own neighbour: that loop vectorises. Per row with a clamped neighbour index per pixel
and the tile looked up through each pixel's tile column, as before, the kernel took 1.8x as long at 64
frames of 128 x 128 (``tests/test_segmentation.py`` pins both against the torch ops).
"""

from __future__ import annotations

import numba
import numpy as np


@numba.njit(parallel=True, cache=True, nogil=True)
def corrupt_labels(
    semantic, tile, offset, size, relabel, side, coins, coin_max, use_tiles, use_relabel, use_bleed,
    scratch, out,
):  # pragma: no cover - compiled; tested through corrupt_observation against the torch ops
    """Noisy labels of ``semantic`` (n, h, w) uint8 into ``out`` (n, h, w) uint8.

    Args (the draws of ``segmentation``): ``tile`` (n, rows, cols) uint8 misread class per tile (0 = read
    right) of each frame's grid of ``size`` pixel tiles shifted by ``offset`` (n, 2) int64 (row, column)
    pixels; ``relabel`` (n, 41) uint8 per-frame class map; ``side`` (n,) int64 bleed direction (0 from
    the left, 1 right, 2 above, 3 below), ``coins`` (n, h, w) uint8 bytes, a pixel bleeds where its byte is
    at most ``coin_max`` (uint8). The ``use_*`` flags switch the three stages (their inputs are then
    ignored). ``scratch`` (n, h, w) uint8 holds the labels before the bleed.
    """
    n, h, w = semantic.shape
    for i in numba.prange(n):
        first = scratch[i] if use_bleed else out[i]
        if use_tiles:
            # The misread class over each pixel column, per tile row of the frame's shifted grid.
            rows = tile.shape[1]
            misread = np.empty((rows, w), np.uint8)
            for c in range(w):
                col = (c + offset[i, 1]) // size
                for row in range(rows):
                    misread[row, c] = tile[i, row, col]
        # Pass 1, per row: misread tiles, then the frame's class map, in one loop over the row.
        for r in range(h):
            src, dst = semantic[i, r], first[r]
            if use_tiles:
                tiles = misread[(r + offset[i, 0]) // size]
                if use_relabel:
                    table = relabel[i]
                    for c in range(w):
                        v, m = src[c], tiles[c]
                        dst[c] = table[m if (m > 0) & (v > 0) else v]
                else:
                    for c in range(w):
                        v, m = src[c], tiles[c]
                        dst[c] = m if (m > 0) & (v > 0) else v
            elif use_relabel:
                table = relabel[i]
                for c in range(w):
                    dst[c] = table[src[c]]
            else:
                dst[:] = src
        if not use_bleed:
            continue
        # Pass 2, the frame as one flat array: pixel p takes p - 1 (from the left), p + 1 (right), p - w
        # (above) or p + w (below) where its coin says so; then the edge pixels, which wrapped onto the
        # next or previous row or fell outside, take their own label (the edge is its own neighbour).
        here, dst, coin = first.ravel(), out[i].ravel(), coins[i].ravel()
        s, m = side[i], h * w
        if s <= 1:
            if s == 0:
                _blend(dst[1:], here[: m - 1], here[1:], coin[1:], coin_max)
            else:
                _blend(dst[: m - 1], here[1:], here[: m - 1], coin[: m - 1], coin_max)
            edge = 0 if s == 0 else w - 1
            for r in range(h):
                dst[r * w + edge] = here[r * w + edge]
        elif s == 2:
            dst[:w] = here[:w]
            _blend(dst[w:], here[: m - w], here[w:], coin[w:], coin_max)
        else:
            dst[m - w :] = here[m - w :]
            _blend(dst[: m - w], here[w:], here[: m - w], coin[: m - w], coin_max)


@numba.njit(cache=True, inline="always")
def _blend(dst, neighbour, here, coin, coin_max):  # pragma: no cover - compiled; tested as above
    """``dst = neighbour where coin <= coin_max else here``, elementwise over equal-length uint8 arrays, as
    a branch-free bit blend that vectorises."""
    for c in range(dst.shape[0]):
        take = np.uint8(0) - np.uint8(coin[c] <= coin_max)  # 0x00 or 0xff
        dst[c] = here[c] ^ ((here[c] ^ neighbour[c]) & take)
