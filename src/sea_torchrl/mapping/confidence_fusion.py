"""Confidence-aware accumulation of local completed maps into full maps (SEA III.D), as pure functions.

The full mapper keeps two full-size maps per env: ``guess`` (N, F, F) uint8, the completed class of every cell
some local map covered, and ``confidence`` (N, F, F) uint8, M_conf, the highest confidence any local map gave
that cell. Each goal period's local ``m_cmplt`` and ``m_conf`` (M x M crops at ``corner``) are fused with
:func:`fuse_confidence`:

- ``mask_conf = level(m_conf) > M_conf`` on the crop's window, **strictly**: on a tie the earlier label stays,
  so revisiting a place with the same confidence never flickers its labels;
- ``M_conf = max(M_conf, level(m_conf))`` on the window;
- ``guess = m_cmplt`` where ``mask_conf``, unchanged elsewhere.

:func:`completed_map` then gives M_cmplt: the projected labels wherever anything was observed (observed cells
carry confidence 1), the guess elsewhere. So M_cmplt equals M_proj on every observed cell, and a later
low-confidence guess never overwrites an earlier confident one.

**The confidence gate (SEA III.D read literally).** The paper applies ``mask_conf`` to ``m_proj`` as well as
to ``m_cmplt`` before stitching them into M_proj and M_cmplt, with ``m_conf`` the network's confidence on
every cell. With the gate, observed cells keep the network's confidence (not 1), so ``mask_conf`` decides
for them too, and :func:`gate_projected` keeps the paper's M_proj, ``gated`` (N, F, F) uint8: on the window,
``gated = m_proj`` where ``mask_conf`` and ``m_proj`` knows the class, unchanged elsewhere. M_cmplt is then
``completed_map(gated, guess)``, which equals ``guess``: where ``gated`` was written, ``guess`` was written
in the same fusion with ``m_cmplt``, which equals ``m_proj`` on observed cells.

**Confidence levels.** M_conf is stored quantised in one byte (:func:`quantize_confidence`): level 0 means
"never covered", and a confidence ``c`` in [0, 1] is level ``1 + round(254 c)`` (1..255, steps of 1/254).
float32 maps would be 420 MB at N = 64, F = 1280; levels are a quarter of that, and because every covered cell
has a level of at least 1, any prediction (even of confidence 0) fills a cell nothing covered before.
Confidences closer than 1/508 compare equal.

Only the ``M x M`` windows are read and written (flat gather / ``index_put_`` over the windows' cells): a
fusion costs ``N * M * M`` cells, never a full-map temporary, and no Python loop runs over envs.

Examples:
    >>> guess = torch.zeros(1, 3, 3, dtype=torch.uint8); conf = torch.zeros_like(guess)
    >>> m_cmplt = torch.full((1, 2, 2), 5, dtype=torch.uint8)
    >>> mask = fuse_confidence(guess, conf, m_cmplt, torch.full((1, 2, 2), 0.5), torch.tensor([[1, 0]]))
    >>> guess[0]
    tensor([[0, 0, 0],
            [5, 5, 0],
            [5, 5, 0]], dtype=torch.uint8)
    >>> labels = torch.zeros_like(guess); labels[0, 2, 0] = 2          # one observed cell
    >>> completed_map(labels, guess)[0]
    tensor([[0, 0, 0],
            [5, 5, 0],
            [2, 5, 0]], dtype=torch.uint8)
"""

from __future__ import annotations

import torch

#: Confidence levels above "never covered" (level 0): confidence c in [0, 1] is level 1 + round(254 c).
CONFIDENCE_STEPS = 254


def quantize_confidence(conf: torch.Tensor) -> torch.Tensor:
    """Confidences in [0, 1] to stored levels: ``1 + round(254 * conf)``, uint8 in 1..255 (0 = never covered).

    Args:
        conf: (...) float in [0, 1].

    Returns:
        (...) uint8.

    Raises:
        TypeError: ``conf`` is not floating point.
        ValueError: a value lies outside [0, 1] (or is NaN).

    Examples:
        >>> quantize_confidence(torch.tensor([0.0, 0.5, 1.0]))
        tensor([  1, 128, 255], dtype=torch.uint8)
    """
    if not isinstance(conf, torch.Tensor) or not conf.is_floating_point():
        raise TypeError(
            f"confidence must be a float tensor in [0, 1]; got {getattr(conf, 'dtype', type(conf))}"
        )
    if conf.numel() and not bool(((conf >= 0) & (conf <= 1)).all()):
        raise ValueError(
            f"confidence must lie in [0, 1]; got values in [{float(conf.min())}, {float(conf.max())}] "
            "(NaN included if that range looks fine)"
        )
    return torch.round(conf.float() * CONFIDENCE_STEPS).add_(1).to(torch.uint8)


