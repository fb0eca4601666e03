"""Tests of the procedural house generator and the scene splits (sea_torchrl.sim.scenes)."""

from __future__ import annotations

import math
from dataclasses import fields

import cv2
import numpy as np
import pytest

from sea_torchrl.categories import CLASS_HEIGHT, CLASS_INDEX, DOOR, FLOOR, VOID, WALL
from sea_torchrl.sim import furnish, scenes
from sea_torchrl.sim.layout import MAX_ROOM_ASPECT
from sea_torchrl.sim.scene import ROOM_TYPES, navigable_mask
from sea_torchrl.sim.scenes import SPLIT_SEEDS, HouseSpec, generate_house, load_split, split_scene

SPEC = HouseSpec()
N_HOUSES = 50
#: Classes that are structure, not furniture or decoration.
STRUCTURE = {VOID, WALL, FLOOR, DOOR}
#: Classes the generator draws as wall-face bands.
BAND_CLASSES = {
    CLASS_INDEX[n]
    for n in (
        "picture",
        "window",
        "mirror",
        "towel",
        "curtain",
        "tv_monitor",
        "blinds",
        "board_panel",
        "door",
    )
}


@pytest.fixture(scope="module")
def houses():
    return [split_scene("train", i) for i in range(N_HOUSES)]


def _room_cells(scene, room) -> tuple[slice, slice]:
    """Grid slices of a room's (rectangular) polygon."""
    xs, ys = room.polygon[:, 0], room.polygon[:, 1]
    res = scene.resolution
    return (
        slice(round(ys.min() / res), round(ys.max() / res)),
        slice(round(xs.min() / res), round(xs.max() / res)),
    )


def _components(mask: np.ndarray) -> tuple[int, np.ndarray]:
    n, labels = cv2.connectedComponents(mask.astype(np.uint8), connectivity=4)
    return n - 1, labels


def _wall_runs(semantic: np.ndarray):
    """Runs of wall cells along rows and along columns: (length, class before, class after)."""
    out = []
    for sem in (semantic, semantic.T):
        edge = np.diff(np.pad(sem == WALL, ((0, 0), (1, 1))).astype(np.int8), axis=1)
        starts, ends = np.argwhere(edge == 1), np.argwhere(edge == -1)
        rows = starts[:, 0]
        before = sem[rows, np.maximum(starts[:, 1] - 1, 0)]
        after = sem[rows, np.minimum(ends[:, 1], sem.shape[1] - 1)]
        out.append(np.stack([ends[:, 1] - starts[:, 1], before, after], axis=1))
    return np.concatenate(out)


# ------------------------------------------------------------------------------------- generated houses


def test_navigable_is_one_component_and_matches_the_mask(houses):
    for scene in houses:
        n, _ = _components(scene.navigable)
        assert n == 1, scene.name
        expect = navigable_mask(
            scene.semantic, scene.height, scene.resolution, SPEC.agent_radius, SPEC.step_height
        )
        np.testing.assert_array_equal(scene.navigable, expect, err_msg=scene.name)


def test_rooms_types_shapes_and_area(houses):
    for scene in houses:
        kinds = [r.kind for r in scene.rooms]
        assert SPEC.min_rooms <= len(kinds) <= SPEC.max_rooms, scene.name
        assert set(kinds) <= set(ROOM_TYPES) - {"room"}
        assert kinds.count("living_room") == 1 and kinds.count("kitchen") == 1, kinds
        assert kinds.count("bedroom") >= 1
        assert len(kinds) < 4 or kinds.count("bathroom") >= 1, kinds
        assert SPEC.min_area <= sum(r.area for r in scene.rooms) <= SPEC.max_area, scene.name
        for room in scene.rooms:
            sl = _room_cells(scene, room)
            cells = scene.semantic[sl]
            # A polygon covers exactly its room's floor: no wall or exterior inside, reachable cells present.
            assert cells.size and not np.isin(cells, [VOID, WALL]).any(), (scene.name, room.kind)
            assert scene.navigable[sl].any(), (scene.name, room.kind)
            short, long = sorted(np.ptp(room.polygon, axis=0))
            assert short >= {"hallway": 1.0, "bathroom": 1.6}.get(room.kind, 2.0) - 1e-4, (scene.name, room)
            assert room.kind == "hallway" or long <= MAX_ROOM_ASPECT * short + 1e-4


