"""Binary dilation of batched grids by a disk: the planners' obstacle inflation.

SemExp inflates its obstacle map with ``skimage.morphology.binary_dilation(map, disk(3))`` before planning,
one map at a time. :func:`dilate_disk` does the same for a batch of maps in a few whole-batch ops: a disk is a
stack of rows, so the dilation is, for each row offset ``dy``, a horizontal dilation by the half-width
``floor(sqrt(r^2 - dy^2))`` (a difference of row prefix sums), shifted by ``dy`` and or-ed in. That is
``r + 1`` distinct widths and ``2 r + 1`` shifted ors, instead of ``(2 r + 1)^2`` shifted ors.
:func:`stamp_new_obstacles` keeps an inflated map up to date as obstacles accumulate, stamping the disk
around the new cells only.

Examples:
    >>> import torch
    >>> m = torch.zeros(1, 5, 5, dtype=torch.bool); m[0, 2, 2] = True
    >>> dilate_disk(m, 1)[0].int()
    tensor([[0, 0, 0, 0, 0],
            [0, 0, 1, 0, 0],
            [0, 1, 1, 1, 0],
            [0, 0, 1, 0, 0],
            [0, 0, 0, 0, 0]], dtype=torch.int32)
"""

from __future__ import annotations

import math

import torch

from sea_torchrl.backend import use_kernel


def disk_offsets(radius: float) -> torch.Tensor:
    """Integer offsets ``(drow, dcol)`` with ``drow^2 + dcol^2 <= radius^2``: skimage's ``disk(radius)``.

    Args:
        radius: cells, >= 0 (fractional radii are allowed).

    Returns:
        (K, 2) int64 offsets, row-major order.

    Examples:
        >>> disk_offsets(1).tolist()
        [[-1, 0], [0, -1], [0, 0], [0, 1], [1, 0]]
    """
    if not radius >= 0:
        raise ValueError(f"radius must be >= 0 cells, got {radius}")
    r = math.floor(radius)
    d = torch.arange(-r, r + 1)
    rows, cols = torch.meshgrid(d, d, indexing="ij")
    keep = rows**2 + cols**2 <= radius**2
    return torch.stack((rows[keep], cols[keep]), -1)


def dilate_disk(mask: torch.Tensor, radius: int) -> torch.Tensor:
    """Dilate each (H, W) map of a batch by a disk of ``radius`` cells (skimage's ``disk(radius)``).

    A cell is set when some set cell lies within Euclidean distance ``radius`` of it (in whole cells). Off-map
    cells count as unset.

    Args:
        mask: (N, H, W) bool.
        radius: cells, an int >= 0; 0 returns a copy.

    Returns:
        (N, H, W) bool, a new tensor.

    Raises:
        TypeError: ``mask`` is not a bool tensor or ``radius`` not an int.
        ValueError: ``mask`` is not 3-D or ``radius`` < 0.

    Examples:
        >>> import torch
        >>> m = torch.zeros(1, 1, 7, dtype=torch.bool); m[0, 0, 3] = True
        >>> dilate_disk(m, 2)[0, 0].int().tolist()
        [0, 1, 1, 1, 1, 1, 0]
    """
    if not isinstance(mask, torch.Tensor) or mask.dtype != torch.bool:
        raise TypeError(f"mask must be a bool tensor, got {getattr(mask, 'dtype', type(mask).__name__)}")
    if mask.ndim != 3:
        raise ValueError(f"mask must be (N, H, W), got shape {tuple(mask.shape)}")
    if isinstance(radius, bool) or not isinstance(radius, int):
        raise TypeError(f"radius must be an int number of cells, got {radius!r}")
    if radius < 0:
        raise ValueError(f"radius must be >= 0 cells, got {radius}")
    if radius == 0:
        return mask.clone()
    n, h, w = mask.shape
    r = radius
    # Row prefix sums, padded so that any window [c - k, c + k] reads two in-range columns:
    # prefix[..., j] = number of set cells in columns < j - r - 1 (0 on the left, the row total on the right).
    counts = mask.to(torch.int16 if w < 2**15 else torch.int32).cumsum(-1, dtype=torch.int32)
    prefix = counts.new_zeros(n, h, w + 2 * r + 1)
    prefix[..., r + 1:r + 1 + w] = counts
    prefix[..., r + 1 + w:] = counts[..., -1:]
    out = torch.zeros(n, h + 2 * r, w, dtype=torch.bool, device=mask.device)  # r rows of margin each side
    rows = {}
    for dy in range(-r, r + 1):
        k = math.isqrt(r * r - dy * dy)
        if k not in rows:
            rows[k] = prefix[..., r + 1 + k:r + 1 + k + w] > prefix[..., r - k:r - k + w]
        # Set cells of row y dilate row y + dy: write the horizontal dilation shifted down by dy.
        out[:, r + dy:r + dy + h] |= rows[k]
    return out[:, r:r + h]