def dequantize_confidence(levels: torch.Tensor) -> torch.Tensor:
    """Stored levels back to confidences: level ``k >= 1`` is ``(k - 1) / 254``; level 0 (never covered) is 0.

    Args:
        levels: (...) uint8, as :func:`quantize_confidence` writes them.

    Returns:
        (...) float32 in [0, 1].

    Examples:
        >>> dequantize_confidence(torch.tensor([0, 1, 128, 255], dtype=torch.uint8))
        tensor([0.0000, 0.0000, 0.5000, 1.0000])
    """
    if not isinstance(levels, torch.Tensor) or levels.dtype != torch.uint8:
        raise TypeError(f"levels must be a uint8 tensor; got {getattr(levels, 'dtype', type(levels))}")
    return (levels.float() - 1).clamp_(min=0) / CONFIDENCE_STEPS


def window_cells(
    corner: torch.Tensor, window: int, map_size: int, envs: torch.Tensor | None = None
) -> torch.Tensor:
    """Flat indices into (N, F, F) maps of each env's ``window x window`` crop at ``corner``.

    Args:
        corner: (K, 2) integer, full-map ``row, col`` of crop cell (0, 0); every crop must lie inside the map,
            ``0 <= corner <= F - window`` (SemanticMapping shifts its crops inward at the border).
        window: M, cells per side of the crop.
        map_size: F, cells per side of the full maps.
        envs: optional (K,) int64, the map each crop belongs to; default ``0..K-1``.

    Returns:
        (K, M, M) int64, ``(env * F + row) * F + col``.

    Raises:
        ValueError: ``corner`` is not (N, 2) integer, or a crop leaves the map.

    Examples:
        >>> window_cells(torch.tensor([[1, 0]]), 2, 3)
        tensor([[[3, 4],
                 [6, 7]]])
    """
    if not isinstance(window, int) or not isinstance(map_size, int) or not 1 <= window <= map_size:
        raise ValueError(f"need ints 1 <= window <= map_size; got window={window!r}, map_size={map_size!r}")
    if (
        not isinstance(corner, torch.Tensor)
        or corner.ndim != 2
        or corner.shape[1] != 2
        or corner.dtype.is_floating_point
        or corner.dtype == torch.bool
    ):
        raise ValueError(
            f"corner must be an (N, 2) integer tensor of row, col; got "
            f"{tuple(getattr(corner, 'shape', ()))} {getattr(corner, 'dtype', type(corner).__name__)}"
        )
    corner = corner.long()
    if corner.numel() and not bool(((corner >= 0) & (corner <= map_size - window)).all()):
        bad = corner[~((corner >= 0) & (corner <= map_size - window)).all(1)][0].tolist()
        raise ValueError(
            f"every {window} x {window} crop must lie inside the {map_size} x {map_size} map, corners in "
            f"[0, {map_size - window}]; got corner {bad}"
        )
    n = corner.shape[0]
    steps = torch.arange(window, device=corner.device)
    env = torch.arange(n, device=corner.device) if envs is None else envs.to(corner.device, torch.int64)
    if env.shape != (n,):
        raise ValueError(f"envs must be ({n},) map indices, one per corner; got {tuple(env.shape)}")
    env = env[:, None]
    rows = (env * map_size + corner[:, 0:1] + steps) * map_size  # (N, M): flat index of each row's cell 0
    cols = corner[:, 1:2] + steps  # (N, M)
    return rows[:, :, None] + cols[:, None, :]