def test_every_house_has_many_object_classes(houses):
    for scene in houses:
        classes = (set(np.unique(scene.semantic)) | set(np.unique(scene.decor_class))) - STRUCTURE
        assert len(classes) >= 8, (scene.name, sorted(classes))


def test_structure_heights(houses):
    for scene in houses:
        assert SPEC.min_wall_height <= scene.wall_height <= SPEC.max_wall_height
        sem, h = scene.semantic, scene.height
        assert (h[sem == WALL] == np.float32(scene.wall_height)).all()
        assert (h[np.isin(sem, [VOID, FLOOR, DOOR])] == 0).all()
        furniture = ~np.isin(sem, list(STRUCTURE))
        assert (h[furniture] > SPEC.step_height).all() and (h[furniture] < scene.wall_height).all()


def test_wall_thickness_measured_equals_recorded(houses):
    for scene in houses:
        t = scene.meta["wall_thickness_cells"]
        assert SPEC.min_wall_thickness <= t * scene.resolution <= SPEC.max_wall_thickness
        assert scene.meta["wall_thickness"] == pytest.approx(t * scene.resolution)
        runs = _wall_runs(scene.semantic)
        interior = runs[(runs[:, 1] != VOID) & (runs[:, 2] != VOID), 0]
        exterior = runs[(runs[:, 1] == VOID) != (runs[:, 2] == VOID), 0]
        # Crossing a wall is by far the commonest wall run, inside and on the outer shell.
        assert np.bincount(interior).argmax() == t, scene.name
        assert np.bincount(exterior).argmax() == t, scene.name


def test_doors_are_open_thresholds_of_the_right_width(houses):
    lo, hi = (
        math.ceil(SPEC.min_door_width / SPEC.resolution),
        math.floor(SPEC.max_door_width / SPEC.resolution),
    )
    for scene in houses:
        door = scene.semantic == DOOR
        n, labels = _components(door)
        assert n == len(scene.meta["doors"]) >= len(scene.rooms) - 1 - len(scene.meta["open_plan"]), (
            scene.name
        )
        assert (scene.height[door] == 0).all()
        t = scene.meta["wall_thickness_cells"]
        for k in range(1, n + 1):
            rows, cols = np.nonzero(labels == k)
            assert scene.navigable[rows, cols].any(), scene.name
            span = sorted((np.ptp(rows) + 1, np.ptp(cols) + 1))
            assert span[0] == t and lo <= span[1] <= hi, (scene.name, span)


def test_no_furniture_in_front_of_doorways(houses):
    depth = round(0.8 / SPEC.resolution)  # within the generator's 0.9 m keep-out
    for scene in houses:
        n, labels = _components(scene.semantic == DOOR)
        furniture = ~np.isin(scene.semantic, list(STRUCTURE))
        for k in range(1, n + 1):
            rows, cols = np.nonzero(labels == k)
            r0, r1, c0, c1 = rows.min(), rows.max() + 1, cols.min(), cols.max() + 1
            if r1 - r0 < c1 - c0:  # a door in a wall of constant row: look up and down
                approach = furniture[max(r0 - depth, 0) : r1 + depth, c0:c1]
            else:
                approach = furniture[r0:r1, max(c0 - depth, 0) : c1 + depth]
            assert not approach.any(), scene.name


