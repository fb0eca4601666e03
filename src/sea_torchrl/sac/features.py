"""What SEA's goal policy sees: block-pooled class fractions of the local maps, and the agent's local pose.

A policy over 41-class maps at 128 x 128 would embed every cell (41 -> C) and convolve at full resolution:
5-6.5 s per SAC update at batch 64 on two CPU cores (DESIGN). A 1x1 convolution over per-block class
fractions is exactly an embedding followed by average pooling over the block, at a fraction of the cost, so
:func:`block_class_fractions` pools once (no parameters, one ``bincount``) and the networks learn from the
pooled grid (:mod:`sea_torchrl.sac.networks`).

Examples:
    >>> import torch
    >>> labels = torch.zeros(1, 4, 4, dtype=torch.uint8); labels[0, :2, :2] = 3
    >>> frac = block_class_fractions(labels, block=2, num_classes=4)
    >>> frac.shape, frac[0, 3].tolist(), frac[0, 0].tolist()
    (torch.Size([1, 4, 2, 2]), [[1.0, 0.0], [0.0, 0.0]], [[0.0, 1.0], [1.0, 1.0]])
"""

from __future__ import annotations

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase

from sea_torchrl.categories import NUM_CLASSES

#: Pose features: the agent's local cell as fractions of M (row, col), and cos, sin of its heading.
POSE_FEATURES = 4


def block_class_fractions(labels: torch.Tensor, block: int, num_classes: int = NUM_CLASSES) -> torch.Tensor:
    """Fraction of each class in each ``block x block`` block of each map.

    Args:
        labels: (B, M, M) uint8 or int64 class indices in ``[0, num_classes)``; ``M`` divisible by ``block``.
        block: cells per block side.
        num_classes: C.

    Returns:
        (B, C, M / block, M / block) float32, summing to 1 over C in every block.
    """
    b, m = labels.shape[0], labels.shape[-1]
    if labels.ndim != 3 or labels.shape[-2] != m or m % block:
        raise ValueError(
            f"labels must be (B, M, M) with M divisible by block={block}; got {tuple(labels.shape)}"
        )
    s = m // block
    rows = torch.arange(m, device=labels.device) // block
    cell_block = (rows[:, None] * s + rows[None, :]).reshape(-1)  # (M * M,) block of each cell
    index = labels.reshape(b, -1).long() * (s * s) + cell_block
    index = index + torch.arange(b, device=labels.device)[:, None] * (num_classes * s * s)
    counts = torch.bincount(index.reshape(-1), minlength=b * num_classes * s * s)
    return counts.reshape(b, num_classes, s, s).to(torch.float32) / float(block * block)


def map_channels(use_cmplt: bool, use_conf: bool, num_classes: int = NUM_CLASSES) -> int:
    """Channels of :func:`map_features`: m_proj's classes, m_cmplt's, mean m_conf, the agent's block."""
    return num_classes * (1 + int(use_cmplt)) + int(use_conf) + 1


def map_features(
    m_proj: torch.Tensor,
    m_cmplt: torch.Tensor | None,
    m_conf: torch.Tensor | None,
    agent_local_cell: torch.Tensor,
    block: int,
) -> torch.Tensor:
    """The policy's map input: block class fractions of ``m_proj`` (and ``m_cmplt``), block means of
    ``m_conf``, and a one-hot of the agent's block.

    Args:
        m_proj: (B, M, M) uint8, the local projected map.
        m_cmplt: (B, M, M) uint8 or None (``policy.use_cmplt=false``).
        m_conf: (B, M, M) float in [0, 1] or None (``policy.use_conf=false``).
        agent_local_cell: (B, 2) int64 ``(row, col)`` of the agent on the local map.
        block: cells per block side.

    Returns:
        (B, :func:`map_channels`, M / block, M / block) float32.
    """
    parts = [block_class_fractions(m_proj, block)]
    if m_cmplt is not None:
        parts.append(block_class_fractions(m_cmplt, block))
    b, m = m_proj.shape[0], m_proj.shape[-1]
    s = m // block
    if m_conf is not None:
        parts.append(torch.nn.functional.avg_pool2d(m_conf.float()[:, None], block))
    agent = torch.zeros(b, 1, s, s, dtype=torch.float32, device=m_proj.device)
    cell = (agent_local_cell.long() // block).clamp(0, s - 1)
    agent[torch.arange(b, device=m_proj.device), 0, cell[:, 0], cell[:, 1]] = 1.0
    parts.append(agent)
    return torch.cat(parts, 1)


def pose_features(agent_local_cell: torch.Tensor, pose: torch.Tensor, size: int) -> torch.Tensor:
    """(B, 4) float32: the agent's local cell over ``size`` (row, col) and ``cos, sin`` of its heading.

    Args:
        agent_local_cell: (B, 2) int64 ``(row, col)`` on the ``size x size`` local map.
        pose: (B, 3) float32 ``(x, y, theta)``, world frame, metres and radians.
        size: M.
    """
    theta = pose[:, 2]
    cell = agent_local_cell.to(torch.float32) / float(size)
    return torch.stack([cell[:, 0], cell[:, 1], torch.cos(theta), torch.sin(theta)], -1)


class PolicyFeatures(TensorDictModuleBase):
    """Writes ``features`` and ``pose_features`` from the local maps and pose of a tensordict (any batch
    shape), for the actor and the critics; no parameters.

    Card: in keys ``m_proj``, ``m_cmplt`` (if ``use_cmplt``), ``m_conf`` (if ``use_conf``),
    ``agent_local_cell``, ``pose``; out keys ``features`` (..., C, M / block, M / block) float32 and
    ``pose_features`` (..., 4) float32.

    Args:
        block: cells per block side of the pooled grid (8: 128 -> 16 x 16).
        use_cmplt, use_conf: whether ``m_cmplt`` / ``m_conf`` are inputs (Table II's ablations).
    """

    def __init__(self, block: int = 8, use_cmplt: bool = True, use_conf: bool = True) -> None:
        super().__init__()
        self.block, self.use_cmplt, self.use_conf = block, use_cmplt, use_conf
        self.in_keys = [
            "m_proj",
            *(["m_cmplt"] if use_cmplt else []),
            *(["m_conf"] if use_conf else []),
            "agent_local_cell",
            "pose",
        ]
        self.out_keys = ["features", "pose_features"]

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        batch = tensordict.batch_size
        flat = tensordict.reshape(-1) if len(batch) != 1 else tensordict
        m_proj = flat.get("m_proj")
        cell = flat.get("agent_local_cell")
        feats = map_features(
            m_proj,
            flat.get("m_cmplt") if self.use_cmplt else None,
            flat.get("m_conf") if self.use_conf else None,
            cell,
            self.block,
        )
        pose = pose_features(cell, flat.get("pose"), m_proj.shape[-1])
        tensordict.set("features", feats.reshape(*batch, *feats.shape[1:]))
        tensordict.set("pose_features", pose.reshape(*batch, POSE_FEATURES))
        return tensordict
