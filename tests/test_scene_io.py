"""Tests of scene files (sea_torchrl.sim.scene_io): .npz round trip, ROS map_server maps, semantic plans."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from sea_torchrl.categories import CLASS_INDEX, FLOOR, HEIGHTS, VOID, WALL
from sea_torchrl.sim.scene import Room, Scene, navigable_mask
from sea_torchrl.sim.scene_io import FORMAT_VERSION, load_scene, save_scene
from sea_torchrl.sim.scenes import HouseSpec, generate_house

ARRAYS = ("semantic", "height", "decor_class", "decor_bottom", "decor_top", "navigable")

# A 4 x 5 ROS map as drawn (row 0 = top = north): 0 = occupied (black), 254 = free, 205 = unknown.
ROS_IMAGE = np.array(
    [
        [0, 0, 0, 0, 0],
        [0, 254, 254, 205, 0],
        [0, 254, 254, 254, 0],
        [0, 0, 0, 0, 205],
    ],
    np.uint8,
)
W, F, V = WALL, FLOOR, VOID
ROS_SEMANTIC = np.array(
    [  # our rows: row 0 = smallest y = the image's bottom row
        [W, W, W, W, V],
        [W, F, F, F, W],
        [W, F, F, V, W],
        [W, W, W, W, W],
    ],
    np.uint8,
)


def _write_pgm(path, image: np.ndarray) -> None:
    """A binary PGM written by hand, as map_server's map_saver does."""
    path.write_bytes(f"P5\n{image.shape[1]} {image.shape[0]}\n255\n".encode() + image.tobytes())


def _ros_yaml(path, image: str = "map.pgm", **extra) -> None:
    keys = {
        "image": image,
        "resolution": 0.05,
        "origin": [-1.0, -2.0, 0.0],
        "negate": 0,
        "occupied_thresh": 0.65,
        "free_thresh": 0.196,
        **extra,
    }
    path.write_text("".join(f"{k}: {v}\n" for k, v in keys.items()))


def _plan() -> np.ndarray:
    """A 6 x 7 semantic plan in our rows (row 0 = south) with a wall ring, a bed and a table."""
    sem = np.full((6, 7), FLOOR, np.uint8)
    sem[0], sem[-1], sem[:, 0], sem[:, -1] = WALL, WALL, WALL, WALL
    sem[1, 1:3] = CLASS_INDEX["bed"]
    sem[4, 5] = CLASS_INDEX["table"]
    sem[0, 3] = CLASS_INDEX["door"]
    return sem


def _write_plan(tmp_path, sem: np.ndarray, **extra) -> object:
    cv2.imwrite(str(tmp_path / "plan.png"), np.ascontiguousarray(sem[::-1]))  # files are drawn north up
    keys = {"semantic": "plan.png", "resolution": 0.1, **extra}
    path = tmp_path / "plan.yaml"
    path.write_text("".join(f"{k}: {v}\n" for k, v in keys.items()))
    return path


# --------------------------------------------------------------------------------------------------- npz


def test_npz_round_trip_is_exact(tmp_path):
    scene = generate_house(5, HouseSpec(resolution=0.05))
    path = save_scene(scene, tmp_path / "house.npz")
    assert [p.name for p in tmp_path.iterdir()] == ["house.npz"]  # the temporary file was renamed away
    back = load_scene(path)
    for key in ARRAYS:
        a, b = getattr(scene, key), getattr(back, key)
        assert a.dtype == b.dtype
        np.testing.assert_array_equal(a, b)
    for key in ("resolution", "wall_height", "agent_radius", "step_height", "name"):
        assert getattr(scene, key) == getattr(back, key), key
    assert back.meta == scene.meta
    assert [r.kind for r in back.rooms] == [r.kind for r in scene.rooms]
    for a, b in zip(scene.rooms, back.rooms, strict=True):
        np.testing.assert_array_equal(a.polygon, b.polygon)
    save_scene(back, path)  # overwriting is fine
    np.testing.assert_array_equal(load_scene(path).semantic, scene.semantic)