def test_decorations_are_bands_on_wall_faces(houses):
    for scene in houses:
        deco = scene.decor_class > 0
        assert deco.any()
        assert set(np.unique(scene.decor_class[deco])) <= BAND_CLASSES
        assert (scene.semantic[deco] == WALL).all()
        b, t = scene.decor_bottom[deco], scene.decor_top[deco]
        assert (b >= 0).all() and (b < t).all() and (t <= scene.wall_height).all()
        # A face cell touches a room: some 4-neighbour is neither wall nor exterior.
        inside = np.pad(~np.isin(scene.semantic, [VOID, WALL]), 1)
        touches = inside[:-2, 1:-1] | inside[2:, 1:-1] | inside[1:-1, :-2] | inside[1:-1, 2:]
        assert touches[deco].all(), scene.name
        # Windows on outer walls, pictures on inner ones: distance to the exterior in cells.
        to_void = cv2.distanceTransform((scene.semantic != VOID).astype(np.uint8), cv2.DIST_L1, 3)
        thick = scene.meta["wall_thickness_cells"]
        assert (to_void[scene.decor_class == CLASS_INDEX["window"]] <= thick).all(), scene.name
        assert (to_void[scene.decor_class == CLASS_INDEX["picture"]] > thick).all(), scene.name


def test_cushions_lie_higher_than_the_sofa_or_bed_under_them(houses):
    checked = 0
    cushion = CLASS_INDEX["cushion"]
    for scene in houses:
        n, labels = _components(scene.semantic == cushion)
        for k in range(1, n + 1):
            blob = labels == k
            ring = cv2.dilate(blob.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool) & ~blob
            below = np.isin(scene.semantic, [CLASS_INDEX["sofa"], CLASS_INDEX["bed"]]) & ring
            assert below.any(), scene.name  # cushions only ever lie on sofas and beds
            assert scene.height[blob].min() > scene.height[below].min(), scene.name
            checked += 1
    assert checked > N_HOUSES


def test_furniture_heights_follow_class_heights(houses):
    jitter = SPEC.height_jitter
    for name in ("bed", "toilet", "shelving", "bathtub", "shower", "plant", "fireplace", "counter"):
        values = np.concatenate([s.height[s.semantic == CLASS_INDEX[name]] for s in houses])
        assert values.size, name
        lo, hi = CLASS_HEIGHT[name] * (1 - jitter), CLASS_HEIGHT[name] * (1 + jitter)
        assert (values >= lo - 1e-5).all() and (values <= hi + 1e-5).all(), name


def test_beds_have_catalogue_sizes(houses):
    res = SPEC.resolution
    for scene in houses:
        n, labels, stats, _ = cv2.connectedComponentsWithStats(
            (scene.semantic == CLASS_INDEX["bed"]).astype(np.uint8), connectivity=4
        )
        for k in range(1, n):
            short, long = sorted(stats[k, [cv2.CC_STAT_WIDTH, cv2.CC_STAT_HEIGHT]] * res)
            assert 0.85 <= short <= 1.85 and 1.9 <= long <= 2.15, (scene.name, short, long)


def test_grid_is_cropped_with_a_void_margin(houses):
    m = SPEC.margin_cells
    for scene in houses:
        inside = scene.semantic != VOID
        assert not inside[:m].any() and not inside[-m:].any()
        assert not inside[:, :m].any() and not inside[:, -m:].any()
        assert inside[m].any() and inside[-m - 1].any() and inside[:, m].any() and inside[:, -m - 1].any()
        assert max(scene.shape) <= SPEC.map_size


def test_layout_variety(houses):
    footprints = {s.meta["footprint"] for s in houses}
    assert footprints == {"rectangle", "L"}
    assert any(s.meta["open_plan"] for s in houses)
    assert any("hallway" in [r.kind for r in s.rooms] for s in houses)
    assert len({len(s.rooms) for s in houses}) >= 6


