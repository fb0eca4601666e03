"""The two records the mapping stages hand on: a projected frame (:class:`FrameProjection`) and the map cells
a fusion wrote (:class:`FusedCells`), with the packed key that ranks a cell's points and the constants that
fix which cell a point lands in.

:func:`~sea_torchrl.mapping.projection.project_frame` makes a :class:`FrameProjection`,
:func:`~sea_torchrl.mapping.fusion.fuse_window` reads it into the full maps and returns :class:`FusedCells`,
which :func:`~sea_torchrl.mapping.metrics.coverage_deltas` counts. Both records are lists of cells, not dense
windows: a frame observes a few thousand of its window's cells.

A point's key is int16 ``level << 6 | class``: its height level in ``[1, 2 * HEIGHT_LEVELS)`` (the floor band
below :data:`HEIGHT_LEVELS`, the obstacle band from it; 0 = no point) above its class. Its maximum over a
cell is the cell's top-most point, so one ``scatter_reduce(amax)`` resolves every cell of a batch; int16
halves a window's memory traffic against int32.

Examples:
    >>> win = torch.tensor([[[0, 3], [2, 0]]], dtype=torch.uint8)
    >>> frame = FrameProjection.from_maps(win, win == 3, win > 0, torch.tensor([[5, 7]]))
    >>> frame.cells.tolist(), frame.keys.tolist(), frame.obstacle[0].tolist()
    ([1, 2], [16387, 66], [[False, True], [False, False]])
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import torch

from sea_torchrl.mapping._checks import check_cells, check_classes

#: Height levels per band in a point's key: the top-most comparison resolves heights to
#: ``(obstacle_high - obstacle_low) / 256``, 2.5 mm with the default bands, below depth noise (about 1 cm at
#: 2 m for Kinect-class sensors). Points closer than that in one cell tie, and the larger class index wins.
HEIGHT_LEVELS = 256

#: How far (in cells) a point is pushed along its ray into the surface it hit, so that a point on a grid line
#: (a wall face seen head-on) lands in the surface's cell: 1 % of a cell, below any sensor's noise.
SURFACE_NUDGE_CELLS = 0.01

#: Bits of the class in a key: 2**6 = 64 > NUM_CLASSES = 41.
CLASS_BITS = 6
#: The class of a key: ``key & CLASS_MASK``.
CLASS_MASK = (1 << CLASS_BITS) - 1
#: The smallest obstacle-band key, 16384; the largest key, 511 << 6 | 63 = 32767, fits int16.
OBSTACLE_KEY = HEIGHT_LEVELS << CLASS_BITS
#: Window cells are indexed in float32 on the way (cheaper than int64 arithmetic), exact below 2**24.
MAX_WINDOW_CELLS = 1 << 24


@dataclass(frozen=True)
class FrameProjection:
    """One frame binned into a window of ``S x S`` map cells around each agent
    (:func:`~sea_torchrl.mapping.projection.window_size`), kept as the list of the cells it observed.

    Window cell ``(i, j)`` of env ``n`` is map cell ``corner[n] + (i, j)``: the window is aligned with the map
    grid, so fusing it is a shift, not a resampling. A frame observes a few thousand of the window's cells
    (S = 349 for the default camera at 3.75 cm cells, 121801 cells), so the window is stored as the observed
    cells and the packed key of each (height level, then class, of its top-most point):
    :func:`~sea_torchrl.mapping.fusion.fuse_window` reads nothing else, and the dense ``labels``,
    ``obstacle``, ``explored`` windows are built when read.

    Attributes:
        cells: (K,) int64, the observed cells as flat window indices ``n * S * S + i * S + j``, each listed
            at least once (a few twice), in env order.
        keys: (K,) int16, the packed key of each listed cell (> 0).
        corner: (N, 2) int64, map cell ``(row, col)`` of window cell ``(0, 0)``; may lie off the map.
        size: S, the window's side in cells.
        quality: (K,) uint8 or None, the view quality of each listed cell's label
            (:mod:`~sea_torchrl.mapping.view_quality`: 255 = head-on from near, 0 = grazing or far); None
            when the projection was not asked for it (``near_range=None``).
    """

    cells: torch.Tensor
    keys: torch.Tensor
    corner: torch.Tensor
    size: int
    quality: torch.Tensor | None = None

    @property
    def labels(self) -> torch.Tensor:
        """(N, S, S) uint8, class of each cell's top-most point; 0 where no point (or a void one)."""
        return (self._dense_keys() & CLASS_MASK).to(torch.uint8)

    @property
    def obstacle(self) -> torch.Tensor:
        """(N, S, S) bool, some point of the cell lies in the obstacle band."""
        return self._dense_keys() >= OBSTACLE_KEY

    @property
    def explored(self) -> torch.Tensor:
        """(N, S, S) bool, the cell holds a kept point (floor or obstacle band)."""
        return self._dense_keys() > 0

    def _dense_keys(self) -> torch.Tensor:
        n = self.corner.shape[0]
        dense = torch.zeros(n * self.size * self.size, dtype=torch.int16, device=self.keys.device)
        dense[self.cells] = self.keys  # a cell listed twice carries one key
        return dense.view(n, self.size, self.size)

    @classmethod
    def from_maps(
        cls, labels: torch.Tensor, obstacle: torch.Tensor, explored: torch.Tensor, corner: torch.Tensor,
        quality: torch.Tensor | None = None,
    ) -> FrameProjection:
        """A window given as dense maps: another projector's output, or a hand-made window.

        Args:
            labels: (N, S, S) uint8 classes in ``[0, 41)``; read only where explored or obstacle.
            obstacle: (N, S, S) bool; implies explored.
            explored: (N, S, S) bool.
            corner: (N, 2) integer map cell of window cell ``(0, 0)``.
            quality: optional (N, S, S) uint8 view quality of each cell's label (read where listed).

        Examples:
            >>> win = torch.tensor([[[0, 3], [2, 0]]], dtype=torch.uint8)
            >>> frame = FrameProjection.from_maps(win, win == 3, win > 0, torch.tensor([[5, 7]]))
            >>> frame.labels.equal(win), frame.obstacle.equal(win == 3), frame.cells.tolist()
            (True, True, [1, 2])
        """
        if labels.ndim != 3 or labels.shape[1] != labels.shape[2] or labels.dtype != torch.uint8:
            raise ValueError(f"labels must be (N, S, S) uint8; got {tuple(labels.shape)} {labels.dtype}")
        for name, mask in (("obstacle", obstacle), ("explored", explored)):
            if mask.shape != labels.shape or mask.dtype != torch.bool:
                raise ValueError(
                    f"{name} must be {tuple(labels.shape)} bool; got {tuple(mask.shape)} {mask.dtype}"
                )
        check_classes(labels, "labels")
        n, size, _ = labels.shape
        if size * size >= MAX_WINDOW_CELLS:
            raise ValueError(f"windows must have fewer than {MAX_WINDOW_CELLS} cells; got {size} x {size}")
        check_cells(corner, "corner", n)
        if quality is not None and (quality.shape != labels.shape or quality.dtype != torch.uint8):
            raise ValueError(
                f"quality must be {tuple(labels.shape)} uint8; got {tuple(quality.shape)} {quality.dtype}"
            )
        cells = (explored | obstacle).reshape(-1).nonzero().squeeze(1)
        # One point per cell: a level of 1 (floor band) or HEIGHT_LEVELS (obstacle band) ranks it.
        level = torch.where(obstacle.reshape(-1)[cells], HEIGHT_LEVELS, 1)
        keys = (level * (1 << CLASS_BITS) + labels.reshape(-1)[cells]).to(torch.int16)
        listed_quality = None if quality is None else quality.reshape(-1)[cells]
        return cls(cells=cells, keys=keys, corner=corner.to(torch.int64), size=size, quality=listed_quality)


class FusedCells(NamedTuple):
    """The map cells one :func:`~sea_torchrl.mapping.fusion.fuse_window` call wrote, with their labels before
    and after.

    Attributes:
        target: (K,) int64 flat index into the ``(N, H, W)`` maps; a cell may be listed more than once (with
            equal values); window cells off the map are not listed.
        before: (K,) uint8 label before the write.
        after: (K,) uint8 label after it.
    """

    target: torch.Tensor
    before: torch.Tensor
    after: torch.Tensor