def test_npz_of_a_scene_without_rooms_and_with_numpy_meta(tmp_path):
    sem = _plan()
    scene = Scene.from_grids(sem, HEIGHTS[sem], 0.1, name="x")
    scene.meta["count"] = np.int64(3)
    back = load_scene(save_scene(scene, tmp_path / "x.npz"))
    assert back.rooms == () and back.meta == {"count": 3}


def test_npz_load_overrides_agent_and_name(tmp_path):
    scene = generate_house(2, HouseSpec(resolution=0.1, max_area=80.0))
    path = save_scene(scene, tmp_path / "h.npz")
    back = load_scene(path, agent_radius=0.3, step_height=0.2, name="mine")
    assert (back.agent_radius, back.step_height, back.name) == (0.3, 0.2, "mine")
    expect = navigable_mask(scene.semantic, scene.height, scene.resolution, 0.3, 0.2)
    np.testing.assert_array_equal(back.navigable, expect)
    assert back.navigable.sum() < scene.navigable.sum()


def test_save_scene_wants_npz(tmp_path):
    scene = Scene.from_grids(_plan(), HEIGHTS[_plan()], 0.1)
    with pytest.raises(ValueError, match=r"end in \.npz"):
        save_scene(scene, tmp_path / "scene.npy")


def _archive(tmp_path, **changes):
    """A valid archive's contents with some keys changed (None removes a key)."""
    scene = Scene.from_grids(_plan(), HEIGHTS[_plan()], 0.1)
    with np.load(save_scene(scene, tmp_path / "ok.npz")) as z:
        data = {k: z[k] for k in z.files}
    for key, value in changes.items():
        if value is None:
            del data[key]
        else:
            data[key] = value
    path = tmp_path / "bad.npz"
    np.savez(path, **data)
    return path


@pytest.mark.parametrize(
    ("changes", "match"),
    [
        ({"height": None}, r"lacks \['height'\]"),
        ({"format_version": np.int64(FORMAT_VERSION + 1)}, "format version"),
        ({"semantic": np.zeros((6, 7), np.int32)}, "semantic must be a 2-D uint8"),
        ({"navigable": np.zeros((6, 7, 1), bool)}, "navigable must be a 2-D bool"),
        ({"height": np.zeros((5, 7), np.float32)}, "invalid scene.*height"),
        ({"semantic": np.full((6, 7), 41, np.uint8)}, "invalid scene.*class 41"),
        ({"room_offsets": np.array([0, 3], np.int64)}, "room_offsets"),
    ],
)
def test_malformed_npz_is_refused(tmp_path, changes, match):
    path = _archive(tmp_path, **changes)
    with pytest.raises(ValueError, match=match) as err:
        load_scene(path)
    assert str(path) in str(err.value)


def test_non_archive_npz_is_refused(tmp_path):
    path = tmp_path / "junk.npz"
    path.write_bytes(b"definitely not a zip file")
    with pytest.raises(ValueError, match=f"{path}: not a readable .npz"):
        load_scene(path)
    with pytest.raises(ValueError, match="not a readable"):
        load_scene(tmp_path / "missing.npz")


def test_unknown_extension_is_refused(tmp_path):
    with pytest.raises(ValueError, match=r"unknown scene file extension '\.png'"):
        load_scene(tmp_path / "plan.png")


# ------------------------------------------------------------------------------------------- ROS maps


def test_ros_map_trinary_and_row_flip(tmp_path):
    _write_pgm(tmp_path / "map.pgm", ROS_IMAGE)
    _ros_yaml(tmp_path / "map.yaml")
    scene = load_scene(tmp_path / "map.yaml")
    np.testing.assert_array_equal(scene.semantic, ROS_SEMANTIC)
    np.testing.assert_array_equal(scene.height, np.where(ROS_SEMANTIC == WALL, 2.5, 0.0).astype(np.float32))
    assert scene.resolution == 0.05 and scene.wall_height == 2.5 and scene.name == "map"
    assert scene.meta["ros_origin"] == [-1.0, -2.0, 0.0]
    tall = load_scene(tmp_path / "map.yaml", wall_height=3.0)
    assert tall.wall_height == 3.0 and tall.height.max() == np.float32(3.0)


