"""What a procedural house may be: :class:`HouseSpec`, the generator's one structured-config node.

It holds the spec's fields (each with a one-line doc), their allowed ranges and checks, and
:data:`GENERATOR_VERSION`, which the spec's cache :attr:`~HouseSpec.key` hashes with it. The generator itself
lives in :mod:`sea_torchrl.sim.scenes` (which re-exports both names), :mod:`sea_torchrl.sim.layout` and
:mod:`sea_torchrl.sim.furnish`; this module imports none of them.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import asdict, dataclass, fields

from sea_torchrl.sim.scene import DEFAULT_AGENT_RADIUS, DEFAULT_STEP_HEIGHT

#: Bumped whenever the generator's output for a given (seed, spec) changes; part of the cache key.
GENERATOR_VERSION = 1


@dataclass
class HouseSpec:
    """What :func:`~sea_torchrl.sim.scenes.generate_house` may build; one structured-config node (plain typed
    fields).

    Lengths in metres, areas in m^2, probabilities in [0, 1]. Every field is checked on construction: a bad
    value raises ``ValueError`` naming the field, the value and the allowed range. Not frozen, like
    :class:`~sea_torchrl.camera.Camera`: OmegaConf makes frozen dataclass nodes read-only, so hydra overrides
    such as ``env.house.min_rooms=4`` would fail; ``OmegaConf.to_object`` builds (and so checks) the spec.

    Examples:
        >>> HouseSpec().resolution * HouseSpec().map_size
        48.0
        >>> HouseSpec(min_rooms=0)
        Traceback (most recent call last):
        ...
        ValueError: HouseSpec.min_rooms must lie in [3, 16]; got 0
        >>> from omegaconf import OmegaConf
        >>> node = OmegaConf.structured(HouseSpec)
        >>> node.min_rooms = 4
        >>> OmegaConf.to_object(node).min_rooms
        4
    """

    #: Metres per cell; the paper's full map is 1280 cells = 48 m, so 0.0375 m.
    resolution: float = 0.0375
    #: Side in cells of the map a house plus its void margin must fit in (the paper's full map, 1280 cells);
    #: the mapping's own full map is ``mapping.map_size`` in the run config, which defaults to this value.
    map_size: int = 1280
    #: Fewest rooms of a house (a hallway counts as a room).
    min_rooms: int = 3
    #: Most rooms of a house.
    max_rooms: int = 12
    #: Smallest total room floor area, m^2.
    min_area: float = 50.0
    #: Largest total room floor area, m^2.
    max_area: float = 400.0
    #: Thinnest wall, metres (one thickness per house).
    min_wall_thickness: float = 0.10
    #: Thickest wall, metres.
    max_wall_thickness: float = 0.20
    #: Lowest wall (= ceiling) height, metres (one height per house).
    min_wall_height: float = 2.5
    #: Highest wall height, metres.
    max_wall_height: float = 3.0
    #: Narrowest doorway, metres.
    min_door_width: float = 0.8
    #: Widest doorway, metres.
    max_door_width: float = 1.0
    #: Agent radius the navigable map is computed for, metres (Habitat's default).
    agent_radius: float = DEFAULT_AGENT_RADIUS
    #: Tallest obstacle the agent steps over, metres.
    step_height: float = DEFAULT_STEP_HEIGHT
    #: Probability that an adjacent pair among kitchen, dining and living room shares an open wall.
    open_plan_prob: float = 0.5
    #: Probability of an extra (loop) door on each remaining adjacency among public rooms and hallways, or
    #: between a bedroom and a bathroom (en suite).
    loop_door_prob: float = 0.3
    #: Probability of an L-shaped footprint (a rectangle less a corner notch).
    l_shape_prob: float = 0.35
    #: Place furniture at all (False gives empty rooms, decorations only).
    furniture: bool = True
    #: Probability of each optional item (plants, lamps, armchairs, shelves, islands...).
    clutter_prob: float = 0.5
    #: Probability of each optional wall decoration (pictures, curtains, mirrors...).
    decor_prob: float = 0.7
    #: Probability that an exterior side of a room has a window.
    window_prob: float = 0.8
    #: Free gap kept between furniture groups and across a room, metres (>= the agent's diameter).
    furniture_clearance: float = 0.5
    #: Relative jitter of furniture heights around their class height.
    height_jitter: float = 0.05
    #: Void cells around the house in the scene grid.
    margin_cells: int = 4
    #: Layout draws tried before a seed is given up (a draw fails when it breaks a rule).
    max_attempts: int = 60

    def __post_init__(self) -> None:
        kinds = {"float": (int, float), "int": (int,), "bool": (bool,)}
        for f in fields(self):
            value = getattr(self, f.name)
            allowed = kinds[str(f.type)]
            if isinstance(value, bool) != (f.type == "bool") or not isinstance(value, allowed):
                raise TypeError(f"HouseSpec.{f.name} must be {f.type}; got {type(value).__name__} {value!r}")
            if f.name in _SPEC_RANGES:
                lo, hi = _SPEC_RANGES[f.name]
                if not lo <= value <= hi:
                    raise ValueError(f"HouseSpec.{f.name} must lie in [{lo}, {hi}]; got {value!r}")
        for low, high in (
            ("min_rooms", "max_rooms"),
            ("min_area", "max_area"),
            ("min_wall_thickness", "max_wall_thickness"),
            ("min_wall_height", "max_wall_height"),
            ("min_door_width", "max_door_width"),
        ):
            if getattr(self, high) < getattr(self, low):
                raise ValueError(
                    f"HouseSpec.{high} must be >= {low} = {getattr(self, low)}; got {getattr(self, high)}"
                )
        diameter = 2 * self.agent_radius
        if self.min_door_width < diameter + 2 * self.resolution:
            raise ValueError(
                f"HouseSpec.min_door_width must exceed the agent diameter plus two cells "
                f"({diameter + 2 * self.resolution:.3f} m); got {self.min_door_width}"
            )
        if self.furniture_clearance < diameter:
            raise ValueError(
                f"HouseSpec.furniture_clearance must be >= the agent diameter {diameter:.3f} m; "
                f"got {self.furniture_clearance}"
            )
        side = (self.map_size - 2 * self.margin_cells) * self.resolution
        # Gross footprint ~ 1.5x the floor area (walls, notch) at aspect <= 1.6 must fit in the map.
        if self.max_area > _MAP_FILL * side**2:
            raise ValueError(
                f"HouseSpec.max_area must be <= {_MAP_FILL * side**2:.1f} m^2 for a {side:.1f} m "
                f"map (map_size={self.map_size}, resolution={self.resolution}); got {self.max_area}"
            )

    @property
    def key(self) -> str:
        """A hex digest of every field and the generator version (cache key part)."""
        text = json.dumps({**asdict(self), "generator_version": GENERATOR_VERSION}, sort_keys=True)
        return hashlib.sha256(text.encode()).hexdigest()[:16]


#: Allowed closed range of each numeric HouseSpec field.
_SPEC_RANGES: dict[str, tuple[float, float]] = {
    "resolution": (0.01, 0.1),
    "map_size": (64, 8192),
    "min_rooms": (3, 16),
    "max_rooms": (3, 16),
    "min_area": (20.0, 2000.0),
    "max_area": (20.0, 2000.0),
    "min_wall_thickness": (0.05, 0.5),
    "max_wall_thickness": (0.05, 0.5),
    "min_wall_height": (2.0, 5.0),
    "max_wall_height": (2.0, 5.0),
    "min_door_width": (0.6, 2.0),
    "max_door_width": (0.6, 2.0),
    "agent_radius": (0.05, 0.5),
    "step_height": (0.0, 0.5),
    "open_plan_prob": (0.0, 1.0),
    "loop_door_prob": (0.0, 1.0),
    "l_shape_prob": (0.0, 1.0),
    "clutter_prob": (0.0, 1.0),
    "decor_prob": (0.0, 1.0),
    "window_prob": (0.0, 1.0),
    "furniture_clearance": (0.1, 2.0),
    "height_jitter": (0.0, 0.3),
    "margin_cells": (1, 64),
    "max_attempts": (1, 1000),
}
#: Largest floor area per m^2 of map (see the check in HouseSpec).
_MAP_FILL = 0.35


__all__ = ["GENERATOR_VERSION", "HouseSpec"]
