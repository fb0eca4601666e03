"""The contents of a procedural house: furniture, wall decorations and the connectivity repair.

* :class:`Builder` holds the grids of one house under construction and the placement primitives: a
  furniture group against a wall or free-standing, with clearance and keep-out rules
  (:meth:`Builder.place`), and a decoration band on a free wall face (:meth:`Builder.band`);
* the per-room furniture recipes (``_furnish_<room>``) and the window / picture decoration of each room,
  run for every room by :func:`furnish_rooms`, which also hangs the front door;
* :func:`repair_connectivity` removes furniture until the navigable map is one component that reaches every
  room and doorway.

Sizes are catalogue ranges in metres; the walls, doors and keep-out areas come from
:mod:`sea_torchrl.sim.layout`.
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from sea_torchrl.categories import CLASS_HEIGHT, CLASS_INDEX, FLOOR, VOID, WALL
from sea_torchrl.sim.house_spec import HouseSpec
from sea_torchrl.sim.layout import Plan, cell_area, metres_to_cells, wall_band
from sea_torchrl.sim.scene import navigable_mask

#: Wall-mounted band heights (m, bottom and top ranges): window sill 0.8-1.0 and head 2.0-2.2 m,
#: pictures centred near eye level, mirrors over a vanity, towels on a rail, a closed front door.
WINDOW_BAND = ((0.8, 1.0), (2.0, 2.2))
PICTURE_BAND = ((1.1, 1.4), (1.5, 1.9))
MIRROR_BAND = ((1.05, 1.2), (1.8, 1.95))
TOWEL_BAND = ((0.85, 1.0), (1.4, 1.55))
TV_BAND = ((0.9, 1.0), (1.5, 1.65))
BOARD_BAND = ((0.9, 1.0), (1.8, 2.0))
CURTAIN_BAND = ((0.02, 0.05), (2.25, 2.35))
FRONT_DOOR_BAND = ((0.0, 0.0), (2.0, 2.1))
SMALL_WINDOW_BAND = ((1.4, 1.5), (2.0, 2.2))
FULL_MIRROR_BAND = ((0.3, 0.4), (1.8, 1.95))
#: Smallest kitchen (m^2) that may get a free-standing island.
ISLAND_KITCHEN_AREA = 12.0
#: Floor area (m^2) per round of optional clutter in a room.
CLUTTER_AREA = 12.0
#: A house without a dining room puts its dining table in a living room at least this large (m^2), else in
#: the kitchen.
LIVING_DINING_AREA = 22.0
#: Heights (m) of items that differ from their class's representative in ``CLASS_HEIGHT`` (furniture
#: catalogue sizes): a sofa seat (its back and arms use the sofa height), a nightstand, a coffee table, a
#: TV stand; cushions and pillows add ``CUSHION_THICKNESS`` to what they lie on.
SOFA_SEAT_HEIGHT = 0.45
NIGHTSTAND_HEIGHT = 0.55
COFFEE_TABLE_HEIGHT = 0.45
TV_STAND_HEIGHT = 0.5
LOW_SEAT_HEIGHT = 0.45  # a bench or an ottoman
CUSHION_THICKNESS = 0.15
#: A sink basin's rim sits this far (m) below the counter top, a cooktop this far above it.
COUNTER_INSET = 0.03
#: Table edge (m) per diner: chairs are spread one per 60 cm along each long side.
CHAIR_PITCH = 0.6

#: Wall sides of a room's floor rectangle: south (low rows), north, west (low columns), east.
_SIDES = ("S", "N", "W", "E")
_OPPOSITE = {"S": "N", "N": "S", "W": "E", "E": "W"}
_C = CLASS_INDEX


class Builder:
    """Mutable grids of one house under construction, and the placement primitives furnishing uses.

    Furniture groups are lists of parts ``(u0, v0, u1, v1, class, height)`` in a room's *wall frame* of one
    side: ``u`` runs along that wall, ``v`` away from it into the room, cells from the group's corner.
    """

    def __init__(self, rng: np.random.Generator, spec: HouseSpec, plan: Plan, wall_height: float):
        self.rng, self.spec, self.plan = rng, spec, plan
        self.res, self.t, self.wall_height = spec.resolution, plan.t, wall_height
        self.sem = np.zeros(plan.shape, np.uint8)
        self.height = np.zeros(plan.shape, np.float32)
        self.occ = np.zeros(plan.shape, np.int32)  # furniture group id + 1, 0 = free
        self.keep = np.zeros(plan.shape, bool)  # no furniture here (door approaches, openings)
        self.decor_class = np.zeros(plan.shape, np.uint8)
        self.decor_bottom = np.zeros(plan.shape, np.float32)
        self.decor_top = np.zeros(plan.shape, np.float32)
        self.essential: list[bool] = []  # per furniture group: removed last by the repair
        self.removed = 0  # groups the connectivity repair took out
        self.clear = self.c(spec.furniture_clearance)

    def c(self, metres: float) -> int:
        """Metres to a whole number of cells (at least 1)."""
        return metres_to_cells(metres, self.res)

    def u(self, lo: float, hi: float) -> int:
        """A uniform length in ``[lo, hi]`` metres, in cells."""
        return self.c(self.rng.uniform(lo, hi))

    def h(self, name: str, base: float | None = None) -> float:
        """A jittered height, metres: ``base`` or the class's ``CLASS_HEIGHT``."""
        j = self.spec.height_jitter
        return float((CLASS_HEIGHT[name] if base is None else base) * (1.0 + self.rng.uniform(-j, j)))

    def chance(self, p: float) -> bool:
        return bool(self.rng.random() < p)

    # -- frames
    def frame(self, arr: np.ndarray, floor: np.ndarray, side: str) -> np.ndarray:
        """View of a room's floor rectangle of ``arr`` indexed ``[v, u]`` in the frame of ``side``."""
        r0, c0, r1, c1 = floor
        sub = arr[r0:r1, c0:c1]
        return {"S": sub, "N": sub[::-1], "W": sub.T, "E": sub[:, ::-1].T}[side]

    @staticmethod
    def to_grid(floor: np.ndarray, side: str, u0: int, v0: int, u1: int, v1: int):
        """Grid slices of the frame rectangle ``u in [u0, u1), v in [v0, v1)``."""
        r0, c0, r1, c1 = (int(x) for x in floor)
        if side == "S":
            return slice(r0 + v0, r0 + v1), slice(c0 + u0, c0 + u1)
        if side == "N":
            return slice(r1 - v1, r1 - v0), slice(c0 + u0, c0 + u1)
        if side == "W":
            return slice(r0 + u0, r0 + u1), slice(c0 + v0, c0 + v1)
        return slice(r0 + u0, r0 + u1), slice(c1 - v1, c1 - v0)

    # -- furniture
    def place(
        self,
        floor: np.ndarray,
        w: int,
        d: int,
        parts: list,
        *,
        sides=_SIDES,
        wall: bool = True,
        corner: bool = False,
        essential: bool = False,
        u_target: int | None = None,
    ):
        """Place a ``w x d`` group with its ``v = 0`` edge on a wall (``wall``) or free-standing at least a
        clearance from every wall; keeps the clearance from other groups, stays out of keep-out areas and
        leaves a passage across the room. Returns ``(side, u, v)`` of its corner or None."""
        for k in self.rng.permutation(len(sides)):
            side = sides[int(k)]
            occ = np.ascontiguousarray(self.frame(self.occ, floor, side) > 0).astype(np.uint8)
            depth, length = occ.shape
            margin = 0 if wall else self.clear
            if w + 2 * margin > length or d + 2 * margin > depth or (wall and depth - d < self.clear):
                continue
            if occ.any():
                occ = cv2.dilate(occ, np.ones((2 * self.clear + 1,) * 2, np.uint8))
            bad = occ | np.ascontiguousarray(self.frame(self.keep, floor, side)).astype(np.uint8)
            ii = cv2.integral(bad)
            ok = (ii[d:, w:] - ii[:-d, w:] - ii[d:, :-w] + ii[:-d, :-w]) == 0  # [v, u] of the corner
            ok = ok[:1] if wall else ok[margin : depth - d - margin + 1, margin : length - w - margin + 1]
            if corner:
                ok[:, 1:-1] = False
            cand = np.flatnonzero(ok)
            if cand.size == 0:
                continue
            if u_target is not None:
                pick = cand[np.argmin(np.abs(cand % ok.shape[1] + margin - u_target))]
            else:
                pick = cand[self.rng.integers(cand.size)]
            v, u = int(pick // ok.shape[1]) + margin, int(pick % ok.shape[1]) + margin
            gid = len(self.essential) + 1
            self.essential.append(essential)
            for u0, v0, u1, v1, cls, height in parts:
                sl = self.to_grid(floor, side, u + u0, v + v0, u + u1, v + v1)
                self.sem[sl], self.height[sl], self.occ[sl] = cls, height, gid
            return side, u, v
        return None

    def remove(self, gid: int) -> None:
        """Take furniture group ``gid`` out (its cells become bare floor)."""
        cells = self.occ == gid
        self.sem[cells], self.height[cells], self.occ[cells] = FLOOR, 0.0, 0

    # -- decor
    def face(self, floor: np.ndarray, side: str):
        """Wall-face cells along ``side`` of a floor rectangle, in ``u`` order, and whether each is on an
        exterior wall (the cell one wall thickness further out is void)."""
        r0, c0, r1, c1 = (int(x) for x in floor)
        t = self.t
        if side in ("S", "N"):
            cols = np.arange(c0, c1)
            row, probe = (r0 - 1, r0 - 1 - t) if side == "S" else (r1, r1 + t)
            rows, out = np.full_like(cols, row), self.sem[probe, c0:c1] == VOID
        else:
            rows = np.arange(r0, r1)
            col, probe = (c0 - 1, c0 - 1 - t) if side == "W" else (c1, c1 + t)
            cols, out = np.full_like(rows, col), self.sem[r0:r1, probe] == VOID
        return rows, cols, out

    def band(
        self,
        floor: np.ndarray,
        width: int,
        cls: str,
        band,
        *,
        exterior: bool | None = None,
        sides=_SIDES,
        at: tuple[str, int] | None = None,
        gap: int = 0,
    ):
        """Put a decoration band of class ``cls`` and ``width`` cells on a free wall face of the room (on an
        exterior / interior wall when ``exterior`` says so), ``gap`` cells from other bands and the corners,
        or exactly at ``at = (side, u)``. ``band`` gives the (bottom, top) ranges in metres. Returns the
        ``(side, u)`` used or None."""
        bottom = self.rng.uniform(*band[0])
        top = min(self.rng.uniform(*band[1]), self.wall_height - 0.05)
        for k in [0] if at else self.rng.permutation(len(sides)):
            side = at[0] if at else sides[int(k)]
            rows, cols, out = self.face(floor, side)
            free = (self.sem[rows, cols] == WALL) & (self.decor_class[rows, cols] == 0)
            if exterior is not None:
                free &= out == exterior
            if not at:
                free[:gap] = free[len(free) - gap :] = False
                busy = np.convolve(~free, np.ones(2 * gap + 1), mode="same") > 0 if gap else ~free
                free = ~busy
            window = np.convolve(free, np.ones(width, int), mode="valid") == width  # start u of full fit
            if at:
                u = at[1]
                if not 0 <= u < len(window) or not window[u]:
                    return None
            else:
                cand = np.flatnonzero(window)
                if cand.size == 0:
                    continue
                u = int(cand[self.rng.integers(cand.size)])
            r, cc = rows[u : u + width], cols[u : u + width]
            self.decor_class[r, cc], self.decor_bottom[r, cc], self.decor_top[r, cc] = _C[cls], bottom, top
            return side, u
        return None


# Furniture recipes. Each takes the builder and a room's floor rectangle; sizes are catalogue ranges (m).


def _bed(b: Builder, floor: np.ndarray) -> None:
    for double, stands in ((b.chance(0.7), b.chance(0.8)), (False, True), (False, False)):
        bw = b.u(1.4, 1.8) if double else b.u(0.9, 1.0)
        bl, ns = b.u(1.95, 2.1), b.c(0.45) * stands
        bed_h = b.h("bed")
        parts = [(ns, 0, ns + bw, bl, _C["bed"], bed_h)]
        gap, pillow_h = b.c(0.08), bed_h + CUSHION_THICKNESS
        n = 2 if double else 1
        pw = (bw - (n + 1) * gap) // n
        parts += [
            (
                ns + gap + k * (pw + gap),
                gap,
                ns + gap + k * (pw + gap) + pw,
                gap + b.c(0.35),
                _C["cushion"],
                pillow_h,
            )
            for k in range(n)
        ]
        if stands:
            nd, nh = b.c(0.4), b.h("chest_of_drawers", NIGHTSTAND_HEIGHT)
            parts += [
                (0, 0, ns, nd, _C["chest_of_drawers"], nh),
                (ns + bw, 0, 2 * ns + bw, nd, _C["chest_of_drawers"], nh),
            ]
        if b.place(floor, bw + 2 * ns, bl, parts, essential=True):
            return


def _simple(
    b: Builder,
    floor: np.ndarray,
    cls: str,
    w: tuple[float, float],
    d: tuple[float, float],
    *,
    height: float | None = None,
    corner: bool = False,
    wall: bool = True,
    essential: bool = False,
):
    """One rectangular item of class ``cls``, ``w`` along the wall and ``d`` deep."""
    ww, dd = b.u(*w), b.u(*d)
    return b.place(
        floor,
        ww,
        dd,
        [(0, 0, ww, dd, _C[cls], b.h(cls, height))],
        corner=corner,
        wall=wall,
        essential=essential,
    )


def _table_with_chairs(
    b: Builder, floor: np.ndarray, long: tuple[float, float], wide: tuple[float, float], essential: bool
) -> None:
    """A table ringed by chairs (0.45 m square, 5 cm off the table edge), free-standing."""
    for shrink in (1.0, 0.7):
        tl, tw = b.u(long[0] * shrink, long[1] * shrink), b.u(*wide)
        cs, g = b.c(0.45), b.c(0.05)
        per_side = max(1, int(tl * b.res / CHAIR_PITCH))
        off = cs + g
        parts = [(off, off, off + tl, off + tw, _C["table"], b.h("table"))]
        ch = b.h("chair")
        for k in range(per_side):
            u = off + (tl * (2 * k + 1)) // (2 * per_side) - cs // 2
            parts += [
                (u, 0, u + cs, cs, _C["chair"], ch),
                (u, off + tw + g, u + cs, off + tw + off, _C["chair"], ch),
            ]
        if tl * b.res >= 1.4:
            mid = off + (tw - cs) // 2
            parts += [
                (0, mid, cs, mid + cs, _C["chair"], ch),
                (off + tl + g, mid, off + tl + off, mid + cs, _C["chair"], ch),
            ]
        if b.place(floor, tl + 2 * off, tw + 2 * off, parts, wall=False, essential=essential):
            return


def _clutter(
    b: Builder, floor: np.ndarray, kinds: tuple[str, ...] = ("plant", "lighting", "objects")
) -> None:
    """Occasional small items in corners or along walls, one round per :data:`CLUTTER_AREA` m^2 of floor."""
    p = b.spec.clutter_prob
    area = cell_area(floor, b.res)
    for _ in range(max(1, round(area / CLUTTER_AREA))):
        if "plant" in kinds and b.chance(p):
            _simple(b, floor, "plant", (0.35, 0.5), (0.35, 0.5), corner=True)
        if "lighting" in kinds and b.chance(p * 0.6):
            _simple(b, floor, "lighting", (0.3, 0.35), (0.3, 0.35), corner=True)
        if "objects" in kinds and b.chance(p * 0.4):
            _simple(b, floor, "objects", (0.3, 0.6), (0.3, 0.5))
        if "misc" in kinds and b.chance(p * 0.3):
            _simple(b, floor, "misc", (0.3, 0.6), (0.3, 0.5))


def _furnish_bedroom(b: Builder, floor: np.ndarray) -> None:
    _bed(b, floor)
    _simple(b, floor, "chest_of_drawers", (0.8, 1.2), (0.45, 0.5))
    _simple(b, floor, "cabinet", (1.0, 1.8), (0.55, 0.6), essential=False)
    if b.chance(b.spec.clutter_prob * 0.5):
        _simple(b, floor, "clothes", (0.8, 1.2), (0.4, 0.5))
    if b.chance(b.spec.clutter_prob * 0.5):
        _simple(b, floor, "chair", (0.45, 0.5), (0.45, 0.5))
    _clutter(b, floor, ("plant", "lighting", "misc"))


def _furnish_bathroom(b: Builder, floor: np.ndarray) -> None:
    # Largest first: a bathtub or a shower in a corner (along a wall if no corner is free).
    tub = b.chance(0.5)
    for corner in (True, False):
        if (
            tub and _simple(b, floor, "bathtub", (1.5, 1.7), (0.7, 0.8), corner=corner, essential=True)
        ) or _simple(b, floor, "shower", (0.8, 0.9), (0.8, 0.9), corner=corner, essential=True):
            break
    tw, td = b.u(0.38, 0.42), b.u(0.65, 0.7)
    b.place(floor, tw, td, [(0, 0, tw, td, _C["toilet"], b.h("toilet"))], essential=True)
    sw, sd = b.u(0.5, 0.8), b.u(0.42, 0.48)
    sink = b.place(floor, sw, sd, [(0, 0, sw, sd, _C["sink"], b.h("sink"))], essential=True)
    if sink:
        b.band(floor, sw, "mirror", MIRROR_BAND, at=(sink[0], sink[1]))
    b.band(floor, b.u(0.4, 0.6), "towel", TOWEL_BAND, exterior=False, gap=b.c(0.1))
    if b.chance(b.spec.clutter_prob * 0.5):
        _simple(b, floor, "cabinet", (0.4, 0.6), (0.3, 0.35))


def _furnish_kitchen(b: Builder, floor: np.ndarray, dining: bool) -> None:
    length = floor[2:] - floor[:2]
    run = min(b.u(1.8, 3.6), int(length.max()) - b.c(0.8))
    cd, fw = b.c(0.6), b.c(0.7)
    ch = b.h("counter")
    parts = [(0, 0, run, cd, _C["counter"], ch), (run, 0, run + fw, fw, _C["appliances"], b.h("appliances"))]
    sw = b.c(0.6)
    su = int(b.rng.integers(0, max(run - sw, 1)))
    parts.append((su, b.c(0.05), su + sw, cd - b.c(0.08), _C["sink"], ch - COUNTER_INSET))
    stove = su + sw + b.c(0.3) if su + sw + b.c(0.9) <= run else su - b.c(0.9) if su >= b.c(0.9) else None
    if stove is not None:
        parts.append((stove, 0, stove + b.c(0.6), cd, _C["appliances"], ch + COUNTER_INSET))
    b.place(floor, run + fw, fw, parts, corner=True, essential=True)
    _simple(b, floor, "cabinet", (0.6, 1.0), (0.55, 0.6), essential=False)
    if cell_area(floor, b.res) >= ISLAND_KITCHEN_AREA and b.chance(b.spec.clutter_prob * 0.8):
        _simple(b, floor, "counter", (1.2, 1.8), (0.8, 0.9), wall=False)
    if dining:
        _table_with_chairs(b, floor, (0.8, 1.2), (0.7, 0.8), essential=False)
    _clutter(b, floor, ("plant", "objects"))


def _furnish_living(b: Builder, floor: np.ndarray, dining: bool) -> None:
    sofa = None
    for with_table in (True, False):
        sl, sd = b.u(1.8, 2.6), b.u(0.85, 0.95)
        back, arm = b.c(0.2), b.c(0.15)
        top, seat = b.h("sofa"), b.h("sofa", SOFA_SEAT_HEIGHT)
        parts = [
            (0, 0, sl, sd, _C["sofa"], seat),
            (0, 0, sl, back, _C["sofa"], top),
            (0, 0, arm, sd, _C["sofa"], top),
            (sl - arm, 0, sl, sd, _C["sofa"], top),
        ]
        n = int(b.rng.integers(2, 4))
        cw = (sl - 2 * arm) // n
        parts += [
            (
                arm + k * cw + 1,
                back,
                arm + (k + 1) * cw - 1,
                back + b.c(0.45),
                _C["cushion"],
                seat + CUSHION_THICKNESS,
            )
            for k in range(n)
        ]
        depth = sd
        if with_table:
            tw, td, gap = b.u(0.9, 1.2), b.u(0.5, 0.6), b.c(0.4)
            tu = (sl - tw) // 2
            parts.append(
                (tu, sd + gap, tu + tw, sd + gap + td, _C["table"], b.h("table", COFFEE_TABLE_HEIGHT))
            )
            depth = sd + gap + td
        sofa = b.place(floor, sl, depth, parts, essential=True)
        if sofa:
            break
    across = _OPPOSITE[sofa[0]] if sofa else None
    tv_u = sofa[1] + sl // 2 if sofa else None
    if b.chance(0.5):
        sw, sd = b.u(1.2, 1.8), b.c(0.4)
        mw = min(b.u(1.0, 1.4), sw)
        mu = (sw - mw) // 2
        parts = [
            (0, 0, sw, sd, _C["cabinet"], b.h("cabinet", TV_STAND_HEIGHT)),
            (mu, b.c(0.1), mu + mw, b.c(0.25), _C["tv_monitor"], b.h("tv_monitor")),
        ]
        sides = (across,) if across else _SIDES
        placed = b.place(floor, sw, sd, parts, sides=sides, u_target=None if tv_u is None else tv_u - sw // 2)
    else:
        placed = None
    if not placed:
        b.band(
            floor, b.u(1.0, 1.4), "tv_monitor", TV_BAND, sides=(across,) if across else _SIDES, gap=b.c(0.2)
        )
    if b.chance(0.25):
        _simple(b, floor, "fireplace", (1.2, 1.6), (0.4, 0.5))
    if dining:
        _table_with_chairs(b, floor, (1.2, 1.8), (0.8, 1.0), essential=False)
    for _ in range(2):  # armchairs
        if b.chance(b.spec.clutter_prob):
            _simple(b, floor, "chair", (0.7, 0.8), (0.7, 0.8))
    if b.chance(b.spec.clutter_prob * 0.6):
        _simple(b, floor, "shelving", (0.8, 1.6), (0.3, 0.4))
    if b.chance(b.spec.clutter_prob * 0.4):
        _simple(b, floor, "seating", (0.45, 0.6), (0.45, 0.6), height=LOW_SEAT_HEIGHT, wall=False)
    _clutter(b, floor)


def _furnish_dining(b: Builder, floor: np.ndarray) -> None:
    _table_with_chairs(b, floor, (1.4, 2.0), (0.9, 1.0), essential=True)
    _simple(b, floor, "cabinet", (1.2, 1.8), (0.42, 0.48))
    _clutter(b, floor, ("plant", "lighting"))


def _furnish_office(b: Builder, floor: np.ndarray) -> None:
    dw, dd, cs, g = b.u(1.2, 1.6), b.u(0.6, 0.75), b.c(0.5), b.c(0.1)
    cu = (dw - cs) // 2
    b.place(
        floor,
        dw,
        dd + g + cs,
        [
            (0, 0, dw, dd, _C["table"], b.h("table")),
            (cu, dd + g, cu + cs, dd + g + cs, _C["chair"], b.h("chair")),
        ],
        essential=True,
    )
    _simple(b, floor, "shelving", (0.8, 1.6), (0.3, 0.4), essential=True)
    if b.chance(b.spec.clutter_prob):
        _simple(b, floor, "cabinet", (0.45, 0.8), (0.5, 0.6))
    if b.chance(b.spec.decor_prob * 0.4):
        b.band(floor, b.u(0.9, 1.5), "board_panel", BOARD_BAND, exterior=False, gap=b.c(0.2))
    _clutter(b, floor, ("plant", "lighting", "objects"))


def _furnish_hallway(b: Builder, floor: np.ndarray) -> None:
    p = b.spec.clutter_prob
    if b.chance(p):
        _simple(b, floor, "cabinet", (0.8, 1.2), (0.3, 0.35))
    if b.chance(p * 0.6):
        _simple(b, floor, "seating", (1.0, 1.4), (0.35, 0.4), height=LOW_SEAT_HEIGHT)
    if b.chance(p * 0.6):
        b.band(floor, b.u(0.5, 0.7), "mirror", FULL_MIRROR_BAND, gap=b.c(0.2))
    _clutter(b, floor, ("plant", "lighting"))


def _decorate(b: Builder, kind: str, floor: np.ndarray) -> None:
    """Windows on exterior walls (curtains or blinds on some), pictures on interior walls."""
    for side in _SIDES:
        if kind == "hallway" or not b.chance(b.spec.window_prob):
            continue
        small = kind == "bathroom"
        width = b.u(0.5, 0.8) if small else b.u(0.8, 1.6)
        band = SMALL_WINDOW_BAND if small else WINDOW_BAND
        cls = "blinds" if kind == "office" and b.chance(0.4) else "window"
        got = b.band(floor, width, cls, band, exterior=True, sides=(side,), gap=b.c(0.4))
        if got and kind in ("living_room", "bedroom") and b.chance(b.spec.decor_prob):
            cw = b.c(0.25)
            for u in (got[1] - cw, got[1] + width):
                b.band(floor, cw, "curtain", CURTAIN_BAND, at=(side, u))
    if kind in ("living_room", "bedroom", "dining_room", "office", "hallway"):
        for _ in range(2):
            if b.chance(b.spec.decor_prob):
                b.band(floor, b.u(0.4, 1.0), "picture", PICTURE_BAND, exterior=False, gap=b.c(0.3))


def furnish_rooms(b: Builder, plan: Plan) -> None:
    """Decorations and furniture of every room, then a front door on an outer wall of the hallway, the
    living room or the kitchen."""
    living = plan.floors[plan.kinds.index("living_room")]
    table_in = (
        None
        if "dining_room" in plan.kinds
        else ("living_room" if cell_area(living, b.res) >= LIVING_DINING_AREA else "kitchen")
    )
    for kind, floor in zip(plan.kinds, plan.floors, strict=True):
        if kind == "void":
            continue
        _decorate(b, kind, floor)
        if not b.spec.furniture:
            continue
        if kind == "bedroom":
            _furnish_bedroom(b, floor)
        elif kind == "bathroom":
            _furnish_bathroom(b, floor)
        elif kind == "kitchen":
            _furnish_kitchen(b, floor, table_in == "kitchen")
        elif kind == "living_room":
            _furnish_living(b, floor, table_in == "living_room")
        elif kind == "dining_room":
            _furnish_dining(b, floor)
        elif kind == "office":
            _furnish_office(b, floor)
        elif kind == "hallway":
            _furnish_hallway(b, floor)
    for kind in ("hallway", "living_room", "kitchen"):
        if kind in plan.kinds and b.band(
            plan.floors[plan.kinds.index(kind)],
            b.u(0.9, 1.0),
            "door",
            FRONT_DOOR_BAND,
            exterior=True,
            gap=b.c(0.2),
        ):
            break


def repair_connectivity(b: Builder, plan: Plan, doors: list) -> np.ndarray | None:
    """Remove furniture until the navigable map is one 4-connected component that reaches every room and
    doorway; optional pieces go before essential ones, later before earlier. Returns the navigable map, or
    None when furniture is not to blame (the draw is then rejected)."""
    spec = b.spec
    reach = int(math.ceil(spec.agent_radius / b.res)) + 2
    kernel = np.ones((2 * reach + 1,) * 2, np.uint8)
    while True:
        nav = navigable_mask(b.sem, b.height, b.res, spec.agent_radius, spec.step_height)
        n, labels, stats, _ = cv2.connectedComponentsWithStats(nav.view(np.uint8), connectivity=4)
        if n < 2:
            return None
        if n == 2:
            break
        main = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
        stray = ((labels > 0) & (labels != main)).astype(np.uint8)
        near = np.unique(b.occ[cv2.dilate(stray, kernel).astype(bool)])
        near = near[near > 0]
        if near.size == 0:
            return None
        optional = [g for g in near if not b.essential[g - 1]]
        b.remove(int(max(optional) if optional else near.max()))
        b.removed += 1
    for kind, (r0, c0, r1, c1) in zip(plan.kinds, plan.floors, strict=True):
        if kind != "void" and not nav[r0:r1, c0:c1].any():
            return None
    for _, _, axis, bnd, o0, o1 in doors:
        if not nav[wall_band(plan, axis, bnd, o0, o1)].any():
            return None
    return nav


__all__ = ["Builder", "furnish_rooms", "repair_connectivity"]
