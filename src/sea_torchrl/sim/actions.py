"""The agents' discrete action space, shared by the motion's torch ops and its CPU kernel.

Examples:
    >>> MOVE_FORWARD, TURN_LEFT, TURN_RIGHT, NUM_ACTIONS
    (0, 1, 2, 3)
    >>> substep_count(0.25, 0.0375)  # a 0.25 m move checked every 1.875 cm at most
    14
"""

from __future__ import annotations

import math

#: Action indices of the discrete action space (Habitat's order: forward, turn left, turn right).
MOVE_FORWARD, TURN_LEFT, TURN_RIGHT = 0, 1, 2
NUM_ACTIONS = 3


def substep_count(forward_step: float, resolution: float) -> int:
    """How many sub-steps a forward move of ``forward_step`` metres is checked at: each at most half a cell
    of ``resolution`` metres long, so that no cell on the way is skipped."""
    return max(1, math.ceil(forward_step / (0.5 * resolution)))


__all__ = ["MOVE_FORWARD", "TURN_LEFT", "TURN_RIGHT", "NUM_ACTIONS", "substep_count"]
