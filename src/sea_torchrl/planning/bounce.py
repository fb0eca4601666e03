"""`BouncePolicy`: a random-bounce walker over the discrete actions (no map, no planner)."""

from __future__ import annotations

import torch


class BouncePolicy:
    """Forward until blocked, then turn a random number of times (1-6) in a random direction: a seeded,
    batched low-level explorer for demos and calibration runs that need no goal planner.

    Examples:
        >>> import torch
        >>> policy = BouncePolicy(2, torch.Generator().manual_seed(0))
        >>> policy(torch.tensor([[False], [True]])).tolist()[0]
        0
    """

    def __init__(self, n: int, generator: torch.Generator) -> None:
        self.generator = generator
        self.turns_left = torch.zeros(n, dtype=torch.long)
        self.direction = torch.ones(n, dtype=torch.long)

    def __call__(self, collision: torch.Tensor) -> torch.Tensor:
        """(N, 1) bool collision flags of the last step -> (N,) int64 actions."""
        hit = collision.reshape(-1).cpu() & (self.turns_left == 0)
        draws = torch.randint(1, 7, hit.shape, generator=self.generator)
        sides = torch.randint(1, 3, hit.shape, generator=self.generator)
        self.turns_left = torch.where(hit, draws, self.turns_left)
        self.direction = torch.where(hit, sides, self.direction)
        action = torch.where(self.turns_left > 0, self.direction, torch.zeros_like(self.direction))
        self.turns_left = (self.turns_left - 1).clamp(min=0)
        return action.to(collision.device)