def test_connectivity_repair_removes_blocking_furniture(monkeypatch):
    stairs = CLASS_INDEX["stairs"]  # a class the generator never places

    def wall_to_wall_bar(b, floor):
        r0, c0, r1, c1 = (int(x) for x in floor)
        b.essential.append(True)
        bar = np.s_[(r0 + r1) // 2 : (r0 + r1) // 2 + 6, c0:c1]
        b.sem[bar], b.height[bar], b.occ[bar] = stairs, 0.5, len(b.essential)

    monkeypatch.setattr(furnish, "_furnish_bedroom", wall_to_wall_bar)
    spec = HouseSpec(resolution=0.05)
    removed = 0
    for seed in range(12):
        scene = generate_house(seed, spec)
        assert _components(scene.navigable)[0] == 1
        if (scene.semantic == stairs).any():  # a bar that cut nothing off may stay
            free = navigable_mask(
                np.where(scene.semantic == stairs, FLOOR, scene.semantic).astype(np.uint8),
                np.where(scene.semantic == stairs, 0, scene.height).astype(np.float32),
                spec.resolution,
                spec.agent_radius,
                spec.step_height,
            )
            assert _components(free)[0] == 1
        removed += scene.meta["furniture_removed"]
    assert removed > 0


def test_other_resolutions_and_sizes():
    for spec in (
        HouseSpec(resolution=0.05),
        HouseSpec(resolution=0.1, min_rooms=10, min_area=250.0),
        HouseSpec(max_area=60.0, max_rooms=4, furniture=False),
    ):
        for seed in range(3):
            scene = generate_house(seed, spec)
            assert scene.resolution == spec.resolution
            assert _components(scene.navigable)[0] == 1
            assert spec.min_rooms <= len(scene.rooms) <= spec.max_rooms
            assert spec.min_area <= sum(r.area for r in scene.rooms) <= spec.max_area
            t = scene.meta["wall_thickness_cells"] * spec.resolution
            assert spec.min_wall_thickness - 1e-9 <= t <= spec.max_wall_thickness + 1e-9
            if not spec.furniture:
                assert set(np.unique(scene.semantic)) <= STRUCTURE


# ------------------------------------------------------------------------------------ determinism, splits


def test_same_seed_same_house_different_seed_different_house():
    spec = HouseSpec(resolution=0.05)
    a, b, c = generate_house(11, spec), generate_house(11, spec), generate_house(12, spec)
    for key in ("semantic", "height", "decor_class", "decor_bottom", "decor_top", "navigable"):
        np.testing.assert_array_equal(getattr(a, key), getattr(b, key))
    assert a.wall_height == b.wall_height and a.meta == b.meta
    assert [r.kind for r in a.rooms] == [r.kind for r in b.rooms]
    assert all(np.array_equal(p.polygon, q.polygon) for p, q in zip(a.rooms, b.rooms, strict=True))
    assert a.shape != c.shape or not np.array_equal(a.semantic, c.semantic)


def test_generation_leaves_the_global_rng_alone():
    # The legacy global state is read on purpose: generation must never draw from it.
    before = np.random.get_state()[1].copy()  # noqa: NPY002
    generate_house(4, HouseSpec(resolution=0.1))
    np.testing.assert_array_equal(np.random.get_state()[1], before)  # noqa: NPY002


def test_splits_are_disjoint_and_named():
    ranges = list(SPLIT_SEEDS.values())
    for i, a in enumerate(ranges):
        for b in ranges[i + 1 :]:
            assert not set(a) & set(b)
    assert (len(SPLIT_SEEDS["train"]), len(SPLIT_SEEDS["val"]), len(SPLIT_SEEDS["test"])) == (
        100_000,
        1000,
        1000,
    )
    spec = HouseSpec(resolution=0.1, max_area=80.0)
    scene = split_scene("val", 3, spec)
    assert scene.name == "val/3" and scene.meta["seed"] == 100_003
    np.testing.assert_array_equal(scene.semantic, generate_house(100_003, spec).semantic)


@pytest.mark.parametrize(
    ("split", "index", "match"),
    [
        ("dev", 0, "split must be one of"),
        ("val", 1000, r"\[0, 1000\)"),
        ("test", -1, "index"),
        ("train", 1.5, "index"),
    ],
)
def test_split_scene_rejects_bad_arguments(split, index, match):
    with pytest.raises(ValueError, match=match):
        split_scene(split, index)


def test_generate_house_rejects_bad_seeds():
    with pytest.raises(TypeError, match="seed"):
        generate_house("3")
    with pytest.raises(ValueError, match="seed must be >= 0"):
        generate_house(-1)


def test_load_split_cache_round_trip(tmp_path, monkeypatch):
    spec = HouseSpec(resolution=0.1, max_area=80.0)
    first = load_split("val", 3, spec, cache_dir=tmp_path / "cache")
    files = sorted((tmp_path / "cache").iterdir())
    assert [f.name.split("-")[:2] for f in files] == [["val", "000000"], ["val", "000001"], ["val", "000002"]]
    assert all(f.suffix == ".npz" for f in files)  # no temporary files left behind

    def no_generation(*args, **kwargs):
        raise AssertionError("the cache should have been used")

    monkeypatch.setattr(scenes, "generate_house", no_generation)
    again = load_split("val", 3, spec, cache_dir=tmp_path / "cache")
    for a, b in zip(first, again, strict=True):
        assert a.name == b.name and a.meta == b.meta
        np.testing.assert_array_equal(a.semantic, b.semantic)
        np.testing.assert_array_equal(a.decor_top, b.decor_top)
    monkeypatch.undo()
    # Another spec is another key; a damaged entry is rebuilt.
    load_split("val", 1, HouseSpec(resolution=0.1, max_area=90.0), cache_dir=tmp_path / "cache")
    assert len(list((tmp_path / "cache").iterdir())) == 4
    files[0].write_bytes(b"not an archive")
    rebuilt = load_split("val", 1, spec, cache_dir=tmp_path / "cache")[0]
    np.testing.assert_array_equal(rebuilt.semantic, first[0].semantic)


def test_load_split_rejects_bad_counts():
    with pytest.raises(ValueError, match="count"):
        load_split("val", 1001)
    with pytest.raises(ValueError, match="split must be one of"):
        load_split("nope", 1)
    assert load_split("val", 0) == []


# ------------------------------------------------------------------------------------------------ HouseSpec


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"resolution": 0.0}, "resolution"),
        ({"resolution": 0.5}, "resolution"),
        ({"min_rooms": 2}, "min_rooms"),
        ({"min_rooms": 6, "max_rooms": 5}, "max_rooms"),
        ({"min_area": 10.0}, "min_area"),
        ({"min_area": 200.0, "max_area": 100.0}, "max_area"),
        ({"max_wall_thickness": 0.6}, "max_wall_thickness"),
        ({"min_wall_height": 1.0}, "min_wall_height"),
        ({"open_plan_prob": 1.5}, "open_plan_prob"),
        ({"loop_door_prob": -0.1}, "loop_door_prob"),
        ({"min_door_width": 0.3}, "min_door_width"),
        ({"furniture_clearance": 0.2}, "furniture_clearance"),
        ({"map_size": 256}, "max_area"),
        ({"margin_cells": 0}, "margin_cells"),
    ],
)
def test_house_spec_rejects_bad_values(kwargs, field):
    with pytest.raises(ValueError, match=f"HouseSpec.{field} "):
        HouseSpec(**kwargs)


def test_house_spec_rejects_wrong_types():
    with pytest.raises(TypeError, match="HouseSpec.min_rooms must be int"):
        HouseSpec(min_rooms=3.0)
    with pytest.raises(TypeError, match="HouseSpec.furniture must be bool"):
        HouseSpec(furniture=1)


def test_house_spec_is_a_structured_config_node():
    omegaconf = pytest.importorskip("omegaconf")
    cfg = omegaconf.OmegaConf.structured(HouseSpec)
    cfg = omegaconf.OmegaConf.merge(cfg, omegaconf.OmegaConf.from_dotlist(["max_rooms=6", "resolution=0.05"]))
    spec = omegaconf.OmegaConf.to_object(cfg)
    assert isinstance(spec, HouseSpec) and spec.max_rooms == 6 and spec.resolution == 0.05
    assert {f.name for f in fields(HouseSpec)} == set(cfg.keys())
    assert HouseSpec().key != spec.key and HouseSpec().key == HouseSpec().key