def stamp_new_obstacles(obstacle: torch.Tensor, collision: torch.Tensor, raw: torch.Tensor,
                        free: torch.Tensor, fresh: torch.Tensor, disk: torch.Tensor, radius: int,
                        backend: str = "auto") -> None:
    """Bring ``raw`` and ``free = ~dilate_disk(raw, radius)`` up to date with new obstacle cells, in place.

    ``raw`` becomes ``obstacle | collision``. On the maps not ``fresh`` raw cells only accumulate (the
    caller's invariant), so ``free`` loses the ``disk`` around each cell that became raw, and is otherwise
    kept; the ``fresh`` maps' ``free`` is left for the caller to recompute from scratch.

    Args:
        obstacle, collision: (N, P, P) bool, the two sources of raw obstacles.
        raw: (N, P, P) bool, the ``obstacle | collision`` that ``free`` was inflated from; updated.
        free: (N, P, P) bool, ``~dilate_disk(raw, radius)``; updated on the maps not ``fresh``.
        fresh: (N,) bool, maps whose ``free`` the caller recomputes.
        disk: (D, 2) int64 ``disk_offsets(radius)``.
        radius: cells, the disk's radius.
        backend: torch ops or, on a CPU, the loop of ``planning._controller_kernel`` (the same maps;
            :data:`~sea_torchrl.backend.BACKENDS`).

    Examples:
        >>> raw = torch.zeros(1, 3, 3, dtype=torch.bool); free = ~raw
        >>> obstacle = raw.clone(); obstacle[0, 1, 1] = True
        >>> stamp_new_obstacles(obstacle, raw.clone(), raw, free, torch.tensor([False]), disk_offsets(1), 1)
        >>> free[0].int().tolist()
        [[1, 0, 1], [0, 0, 0], [1, 0, 1]]
    """
    if use_kernel(backend, raw.device):
        from sea_torchrl.planning._controller_kernel import stamp_new_obstacles_kernel  # noqa: PLC0415 - numba

        return stamp_new_obstacles_kernel(obstacle, collision, raw, free, fresh, disk, radius)
    return _stamp_new_obstacles_torch(obstacle, collision, raw, free, fresh, disk, radius)


def _stamp_new_obstacles_torch(obstacle: torch.Tensor, collision: torch.Tensor, raw: torch.Tensor,
                               free: torch.Tensor, fresh: torch.Tensor, disk: torch.Tensor,
                               radius: int) -> None:
    """:func:`stamp_new_obstacles` in torch ops: a scatter of the disk around the new cells, or a dense
    dilation of the maps that gained them where that is cheaper."""
    now = obstacle | collision
    grown = (now & ~raw).masked_fill_(fresh[:, None, None], False).nonzero()  # (K, 3) map, row, col
    raw.copy_(now)
    if len(grown) == 0:
        return
    if len(grown) * len(disk) > now.numel() // 4:  # many new cells: a dense pass is cheaper
        idx = grown[:, 0].unique()
        free[idx] = ~dilate_disk(now[idx], radius)
        return
    size = raw.shape[-1]
    cells = grown[:, None, 1:] + disk[None]  # (K, D, 2)
    ok = ((cells >= 0) & (cells < size)).all(-1)
    flat = (grown[:, :1] * size + cells[..., 0]) * size + cells[..., 1]
    free.view(-1)[flat[ok]] = False
