"""What evidence fusion keeps per map cell besides its label, and the rules' constants (shared by the torch
ops and the CPU kernel of :func:`~sea_torchrl.mapping.fusion.fuse_window`).

:data:`FUSION_MODES` are the ways a new view of a cell changes its label (docs/mapping.md, Evidence fusion):

- ``last``: the newest non-void label wins; nothing else is kept.
- ``best_view``: the label of the best view so far wins, views ranked by their quality
  (:mod:`~sea_torchrl.mapping.view_quality`); a view at least as good as the held one replaces it (ties: the
  newest). :class:`ViewEvidence` ``score`` holds the held view's quality.
- ``votes``: quality-weighted votes for the two leading classes: the label is the leader, ``score`` its
  weight, ``runner`` / ``runner_score`` the runner-up and its weight (:func:`vote_weight` per view).

Every mode but ``last`` also counts the frames that saw each cell (``views``, saturating at 255). All of it
is uint8, full-map sized, the bytes of a cell side by side (a fusion reads and writes one cache line per
cell, not one per map): 2 bytes per cell for ``best_view``, 4 for ``votes``, in transform state, never in an
observation.

Examples:
    >>> evidence = ViewEvidence.empty("votes", (2, 8, 8), torch.device("cpu"))
    >>> tuple(evidence.data.shape), evidence.mode, tuple(evidence.runner.shape)
    ((2, 8, 8, 4), 'votes', (2, 8, 8))
    >>> ViewEvidence.empty("best_view", (2, 8, 8), torch.device("cpu")).runner is None
    True
"""

from __future__ import annotations

from typing import NamedTuple

import torch

#: How a new view of a cell changes its label: see the module docstring.
FUSION_MODES: tuple[str, ...] = ("last", "best_view", "votes")
#: The mode ``SemanticMapping`` and ``mapping.fusion`` default to (docs/results.md, Evidence fusion).
DEFAULT_FUSION = "best_view"
#: Bytes of evidence per cell of each mode but ``last``: views, score (and runner, runner_score).
EVIDENCE_BYTES = {"best_view": 2, "votes": 4}

#: The vote of a view of quality ``q`` (0..255) weighs ``1 + q >> VOTE_SHIFT``: 1 (grazing or far) to 16
#: (head-on from ``near_range``), so that a near head-on view outweighs about four views from 5 m.
VOTE_SHIFT = 4
#: Vote weights live in a byte: when the leader's weight would pass it, both weights are halved (older
#: votes fade, the ratio between the two classes stays).
MAX_WEIGHT = 255


def check_fusion(fusion: str) -> str:
    """``fusion`` if it is one of :data:`FUSION_MODES`, else a ValueError naming it."""
    if fusion not in FUSION_MODES:
        raise ValueError(f"fusion must be one of {FUSION_MODES}; got {fusion!r}")
    return fusion


def vote_weight(quality: torch.Tensor) -> torch.Tensor:
    """The vote of a view: ``1 + quality >> VOTE_SHIFT``, int32 in 1..16, from (...) uint8 qualities.

    Examples:
        >>> vote_weight(torch.tensor([0, 15, 16, 255], dtype=torch.uint8)).tolist()
        [1, 1, 2, 16]
    """
    return (quality.to(torch.int32) >> VOTE_SHIFT) + 1


class ViewEvidence(NamedTuple):
    """The per-cell evidence of a :data:`FUSION_MODES` mode other than ``last``, updated in place by
    :func:`~sea_torchrl.mapping.fusion.fuse_window` beside the label map.

    Attributes:
        data: (N, H, W, C) uint8, contiguous: per cell ``views, score`` (C = 2, ``best_view``) or ``views,
            score, runner, runner_score`` (C = 4, ``votes``); read them through the properties.
    """

    data: torch.Tensor

    @classmethod
    def empty(cls, fusion: str, shape: tuple[int, int, int], device: torch.device) -> ViewEvidence | None:
        """Zero evidence of mode ``fusion`` for (N, H, W) maps; None for ``last`` (it keeps none)."""
        if check_fusion(fusion) == "last":
            return None
        return cls(torch.zeros((*shape, EVIDENCE_BYTES[fusion]), dtype=torch.uint8, device=device))

    @classmethod
    def from_maps(cls, *maps: torch.Tensor) -> ViewEvidence:
        """Evidence from its (N, H, W) uint8 maps in field order: ``views, score`` or ``views, score, runner,
        runner_score``."""
        return cls(torch.stack(maps, dim=-1).contiguous())

    @property
    def mode(self) -> str:
        """``best_view`` or ``votes``, from the bytes per cell."""
        return "best_view" if self.data.shape[-1] == EVIDENCE_BYTES["best_view"] else "votes"

    @property
    def views(self) -> torch.Tensor:
        """(N, H, W) uint8 view: frames that saw the cell (any label), saturating at 255."""
        return self.data[..., 0]

    @property
    def score(self) -> torch.Tensor:
        """(N, H, W) uint8 view: ``best_view``: the quality of the view whose label the cell holds (0 before
        any); ``votes``: the vote weight of the held label."""
        return self.data[..., 1]

    @property
    def runner(self) -> torch.Tensor | None:
        """(N, H, W) uint8 view: ``votes``: the runner-up class (0 = none); None for ``best_view``."""
        return self.data[..., 2] if self.mode == "votes" else None

    @property
    def runner_score(self) -> torch.Tensor | None:
        """(N, H, W) uint8 view: ``votes``: the runner-up's vote weight, <= ``score``; None for
        ``best_view``."""
        return self.data[..., 3] if self.mode == "votes" else None
