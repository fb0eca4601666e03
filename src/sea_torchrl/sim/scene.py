"""`Scene`: one 2.5-D indoor world, and `SceneTensors`: a padded batch of scenes on a torch device.

A scene is a top-down grid (see :mod:`sea_torchrl.geometry` for the ``row, col`` <-> ``x, y``
convention) where every cell has one class and one height: the 2.5-D world of the simulator. Walls may
carry a *decoration band* (a picture, window, mirror, towel...) visible on their faces between two heights;
the cell's ground-truth class stays that of the top-most surface (the wall), as a top-down semantic map
(SMNet's convention) sees it.

Examples:
    >>> import numpy as np
    >>> semantic = np.full((6, 8), FLOOR, np.uint8); semantic[:, 0] = WALL
    >>> height = np.where(semantic == WALL, 2.5, 0.0).astype(np.float32)
    >>> scene = Scene.from_grids(semantic, height, resolution=0.1, agent_radius=0.1)
    >>> scene.shape, int(scene.navigable.sum())
    ((6, 8), 20)
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import cv2
import numpy as np
import torch

from sea_torchrl.categories import FLOOR, NUM_CLASSES, VOID, WALL
from sea_torchrl.geometry import AGENT_RADIUS_M

#: Room types the generator knows; a loaded floor plan may use any of them or "room".
ROOM_TYPES: tuple[str, ...] = (
    "bedroom",
    "bathroom",
    "kitchen",
    "living_room",
    "dining_room",
    "office",
    "hallway",
    "room",
)

#: Habitat's default agent radius, metres (the one declared in :mod:`sea_torchrl.geometry`).
DEFAULT_AGENT_RADIUS = AGENT_RADIUS_M
#: Cells taller than this (metres) block the agent; lower ones (thresholds, rugs) are stepped over.
DEFAULT_STEP_HEIGHT = 0.1


@dataclass(frozen=True)
class Room:
    """A room of a floor plan.

    Args:
        kind: one of :data:`ROOM_TYPES`.
        polygon: (K, 2) float32, vertices in world ``x, y`` metres, counter-clockwise.
    """

    kind: str
    polygon: np.ndarray

    def __post_init__(self) -> None:
        if self.kind not in ROOM_TYPES:
            raise ValueError(f"room kind must be one of {ROOM_TYPES}; got {self.kind!r}")
        poly = np.asarray(self.polygon, dtype=np.float32)
        if poly.ndim != 2 or poly.shape[1] != 2 or poly.shape[0] < 3:
            raise ValueError(f"room polygon must have shape (K>=3, 2); got {poly.shape}")
        object.__setattr__(self, "polygon", poly)

    @property
    def area(self) -> float:
        """Polygon area, m^2 (shoelace formula)."""
        x, y = self.polygon[:, 0], self.polygon[:, 1]
        return float(abs(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))) / 2.0)


def navigable_mask(
    semantic: np.ndarray, height: np.ndarray, resolution: float, agent_radius: float, step_height: float
) -> np.ndarray:
    """Cells where the centre of a disk agent can stand.

    A cell is an obstacle when it is taller than ``step_height`` or void (exterior / unknown); the obstacle
    map is dilated by a disk of ``agent_radius``.

    Args:
        semantic: (H, W) uint8 classes.
        height: (H, W) float32 metres.
        resolution: metres per cell.
        agent_radius: metres.
        step_height: metres.

    Returns:
        (H, W) bool.
    """
    obstacle = ((height > step_height) | (semantic == VOID)).astype(np.uint8)
    r = int(math.ceil(agent_radius / resolution - 1e-6))
    if r > 0:
        yy, xx = np.mgrid[-r : r + 1, -r : r + 1]
        disk = ((yy**2 + xx**2) <= (agent_radius / resolution) ** 2 + 1e-6).astype(np.uint8)
        obstacle = cv2.dilate(obstacle, disk, borderType=cv2.BORDER_CONSTANT, borderValue=1)
    return obstacle == 0


@dataclass(frozen=True)
class Scene:
    """One 2.5-D house.

    Args:
        semantic: (H, W) uint8, top-down ground-truth class of every cell; exterior = 0 (void).
        height: (H, W) float32, metres above the floor of each cell's top surface; floor = 0.
        resolution: metres per cell.
        rooms: the room polygons with their types.
        wall_height: metres; also the ceiling height over interior cells.
        decor_class: (H, W) uint8, class of a band drawn on a wall face (0 = none).
        decor_bottom: (H, W) float32, metres, bottom of the band.
        decor_top: (H, W) float32, metres, top of the band.
        navigable: (H, W) bool, where the agent's centre may stand (see :func:`navigable_mask`).
        agent_radius: metres, the radius ``navigable`` was computed for.
        step_height: metres, the obstacle threshold ``navigable`` was computed for.
        name: a label (``"train/17"`` for generated scenes, the file stem for loaded ones).
    """

    semantic: np.ndarray
    height: np.ndarray
    resolution: float
    rooms: tuple[Room, ...]
    wall_height: float
    decor_class: np.ndarray
    decor_bottom: np.ndarray
    decor_top: np.ndarray
    navigable: np.ndarray
    agent_radius: float = DEFAULT_AGENT_RADIUS
    step_height: float = DEFAULT_STEP_HEIGHT
    name: str = ""
    meta: dict = field(default_factory=dict, compare=False)

    def __post_init__(self) -> None:
        sem = self.semantic
        if not isinstance(sem, np.ndarray) or sem.ndim != 2 or sem.dtype != np.uint8:
            raise TypeError(
                f"semantic must be a (H, W) uint8 array; got {getattr(sem, 'dtype', type(sem))} "
                f"{getattr(sem, 'shape', '')}"
            )
        if sem.size and sem.max() >= NUM_CLASSES:
            raise ValueError(f"semantic holds class {sem.max()}; classes lie in [0, {NUM_CLASSES})")
        checks = {
            "height": np.float32,
            "decor_bottom": np.float32,
            "decor_top": np.float32,
            "decor_class": np.uint8,
            "navigable": np.bool_,
        }
        for name, dtype in checks.items():
            arr = getattr(self, name)
            if not isinstance(arr, np.ndarray) or arr.shape != sem.shape or arr.dtype != dtype:
                raise TypeError(
                    f"{name} must be a {sem.shape} {np.dtype(dtype).name} array; got "
                    f"{getattr(arr, 'dtype', type(arr))} {getattr(arr, 'shape', '')}"
                )
        if not np.isfinite(self.height).all() or (self.height < 0).any():
            raise ValueError("height must be finite and >= 0 metres everywhere")
        if not self.resolution > 0:
            raise ValueError(f"resolution must be > 0 metres per cell; got {self.resolution}")
        if not self.wall_height > 0:
            raise ValueError(f"wall_height must be > 0 metres; got {self.wall_height}")

    @classmethod
    def from_grids(
        cls,
        semantic: np.ndarray,
        height: np.ndarray,
        resolution: float,
        rooms: tuple[Room, ...] = (),
        wall_height: float | None = None,
        agent_radius: float = DEFAULT_AGENT_RADIUS,
        step_height: float = DEFAULT_STEP_HEIGHT,
        name: str = "",
        meta: dict | None = None,
    ) -> Scene:
        """A scene from its class and height grids, with no decorations and ``navigable`` derived.

        ``wall_height`` defaults to the tallest wall cell (or 2.5 m if there is none).
        """
        semantic = np.ascontiguousarray(semantic, dtype=np.uint8)
        height = np.ascontiguousarray(height, dtype=np.float32)
        if wall_height is None:
            walls = height[semantic == WALL]
            wall_height = float(walls.max()) if walls.size else 2.5
        zeros = np.zeros(semantic.shape, np.float32)
        return cls(
            semantic=semantic,
            height=height,
            resolution=float(resolution),
            rooms=tuple(rooms),
            wall_height=float(wall_height),
            decor_class=np.zeros_like(semantic),
            decor_bottom=zeros,
            decor_top=zeros.copy(),
            navigable=navigable_mask(semantic, height, resolution, agent_radius, step_height),
            agent_radius=agent_radius,
            step_height=step_height,
            name=name,
            meta=meta or {},
        )

    @property
    def shape(self) -> tuple[int, int]:
        return tuple(self.semantic.shape)  # type: ignore[return-value]

    @property
    def interior(self) -> np.ndarray:
        """(H, W) bool, cells inside the house (anything but void)."""
        return self.semantic != VOID

    def with_agent(self, agent_radius: float, step_height: float) -> Scene:
        """The same scene with ``navigable`` recomputed for another agent."""
        if agent_radius == self.agent_radius and step_height == self.step_height:
            return self
        nav = navigable_mask(self.semantic, self.height, self.resolution, agent_radius, step_height)
        return replace(self, navigable=nav, agent_radius=agent_radius, step_height=step_height)


@dataclass
class SceneTensors:
    """A batch of ``P`` scenes padded to a common ``(H, W)`` on one device, for batched simulation.

    Padding is void, height 0, not navigable. All scenes share one resolution.

    Attributes:
        semantic: (P, H, W) uint8.
        height: (P, H, W) float32, metres.
        decor_class: (P, H, W) uint8.
        decor_bottom: (P, H, W) float32, metres.
        decor_top: (P, H, W) float32, metres.
        navigable: (P, H, W) bool.
        wall_height: (P,) float32, metres (ceiling height).
        size: (P, 2) int64, each scene's own ``H, W``.
        resolution: metres per cell.
    """

    semantic: torch.Tensor
    height: torch.Tensor
    decor_class: torch.Tensor
    decor_bottom: torch.Tensor
    decor_top: torch.Tensor
    navigable: torch.Tensor
    wall_height: torch.Tensor
    size: torch.Tensor
    resolution: float

    @classmethod
    def stack(
        cls, scenes: list[Scene] | tuple[Scene, ...], device: torch.device | str = "cpu"
    ) -> SceneTensors:
        if not scenes:
            raise ValueError("need at least one scene")
        res = {s.resolution for s in scenes}
        if len(res) != 1:
            raise ValueError(f"all scenes of a batch must share one resolution; got {sorted(res)}")
        h = max(s.shape[0] for s in scenes)
        w = max(s.shape[1] for s in scenes)

        def pad(name: str, dtype: np.dtype) -> torch.Tensor:
            out = np.zeros((len(scenes), h, w), dtype=dtype)
            for i, s in enumerate(scenes):
                arr = getattr(s, name)
                out[i, : arr.shape[0], : arr.shape[1]] = arr
            return torch.from_numpy(out).to(device)

        return cls(
            semantic=pad("semantic", np.uint8),
            height=pad("height", np.float32),
            decor_class=pad("decor_class", np.uint8),
            decor_bottom=pad("decor_bottom", np.float32),
            decor_top=pad("decor_top", np.float32),
            navigable=pad("navigable", np.bool_),
            wall_height=torch.tensor([s.wall_height for s in scenes], dtype=torch.float32, device=device),
            size=torch.tensor([s.shape for s in scenes], dtype=torch.int64, device=device),
            resolution=float(res.pop()),
        )

    @property
    def num_scenes(self) -> int:
        return self.semantic.shape[0]

    @property
    def grid_shape(self) -> tuple[int, int]:
        return tuple(self.semantic.shape[1:])  # type: ignore[return-value]

    def to(self, device: torch.device | str) -> SceneTensors:
        return SceneTensors(
            **{
                k: getattr(self, k).to(device)
                for k in (
                    "semantic",
                    "height",
                    "decor_class",
                    "decor_bottom",
                    "decor_top",
                    "navigable",
                    "wall_height",
                    "size",
                )
            },
            resolution=self.resolution,
        )


__all__ = ["Room", "Scene", "SceneTensors", "navigable_mask", "ROOM_TYPES", "FLOOR", "WALL", "VOID"]
