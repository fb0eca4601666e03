"""The 41 semantic classes: 0 = void, 1..40 = the mpcat40 categories in their standard order.

Index 0 means *unknown* in a built map and *exterior / nothing* in ground truth. Maps store these indices as
``uint8``; one-hot expansion happens inside networks only.

Examples:
    >>> NUM_CLASSES, CLASS_NAMES[1], CLASS_NAMES[40], CLASS_INDEX["table"]
    (41, 'wall', 'misc', 5)
    >>> PALETTE.shape, PALETTE.dtype
    ((41, 3), dtype('uint8'))
"""

from __future__ import annotations

import colorsys

import numpy as np

#: Class names by index; 1..40 follow Matterport's mpcat40 order.
CLASS_NAMES: tuple[str, ...] = (
    "void",
    "wall",
    "floor",
    "chair",
    "door",
    "table",
    "picture",
    "cabinet",
    "cushion",
    "window",
    "sofa",
    "bed",
    "curtain",
    "chest_of_drawers",
    "plant",
    "sink",
    "stairs",
    "ceiling",
    "toilet",
    "stool",
    "towel",
    "mirror",
    "tv_monitor",
    "shower",
    "column",
    "bathtub",
    "counter",
    "fireplace",
    "lighting",
    "beam",
    "railing",
    "shelving",
    "blinds",
    "gym_equipment",
    "seating",
    "board_panel",
    "furniture",
    "appliances",
    "clothes",
    "objects",
    "misc",
)
NUM_CLASSES: int = len(CLASS_NAMES)
CLASS_INDEX: dict[str, int] = {name: i for i, name in enumerate(CLASS_NAMES)}

VOID, WALL, FLOOR, DOOR, CEILING = (CLASS_INDEX[n] for n in ("void", "wall", "floor", "door", "ceiling"))

#: Typical top height above the floor in metres of an object of each class, as the 2.5-D simulator
#: builds it (furniture-catalogue sizes). Floor-level classes are 0: a doorway is an open threshold, so
#: ``door`` is floor-level. Wall-mounted classes (picture, window, mirror, towel, ...) are drawn as bands on a
#: wall face, so their entry is the band's top, not a column height. Walls get their height per scene.
CLASS_HEIGHT: dict[str, float] = {
    "void": 0.0,
    "wall": 2.7,
    "floor": 0.0,
    "chair": 0.9,
    "door": 0.0,
    "table": 0.75,
    "picture": 1.7,
    "cabinet": 0.9,
    "cushion": 0.6,
    "window": 2.1,
    "sofa": 0.85,
    "bed": 0.6,
    "curtain": 2.3,
    "chest_of_drawers": 1.0,
    "plant": 1.0,
    "sink": 0.9,
    "stairs": 1.0,
    "ceiling": 2.7,
    "toilet": 0.45,
    "stool": 0.65,
    "towel": 1.5,
    "mirror": 1.9,
    "tv_monitor": 1.2,
    "shower": 2.0,
    "column": 2.7,
    "bathtub": 0.55,
    "counter": 0.92,
    "fireplace": 1.1,
    "lighting": 1.6,
    "beam": 2.7,
    "railing": 1.0,
    "shelving": 1.8,
    "blinds": 2.1,
    "gym_equipment": 1.2,
    "seating": 0.8,
    "board_panel": 1.2,
    "furniture": 1.0,
    "appliances": 1.6,
    "clothes": 1.2,
    "objects": 0.5,
    "misc": 0.5,
}
HEIGHTS: np.ndarray = np.array([CLASS_HEIGHT[n] for n in CLASS_NAMES], dtype=np.float32)
"""(41,) float32, metres: :data:`CLASS_HEIGHT` indexed by class."""


def _make_palette() -> np.ndarray:
    """Distinct RGB colours: void black, wall grey, floor light beige, the rest spread in hue by the golden
    ratio with alternating saturation and value so that neighbouring indices never look alike."""
    colours = np.zeros((NUM_CLASSES, 3), dtype=np.uint8)
    colours[WALL] = (90, 90, 90)
    colours[FLOOR] = (225, 215, 195)
    golden = 0.618033988749895
    hue = 0.11
    for i in range(3, NUM_CLASSES):
        hue = (hue + golden) % 1.0
        sat = (0.85, 0.55, 0.95)[i % 3]
        val = (0.95, 0.75, 0.55)[(i // 3) % 3]
        colours[i] = np.round(np.array(colorsys.hsv_to_rgb(hue, sat, val)) * 255).astype(np.uint8)
    return colours


#: (41, 3) uint8 RGB colour per class.
PALETTE: np.ndarray = _make_palette()


def colorize(labels: np.ndarray) -> np.ndarray:
    """Map class indices to RGB colours.

    Args:
        labels: (..., ) integer class indices in [0, 41).

    Returns:
        (..., 3) uint8 RGB.
    """
    labels = np.asarray(labels)
    if labels.size and (labels.min() < 0 or labels.max() >= NUM_CLASSES):
        raise ValueError(
            f"class indices must lie in [0, {NUM_CLASSES}); got range [{labels.min()}, {labels.max()}]"
        )
    return PALETTE[labels]
