"""Shared fixtures: hand-drawn ASCII scenes (first line = north)."""

from __future__ import annotations

import numpy as np
import pytest

from sea_torchrl.categories import CLASS_HEIGHT, CLASS_INDEX
from sea_torchrl.sim.scene import Scene

#: ASCII legend: character -> class name (heights from categories.CLASS_HEIGHT, walls WALL_HEIGHT).
LEGEND = {" ": "void", "#": "wall", ".": "floor", "D": "door", "T": "table", "C": "cabinet", "B": "bed"}
WALL_HEIGHT = 2.5


def ascii_scene(art: str, resolution: float = 0.1, agent_radius: float = 0.1, name: str = "ascii") -> Scene:
    """A scene from ASCII art; the first line is the northmost row (largest y)."""
    lines = [line for line in art.strip("\n").splitlines()]
    width = max(len(line) for line in lines)
    names = np.array([[LEGEND[ch] for ch in line.ljust(width)] for line in lines])[::-1]
    semantic = np.vectorize(CLASS_INDEX.__getitem__)(names).astype(np.uint8)
    height = np.vectorize(lambda n: WALL_HEIGHT if n == "wall" else CLASS_HEIGHT[n])(names).astype(np.float32)
    return Scene.from_grids(
        semantic, height, resolution, wall_height=WALL_HEIGHT, agent_radius=agent_radius, name=name
    )


@pytest.fixture
def two_rooms() -> Scene:
    """Two 2.2 m x 1.6 m rooms joined by a door in the middle wall, at 0.1 m per cell."""
    return ascii_scene(
        """
#########################
#...........#...........#
#...........#...........#
#...........#...........#
#...........#...........#
#...........D...........#
#...........D...........#
#...........D...........#
#...........#...........#
#...........#...........#
#...........#...........#
#...........#...........#
#########################
"""
    )


@pytest.fixture
def walled_room() -> Scene:
    """One 3.8 m x 1.8 m room with a solid wall across it at x = 2.0 m (col 20): two sealed halves."""
    return ascii_scene("\n".join(["#" * 41] + ["#" + "." * 19 + "#" + "." * 19 + "#"] * 18 + ["#" * 41]))