def fuse_confidence(
    guess: torch.Tensor,
    confidence: torch.Tensor,
    m_cmplt: torch.Tensor,
    m_conf: torch.Tensor,
    corner: torch.Tensor,
    envs: torch.Tensor | None = None,
    min_confidence: float = 0.0,
) -> torch.Tensor:
    """Confidence-aware accumulation of one local map per env, in place: keep the higher confidence.

    On each env's window: ``mask_conf = level(m_conf) > confidence`` (strictly: ties keep the earlier label)
    and ``m_conf >= min_confidence``, ``confidence = max(confidence, level(m_conf))`` where ``mask_conf``,
    ``guess = m_cmplt`` where ``mask_conf``.

    **The decoding rule** (``min_confidence``, ``completion.min_confidence``): a cell predicted with a
    confidence below the threshold is not written, so it stays unknown in M_cmplt unless an earlier, more
    confident prediction filled it. Observed cells carry confidence 1 and are always written.

    Args:
        guess: (N, F, F) uint8 contiguous, completed classes of the covered cells; updated in place.
        confidence: (N, F, F) uint8 contiguous, M_conf levels (:func:`quantize_confidence`); updated in place.
        m_cmplt: (K, M, M) uint8, the local completed maps (K = N without ``envs``).
        m_conf: (K, M, M) float in [0, 1], their confidence.
        corner: (K, 2) integer, full-map ``row, col`` of each local map's cell (0, 0), inside the map
            (``agent_cell - agent_local_cell``).
        envs: optional (K,) int64, distinct, the env of each local map (a partial reset fuses only its envs,
            without gathering their full maps); default ``0..N-1``.
        min_confidence: in [0, 1], the decoding threshold; 0 writes every cell (the rule before it).

    Returns:
        mask_conf: (K, M, M) bool, the local cells that were stitched.

    Raises:
        TypeError, ValueError: naming the argument whose dtype or shape is wrong.
    """
    _check_full(guess, "guess")
    _check_full(confidence, "confidence")
    if confidence.shape != guess.shape or confidence.device != guess.device:
        raise ValueError(
            f"confidence must match guess {tuple(guess.shape)} on {guess.device}; got "
            f"{tuple(confidence.shape)} on {confidence.device}"
        )
    n, f, _ = guess.shape
    if not isinstance(m_cmplt, torch.Tensor) or m_cmplt.dtype != torch.uint8 or m_cmplt.ndim != 3:
        raise TypeError(f"m_cmplt must be (N, M, M) uint8; got {_describe(m_cmplt)}")
    k, m = (n if envs is None else len(envs)), m_cmplt.shape[-1]
    if m_cmplt.shape != (k, m, m):
        raise ValueError(f"m_cmplt must be ({k}, M, M), one local map per env; got {tuple(m_cmplt.shape)}")
    if not isinstance(m_conf, torch.Tensor) or m_conf.shape != m_cmplt.shape:
        raise ValueError(f"m_conf must have m_cmplt's shape {tuple(m_cmplt.shape)}; got {_describe(m_conf)}")
    if not isinstance(corner, torch.Tensor) or corner.shape[:1] != (k,):
        raise ValueError(f"corner must be ({k}, 2); got {_describe(corner)}")
    if isinstance(min_confidence, bool) or not (
        isinstance(min_confidence, (int, float)) and 0.0 <= min_confidence <= 1.0
    ):
        raise ValueError(f"min_confidence must be a number in [0, 1]; got {min_confidence!r}")
    if envs is not None and len(envs) and not (int(envs.min()) >= 0 and int(envs.max()) < n):
        raise ValueError(f"envs must index the {n} maps, in [0, {n}); got {envs.tolist()}")
    cells = window_cells(corner.to(guess.device), m, f, envs)
    level = quantize_confidence(m_conf.to(guess.device))
    flat_conf, flat_guess = confidence.view(-1), guess.view(-1)
    held = flat_conf.take(cells)
    mask = level > held
    if min_confidence > 0.0:
        mask &= m_conf.to(guess.device) >= min_confidence
    flat_conf.index_put_((cells,), torch.where(mask, level, held))
    flat_guess.index_put_((cells,), torch.where(mask, m_cmplt.to(guess.device), flat_guess.take(cells)))
    return mask


