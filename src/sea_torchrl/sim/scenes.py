"""Procedural 2.5-D houses and the train / val / test scene splits.

:func:`generate_house` turns one integer seed into one :class:`~sea_torchrl.sim.scene.Scene`,
deterministically (``np.random.default_rng(seed)`` is its only source of randomness). A house is built in
five steps:

1. *program*: total floor area (log-uniform), room count and room types from a prior (one living room, one
   kitchen, >= 1 bedroom, a bathroom from 4 rooms up, a hallway when there are many rooms);
2. *layout*: a rectangular or L-shaped footprint cut into rooms by an area-balanced recursive bisection that
   keeps rooms near square, or, with a hallway, a public block plus a hallway spine with a row of rooms on
   either side;
3. *structure*: walls of one thickness centred on room boundaries, doors cut on a spanning tree of the room
   adjacency graph plus a few loop doors, and open-plan openings between kitchen, dining and living rooms;
4. *furniture and decor*: mpcat40 objects with room-conditioned priors, placed against walls or in clusters
   with clearance, never in front of a doorway; windows, pictures, mirrors, towels... as wall-face bands;
5. *repair*: while the navigable map has more than one component, the furniture bordering a stray
   component is removed; a house that still fails is rejected and the next draw of the same generator tried.

Steps 1-3 live in :mod:`sea_torchrl.sim.layout`, steps 4-5 in :mod:`sea_torchrl.sim.furnish`, and
:class:`HouseSpec` with :data:`GENERATOR_VERSION` in :mod:`sea_torchrl.sim.house_spec` (both re-exported
here); this module chains the steps, crops the result into a scene and serves the splits and their cache.

All geometry is integer cells; room polygons are the rooms' floor rectangles in world metres.

Examples:
    >>> spec = HouseSpec(resolution=0.1, min_area=50.0, max_area=70.0)
    >>> a, b = generate_house(7, spec), generate_house(7, spec)
    >>> bool((a.semantic == b.semantic).all()), len(a.rooms) >= 3
    (True, True)
    >>> split_scene("val", 3, spec).name
    'val/3'
"""

from __future__ import annotations

import hashlib
from pathlib import Path

import numpy as np

from sea_torchrl.categories import VOID
from sea_torchrl.sim.furnish import Builder, furnish_rooms, repair_connectivity
from sea_torchrl.sim.house_spec import GENERATOR_VERSION, HouseSpec
from sea_torchrl.sim.layout import connect, draw_plan, draw_structure
from sea_torchrl.sim.scene import Room, Scene
from sea_torchrl.sim.scene_io import load_scene, save_scene

#: Disjoint seed ranges of the scene splits.
SPLIT_SEEDS: dict[str, range] = {
    "train": range(0, 100_000),
    "val": range(100_000, 101_000),
    "test": range(101_000, 102_000),
}
#: How an env picks each reset's scene from its pool: ``random`` (a seeded draw per reset) or ``cycle`` (a
#: fixed walk through the pool, for evaluation).
SCENE_ORDERS: tuple[str, ...] = ("random", "cycle")


# ------------------------------------------------------------------------------------------------- house


def _attempt(rng: np.random.Generator, spec: HouseSpec):
    """One draw of a house; None when it breaks a rule."""
    plan = draw_plan(rng, spec)
    if plan is None:
        return None
    linked = connect(rng, plan, spec)
    if linked is None:
        return None
    openings, doors = linked
    wall_height = float(rng.uniform(spec.min_wall_height, spec.max_wall_height))
    b = Builder(rng, spec, plan, wall_height)
    door_widths, door_spans = draw_structure(
        rng, plan, spec, openings, doors, wall_height, sem=b.sem, height=b.height, keep=b.keep
    )
    furnish_rooms(b, plan)
    nav = repair_connectivity(b, plan, door_spans)
    if nav is None:
        return None
    meta = {
        "footprint": "L" if "void" in plan.kinds else "rectangle",
        "wall_thickness": plan.t * spec.resolution,
        "wall_thickness_cells": plan.t,
        "door_widths": door_widths,
        "doors": [[plan.kinds[i], plan.kinds[j]] for i, j, *_ in doors],
        "open_plan": [[plan.kinds[i], plan.kinds[j]] for i, j, *_ in openings],
        "furniture_groups": len(b.essential),
        "furniture_removed": b.removed,
    }
    return b, plan, nav, wall_height, meta


