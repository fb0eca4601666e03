"""The structure of a procedural house: its room program, layout, walls, doors and room graph.

* *program*: total floor area (log-uniform), room count and room types from a prior, target areas per room
  (:func:`room_program`);
* *layout*: a rectangular or L-shaped (corner notch) footprint cut into rooms by an area-balanced recursive
  bisection, or a public block plus a hallway spine with a row of rooms either side, rasterised onto the
  cell grid as a :class:`Plan` (:func:`draw_plan`);
* *room graph*: doors on a minimum spanning tree of the room adjacency graph plus a few loop doors, and
  open-plan merges between kitchen, dining and living rooms (:func:`connect`);
* *structure*: walls of one thickness centred on room boundaries, with the doors and openings cut into them
  and furniture keep-out areas in front of each (:func:`draw_structure`).

Every random draw takes the generator ``rng`` it is given, in a fixed order, so a house is a pure function of
its seed and :class:`~sea_torchrl.sim.house_spec.HouseSpec`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sea_torchrl.categories import DOOR, FLOOR, VOID, WALL
from sea_torchrl.sim.house_spec import HouseSpec

#: Target floor area range (m^2) of each room type before scaling to the house's total (typical apartment
#: room sizes: living rooms large, bathrooms small).
ROOM_AREA_PRIOR: dict[str, tuple[float, float]] = {
    "living_room": (18.0, 35.0),
    "kitchen": (8.0, 15.0),
    "dining_room": (9.0, 16.0),
    "bedroom": (9.0, 17.0),
    "bathroom": (3.5, 6.5),
    "office": (7.0, 12.0),
}
#: Relative odds of each room added beyond the core (living room, kitchen, bedroom, bathroom).
EXTRA_ROOM_ODDS: dict[str, float] = {"bedroom": 0.45, "bathroom": 0.2, "dining_room": 0.2, "office": 0.15}
#: Shortest floor side (m) of a room type: habitable rooms >= 2 m, a bathroom 1.6 m, a corridor 1.0 m.
MIN_ROOM_SIDE: dict[str, float] = {"bathroom": 1.6, "hallway": 1.0}
MIN_HABITABLE_SIDE = 2.0
#: Longest-to-shortest floor side ratio allowed for any room but a hallway.
MAX_ROOM_ASPECT = 2.6
#: Mean room area bounds (m^2) that tie the room count to the total area.
MEAN_ROOM_AREA = (9.0, 40.0)
#: Footprint aspect ratio range (long side / short side).
FOOTPRINT_ASPECT = (1.0, 1.6)
#: Longest-to-shortest side ratio of any footprint (hallway plans grow long).
MAX_FOOTPRINT_ASPECT = 3.0
#: Share of an L-shaped house's bounding rectangle cut away as the notch.
NOTCH_SHARE = (0.15, 0.3)
#: Hallway width range, metres, and its expected share of the floor area.
HALLWAY_WIDTH = (1.1, 1.6)
HALLWAY_SHARE = 0.1
#: Depth range (m) of the rows of rooms either side of a hallway (near the rooms' square side).
HALLWAY_ROW_DEPTH = (3.0, 6.5)
#: Room orderings tried per layout draw; the best-shaped one is kept.
LAYOUT_TRIES = 12
#: Partition area per unit of floor area: walls eat about 8 % of a partition at 10-20 cm thickness.
WALL_AREA_FACTOR = 1.08
#: Doors keep this far (m) from the room corners along their wall.
DOOR_CORNER_MARGIN = 0.15
#: Depth (m) kept free of furniture in front of each side of a doorway (door swing and approach), and how
#: far (m) that area reaches past the door jambs.
DOOR_KEEPOUT = 0.9
DOOR_KEEPOUT_SIDE = 0.1
#: Depth (m) kept free of furniture on each side of an open-plan opening.
OPENING_KEEPOUT = 0.6
#: Narrowest open-plan opening, metres.
MIN_OPENING = 1.5
#: The public rooms, which may open onto each other and are laid out as one block.
_PUBLIC = ("living_room", "dining_room", "kitchen")


# ----------------------------------------------------------------------------------------------- program


def _room_kinds(rng: np.random.Generator, n: int) -> list[str]:
    """Room types of an ``n``-room house from the prior."""
    kinds = ["living_room", "kitchen", "bedroom"] + ["bathroom"] * (n >= 4)
    if n >= 8 or (n >= 6 and rng.random() < 0.5):
        kinds.append("hallway")
    while len(kinds) < n:
        count = {k: kinds.count(k) for k in EXTRA_ROOM_ODDS}
        caps = {"bedroom": n, "bathroom": 1 + count["bedroom"] // 2, "dining_room": 1, "office": 2}
        odds = {k: w for k, w in EXTRA_ROOM_ODDS.items() if count[k] < caps[k]}
        names = list(odds)
        p = np.array([odds[k] for k in names])
        kinds.append(names[int(rng.choice(len(names), p=p / p.sum()))])
    return kinds


def _room_targets(rng: np.random.Generator, kinds: list[str], floor_area: float) -> list[float]:
    """Target partition areas (m^2) per room, hallway excluded (its area comes from the layout).

    Bathrooms grow only with the square root of the house's scale: big houses have bigger bedrooms, not
    ballroom bathrooms.
    """
    share = floor_area * (1.0 - HALLWAY_SHARE * ("hallway" in kinds)) * WALL_AREA_FACTOR
    base = np.array([rng.uniform(*ROOM_AREA_PRIOR[k]) if k != "hallway" else 0.0 for k in kinds])
    bath = np.array([k == "bathroom" for k in kinds])
    scale = share / base.sum()
    base[bath] *= math.sqrt(scale)
    rest = ~bath & (base > 0)
    base[rest] *= (share - base[bath].sum()) / base[rest].sum()
    return base.tolist()


def room_program(rng: np.random.Generator, spec: HouseSpec) -> tuple[list[str], list[float]]:
    """Room types of one house and their target partition areas (m^2, 0 for a hallway).

    The total floor area is log-uniform in ``[spec.min_area, spec.max_area]``; the room count is uniform
    among the counts that keep the mean room area within :data:`MEAN_ROOM_AREA` (clipped to
    ``[spec.min_rooms, spec.max_rooms]``).
    """
    floor_area = math.exp(rng.uniform(math.log(spec.min_area), math.log(spec.max_area)))
    lo = min(max(spec.min_rooms, math.ceil(floor_area / MEAN_ROOM_AREA[1])), spec.max_rooms)
    hi = max(min(spec.max_rooms, math.floor(floor_area / MEAN_ROOM_AREA[0])), lo)
    kinds = _room_kinds(rng, int(rng.integers(lo, hi + 1)))
    return kinds, _room_targets(rng, kinds, floor_area)


# ------------------------------------------------------------------------------------------------ layout


def _split_score(w: float, h: float, m: int) -> float:
    """How far from square the cells of an ``m``-room rectangle can be (1 = square)."""
    ar = max(w, h) / max(min(w, h), 1e-9)
    return min(max(ar * q * q / m, m / (ar * q * q)) for q in range(1, m + 1))


def _bisect(rect: tuple[float, float, float, float], areas: list[float]) -> list[tuple[float, ...]]:
    """Cut ``rect = (u0, v0, u1, v1)`` into ``len(areas)`` rectangles of those areas, keeping list order
    (earlier rooms nearer the low corner) and choosing each cut so that the pieces stay near square."""
    if len(areas) == 1:
        return [rect]
    u0, v0, u1, v1 = rect
    total = sum(areas)
    best = None
    for k in range(1, len(areas)):
        f = sum(areas[:k]) / total
        for axis in (0, 1):
            if axis == 0:
                a, b = (u0, v0, u0 + f * (u1 - u0), v1), (u0 + f * (u1 - u0), v0, u1, v1)
            else:
                a, b = (u0, v0, u1, v0 + f * (v1 - v0)), (u0, v0 + f * (v1 - v0), u1, v1)
            score = max(
                _split_score(a[2] - a[0], a[3] - a[1], k),
                _split_score(b[2] - b[0], b[3] - b[1], len(areas) - k),
            ) + 0.1 * abs(f - 0.5)
            if best is None or score < best[0]:
                best = (score, k, a, b)
    _, k, a, b = best
    return _bisect(a, areas[:k]) + _bisect(b, areas[k:])


def _slice_row(u0: float, u1: float, v0: float, v1: float, areas: list[float], min_w: np.ndarray):
    """Cut a strip along ``u`` into rooms of widths proportional to ``areas``, none narrower than its
    ``min_w``; None when the strip is too short."""
    a = np.asarray(areas)
    length = u1 - u0
    if min_w.sum() > length:
        return None
    fixed = np.zeros(len(a), bool)
    w = length * a / a.sum()
    while (low := ~fixed & (w < min_w)).any():
        fixed |= low
        w[fixed] = min_w[fixed]
        w[~fixed] = (length - min_w[fixed].sum()) * a[~fixed] / max(a[~fixed].sum(), 1e-9)
    edges = u0 + np.concatenate([[0.0], np.cumsum(w)])
    edges[-1] = u1
    return [(edges[i], v0, edges[i + 1], v1) for i in range(len(a))]


def _min_side(kind: str) -> float:
    return MIN_ROOM_SIDE.get(kind, MIN_HABITABLE_SIDE)


def _shape_badness(kinds: list[str], rects: list[tuple[float, ...]], wall: float) -> float:
    """How badly the worst room of a metric layout breaks the shape rules (<= 1: none does)."""
    worst = 0.0
    for kind, (u0, v0, u1, v1) in zip(kinds, rects, strict=True):
        if kind == "void":
            continue
        short, long = sorted((u1 - u0 - wall, v1 - v0 - wall))
        worst = max(
            worst,
            _min_side(kind) / max(short, 1e-6),
            0.0 if kind == "hallway" else long / max(short, 1e-6) / MAX_ROOM_ASPECT,
        )
    return worst


def _open_layout(rng: np.random.Generator, kinds: list[str], targets: list[float], notch_area: float):
    """Public rooms, then private rooms in a random order, (a notch at one end), bisected."""
    public = [i for k in _PUBLIC for i, kind in enumerate(kinds) if kind == k]
    if rng.random() < 0.5:
        public.reverse()
    private = [int(i) for i in rng.permutation(len(kinds)) if kinds[i] not in _PUBLIC]
    order = public + private if rng.random() < 0.7 else private + public
    areas, out = [targets[i] for i in order], [kinds[i] for i in order]
    if notch_area:
        at_start = rng.random() < 0.5
        areas = [notch_area] + areas if at_start else areas + [notch_area]
        out = ["void"] + out if at_start else out + ["void"]
    u = math.sqrt(sum(areas) * rng.uniform(*FOOTPRINT_ASPECT))
    return out, _bisect((0.0, 0.0, u, sum(areas) / u), areas)


def _hallway_layout(
    rng: np.random.Generator, kinds: list[str], targets: list[float], notch_area: float, wall: float
):
    """A public block at ``u = 0``, then a hallway along ``u`` with a row of private rooms either side."""
    public = [i for k in _PUBLIC for i, kind in enumerate(kinds) if kind == k]
    rows: list[list[int]] = [[], []]
    for i in rng.permutation(len(kinds)):
        if kinds[i] not in _PUBLIC and kinds[i] != "hallway":
            rows[int(sum(targets[j] for j in rows[0]) > sum(targets[j] for j in rows[1]))].append(int(i))
    if not rows[0] or not rows[1]:
        return None
    row_areas = [[targets[i] for i in row] for row in rows]
    row_kinds = [[kinds[i] for i in row] for row in rows]
    if notch_area:
        side = int(rng.integers(2))
        row_areas[side].append(notch_area)
        row_kinds[side].append("void")
    hw = rng.uniform(*HALLWAY_WIDTH)
    pa, pb = sum(row_areas[0]), sum(row_areas[1])
    mean_room = (pa + pb) / (len(row_areas[0]) + len(row_areas[1]))
    row_depth = float(np.clip(math.sqrt(mean_room) * rng.uniform(0.85, 1.15), *HALLWAY_ROW_DEPTH))
    length = (pa + pb) / (2 * row_depth)
    da, db = pa / length, pb / length
    depth = da + hw + db
    lpub = sum(targets[i] for i in public) / depth
    mins = [np.array([_min_side(k) + wall for k in ks]) for ks in row_kinds]
    row_a = _slice_row(lpub, lpub + length, 0.0, da, row_areas[0], mins[0])
    row_b = _slice_row(lpub, lpub + length, da + hw, depth, row_areas[1], mins[1])
    if row_a is None or row_b is None:
        return None
    rects = _bisect((0.0, 0.0, lpub, depth), [targets[i] for i in public])
    rects += [(lpub, da, lpub + length, da + hw)] + row_a + row_b
    return [kinds[i] for i in public] + ["hallway"] + row_kinds[0] + row_kinds[1], rects


def _metric_layout(rng: np.random.Generator, kinds: list[str], targets: list[float], spec: HouseSpec):
    """Room rectangles ``(u0, v0, u1, v1)`` in metres in a frame whose ``u`` is the footprint's long axis:
    the best-shaped of :data:`LAYOUT_TRIES` random orderings. Returns (kinds, rects), where kinds may gain
    a ``"void"`` notch, or None when no ordering gives a plan."""
    notch = rng.random() < spec.l_shape_prob
    notch_area = sum(targets) * rng.uniform(*NOTCH_SHARE) if notch else 0.0
    wall = spec.max_wall_thickness
    best, best_bad = None, math.inf
    for _ in range(LAYOUT_TRIES):
        if "hallway" in kinds:
            laid = _hallway_layout(rng, kinds, targets, notch_area, wall)
        else:
            laid = _open_layout(rng, kinds, targets, notch_area)
        if laid is None:
            continue
        span = np.asarray(laid[1])
        extent = span[:, 2:].max(axis=0) - span[:, :2].min(axis=0)
        bad = max(_shape_badness(*laid, wall), extent.max() / extent.min() / MAX_FOOTPRINT_ASPECT)
        if bad < best_bad:
            best, best_bad = laid, bad
        if bad <= 1.0:
            break
    return best


# --------------------------------------------------------------------------------------------- structure


@dataclass
class Plan:
    """A layout on the cell grid: partition rectangles and floor rectangles, ``(r0, c0, r1, c1)``."""

    kinds: list[str]
    rects: np.ndarray  # (R, 4) int64 partition rectangles (rooms and the notch)
    floors: np.ndarray  # (R, 4) int64 floor rectangles, walls excluded
    shape: tuple[int, int]
    t: int  # wall thickness, cells


def _to_cells(
    kinds: list[str], rects: list[tuple[float, ...]], spec: HouseSpec, t: int, rng: np.random.Generator
) -> Plan | None:
    """Rasterise a metric layout (random orientation), compute floor rectangles and check room shapes."""
    res, m = spec.resolution, spec.margin_cells
    uv = np.rint(np.asarray(rects) / res).astype(np.int64)
    if rng.random() < 0.5:
        uv = uv[:, [1, 0, 3, 2]]  # long axis along x (cols) or y (rows)
    cells = np.stack([uv[:, 1], uv[:, 0], uv[:, 3], uv[:, 2]], axis=1) + m  # (r0, c0, r1, c1)
    hc, wc = int(cells[:, 2].max()) - m, int(cells[:, 3].max()) - m
    if hc + 2 * m > spec.map_size or wc + 2 * m > spec.map_size:
        return None
    h0, h1 = t // 2, t - t // 2
    lo = np.where(cells[:, :2] == m, t, h1)
    hi = np.where(cells[:, 2:] == np.array([hc + m, wc + m]), t, h0)
    void = np.array([k == "void" for k in kinds])
    lo[void] = np.where(cells[void, :2] == m, 0, h1)
    hi[void] = np.where(cells[void, 2:] == np.array([hc + m, wc + m]), 0, h0)
    floors = np.concatenate([cells[:, :2] + lo, cells[:, 2:] - hi], axis=1)
    for kind, (r0, c0, r1, c1) in zip(kinds, floors, strict=True):
        short, long = sorted(((r1 - r0) * res, (c1 - c0) * res))
        if kind == "void":
            if short <= 0:
                return None
        elif short < MIN_ROOM_SIDE.get(kind, MIN_HABITABLE_SIDE) or (
            kind != "hallway" and long > MAX_ROOM_ASPECT * short
        ):
            return None
    return Plan(kinds, cells, floors, (hc + 2 * m, wc + 2 * m), t)


def cell_area(rect: np.ndarray, res: float) -> float:
    """Area (m^2) of a cell rectangle ``(r0, c0, r1, c1)``."""
    return float((rect[2] - rect[0]) * (rect[3] - rect[1])) * res**2


def metres_to_cells(metres: float, res: float) -> int:
    """A length in metres as a whole number of cells of ``res`` metres (at least 1)."""
    return max(1, int(round(metres / res)))


def _wall_thickness(rng: np.random.Generator, spec: HouseSpec) -> int:
    """The house's one wall thickness, cells: uniform in the spec's metric range, rounded into it."""
    res = spec.resolution
    t_lo = max(1, math.ceil(spec.min_wall_thickness / res - 1e-6))
    return int(
        np.clip(
            round(rng.uniform(spec.min_wall_thickness, spec.max_wall_thickness) / res),
            t_lo,
            max(t_lo, math.floor(spec.max_wall_thickness / res + 1e-6)),
        )
    )


def draw_plan(rng: np.random.Generator, spec: HouseSpec) -> Plan | None:
    """One draw of a house's program and layout, on the cell grid; None when it breaks a shape rule or its
    floor area (walls excluded) leaves ``[spec.min_area, spec.max_area]``."""
    kinds, targets = room_program(rng, spec)
    laid = _metric_layout(rng, kinds, targets, spec)
    t = _wall_thickness(rng, spec)  # drawn even when the layout failed: the draws stay in step
    if laid is None or (plan := _to_cells(*laid, spec, t, rng)) is None:
        return None
    res = spec.resolution
    area = sum(cell_area(f, res) for k, f in zip(plan.kinds, plan.floors, strict=True) if k != "void")
    if not spec.min_area <= area <= spec.max_area:
        return None
    return plan


def _shared_wall(plan: Plan, i: int, j: int):
    """The wall between rooms i and j as ``(axis, b, o0, o1)``: ``axis`` 1 = a wall of constant column
    ``b`` (cells ``[b - t//2, b + t - t//2)``), 0 = constant row; ``[o0, o1)`` the span along it where both
    floors face each other. None when not adjacent."""
    a, b = plan.rects[i], plan.rects[j]
    fa, fb = plan.floors[i], plan.floors[j]
    for axis in (0, 1):  # axis 0: boundary is a row, rooms stacked in rows
        other = 1 - axis
        for x, y, fx, fy in ((a, b, fa, fb), (b, a, fb, fa)):
            if x[axis + 2] == y[axis]:
                o0, o1 = max(fx[other], fy[other]), min(fx[other + 2], fy[other + 2])
                if o1 > o0:
                    return axis, int(x[axis + 2]), int(o0), int(o1)
    return None


def wall_band(plan: Plan, axis: int, b: int, o0: int, o1: int) -> tuple[slice, slice]:
    """Grid slices of the wall cells on boundary ``b`` over the span ``[o0, o1)``."""
    across = slice(b - plan.t // 2, b + plan.t - plan.t // 2)
    return (across, slice(o0, o1)) if axis == 0 else (slice(o0, o1), across)


def _keepout(plan: Plan, axis: int, b: int, o0: int, o1: int, depth: int, side: int):
    """Grid slices of the area within ``depth`` cells of both faces of a wall stretch, widened by ``side``."""
    across = slice(max(b - plan.t // 2 - depth, 0), b + plan.t - plan.t // 2 + depth)
    along = slice(max(o0 - side, 0), o1 + side)
    return (across, along) if axis == 0 else (along, across)


def _door_cells(spec: HouseSpec) -> tuple[int, int, int]:
    """Narrowest and widest doorway and the corner margin, cells (within the spec's metric ranges)."""
    res = spec.resolution
    d_lo = math.ceil(spec.min_door_width / res - 1e-6)
    return d_lo, max(d_lo, math.floor(spec.max_door_width / res + 1e-6)), math.ceil(DOOR_CORNER_MARGIN / res)


_EDGE_WEIGHT = {"hallway": 0.0, "living_room": 0.3, "dining_room": 0.5, "kitchen": 0.6}


def _edge_weight(a: str, b: str) -> float:
    """Preference for a door between room types (lower first): circulation through hallways and living
    rooms, never bathroom to bathroom."""
    w = min(_EDGE_WEIGHT.get(a, 2.0), _EDGE_WEIGHT.get(b, 2.0))
    if {a, b} == {"bedroom", "bathroom"}:
        w = min(w, 1.0)
    if a == b == "bathroom" or "bathroom" in (a, b) and "kitchen" in (a, b):
        w = 3.0
    return w


def _loop_ok(a: str, b: str) -> bool:
    """Whether a second way between two rooms is plausible: among public rooms and hallways, or en suite."""
    circulation = (*_PUBLIC, "hallway")
    return (a in circulation and b in circulation) or {a, b} == {"bedroom", "bathroom"}


def connect(rng: np.random.Generator, plan: Plan, spec: HouseSpec):
    """Choose open-plan openings and doors: a minimum spanning tree of randomly perturbed type weights,
    open-plan pairs first, then loop doors where :func:`_loop_ok`. Returns (openings, doors) as lists of
    ``(i, j, axis, b, o0, o1)`` or None when the rooms cannot all be connected."""
    res = spec.resolution
    rooms = [i for i, k in enumerate(plan.kinds) if k != "void"]
    _, d_hi, corner = _door_cells(spec)
    need = d_hi + 2 * corner
    edges = []
    for x, i in enumerate(rooms):
        for j in rooms[x + 1 :]:
            wall = _shared_wall(plan, i, j)
            if wall is not None and wall[3] - wall[2] >= need:
                edges.append((i, j) + wall)
    parent = list(range(len(plan.kinds)))

    def find(i: int) -> int:
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    openings, doors, spare = [], [], []
    for e in edges:
        ki, kj = plan.kinds[e[0]], plan.kinds[e[1]]
        if (
            ki in _PUBLIC
            and kj in _PUBLIC
            and (e[5] - e[4]) * res >= MIN_OPENING
            and rng.random() < spec.open_plan_prob
        ):
            openings.append(e)
            parent[find(e[0])] = find(e[1])
    weights = [_edge_weight(plan.kinds[e[0]], plan.kinds[e[1]]) + rng.uniform(0, 0.5) for e in edges]
    for _, e in sorted(zip(weights, edges, strict=True), key=lambda p: p[0]):
        if e in openings:
            continue
        if find(e[0]) != find(e[1]):
            parent[find(e[0])] = find(e[1])
            doors.append(e)
        elif _loop_ok(plan.kinds[e[0]], plan.kinds[e[1]]) and rng.random() < spec.loop_door_prob:
            spare.append(e)
    if len({find(i) for i in rooms}) != 1:
        return None
    return openings, doors + spare


def draw_structure(
    rng: np.random.Generator,
    plan: Plan,
    spec: HouseSpec,
    openings: list,
    doors: list,
    wall_height: float,
    *,
    sem: np.ndarray,
    height: np.ndarray,
    keep: np.ndarray,
) -> tuple[list[float], list[tuple[int, ...]]]:
    """Draw walls, floors (void in the notch), doorways and open-plan openings into the grids.

    Args:
        rng: draws each door's width and position, then each opening's.
        plan: the rasterised layout; ``openings`` and ``doors`` are :func:`connect`'s lists of
            ``(i, j, axis, b, o0, o1)``.
        spec: door widths and the cell size.
        wall_height: metres, written into ``height`` on every wall cell.
        sem: ``plan.shape`` uint8 semantic grid, filled in place.
        height: ``plan.shape`` float32 heights, metres, filled in place.
        keep: ``plan.shape`` bool, set in place where furniture may not go (in front of doors and openings).

    Returns:
        The door widths (m) and the doors as ``(i, j, axis, b, p0, p1)`` with ``[p0, p1)`` the doorway cells.
    """
    res = spec.resolution
    for rect in plan.rects:
        sem[rect[0] : rect[2], rect[1] : rect[3]] = WALL
    for kind, f in zip(plan.kinds, plan.floors, strict=True):
        sem[f[0] : f[2], f[1] : f[3]] = VOID if kind == "void" else FLOOR
    d_lo, d_hi, corner = _door_cells(spec)
    door_widths, door_spans = [], []
    for i, j, axis, bnd, o0, o1 in doors:
        dw = int(rng.integers(d_lo, d_hi + 1))
        p = int(rng.integers(o0 + corner, o1 - corner - dw + 1))
        sem[wall_band(plan, axis, bnd, p, p + dw)] = DOOR
        depth, side = metres_to_cells(DOOR_KEEPOUT, res), metres_to_cells(DOOR_KEEPOUT_SIDE, res)
        keep[_keepout(plan, axis, bnd, p, p + dw, depth, side)] = True
        door_widths.append(dw * res)
        door_spans.append((i, j, axis, bnd, p, p + dw))
    for _, _, axis, bnd, o0, o1 in openings:
        width = int(rng.integers(min(metres_to_cells(MIN_OPENING, res), o1 - o0), o1 - o0 + 1))
        p = int(rng.integers(o0, o1 - width + 1))
        sem[wall_band(plan, axis, bnd, p, p + width)] = FLOOR
        keep[_keepout(plan, axis, bnd, p, p + width, metres_to_cells(OPENING_KEEPOUT, res), 0)] = True
    height[sem == WALL] = wall_height
    return door_widths, door_spans


__all__ = [
    "Plan",
    "cell_area",
    "connect",
    "draw_plan",
    "draw_structure",
    "metres_to_cells",
    "room_program",
    "wall_band",
]
