"""The label noise's CPU kernel: region misreads, segment confusions and boundary bleed in one pass.

:func:`~sea_torchrl.sim.segmentation.corrupt_observation` draws every random number with torch (so the
stream, and the result, is the same on every path) and applies them per pixel either with torch ops (any
device) or, on a CPU, with this compiled loop, which reads each label once and writes it once instead of
building several full-size intermediate images. The two give identical labels (tested).

For pixel ``p`` let ``f(p)`` be its label after the region misread (``tile`` > 0 over a labelled pixel)
and the confusion (``relabel``); the output is ``f(neighbour(p))`` where the boundary draw took the
neighbour, else ``f(p)``, exactly the composition of ``_misread_regions``, ``_confuse`` and ``_bleed``.
"""

from __future__ import annotations

import numba


@numba.njit(parallel=True, cache=True, nogil=True)
def corrupt_labels(
    semantic, tile, tile_row, tile_col, relabel, side, random, threshold, use_tiles, use_relabel, use_bleed,
    scratch, out,
):  # pragma: no cover - compiled; tested through corrupt_observation against the torch ops
    """Noisy labels of ``semantic`` (n, h, w) uint8 into ``out`` (n, h, w) uint8.

    Args (the draws of ``segmentation``): ``tile`` (n, rows, cols) uint8 misread class per tile (0 = read
    right), ``tile_row`` (n, h) and ``tile_col`` (n, w) int64 the tile of each pixel row and column (the
    grid shifted per frame); ``relabel`` (n, 41) uint8 per-frame class map; ``side`` (n,) int64 bleed
    direction (0 from the left, 1 right, 2 above, 3 below), ``random`` (n, h, w) uint8 bytes, a pixel bleeds
    where its byte is below ``threshold`` (0..256). The ``use_*`` flags switch the three stages (their
    inputs are then ignored). ``scratch`` (n, h, w) uint8 holds the labels before the bleed.
    """
    n, h, w = semantic.shape
    first = scratch if use_bleed else out
    # Pass 1, per row: misread tiles, then the frame's class map, in one loop over the row (the two
    # lookups in one pass: 20 % faster than a loop each).
    for t in numba.prange(n * h):
        i = t // h
        r = t - i * h
        src, dst = semantic[i, r], first[i, r]
        if use_tiles and use_relabel:
            tiles, cols, table = tile[i, tile_row[i, r]], tile_col[i], relabel[i]
            for c in range(w):
                v, m = src[c], tiles[cols[c]]
                dst[c] = table[m if (m > 0) & (v > 0) else v]
        elif use_tiles:
            tiles, cols = tile[i, tile_row[i, r]], tile_col[i]
            for c in range(w):
                v, m = src[c], tiles[cols[c]]
                dst[c] = m if (m > 0) & (v > 0) else v
        elif use_relabel:
            table = relabel[i]
            for c in range(w):
                dst[c] = table[src[c]]
        else:
            dst[:] = src
    if not use_bleed:
        return
    # Pass 2, per row: take the neighbour's label on the frame's side where the random byte says so.
    for t in numba.prange(n * h):
        i = t // h
        r = t - i * h
        s = side[i]
        here, dst, coin = first[i, r], out[i, r], random[i, r]
        if s <= 1:  # from the left or the right: the same row, shifted by one column
            step = -1 if s == 0 else 1
            for c in range(w):
                nc = min(max(c + step, 0), w - 1)
                dst[c] = here[nc] if coin[c] < threshold else here[c]
        else:  # from above or below: the row before or after
            there = first[i, min(max(r + (-1 if s == 2 else 1), 0), h - 1)]
            for c in range(w):
                dst[c] = there[c] if coin[c] < threshold else here[c]
