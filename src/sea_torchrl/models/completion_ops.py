"""The equations of SEA's local mapper (paper III.B) as pure functions over batched maps.

- :func:`unseen_mask`: ``mask_us``, the unseen (unknown, class 0) cells of the projected map ``m_proj``.
- :func:`complete`: ``m_cmplt = (1 - mask_us) * m_proj + mask_us * argmax(m_pred)``.
- :func:`completion_loss`: the cross entropy between ``m_cmplt`` and the ground truth ``m_gt``.
- :func:`accuracy_target`: ``m_acc = [argmax(m_pred) == m_gt]``, the confidence network's target.
- :func:`confidence_loss`: binary cross entropy of the confidence logits against ``m_acc``, unseen cells only.

Maps are ``(B, M, M) uint8`` class indices (0 = unknown in ``m_proj``, void / exterior in ``m_gt``);
``m_pred`` is ``(B, C, M, M)`` float logits, ``C`` classes (41 in the package). Nothing here holds state or
knows about a network, so the functions work on any logits, on CPU or CUDA.

**Why the losses only see unseen cells.** ``m_cmplt`` equals ``m_proj`` on observed cells whatever the
network outputs, so the cross entropy between ``m_cmplt`` and ``m_gt`` there is a constant: no change of the
logits can move it. The loss is therefore the cross entropy of ``m_pred`` against ``m_gt`` over the unseen
cells, averaged over the unseen cells of the whole batch (a batch with none gives 0, with a gradient path).
The per-cell losses of observed cells are dropped with ``torch.where`` (a select, not a product with 0),
so the loss does not change whatever the logits there are, ``inf`` and ``nan`` included, and their
gradient is exactly 0 wherever they are finite (a non-finite logit, which only a diverged network makes,
gives a ``nan`` gradient at its own cell alone). Masking the logits before the cross entropy would also
cover that case, at the cost of a copy of ``m_pred``: 40 % more time in the loss. The confidence loss
works the same way. This is SSCNav's ``ratio = 1`` case of its seen/unseen weighting.

Examples:
    >>> import torch
    >>> m_proj = torch.tensor([[[1, 0], [0, 2]]], dtype=torch.uint8)    # wall, unknown / unknown, floor
    >>> m_pred = torch.zeros(1, 3, 2, 2); m_pred[0, 2] = 5.0              # "floor" everywhere
    >>> complete(m_proj, m_pred)
    tensor([[[1, 2],
             [2, 2]]], dtype=torch.uint8)
    >>> truth = torch.tensor([[[1, 2], [1, 2]]], dtype=torch.uint8)
    >>> accuracy_target(m_pred, truth)
    tensor([[[False,  True],
             [False,  True]]])
"""

from __future__ import annotations

import torch
import torch.nn.functional as F

from sea_torchrl.categories import VOID

#: Class index of an unseen cell in a projected map (``categories.VOID``).
UNKNOWN: int = VOID

#: ``complete`` returns ``uint8``: it can hold at most this many classes.
MAX_CLASSES: int = 256


def check_label_map(m: object, name: str, num_classes: int | None = None) -> None:
    """Raise unless ``m`` is a ``(B, M, M) uint8`` tensor of class indices (below ``num_classes`` if given).

    Args:
        m: the tensor to check.
        name: its name in the error message (``"m_proj"``, ``"truth"``).
        num_classes: if given, every value must be smaller (one device-to-host sync on CUDA).

    Raises:
        TypeError: ``m`` is not a ``uint8`` tensor.
        ValueError: ``m`` is not 3-D, or a value is ``>= num_classes``.

    Examples:
        >>> check_label_map(torch.zeros(2, 4, 4, dtype=torch.uint8), "m_proj", num_classes=41)  # passes
        >>> check_label_map(torch.zeros(2, 4, 4, dtype=torch.long), "m_proj")  # doctest: +ELLIPSIS
        Traceback (most recent call last):
        ...
        TypeError: m_proj must be a uint8 tensor of class indices (B, M, M), got torch.int64; ...
    """
    if not isinstance(m, torch.Tensor):
        raise TypeError(f"{name} must be a uint8 tensor of class indices (B, M, M), got {type(m).__name__}")
    if m.dtype != torch.uint8:
        raise TypeError(
            f"{name} must be a uint8 tensor of class indices (B, M, M), got {m.dtype}; "
            "convert with .to(torch.uint8)"
        )
    if m.ndim != 3:
        raise ValueError(f"{name} must be (B, M, M), got shape {tuple(m.shape)}")
    if num_classes is not None and m.numel() and (top := int(m.max())) >= num_classes:
        raise ValueError(f"{name} holds class {top}; class indices must lie in [0, {num_classes})")


