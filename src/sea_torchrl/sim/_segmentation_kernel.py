"""The uniform label noise's CPU kernel: region misreads, segment confusions and boundary bleed, one frame at
a time (and the bleed pass the viewpoint model's kernel shares, :func:`bleed_frame`).

:func:`corrupt_labels_kernel` is the twin of the torch ops of :mod:`sea_torchrl.sim._uniform_noise`
(``sim.corrupt_labels`` in :data:`sea_torchrl.twins.TWINS`): it takes the same draws, made beforehand with
torch from the one generator, and gives the same labels while reading each label once and writing it once
instead of building several full-size intermediate images. For pixel ``p`` let ``f(p)`` be its label after
the region misread (a misread tile over a labelled pixel) and the confusion (``relabel``); the output is
``f(neighbour(p))`` where the boundary draw took the neighbour, else ``f(p)``: the composition of the torch
ops' misread, confusion and bleed.

A thread takes whole frames, reads each pixel's tile from a per-frame table of tile rows by pixel columns,
and runs the bleed over the frame as one flat array shifted by one pixel (left, right) or one row (above,
below), then mends the image edge, which is its own neighbour: that loop vectorises (``docs/rendering.md``).
"""

from __future__ import annotations

from typing import NamedTuple

import numba
import numpy as np
import torch

from sea_torchrl.backend import kernel_threads


class _LabelArrays(NamedTuple):
    """The arrays of one call of :func:`_corrupt_frames` (n frames of h x w pixels)."""

    semantic: np.ndarray  # (n, h, w) uint8, the exact labels
    tile: np.ndarray  # (n, rows, cols) uint8: misread class of each tile, 0 = read right
    offset: np.ndarray  # (n, 2) int64: (row, column) pixel shift of each frame's tile grid
    relabel: np.ndarray  # (n, 41) uint8: each frame's class map
    side: np.ndarray  # (n,) int64: bleed direction, 0 from the left, 1 right, 2 above, 3 below
    coins: np.ndarray  # (n, h, w) uint8: a pixel bleeds where its byte is at most coin_max
    scratch: np.ndarray  # (n, h, w) uint8: the labels before the bleed
    out: np.ndarray  # (n, h, w) uint8, written


class _LabelSwitches(NamedTuple):
    """The scalars of one call of :func:`_corrupt_frames`; a stage switched off ignores its arrays."""

    size: int  # side of the misread tiles, pixels
    coin_max: np.uint8  # largest byte that bleeds
    use_tiles: bool
    use_relabel: bool
    use_bleed: bool


def corrupt_labels_kernel(
    semantic: torch.Tensor, regions: tuple[torch.Tensor, torch.Tensor] | None, confusion: torch.Tensor | None,
    bleed: tuple[torch.Tensor, torch.Tensor | None, int] | None, region_size: int,
) -> torch.Tensor:
    """The noisy labels of ``semantic`` (n, h, w) uint8 (CPU) from the draws of the three stages (each None
    when switched off; see ``_uniform_noise._corrupt_labels_torch``), as a new (n, h, w) uint8 tensor."""
    # Stand-ins for the inputs of switched-off stages (the loop never reads them).
    empty, none = torch.zeros((1, 1, 1), dtype=torch.uint8), torch.zeros((1, 2), dtype=torch.int64)
    offset, tile = regions if regions is not None else (none, empty)
    side, coins, threshold = bleed if bleed is not None else (none[0], empty, 0)
    use_bleed = threshold > 0  # below 1/512 no pixel bleeds (the draws are made all the same)
    if use_bleed and coins is None:  # every pixel bleeds: any byte is at most 255
        coins = torch.zeros_like(semantic)
    relabel = confusion if confusion is not None else empty[0]
    out = torch.empty_like(semantic)
    scratch = torch.empty_like(semantic) if use_bleed else empty
    arrays = _LabelArrays(semantic.numpy(), tile.numpy(), offset.numpy(), relabel.numpy(), side.numpy(),
                          coins.numpy(), scratch.numpy(), out.numpy())
    switches = _LabelSwitches(region_size, np.uint8(max(threshold, 1) - 1), regions is not None,
                              confusion is not None, use_bleed)
    kernel_threads()
    _corrupt_frames(arrays, switches)
    return out


@numba.njit(parallel=True, cache=True, nogil=True)
def _corrupt_frames(a, sw):  # pragma: no cover - compiled; tested against the torch ops (TWINS)
    """Noisy labels of the :class:`_LabelArrays` ``a`` into ``a.out``, stages switched by ``sw`` (a
    :class:`_LabelSwitches`)."""
    semantic, tile, offset, relabel, side, coins, scratch, out = a
    size, coin_max, use_tiles, use_relabel, use_bleed = sw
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
        bleed_frame(first.ravel(), out[i].ravel(), coins[i].ravel(), side[i], w, coin_max)


@numba.njit(cache=True, inline="always")
def bleed_frame(here, dst, coin, side, w, coin_max):  # pragma: no cover - compiled; tested as above
    """The boundary bleed of one frame, as flat arrays of its ``h * w`` pixels (``here`` the labels, ``dst``
    written, ``coin`` the bytes): pixel p takes p - 1 (from the left, ``side`` 0), p + 1 (right, 1), p - w
    (above, 2) or p + w (below, 3) where its coin is at most ``coin_max``; then the edge pixels, which
    wrapped onto the next or previous row or fell outside, take their own label (the edge is its own
    neighbour)."""
    m = here.shape[0]
    if side <= 1:
        if side == 0:
            _blend(dst[1:], here[: m - 1], here[1:], coin[1:], coin_max)
        else:
            _blend(dst[: m - 1], here[1:], here[: m - 1], coin[: m - 1], coin_max)
        edge = 0 if side == 0 else w - 1
        for r in range(m // w):
            dst[r * w + edge] = here[r * w + edge]
    elif side == 2:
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
