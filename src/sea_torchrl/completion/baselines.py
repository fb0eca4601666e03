"""Two non-learned completions of the unseen cells, the yardsticks the completion network must beat.

- :func:`most_frequent_fill`: every unseen cell gets the class most frequent on unseen cells of the train
  truth (:func:`unseen_class_counts`); ties go to the lower class index.
- :func:`nearest_label_fill`: every unseen cell gets the label of the nearest observed cell (Euclidean
  distance between cell centres, exact); ties go to the observed cell first in row-major order (smallest
  ``row * M + col``). A map with no observed cell is left all void.

Both keep observed cells as they are (like :func:`~sea_torchrl.models.completion_ops.complete`) and return
``(B, M, M) uint8`` completed maps, so :mod:`~sea_torchrl.completion.evaluation` scores them like the network.

Examples:
    >>> import torch
    >>> m_proj = torch.tensor([[[2, 0, 0, 1]]], dtype=torch.uint8)       # floor, ?, ?, wall
    >>> nearest_label_fill(m_proj)
    tensor([[[2, 2, 1, 1]]], dtype=torch.uint8)
    >>> most_frequent_fill(m_proj, torch.tensor([0, 5, 9]))              # class 2 is the most frequent
    tensor([[[2, 2, 2, 1]]], dtype=torch.uint8)
"""

from __future__ import annotations

import torch
from tensordict import TensorDictBase

from sea_torchrl.categories import NUM_CLASSES

#: Map rows per chunk of :func:`nearest_label_fill`'s (B, rows, M, M) float32 distance table.
NEAREST_CHUNK = 16


def unseen_class_counts(
    pairs: TensorDictBase, chunk: int = 256, num_classes: int = NUM_CLASSES
) -> torch.Tensor:
    """How often each class is the truth of an unseen cell, over a (memory-mapped) pair dataset.

    Args:
        pairs: (P,) with ``truth`` (P, M, M) uint8 and ``unseen`` (P, M, M) bool.
        chunk: pairs read at a time.
        num_classes: length of the result.

    Returns:
        (num_classes,) int64 counts.

    Examples:
        >>> from tensordict import TensorDict
        >>> td = TensorDict(truth=torch.tensor([[[0, 2, 2]]], dtype=torch.uint8),
        ...                 unseen=torch.tensor([[[True, True, False]]]), batch_size=[1])
        >>> unseen_class_counts(td, num_classes=3)
        tensor([1, 0, 1])
    """
    counts = torch.zeros(num_classes, dtype=torch.int64)
    for start in range(0, pairs.batch_size[0], chunk):
        part = pairs[start : start + chunk]
        truth, unseen = part.get("truth"), part.get("unseen")
        counts += torch.bincount(truth[unseen].long(), minlength=num_classes)[:num_classes]
    return counts


def most_frequent_fill(m_proj: torch.Tensor, class_counts: torch.Tensor) -> torch.Tensor:
    """Fill the unseen cells (``m_proj == 0``) with the class of highest count (the lowest one on a tie).

    Args:
        m_proj: (B, M, M) uint8, 0 = unseen.
        class_counts: (C,) counts, e.g. :func:`unseen_class_counts` of the train pairs.

    Returns:
        (B, M, M) uint8.
    """
    top = int(torch.argmax(class_counts))  # argmax returns the first maximum: the lowest class on a tie
    return torch.where(m_proj == 0, torch.tensor(top, dtype=torch.uint8, device=m_proj.device), m_proj)


def _nearest_in_rows(observed: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Per row of each map, the nearest observed column of every cell (the left one on a tie).

    Args:
        observed: (B, H, W) bool.

    Returns:
        ``gap`` (B, H, W) float32, column distance to it (``inf`` in a row with nothing observed), and
        ``col`` (B, H, W) int64, its column.
    """
    b, h, w = observed.shape
    cols = torch.arange(w, device=observed.device).expand(b, h, w)
    left = torch.where(observed, cols, -1).cummax(-1).values  # last observed at or left of each cell
    right = torch.where(observed, cols, w).flip(-1).cummin(-1).values.flip(-1)  # first at or right
    none = 4 * w  # farther than any real gap
    gap_left = torch.where(left >= 0, cols - left, none).to(torch.float32)
    gap_right = torch.where(right < w, right - cols, none).to(torch.float32)
    use_left = gap_left <= gap_right
    gap = torch.where(use_left, gap_left, gap_right)
    col = torch.where(use_left, left, right).clamp(0, w - 1)
    return torch.where(gap >= none, torch.inf, gap), col


def nearest_label_fill(m_proj: torch.Tensor, chunk: int = NEAREST_CHUNK) -> torch.Tensor:
    """Fill each unseen cell with the label of its nearest observed cell (exact Euclidean, see module doc).

    Exact and separable (the first stage of Felzenszwalb and Huttenlocher's distance transform): the
    squared distance from cell ``(r, c)`` to the nearest observed cell is ``min_i (r - i)^2 + gap_i(c)^2``,
    ``gap_i(c)`` the distance along row ``i`` from column ``c`` to that row's nearest observed cell. Taking
    the first minimal ``i`` (``argmin``), and in row ``i`` the left cell of two equally near ones, gives the
    observed cell first in row-major order among all the equally near ones. The distances are whole
    numbers below ``2^24``, exact in float32. Batched over maps; costs ``B H^2 W`` additions (a few ms per
    128 x 128 map).

    Args:
        m_proj: (B, H, W) uint8, 0 = unseen.
        chunk: map rows per distance table of (B, chunk, H, W) float32.

    Returns:
        (B, H, W) uint8; a map without observed cells stays all 0.

    Examples:
        >>> m = torch.tensor([[[0, 0, 0], [3, 0, 4], [0, 0, 0]]], dtype=torch.uint8)
        >>> nearest_label_fill(m)[0]                 # the centre is 1 from both: the first in row order wins
        tensor([[3, 3, 4],
                [3, 3, 4],
                [3, 3, 4]], dtype=torch.uint8)
    """
    if m_proj.dtype != torch.uint8 or m_proj.ndim != 3:
        raise TypeError(f"m_proj must be (B, H, W) uint8; got {m_proj.dtype} {tuple(m_proj.shape)}")
    b, h, w = m_proj.shape
    if h * h + w * w >= 2**24:
        raise ValueError(
            f"maps of {h} x {w} cells are too large (squared distances must stay below 2^24, exact in "
            "float32): sides up to 2896"
        )
    observed = m_proj != 0
    gap, col = _nearest_in_rows(observed)  # (B, i, c)
    gap2 = (gap * gap).unsqueeze(1)  # (B, 1, i, c)
    rows = torch.arange(h, device=m_proj.device, dtype=torch.float32)
    best_row = torch.empty(b, h, w, dtype=torch.int64, device=m_proj.device)
    for start in range(0, h, chunk):
        r = rows[start : start + chunk]
        d2 = (r[:, None] - rows[None, :]).square()[None, :, :, None] + gap2  # (B, r, i, c)
        best_row[:, start : start + chunk] = d2.argmin(2)  # the first minimal row i
    batch = torch.arange(b, device=m_proj.device)[:, None, None]
    cols = torch.arange(w, device=m_proj.device)[None, None, :]
    best_col = col[batch, best_row, cols]
    filled = m_proj[batch, best_row, best_col]
    keep = observed | ~observed.flatten(1).any(1)[:, None, None]  # observed cells, and maps with none
    return torch.where(keep, m_proj, filled)