def check_logits(
    m_pred: object, name: str, like: torch.Tensor | None = None, num_classes: int | None = None
) -> None:
    """Raise unless ``m_pred`` is a floating ``(B, C, M, M)`` tensor with ``C >= 2``.

    Args:
        m_pred: the tensor to check.
        name: its name in the error message.
        like: if given, a ``(B, M, M)`` map whose batch and grid ``m_pred`` must share.
        num_classes: if given, the ``C`` that ``m_pred`` must have.

    Raises:
        TypeError: ``m_pred`` is not a floating-point tensor.
        ValueError: its shape is not ``(B, C, M, M)`` with ``C >= 2`` (and ``like``'s ``B, M, M``,
            ``C == num_classes`` where given).
    """
    if not isinstance(m_pred, torch.Tensor) or not m_pred.is_floating_point():
        raise TypeError(
            f"{name} must be a floating-point tensor of logits (B, C, M, M), "
            f"got {getattr(m_pred, 'dtype', type(m_pred).__name__)}"
        )
    b, h, w = like.shape if like is not None else ("B", "M", "M")
    c = num_classes if num_classes is not None else "C >= 2"
    bad = m_pred.ndim != 4 or m_pred.shape[1] < 2
    bad = bad or (like is not None and (m_pred.shape[0] != b or m_pred.shape[2:] != (h, w)))
    bad = bad or (num_classes is not None and m_pred.shape[1] != num_classes)
    if bad:
        raise ValueError(f"{name} must be (B, C, M, M) = ({b}, {c}, {h}, {w}), got {tuple(m_pred.shape)}")


def _check_mask(mask: object, name: str, like: torch.Tensor) -> None:
    if not isinstance(mask, torch.Tensor) or mask.dtype != torch.bool:
        got = getattr(mask, "dtype", type(mask).__name__)
        raise TypeError(f"{name} must be a bool tensor (B, M, M), got {got}")
    if mask.shape != like.shape:
        raise ValueError(f"{name} must have shape {tuple(like.shape)}, got {tuple(mask.shape)}")


def unseen_mask(m_proj: torch.Tensor) -> torch.Tensor:
    """``mask_us``: the cells of the projected map that were never observed (class 0).

    Args:
        m_proj: (B, M, M) uint8 projected map, 0 = unknown.

    Returns:
        (B, M, M) bool, True where unseen.

    Examples:
        >>> unseen_mask(torch.tensor([[[0, 3], [1, 0]]], dtype=torch.uint8)).int()
        tensor([[[1, 0],
                 [0, 1]]], dtype=torch.int32)
    """
    check_label_map(m_proj, "m_proj")
    return m_proj == UNKNOWN


def complete(m_proj: torch.Tensor, m_pred: torch.Tensor) -> torch.Tensor:
    """``m_cmplt``: the projected map with its unseen cells filled by the predicted class.

    Observed cells always keep their ``m_proj`` class; an unseen cell whose prediction is class 0
    (void / exterior) stays 0.

    Args:
        m_proj: (B, M, M) uint8 projected map, 0 = unknown.
        m_pred: (B, C, M, M) float logits (or probabilities), 2 <= C <= 256.

    Returns:
        (B, M, M) uint8 completed map, a new tensor.

    Examples:
        >>> m_pred = torch.zeros(1, 4, 1, 3); m_pred[0, 3] = 1.0
        >>> complete(torch.tensor([[[0, 2, 0]]], dtype=torch.uint8), m_pred)
        tensor([[[3, 2, 3]]], dtype=torch.uint8)
    """
    check_label_map(m_proj, "m_proj")
    check_logits(m_pred, "m_pred", m_proj)
    if m_pred.shape[1] > MAX_CLASSES:
        raise ValueError(f"m_pred has {m_pred.shape[1]} classes; a uint8 map holds at most {MAX_CLASSES}")
    predicted = m_pred.argmax(1).to(torch.uint8)
    return torch.where(m_proj == UNKNOWN, predicted, m_proj)