def test_ros_map_negate_and_thresholds(tmp_path):
    _write_pgm(tmp_path / "map.pgm", ROS_IMAGE)
    _ros_yaml(tmp_path / "map.yaml", negate=1)
    # negate: p = v / 255, so black is free and 254 and 205 (p = 0.80) are occupied.
    expect = np.where(ROS_IMAGE[::-1] == 0, FLOOR, WALL).astype(np.uint8)
    np.testing.assert_array_equal(load_scene(tmp_path / "map.yaml").semantic, expect)
    _ros_yaml(tmp_path / "map.yaml", occupied_thresh=0.9, free_thresh=0.1)  # 205 -> p = 0.196: unknown
    np.testing.assert_array_equal(load_scene(tmp_path / "map.yaml").semantic, ROS_SEMANTIC)


def test_ros_map_png_in_colour_is_averaged(tmp_path):
    rgb = np.repeat(ROS_IMAGE[..., None], 3, axis=2)
    cv2.imwrite(str(tmp_path / "map.png"), rgb)
    _ros_yaml(tmp_path / "map.yaml", image="map.png")
    np.testing.assert_array_equal(load_scene(tmp_path / "map.yaml").semantic, ROS_SEMANTIC)


@pytest.mark.parametrize(
    ("yaml_keys", "match"),
    [
        ({"resolution": None}, "missing key 'resolution'"),
        ({"resolution": 0}, "resolution must be > 0"),
        ({"resolution": -0.05}, "resolution must be > 0"),
        ({"resolution": "fine"}, "resolution must be a finite number"),
        ({"image": "absent.pgm"}, "does not exist"),
        ({"image": "garbage.pgm"}, "cannot read image"),
        ({"free_thresh": 0.9}, "must not exceed occupied_thresh"),
        ({"occupied_thresh": 1.5}, r"occupied_thresh must lie in \[0.0, 1.0\]"),
        ({"mode": "scale"}, "trinary"),
        ({"negate": 2}, "negate must be 0 or 1"),
        ({"image": "deep.png"}, "must be 8-bit"),
    ],
)
def test_malformed_ros_map_is_refused(tmp_path, yaml_keys, match):
    _write_pgm(tmp_path / "map.pgm", ROS_IMAGE)
    (tmp_path / "garbage.pgm").write_bytes(b"P5 nonsense")
    cv2.imwrite(str(tmp_path / "deep.png"), ROS_IMAGE.astype(np.uint16) * 200)
    keys = {"image": "map.pgm", "resolution": 0.05, "negate": 0, **yaml_keys}
    path = tmp_path / "map.yaml"
    path.write_text("".join(f"{k}: {v}\n" for k, v in keys.items() if v is not None))
    with pytest.raises(ValueError, match=match) as err:
        load_scene(path)
    assert str(path) in str(err.value)


# ---------------------------------------------------------------------------------------- semantic plans


def test_semantic_plan_loads_exactly_with_class_heights(tmp_path):
    sem = _plan()
    scene = load_scene(_write_plan(tmp_path, sem, wall_height=2.8))
    np.testing.assert_array_equal(scene.semantic, sem)
    expect = HEIGHTS[sem].copy()
    expect[sem == WALL] = 2.8
    np.testing.assert_array_equal(scene.height, expect)
    assert scene.resolution == 0.1 and scene.wall_height == 2.8 and scene.name == "plan"
    np.testing.assert_array_equal(scene.navigable, navigable_mask(sem, expect, 0.1, 0.18, 0.1))


def test_semantic_plan_default_wall_height_from_keyword(tmp_path):
    scene = load_scene(_write_plan(tmp_path, _plan()), wall_height=3.1)
    assert scene.wall_height == 3.1 and scene.height[0, 0] == np.float32(3.1)