def gate_projected(
    gated: torch.Tensor,
    m_proj: torch.Tensor,
    mask_conf: torch.Tensor,
    corner: torch.Tensor,
    envs: torch.Tensor | None = None,
) -> None:
    """SEA III.D's stitching of M_proj, in place: a local projected map enters only where ``mask_conf``.

    On each env's window: ``gated = m_proj`` where ``mask_conf`` and ``m_proj > 0`` (a known class; an
    unknown cell never erases one), unchanged elsewhere.

    Args:
        gated: (N, F, F) uint8 contiguous, the gated M_proj (0 = unknown); updated in place.
        m_proj: (K, M, M) uint8, the local projected maps (K = N without ``envs``).
        mask_conf: (K, M, M) bool, from :func:`fuse_confidence` of the same local maps.
        corner: (K, 2) integer, full-map ``row, col`` of each local map's cell (0, 0), as for
            :func:`fuse_confidence`.
        envs: optional (K,) int64, distinct, the env of each local map; default ``0..N-1``.

    Raises:
        TypeError, ValueError: naming the argument whose dtype or shape is wrong.

    Examples:
        >>> gated = torch.zeros(1, 3, 3, dtype=torch.uint8)
        >>> m_proj = torch.tensor([[[4, 0], [4, 4]]], dtype=torch.uint8)
        >>> mask = torch.tensor([[[True, True], [False, True]]])
        >>> gate_projected(gated, m_proj, mask, torch.tensor([[0, 1]]))
        >>> gated[0].tolist()
        [[0, 4, 0], [0, 0, 4], [0, 0, 0]]
    """
    _check_full(gated, "gated")
    if not isinstance(m_proj, torch.Tensor) or m_proj.dtype != torch.uint8 or m_proj.ndim != 3:
        raise TypeError(f"m_proj must be (K, M, M) uint8; got {_describe(m_proj)}")
    if not (isinstance(mask_conf, torch.Tensor) and mask_conf.dtype == torch.bool
            and mask_conf.shape == m_proj.shape):
        raise ValueError(
            f"mask_conf must be m_proj's shape {tuple(m_proj.shape)}, bool; got {_describe(mask_conf)}"
        )
    cells = window_cells(corner.to(gated.device), m_proj.shape[-1], gated.shape[-1], envs)
    m_proj, mask_conf = m_proj.to(gated.device), mask_conf.to(gated.device)
    flat = gated.view(-1)
    flat.index_put_((cells,), torch.where(mask_conf & (m_proj > 0), m_proj, flat.take(cells)))


def completed_map(labels: torch.Tensor, guess: torch.Tensor) -> torch.Tensor:
    """M_cmplt: the projected labels where anything was observed, the accumulated guess elsewhere.

    Args:
        labels: (N, H, W) uint8, M_proj (0 = unknown), or any crop of it.
        guess: (N, H, W) uint8, the guess map over the same cells.

    Returns:
        (N, H, W) uint8, a new tensor (one full-size map per env: chunk envs for large batches).

    Examples:
        >>> labels = torch.tensor([[[0, 3, 0]]], dtype=torch.uint8)
        >>> completed_map(labels, torch.tensor([[[2, 2, 0]]], dtype=torch.uint8))
        tensor([[[2, 3, 0]]], dtype=torch.uint8)
    """
    for name, grid in (("labels", labels), ("guess", guess)):
        if not isinstance(grid, torch.Tensor) or grid.dtype != torch.uint8 or grid.ndim != 3:
            raise TypeError(f"{name} must be (N, H, W) uint8; got {_describe(grid)}")
    if labels.shape != guess.shape:
        raise ValueError(
            f"labels and guess must share one shape; got {tuple(labels.shape)} and {tuple(guess.shape)}"
        )
    return torch.where(labels > 0, labels, guess.to(labels.device))


def _check_full(grid: object, name: str) -> None:
    if not isinstance(grid, torch.Tensor) or grid.dtype != torch.uint8 or grid.ndim != 3:
        raise TypeError(f"{name} must be an (N, F, F) uint8 full map; got {_describe(grid)}")
    if grid.shape[1] != grid.shape[2] or not grid.is_contiguous():
        raise ValueError(f"{name} must be square and contiguous (updated in place); got {tuple(grid.shape)}")


def _describe(value: object) -> str:
    if isinstance(value, torch.Tensor):
        return f"{tuple(value.shape)} {value.dtype}"
    return type(value).__name__