def generate_house(seed: int, spec: HouseSpec | None = None, name: str = "") -> Scene:
    """A procedural 2.5-D house, the same for the same ``(seed, spec)``.

    Args:
        seed: non-negative integer; the only source of randomness (``np.random.default_rng(seed)``).
        spec: what to build (sizes, counts, probabilities); see :class:`HouseSpec`. None: ``HouseSpec()``.
        name: the scene's label (default ``"seed/<seed>"``).

    Returns:
        A :class:`Scene` cropped to the house plus ``spec.margin_cells`` of void, with ``navigable`` one
        4-connected component for ``spec.agent_radius`` / ``spec.step_height``. ``scene.meta`` records
        ``seed``, ``attempts``, ``footprint`` ("rectangle" or "L"), ``wall_thickness`` (m) and
        ``wall_thickness_cells``, ``door_widths`` (m), ``doors`` and ``open_plan`` (room-type pairs),
        ``furniture_groups`` and ``furniture_removed`` (by the connectivity repair).

    Raises:
        TypeError / ValueError: a seed that is not a non-negative int.
        RuntimeError: no valid house within ``spec.max_attempts`` draws (not seen with the default spec).

    Examples:
        >>> scene = generate_house(3, HouseSpec(resolution=0.1, max_area=80.0))
        >>> scene.semantic.dtype, scene.resolution, 2.5 <= scene.wall_height <= 3.0
        (dtype('uint8'), 0.1, True)
    """
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)):
        raise TypeError(f"seed must be an int; got {type(seed).__name__} {seed!r}")
    if seed < 0:
        raise ValueError(f"seed must be >= 0; got {seed}")
    spec = HouseSpec() if spec is None else spec
    if not isinstance(spec, HouseSpec):
        raise TypeError(f"spec must be a HouseSpec; got {type(spec).__name__}")
    rng = np.random.default_rng(int(seed))
    built, attempt = None, 0
    while built is None and attempt < spec.max_attempts:
        attempt += 1
        built = _attempt(rng, spec)
    if built is None:
        raise RuntimeError(
            f"no valid house for seed {seed} within {spec.max_attempts} attempts; "
            f"loosen the HouseSpec ({spec})"
        )
    b, plan, nav, wall_height, meta = built
    rows, cols = np.nonzero(b.sem != VOID)
    m = spec.margin_cells
    r_lo, c_lo = rows.min() - m, cols.min() - m
    crop = np.s_[r_lo : rows.max() + m + 1, c_lo : cols.max() + m + 1]
    res = spec.resolution
    rooms = []
    for kind, (r0, c0, r1, c1) in zip(plan.kinds, plan.floors, strict=True):
        if kind != "void":
            x0, x1, y0, y1 = (c0 - c_lo) * res, (c1 - c_lo) * res, (r0 - r_lo) * res, (r1 - r_lo) * res
            rooms.append(Room(kind, np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], np.float32)))
    return Scene(
        semantic=np.ascontiguousarray(b.sem[crop]),
        height=np.ascontiguousarray(b.height[crop]),
        resolution=res,
        rooms=tuple(rooms),
        wall_height=wall_height,
        decor_class=np.ascontiguousarray(b.decor_class[crop]),
        decor_bottom=np.ascontiguousarray(b.decor_bottom[crop]),
        decor_top=np.ascontiguousarray(b.decor_top[crop]),
        navigable=np.ascontiguousarray(nav[crop]),
        agent_radius=spec.agent_radius,
        step_height=spec.step_height,
        name=name or f"seed/{seed}",
        meta={"seed": int(seed), "attempts": attempt, **meta},
    )


# ------------------------------------------------------------------------------------------------ splits


def _check_split(split: str, index: int) -> range:
    if split not in SPLIT_SEEDS:
        raise ValueError(f"split must be one of {sorted(SPLIT_SEEDS)}; got {split!r}")
    seeds = SPLIT_SEEDS[split]
    if isinstance(index, bool) or not isinstance(index, (int, np.integer)) or not 0 <= index < len(seeds):
        raise ValueError(f"index of split {split!r} must be an int in [0, {len(seeds)}); got {index!r}")
    return seeds


def split_scene(split: str, index: int, spec: HouseSpec | None = None) -> Scene:
    """House ``index`` of a split: seed ``SPLIT_SEEDS[split][index]``, named ``"<split>/<index>"``; ``spec``
    as in :func:`generate_house` (None: ``HouseSpec()``).

    Examples:
        >>> split_scene("test", 0, HouseSpec(resolution=0.1, max_area=80.0)).meta["seed"]
        101000
    """
    seeds = _check_split(split, index)
    return generate_house(seeds[index], spec, name=f"{split}/{index}")


def load_split(
    split: str,
    count: int,
    spec: HouseSpec | None = None,
    cache_dir: str | Path | None = None,
) -> list[Scene]:
    """The first ``count`` houses of a split, read from / written to an optional on-disk cache.

    The cache holds one ``.npz`` per scene (see :mod:`sea_torchrl.sim.scene_io`), named
    ``<split>-<index>-<key>.npz`` where ``key`` hashes the spec, the seed and :data:`GENERATOR_VERSION`,
    written atomically; an unreadable entry is regenerated. ``spec`` as in :func:`generate_house` (None:
    ``HouseSpec()``).

    Examples:
        >>> [s.name for s in load_split("val", 2, HouseSpec(resolution=0.1, max_area=80.0))]
        ['val/0', 'val/1']
    """
    seeds = _check_split(split, 0)
    if isinstance(count, bool) or not isinstance(count, (int, np.integer)) or not 0 <= count <= len(seeds):
        raise ValueError(f"count of split {split!r} must be an int in [0, {len(seeds)}]; got {count!r}")
    spec = HouseSpec() if spec is None else spec
    cache = None if cache_dir is None else Path(cache_dir)
    if cache is not None:
        cache.mkdir(parents=True, exist_ok=True)
    scenes = []
    for index in range(count):
        seed = seeds[index]
        if cache is None:
            scenes.append(split_scene(split, index, spec))
            continue
        key = hashlib.sha256(f"{spec.key}-{seed}".encode()).hexdigest()[:16]
        path = cache / f"{split}-{index:06d}-{key}.npz"
        if path.exists():
            try:
                scenes.append(load_scene(path))
                continue
            except ValueError:
                pass  # a stale or foreign file under our name: rebuild it below
        scene = split_scene(split, index, spec)
        save_scene(scene, path)
        scenes.append(scene)
    return scenes


__all__ = ["GENERATOR_VERSION", "SPLIT_SEEDS", "SCENE_ORDERS", "HouseSpec", "generate_house", "load_split",
           "split_scene"]