def test_semantic_plan_with_height_array_and_rooms(tmp_path):
    sem = _plan()
    height = np.where(sem == WALL, 2.6, 0.0).astype(np.float32)
    height[1, 1:3] = 0.55
    np.save(tmp_path / "h.npy", np.ascontiguousarray(height[::-1]))  # stored north up like the PNG
    rooms = "[{kind: bedroom, polygon: [[0.1, 0.1], [0.6, 0.1], [0.6, 0.5], [0.1, 0.5]]}]"
    scene = load_scene(_write_plan(tmp_path, sem, height="h.npy", rooms=rooms))
    np.testing.assert_array_equal(scene.height, height)
    assert [r.kind for r in scene.rooms] == ["bedroom"] and scene.rooms[0].area == pytest.approx(0.2)


def test_semantic_plan_with_16_bit_height_png(tmp_path):
    sem = _plan()
    millimetres = np.where(sem == WALL, 2700, 0).astype(np.uint16)
    cv2.imwrite(str(tmp_path / "h.png"), np.ascontiguousarray(millimetres[::-1]))
    scene = load_scene(_write_plan(tmp_path, sem, height="h.png"))
    np.testing.assert_allclose(scene.height, millimetres * 0.001, rtol=1e-6)
    halves = load_scene(_write_plan(tmp_path, sem, height="h.png", height_scale=0.0005))
    np.testing.assert_allclose(halves.height, millimetres * 0.0005, rtol=1e-6)


@pytest.mark.parametrize(
    ("setup", "match"),
    [
        ("class_41", "holds class index 41 >= 41"),
        ("rgb", "single-channel 8-bit"),
        ("uint16", "single-channel 8-bit"),
        ("no_resolution", "missing key 'resolution'"),
        ("zero_resolution", "resolution must be > 0"),
        ("height_shape", r"has shape \(5, 7\)"),
        ("height_int", "must hold floats"),
        ("height_png_8bit", "16-bit"),
        ("bad_room", r"rooms\[0\]"),
        ("bad_kind", r"rooms\[0\].*room kind"),
        ("not_png", "cannot read semantic image"),
    ],
)
def test_malformed_semantic_plan_is_refused(tmp_path, setup, match):
    sem = _plan()
    extra = {}
    if setup == "class_41":
        sem[2, 2] = 41
    path = _write_plan(tmp_path, sem)
    if setup == "rgb":
        cv2.imwrite(str(tmp_path / "plan.png"), np.repeat(sem[..., None], 3, axis=2))
    elif setup == "uint16":
        cv2.imwrite(str(tmp_path / "plan.png"), sem.astype(np.uint16))
    elif setup == "not_png":
        (tmp_path / "plan.png").write_bytes(b"\x89PNG but broken")
    elif setup == "no_resolution":
        path.write_text("semantic: plan.png\n")
    elif setup == "zero_resolution":
        extra = {"resolution": 0.0}
    elif setup == "height_shape":
        np.save(tmp_path / "h.npy", np.zeros((5, 7), np.float32))
        extra = {"height": "h.npy"}
    elif setup == "height_int":
        np.save(tmp_path / "h.npy", np.zeros((6, 7), np.int32))
        extra = {"height": "h.npy"}
    elif setup == "height_png_8bit":
        cv2.imwrite(str(tmp_path / "h.png"), np.zeros((6, 7), np.uint8))
        extra = {"height": "h.png"}
    elif setup == "bad_room":
        extra = {"rooms": "[{kind: bedroom}]"}
    elif setup == "bad_kind":
        extra = {"rooms": "[{kind: garage, polygon: [[0, 0], [1, 0], [1, 1]]}]"}
    if extra:
        path = _write_plan(tmp_path, sem, **extra)
    with pytest.raises(ValueError, match=match) as err:
        load_scene(path)
    assert str(path) in str(err.value)


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("resolution: 0.1\nsize: 3\n", "neither a ROS map"),
        ("- just\n- a list\n", "expected a YAML mapping"),
        ("semantic: [unclosed\n", "cannot read YAML"),
    ],
)
def test_yaml_of_unknown_kind_is_refused(tmp_path, text, match):
    path = tmp_path / "thing.yml"
    path.write_text(text)
    with pytest.raises(ValueError, match=match) as err:
        load_scene(path)
    assert str(path) in str(err.value)


def test_room_polygons_are_validated_by_room():
    with pytest.raises(ValueError, match="room kind"):
        Room("garage", np.zeros((3, 2)))