def completion_loss(
    m_pred: torch.Tensor,
    m_proj: torch.Tensor,
    truth: torch.Tensor,
    weight: torch.Tensor | None = None,
    gamma: float = 0.0,
) -> torch.Tensor:
    """Cross entropy between ``m_cmplt`` and the ground truth: the mean CE of ``m_pred`` over unseen cells.

    ``sum over unseen cells of -log softmax(m_pred)[truth] / max(number of unseen cells in the batch, 1)``.
    Observed cells contribute nothing whatever their logits, and get exactly zero gradient (module docstring).
    A ground-truth 0 (exterior) at an unseen cell is a class to predict like any other.

    Against class imbalance (issue 15: unseen cells are 42 % floor, 34 % void, each furniture class at most
    2 %), two options, each reducing to the plain loss at its neutral value:

    - ``weight`` (C,): class weights; each cell's CE is multiplied by ``weight[truth]`` and the sum divided
      by the sum of those weights (PyTorch's weighted mean), so all-ones weights give the plain loss;
    - ``gamma`` >= 0: the focal loss of Lin et al. (2017), each cell's CE times ``(1 - p_truth)^gamma``,
      divided by the number of unseen cells; 0 is the plain loss.

    Args:
        m_pred: (B, C, M, M) float logits.
        m_proj: (B, M, M) uint8 projected map, 0 = unseen.
        truth: (B, M, M) uint8 ground-truth classes in [0, C).
        weight: optional (C,) float class weights, > 0.
        gamma: focal exponent, >= 0.

    Returns:
        () float scalar, nats per unseen cell.

    Examples:
        >>> m_proj = torch.tensor([[[0, 1]]], dtype=torch.uint8)
        >>> m_pred = torch.zeros(1, 2, 1, 2)                       # uniform over 2 classes
        >>> completion_loss(m_pred, m_proj, torch.tensor([[[1, 1]]], dtype=torch.uint8))  # log 2
        tensor(0.6931)
        >>> truth = torch.tensor([[[1, 1]]], dtype=torch.uint8)
        >>> completion_loss(m_pred, m_proj, truth, gamma=1.0)     # (1 - 1/2) log 2
        tensor(0.3466)
    """
    check_label_map(m_proj, "m_proj")
    check_logits(m_pred, "m_pred", m_proj)
    check_label_map(truth, "truth", num_classes=m_pred.shape[1])
    if truth.shape != m_proj.shape:
        raise ValueError(f"truth must have shape {tuple(m_proj.shape)} like m_proj, got {tuple(truth.shape)}")
    if isinstance(gamma, bool) or not isinstance(gamma, (int, float)) or gamma < 0:
        raise ValueError(f"gamma must be a number >= 0; got {gamma!r}")
    unseen = m_proj == UNKNOWN
    target = truth.long()
    per_cell = F.cross_entropy(m_pred, target, reduction="none")
    if gamma > 0:
        p_true = torch.exp(-per_cell)  # softmax probability of the true class
        per_cell = (1.0 - p_true).clamp(min=0.0).pow(gamma) * per_cell
    if weight is not None:
        if not isinstance(weight, torch.Tensor) or weight.shape != (m_pred.shape[1],):
            got = getattr(weight, "shape", weight)
            raise ValueError(f"weight must be a ({m_pred.shape[1]},) tensor; got {got}")
        w = weight.to(m_pred.device, m_pred.dtype)[target]
        w = torch.where(unseen, w, 0.0)
        return (w * torch.where(unseen, per_cell, 0.0)).sum() / w.sum().clamp(min=1e-12)
    return torch.where(unseen, per_cell, 0.0).sum() / unseen.sum().clamp(min=1)


def accuracy_target(m_pred: torch.Tensor, truth: torch.Tensor) -> torch.Tensor:
    """``m_acc``: whether the predicted class of each cell equals the ground truth.

    On unseen cells this is whether ``m_cmplt`` is right; the confidence loss only reads those.

    Args:
        m_pred: (B, C, M, M) float logits.
        truth: (B, M, M) uint8 ground-truth classes.

    Returns:
        (B, M, M) bool.

    Examples:
        >>> m_pred = torch.tensor([[[[2.0, 0.0]], [[1.0, 3.0]]]])  # (1, 2, 1, 2): class 0, then class 1
        >>> accuracy_target(m_pred, torch.tensor([[[0, 0]]], dtype=torch.uint8))
        tensor([[[ True, False]]])
    """
    check_label_map(truth, "truth")
    check_logits(m_pred, "m_pred", truth)
    return m_pred.argmax(1) == truth


def confidence_loss(conf_logits: torch.Tensor, target: torch.Tensor, unseen: torch.Tensor) -> torch.Tensor:
    """Binary cross entropy (with logits) of the confidence map against ``m_acc``, on unseen cells only.

    ``sum over unseen cells of BCE(conf_logits, target) / max(number of unseen cells in the batch, 1)``;
    seen cells contribute nothing and get exactly zero gradient, like :func:`completion_loss`.

    Args:
        conf_logits: (B, M, M) float logits; ``sigmoid`` of them is the confidence ``m_conf``.
        target: (B, M, M) bool, :func:`accuracy_target`.
        unseen: (B, M, M) bool, :func:`unseen_mask` of ``m_proj``.

    Returns:
        () float scalar, nats per unseen cell.

    Examples:
        >>> conf = torch.zeros(1, 1, 2)                            # sigmoid 0.5 everywhere
        >>> target = torch.tensor([[[True, False]]]); unseen = torch.tensor([[[True, False]]])
        >>> confidence_loss(conf, target, unseen)                  # log 2, from the unseen cell alone
        tensor(0.6931)
    """
    if not isinstance(conf_logits, torch.Tensor) or not conf_logits.is_floating_point():
        raise TypeError(
            "conf_logits must be a floating-point tensor (B, M, M), "
            f"got {getattr(conf_logits, 'dtype', type(conf_logits).__name__)}"
        )
    if conf_logits.ndim != 3:
        raise ValueError(f"conf_logits must be (B, M, M), got shape {tuple(conf_logits.shape)}")
    _check_mask(target, "target", conf_logits)
    _check_mask(unseen, "unseen", conf_logits)
    per_cell = F.binary_cross_entropy_with_logits(conf_logits, target.to(conf_logits.dtype), reduction="none")
    return torch.where(unseen, per_cell, 0.0).sum() / unseen.sum().clamp(min=1)
