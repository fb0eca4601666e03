"""Map projection: hand-computed cells, the top-most rule, fusion rules, crops, and oracles."""

from __future__ import annotations

import copy
import math

import pytest
import torch
import torch.nn.functional as F

from sea_torchrl.camera import Camera
from sea_torchrl.categories import CLASS_INDEX, FLOOR, WALL
from sea_torchrl.geometry import world_to_cell
from sea_torchrl.mapping import (
    HEIGHT_LEVELS,
    SURFACE_NUDGE_CELLS,
    FrameProjection,
    HeightBands,
    blind_floor_distance,
    camera_to_world,
    crop_at,
    depth_to_camera_points,
    fuse_window,
    local_crop,
    mark_near_floor,
    near_floor_cells,
    project_frame,
    view_quality,
    window_size,
)
from sea_torchrl.mapping._crop_kernel import crop_at_kernel
from sea_torchrl.twins import TWINS
from tests.test_twins import assert_identical
from tests.twin_cases import CASES

CAM = Camera()  # 128 x 128, 79 deg, 0.88 m, 5 m
FX = CAM.fx  # 77.638 px
# 4 x 4, 90 deg: fx = 2, rays left = (1.5 - col) / 2, up = (1.5 - row) / 2: 0.75, 0.25, -0.25, -0.75.
SMALL = Camera(image_width=4, image_height=4, hfov_deg=90.0, max_depth=3.0)
TABLE, CHAIR = CLASS_INDEX["table"], CLASS_INDEX["chair"]


def frame_of(
    camera: Camera, pixels: dict[tuple[int, int], tuple[float, int]]
) -> tuple[torch.Tensor, torch.Tensor]:
    """A one-env frame: depth 0 (no return) except at ``{(row, col): (depth, class)}``."""
    depth = torch.zeros(1, 1, camera.image_height, camera.image_width)
    semantic = torch.zeros(1, camera.image_height, camera.image_width, dtype=torch.uint8)
    for (r, c), (d, cls) in pixels.items():
        depth[0, 0, r, c], semantic[0, r, c] = d, cls
    return depth, semantic


def observed(frame: FrameProjection, env: int = 0) -> dict[tuple[int, int], tuple[int, bool]]:
    """Map cell (row, col) -> (label, obstacle) of every cell the frame observed."""
    cells = frame.explored[env].nonzero()
    out = {}
    for i, j in cells.tolist():
        r, c = (torch.tensor([i, j]) + frame.corner[env]).tolist()
        out[(r, c)] = (int(frame.labels[env, i, j]), bool(frame.obstacle[env, i, j]))
    return out


def project(depth, semantic, pose, camera=CAM, resolution=0.25, origin=None, bands=None) -> FrameProjection:
    pose = torch.tensor(pose, dtype=torch.float32).view(-1, 3)
    origin = torch.zeros(pose.shape[0], 2) if origin is None else origin
    return project_frame(depth, semantic, pose, camera, resolution, origin, bands)


# --- hand-computed projections ------------------------------------------------------------------------------


def test_pixel_below_centre_facing_east_lands_ahead_as_obstacle():
    # Pixel (64, 64): ray (1, -0.5 / fx, -0.5 / fx). At 2 m: x = 1.1 + 2 = 3.1, y = 1.1 - 0.0129 = 1.087,
    # z = 0.88 - 0.0129 = 0.867: obstacle band [0.25, 0.88). Cells of 0.25 m: col 12 (12.4), row 4 (4.35).
    depth, semantic = frame_of(CAM, {(64, 64): (2.0, WALL)})
    frame = project(depth, semantic, (1.1, 1.1, 0.0))
    assert observed(frame) == {(4, 12): (WALL, True)}


def test_pixel_below_centre_facing_north_swaps_axes():
    # theta = pi/2: forward is +y, left is -x. x = 1.1 - 2 * (-0.5 / fx) = 1.1129 (col 4, 4.45),
    # y = 1.1 + 2 = 3.1 (row 12).
    depth, semantic = frame_of(CAM, {(64, 64): (2.0, WALL)})
    frame = project(depth, semantic, (1.1, 1.1, math.pi / 2))
    assert observed(frame) == {(12, 4): (WALL, True)}


def test_left_and_right_pixels_facing_west():
    # theta = pi: forward is -x, left is -y. Column 0 (left 63.5 / fx = 0.818) at 1 m, row 64:
    # x = 3.1 - 1 = 2.1 (col 8, 8.4), y = 3.1 - 0.818 = 2.282 (row 9, 9.13).
    # Column 127 (left -0.818): y = 3.1 + 0.818 = 3.918 (row 15, 15.67).
    depth, semantic = frame_of(CAM, {(64, 0): (1.0, TABLE), (64, 127): (1.0, CHAIR)})
    frame = project(depth, semantic, (3.1, 3.1, math.pi))
    assert observed(frame) == {(9, 8): (TABLE, True), (15, 8): (CHAIR, True)}


def test_floor_pixel_marks_explored_not_obstacle():
    # Bottom row: up = -63.5 / fx = -0.818; at 1 m, z = 0.88 - 0.818 = 0.062 < 0.25. x = 2.1, col 8.
    depth, semantic = frame_of(CAM, {(127, 64): (1.0, FLOOR)})
    frame = project(depth, semantic, (1.1, 1.1, 0.0))
    assert observed(frame) == {(4, 8): (FLOOR, False)}


def test_pixel_above_obstacle_high_lands_nowhere():
    # Row 63 looks 0.5 / fx above the axis: z = 0.88 + 0.0129 >= 0.88; row 0 hits z = 0.88 + 0.818 * 2.
    depth, semantic = frame_of(CAM, {(63, 64): (2.0, WALL), (0, 10): (2.0, WALL)})
    frame = project(depth, semantic, (1.1, 1.1, 0.0))
    assert observed(frame) == {}
    assert not frame.obstacle.any()


def test_no_return_and_out_of_range_land_nowhere_but_max_depth_does():
    # Depth 0 (no return), beyond max_depth, NaN, negative: dropped. Exactly max_depth: kept.
    pixels = {(100, 10): (0.0, WALL), (100, 20): (5.01, WALL), (100, 30): (5.0, FLOOR)}
    depth, semantic = frame_of(CAM, pixels)
    depth[0, 0, 100, 40], depth[0, 0, 100, 50] = float("nan"), -1.0
    frame = project(depth, semantic, (10.1, 10.1, 0.0))
    # (100, 30): left = 33.5 / fx = 0.4315, up = -36.5 / fx = -0.470: x = 15.1, y = 12.257, z = -1.47.
    assert observed(frame) == {(49, 60): (FLOOR, False)}


def test_small_camera_rows_and_columns():
    # 4 x 4 camera, pose (1.02, 1.03, 0), 0.1 m cells, depth 1 m:
    # (2, 0): left 0.75, up -0.25 -> (2.02, 1.78, 0.63) obstacle;  (3, 3): left -0.75, up -0.75 ->
    # (2.02, 0.28, 0.13) floor band;  (1, 1): up +0.25 -> z = 1.13, dropped.
    depth, semantic = frame_of(SMALL, {(2, 0): (1.0, TABLE), (3, 3): (1.0, FLOOR), (1, 1): (1.0, WALL)})
    frame = project(depth, semantic, (1.02, 1.03, 0.0), camera=SMALL, resolution=0.1)
    assert observed(frame) == {(17, 20): (TABLE, True), (2, 20): (FLOOR, False)}


def test_origin_shifts_cells_and_corner():
    depth, semantic = frame_of(CAM, {(64, 64): (2.0, WALL)})
    near = project(depth, semantic, (1.1, 1.1, 0.0))
    shifted = project(depth, semantic, (1.1, 1.1, 0.0), origin=torch.tensor([[-1.0, -0.5]]))
    # The map's corner 1 m west and 0.5 m south: 4 more columns, 2 more rows.
    assert observed(shifted) == {(6, 16): (WALL, True)}
    assert (shifted.corner - near.corner).tolist() == [[2, 4]]
    assert torch.equal(shifted.cells, near.cells)  # the same window, moved
    assert torch.equal(shifted.keys, near.keys)


def test_custom_bands():
    # Pixel (64, 64) at 2 m is at z = 0.867: with obstacle_low = 0.9 it is floor band, with
    # obstacle_high = 0.8 it is dropped.
    depth, semantic = frame_of(CAM, {(64, 64): (2.0, WALL)})
    pose = (1.1, 1.1, 0.0)
    assert observed(project(depth, semantic, pose, bands=HeightBands(0.9, 1.5))) == {(4, 12): (WALL, False)}
    assert observed(project(depth, semantic, pose, bands=HeightBands(0.25, 0.8))) == {}


# --- the top-most rule --------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("depths", "winner"),
    [((0.9, 1.0), TABLE), ((1.0, 0.9), CHAIR)],  # the nearer point of the row is the higher one
)
def test_top_most_point_wins_whatever_order_or_class(depths, winner):
    # Small camera, row 3 (up -0.75): pixel (3, 1) (left 0.25, TABLE) and (3, 2) (left -0.25, CHAIR), pose
    # (0.2, 0.5, 0), 1 m cells: both land in cell (0, 1); z = 0.88 - 0.75 d. The winner is the first pixel in
    # one case and the second in the other, the larger class index in one case and the smaller in the other.
    depth, semantic = frame_of(SMALL, {(3, 1): (depths[0], TABLE), (3, 2): (depths[1], CHAIR)})
    frame = project(depth, semantic, (0.2, 0.5, 0.0), camera=SMALL, resolution=1.0)
    assert observed(frame) == {(0, 1): (winner, False)}


def test_obstacle_point_over_floor_point_makes_an_obstacle_cell():
    # Same cell, (2, 1) at 1.5 m: z = 0.505 (obstacle, TABLE); (3, 2) at 1.0 m: z = 0.13 (floor).
    # Pixel (2, 1): x = 1.7, y = 0.875; pixel (3, 2): x = 1.2, y = 0.25: cell (0, 1).
    depth, semantic = frame_of(SMALL, {(2, 1): (1.5, TABLE), (3, 2): (1.0, FLOOR)})
    frame = project(depth, semantic, (0.2, 0.5, 0.0), camera=SMALL, resolution=1.0)
    assert observed(frame) == {(0, 1): (TABLE, True)}


@pytest.mark.parametrize("backend", ["torch", "kernel"])
def test_a_cells_view_quality_is_its_top_most_points(backend):
    # The cell above: the floor pixel is nearer (a better view) than the table pixel, whose label the cell
    # keeps, so the cell carries the table pixel's quality.
    depth, semantic = frame_of(SMALL, {(2, 1): (1.5, TABLE), (3, 2): (1.0, FLOOR)})
    pose, origin = torch.tensor([[0.2, 0.5, 0.0]]), torch.zeros(1, 2)
    frame = project_frame(depth, semantic, pose, SMALL, 1.0, origin, backend=backend, near_range=1.0)
    pixels = view_quality(depth, SMALL, 1.0)[0]
    assert pixels[3, 2] > pixels[2, 1] > 0
    assert frame.quality.tolist() == [int(pixels[2, 1])] * len(frame.cells)
    assert project_frame(depth, semantic, pose, SMALL, 1.0, origin, backend=backend).quality is None


def test_heights_one_level_apart_are_ordered():
    # Two floor-band points 1.5 levels (about 3.7 mm) apart in one cell: the higher still wins.
    step = (0.88 - 0.25) / HEIGHT_LEVELS
    d_high = 0.9
    d_low = d_high + 1.5 * step / 0.75
    depth, semantic = frame_of(SMALL, {(3, 1): (d_low, TABLE), (3, 2): (d_high, CHAIR)})
    frame = project(depth, semantic, (0.2, 0.5, 0.0), camera=SMALL, resolution=1.0)
    assert observed(frame) == {(0, 1): (CHAIR, False)}


# --- the oracle: point by point, from the public cloud functions --------------------------------------------


def oracle_cells(depth, semantic, pose, camera, resolution, origin, bands):
    """{env: {map cell: (label, obstacle)}} by a Python loop over the cloud of depth_to_camera_points and
    camera_to_world, binned by geometry.world_to_cell; the top-most point (height level, then class) wins.
    Points are binned SURFACE_NUDGE_CELLS further along their rays (forward distance + nudge), heights not."""
    world = camera_to_world(depth_to_camera_points(depth, camera), pose, camera).double()
    pushed = depth.clamp(max=camera.max_depth) + SURFACE_NUDGE_CELLS * resolution
    world_xy = camera_to_world(depth_to_camera_points(pushed, camera), pose, camera).double()[..., :2]
    step = (bands.obstacle_high - bands.obstacle_low) / HEIGHT_LEVELS
    result = {}
    for n in range(depth.shape[0]):
        cells = world_to_cell(world_xy[n] - origin[n].double(), resolution)
        best: dict[tuple[int, int], tuple[int, int, bool]] = {}
        for p, d in enumerate(depth[n].flatten().tolist()):
            z = float(world[n, p, 2])
            if not (0 < d <= camera.max_depth) or z >= bands.obstacle_high:
                continue
            level = max(math.floor((z - bands.obstacle_low) / step) + HEIGHT_LEVELS, 1)
            rank = (level, int(semantic[n].flatten()[p]), z >= bands.obstacle_low)
            cell = tuple(cells[p].tolist())
            best[cell] = max(best.get(cell, rank), rank)
        result[n] = {cell: (cls, obstacle) for cell, (_, cls, obstacle) in best.items()}
    return result


def random_frames(n, camera, seed, max_factor=1.1):
    gen = torch.Generator().manual_seed(seed)
    h, w = camera.image_height, camera.image_width
    depth = torch.rand(n, 1, h, w, generator=gen) * camera.max_depth * max_factor
    depth[torch.rand(n, 1, h, w, generator=gen) < 0.1] = 0.0
    semantic = torch.randint(0, 41, (n, h, w), generator=gen, dtype=torch.uint8)
    pose = torch.cat([torch.rand(n, 2, generator=gen) * 8 - 2, torch.rand(n, 1, generator=gen) * 7 - 3.5], 1)
    origin = torch.rand(n, 2, generator=gen) * 4 - 6
    return depth, semantic, pose, origin


@pytest.mark.parametrize("seed", [0, 1])
def test_project_frame_matches_point_by_point_oracle(seed):
    camera = Camera(image_width=24, image_height=20, hfov_deg=70.0, mount_height=1.2, max_depth=3.0)
    bands = HeightBands(0.3, 1.2)
    depth, semantic, pose, origin = random_frames(3, camera, seed)
    frame = project_frame(depth, semantic, pose, camera, 0.07, origin, bands)
    expected = oracle_cells(depth, semantic, pose, camera, 0.07, origin, bands)
    for n in range(3):
        assert observed(frame, n) == expected[n]
        assert len(expected[n]) > 50


def test_window_holds_the_farthest_corner_points():
    # Corner pixels at max_depth reach max_depth * sqrt(1 + left**2) away; at 45 degree headings that is the
    # window's corner. Every one of them must be binned (none clipped).
    depth = torch.full((8, 1, 128, 128), CAM.max_depth)
    semantic = torch.full((8, 128, 128), FLOOR, dtype=torch.uint8)
    theta = torch.arange(8) * (math.pi / 4) + math.pi / 8
    pose = torch.stack([torch.full((8,), 20.013), torch.full((8,), 20.029), theta], 1)
    frame = project_frame(depth, semantic, pose, CAM, 0.0375, torch.zeros(8, 2))
    expected = oracle_cells(depth[:1], semantic[:1], pose[:1], CAM, 0.0375, torch.zeros(1, 2), HeightBands())
    assert observed(frame, 0) == expected[0]
    assert frame.size == frame.explored.shape[-1] == window_size(CAM, 0.0375) == 349
    seen = frame.explored
    edge = torch.cat([seen[:, 0], seen[:, -1], seen[:, :, 0], seen[:, :, -1]])
    assert not edge.any()  # the margin cell is never needed
    assert frame.explored[:, 1:-1, 1:-1].flatten(1).any(1).all()


def test_listed_cells_are_the_observed_cells_about_once_each():
    # A level floor seen by the default camera at 10 cm cells: several pixels per cell.
    rows = torch.arange(128, dtype=torch.float32)
    up = (CAM.cy - rows - 0.5) / FX
    floor = torch.where(up < 0, CAM.mount_height / -up.clamp(max=-1e-6), torch.zeros(()))
    depth = torch.where(floor <= CAM.max_depth, floor, 0.0).view(1, 1, 128, 1).repeat(2, 1, 1, 128)
    depth[:, :, 100:, 60:70] = 0.0  # holes among the kept points
    semantic = torch.full((2, 128, 128), FLOOR, dtype=torch.uint8)
    pose = torch.tensor([[10.0, 10.0, 0.3], [10.0, 10.0, 2.0]])
    frame = project_frame(depth, semantic, pose, CAM, 0.1, torch.zeros(2, 2))
    seen = frame.explored.flatten().nonzero().flatten()
    assert torch.equal(frame.cells.unique(), seen)
    assert len(frame.cells) < 1.5 * len(seen)  # close to once each (1.2 here)
    assert len(seen) < 0.3 * (depth > 0).sum()  # while a cell holds about five pixels
    assert not frame.explored[:, 0, 0].any()  # the window corner, where dropped points go, is never reached


def test_point_in_the_agents_cell_beside_a_no_return_pixel_is_fused():
    # 4 m cells: the floor point of pixel (3, 1) (1.17 m ahead) shares the agent's cell, and so would the
    # no-return pixel (3, 0) to its left if dropped points stayed at the camera centre.
    depth, semantic = frame_of(SMALL, {(3, 1): (1.1, FLOOR)})
    frame = project(depth, semantic, (1.0, 1.0, 0.0), camera=SMALL, resolution=4.0)
    labels, obstacle, explored = empty_maps(1, 4)
    fuse_window(labels, obstacle, explored, frame)
    assert explored[0].nonzero().tolist() == [[0, 0]] and labels[0, 0, 0] == FLOOR


def test_batch_is_independent_of_its_neighbours():
    depth, semantic, pose, origin = random_frames(4, SMALL, seed=3)
    together = project_frame(depth, semantic, pose, SMALL, 0.1, origin)
    for n in range(4):
        one = slice(n, n + 1)
        alone = project_frame(depth[one], semantic[one], pose[one], SMALL, 0.1, origin[one])
        for name in ("labels", "obstacle", "explored"):
            assert torch.equal(getattr(alone, name)[0], getattr(together, name)[n])
        assert torch.equal(alone.corner[0], together.corner[n])


def test_point_cloud_functions_small_values():
    points = depth_to_camera_points(torch.full((1, 1, 4, 4), 2.0), SMALL)
    assert points.shape == (1, 16, 3)
    assert points[0, 0].tolist() == [2.0, 1.5, 1.5]  # pixel (0, 0): left 0.75, up 0.75
    assert points[0, 15].tolist() == [2.0, -1.5, -1.5]
    pose = torch.tensor([[1.0, 2.0, math.pi / 2], [0.0, 0.0, math.pi]])
    world = camera_to_world(torch.tensor([[[1.0, 0.5, 0.0]], [[1.0, 0.5, -0.88]]]), pose, CAM)
    torch.testing.assert_close(world, torch.tensor([[[0.5, 3.0, 0.88]], [[-1.0, -0.5, 0.0]]]))


# --- validation ---------------------------------------------------------------------------------------------


def test_bad_inputs_raise_with_the_value():
    depth, semantic = frame_of(SMALL, {})
    pose, origin = torch.zeros(1, 3), torch.zeros(1, 2)
    with pytest.raises(ValueError, match=r"depth must be \(N, 1, 4, 4\); got \(1, 1, 4, 5\)"):
        project_frame(torch.zeros(1, 1, 4, 5), semantic, pose, SMALL, 0.1, origin)
    with pytest.raises(TypeError, match="float"):
        project_frame(depth.long(), semantic, pose, SMALL, 0.1, origin)
    with pytest.raises(ValueError, match="classes must lie in"):
        project_frame(depth, semantic + 41, pose, SMALL, 0.1, origin)
    with pytest.raises(TypeError, match="uint8"):
        project_frame(depth, semantic.long(), pose, SMALL, 0.1, origin)
    with pytest.raises(ValueError, match=r"pose must have shape \(1, 3\)"):
        project_frame(depth, semantic, torch.zeros(2, 3), SMALL, 0.1, origin)
    with pytest.raises(ValueError, match="resolution"):
        project_frame(depth, semantic, pose, SMALL, 0.0, origin)
    with pytest.raises(ValueError, match="obstacle_low < obstacle_high"):
        HeightBands(0.5, 0.5)
    with pytest.raises(ValueError, match="exceeds"):
        window_size(Camera(max_depth=50.0), 0.005)


# --- fusion -------------------------------------------------------------------------------------------------


def empty_maps(n=1, size=8):
    return (torch.zeros(n, size, size, dtype=torch.uint8), torch.zeros(n, size, size, dtype=torch.bool),
            torch.zeros(n, size, size, dtype=torch.bool))


def window(cells: dict[tuple[int, int], tuple[int, bool]], corner, size=3) -> FrameProjection:
    """A one-env window from {window cell: (label, obstacle)}; listed cells are explored."""
    labels = torch.zeros(1, size, size, dtype=torch.uint8)
    obstacle = torch.zeros(1, size, size, dtype=torch.bool)
    explored = torch.zeros(1, size, size, dtype=torch.bool)
    for (i, j), (cls, obs) in cells.items():
        labels[0, i, j], obstacle[0, i, j], explored[0, i, j] = cls, obs, True
    return FrameProjection.from_maps(labels, obstacle, explored, torch.tensor([corner]))


def test_fuse_overwrites_labels_but_void_keeps_them():
    labels, obstacle, explored = empty_maps()
    fuse_window(labels, obstacle, explored, window({(0, 0): (CHAIR, True), (1, 1): (FLOOR, False)}, (2, 3)))
    assert labels[0, 2, 3] == CHAIR and labels[0, 3, 4] == FLOOR
    fuse_window(labels, obstacle, explored, window({(0, 0): (TABLE, True), (1, 1): (0, False)}, (2, 3)))
    assert labels[0, 2, 3] == TABLE  # the newer view wins
    assert labels[0, 3, 4] == FLOOR  # a void observation keeps the class
    assert explored[0, 3, 4]


def test_fuse_accumulates_obstacle_and_explored():
    labels, obstacle, explored = empty_maps()
    fuse_window(labels, obstacle, explored, window({(0, 0): (WALL, True)}, (0, 0)))
    fuse_window(labels, obstacle, explored, window({(0, 0): (FLOOR, False), (2, 2): (FLOOR, False)}, (0, 0)))
    assert obstacle[0, 0, 0] and labels[0, 0, 0] == FLOOR  # a floor-only view does not clear the obstacle
    assert explored[0].nonzero().tolist() == [[0, 0], [2, 2]]
    assert obstacle[0].nonzero().tolist() == [[0, 0]]


@pytest.mark.parametrize("corner", [(-1, -2), (6, 7), (-1, 6), (7, -1)])
def test_fuse_clips_at_the_map_border(corner):
    cells = {(i, j): (1 + 3 * i + j, (i + j) % 2 == 0) for i in range(3) for j in range(3)}
    labels, obstacle, explored = empty_maps()
    fuse_window(labels, obstacle, explored, window(cells, corner))
    expected_labels, expected_obstacle = empty_maps()[:2]
    for (i, j), (cls, obs) in cells.items():
        r, c = corner[0] + i, corner[1] + j
        if 0 <= r < 8 and 0 <= c < 8:
            expected_labels[0, r, c], expected_obstacle[0, r, c] = cls, obs
    assert torch.equal(labels, expected_labels)
    assert torch.equal(obstacle, expected_obstacle)
    assert torch.equal(explored, expected_labels > 0)


def test_fuse_clips_each_env_at_its_own_border():
    # Four envs, windows hanging off four different sides (and one off the map), in one call.
    corners = torch.tensor([[-1, -2], [6, 7], [-1, 6], [7, -1], [9, 2]])
    gen = torch.Generator().manual_seed(7)
    labels = torch.randint(1, 41, (5, 3, 3), generator=gen, dtype=torch.uint8)
    obstacle = torch.rand(5, 3, 3, generator=gen) < 0.5
    explored = torch.rand(5, 3, 3, generator=gen) < 0.7
    frame = FrameProjection.from_maps(labels, obstacle, explored, corners)
    maps = empty_maps(5)
    expected = oracle_fuse(maps, frame)
    fuse_window(*maps, frame)
    for got, want in zip(maps, expected, strict=True):
        assert torch.equal(got, want)
    assert maps[2][:4].flatten(1).any(1).all() and not maps[2][4].any()


def test_fuse_window_off_the_map_changes_nothing():
    maps = empty_maps()
    maps[0][0, 7, 0], maps[1][0, 0, 0] = 9, True
    before = [m.clone() for m in maps]
    for corner in [(8, 0), (-3, 0), (0, 8), (0, -3)]:
        fuse_window(*maps, window({(i, j): (WALL, True) for i in range(3) for j in range(3)}, corner))
    assert all(torch.equal(a, b) for a, b in zip(maps, before, strict=True))


def oracle_fuse(maps, frame):
    """Apply the fusion rules cell by cell over the whole window, in Python."""
    labels, obstacle, explored = (m.clone() for m in maps)
    n = frame.corner.shape[0]
    for e in range(n):
        for i, j in frame.explored[e].nonzero().tolist():
            r, c = int(frame.corner[e, 0]) + i, int(frame.corner[e, 1]) + j
            if 0 <= r < labels.shape[1] and 0 <= c < labels.shape[2]:
                explored[e, r, c] = True
                obstacle[e, r, c] |= bool(frame.obstacle[e, i, j])
                if frame.labels[e, i, j] > 0:
                    labels[e, r, c] = frame.labels[e, i, j]
    return labels, obstacle, explored


@pytest.mark.parametrize("map_size", [200, 60])  # the whole window on the map; windows across the border
def test_fuse_projected_frames_matches_cell_by_cell_oracle_and_touches_only_observed_cells(map_size):
    depth, semantic, pose, origin = random_frames(3, SMALL, seed=4)
    origin = torch.full((3, 2), -6.0) if map_size == 200 else origin
    frame = project_frame(depth, semantic, pose, SMALL, 0.1, origin)
    gen = torch.Generator().manual_seed(5)
    maps = (torch.randint(0, 41, (3, map_size, map_size), generator=gen, dtype=torch.uint8),
            torch.rand(3, map_size, map_size, generator=gen) < 0.3,
            torch.rand(3, map_size, map_size, generator=gen) < 0.5)
    before = [m.clone() for m in maps]
    expected = oracle_fuse(maps, frame)
    fuse_window(*maps, frame)
    for got, want in zip(maps, expected, strict=True):
        assert torch.equal(got, want)
    changed = torch.zeros(3, map_size, map_size, dtype=torch.bool)
    for got, old in zip(maps, before, strict=True):
        changed |= got != old
    seen = oracle_fuse(empty_maps(3, map_size), frame)[2]
    assert changed.any() and not (changed & ~seen).any()


def test_fuse_rejects_mismatched_maps():
    labels, obstacle, explored = empty_maps()
    frame = window({(0, 0): (WALL, True)}, (0, 0))
    with pytest.raises(ValueError, match="full_obstacle must be"):
        fuse_window(labels, obstacle.to(torch.uint8), explored, frame)
    with pytest.raises(ValueError, match="contiguous"):
        fuse_window(labels, obstacle.transpose(1, 2), explored, frame)
    with pytest.raises(ValueError, match=r"frame.corner must be \(2, 2\)"):
        fuse_window(*empty_maps(2), frame)
    with pytest.raises(ValueError, match="frame.cells and frame.keys"):
        bad = FrameProjection(frame.cells, frame.keys.long(), frame.corner, 3)
        fuse_window(labels, obstacle, explored, bad)


# --- crops --------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("dtype", [torch.uint8, torch.bool, torch.float32])
@pytest.mark.parametrize("size", [5, 6])
def test_local_crop_equals_slicing_a_padded_map(dtype, size):
    gen = torch.Generator().manual_seed(6)
    full = (torch.rand(4, 9, 11, generator=gen) * 40).to(dtype)
    padded = F.pad(full.to(torch.float64), (size, size, size, size))
    for centers in ([[4, 5], [3, 3], [5, 6], [4, 4]], [[0, 0], [8, 10], [-2, 5], [11, 13]]):  # inside; across
        center = torch.tensor(centers)
        crop = local_crop(full, center, size)
        assert crop.dtype == dtype and crop.shape == (4, size, size)
        for n, (r, c) in enumerate(centers):
            top, left = r - size // 2 + size, c - size // 2 + size
            assert torch.equal(crop[n].to(torch.float64), padded[n, top : top + size, left : left + size])


def test_crop_at_respects_padded_sizes():
    grid = torch.arange(1, 25, dtype=torch.uint8).view(2, 3, 4)
    crop = crop_at(grid, torch.tensor([[1, 2], [0, 0]]), (2, 3), limits=torch.tensor([[3, 4], [2, 2]]))
    assert crop.tolist() == [[[7, 8, 0], [11, 12, 0]], [[13, 14, 0], [17, 18, 0]]]


def test_near_floor_cells_stop_at_the_first_obstacle_of_each_column():
    # The lowest row of the left half hits an obstacle 0.6 m ahead; the right half sees the floor at the blind
    # distance.
    depth = torch.zeros(1, 1, 128, 128)
    depth[0, 0, -1, :64] = 0.6
    depth[0, 0, -1, 64:] = blind_floor_distance(CAM)
    reach = blind_floor_distance(CAM)
    RES = 0.0375  # the default cells: every second column is kept, so the image halves stay halves
    pose = torch.tensor([[5.0, 5.0, 0.0]])
    cells, valid = near_floor_cells(depth, pose, CAM, RES, torch.zeros(1, 2), reach)
    forward = (cells[0, :, 1].float() + 0.5) * RES - 5.0  # facing +x: forward distance of each sample's cell
    columns = valid.shape[1] // math.ceil(reach / RES)  # the kept (thinned) columns, in image order
    per_column = valid[0].view(columns, -1)
    left, right = per_column[: columns // 2], per_column[columns // 2 :]
    assert right.all()  # the floor at the blind distance: free all the way
    assert not left.all() and left.any()
    assert forward.view(columns, -1)[: columns // 2][left].max() < 0.6 + RES  # never beyond the obstacle
    assert abs(reach - CAM.mount_height / ((CAM.image_height - 0.5 - CAM.cy) / CAM.fy)) < 1e-9


# --- the CPU kernels (their bit identity: tests/test_twins.py walks sea_torchrl.twins.TWINS) ---------------

MAPPING_TWINS = [twin for twin in TWINS if twin.name.startswith("mapping.")]


@pytest.mark.parametrize("twin", MAPPING_TWINS, ids=lambda twin: twin.name)
def test_kernels_agree_at_one_and_two_threads_and_keep_torchs_count(twin):
    args, kwargs, outputs = CASES[twin.name](1)  # N = 30 frames
    a, k = copy.deepcopy(args), copy.deepcopy(kwargs)
    expected = outputs(twin.torch_impl(*a, **k), a, k)
    threads = torch.get_num_threads()
    try:
        for count in (1, 2):
            torch.set_num_threads(count)
            a, k = copy.deepcopy(args), copy.deepcopy(kwargs)
            got = outputs(twin.kernel_impl(*a, **k), a, k)
            assert torch.get_num_threads() == count
            assert_identical(got, expected)
    finally:
        torch.set_num_threads(threads)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_fusion_twin_cases_reach_both_bands_and_cross_the_border_or_stay_on_the_map(seed):
    # What the walk's inputs must exercise for its identity to mean something (N = 1, 4, 8 or 30 frames).
    *maps, frame, evidence = CASES["mapping.fuse_window"](seed)[0]
    n = frame.corner.shape[0]
    fused_maps = [m.clone() for m in maps]
    target = fuse_window(*fused_maps, frame, backend="torch", evidence=copy.deepcopy(evidence)).target
    assert len(frame.cells) > 500 * n
    obstacle = frame.keys >= (HEIGHT_LEVELS << 6)
    assert obstacle.any() and (n == 1 or not obstacle.all())  # both bands
    assert not torch.equal(fused_maps[0], maps[0])
    if maps[0].shape[-1] == 1280:
        assert len(target) == len(frame.cells)  # every window on its map
    else:
        assert len(target) < len(frame.cells)  # windows crossed the border


def test_near_floor_twin_case_marks_its_maps():
    (explored, depth, pose, camera, res, origin, reach, envs), _, _ = CASES["mapping.mark_near_floor"](0)
    before = explored.clone()
    mark_near_floor(explored, depth, pose, camera, res, origin, reach, envs, backend="torch")
    others = torch.ones(40, dtype=torch.bool)
    others[envs] = False
    assert explored[envs].sum() > before[envs].sum() + 1000  # the marked maps gained cells
    assert torch.equal(explored[others], before[others])


@pytest.mark.parametrize("dtype", [torch.uint8, torch.bool])
def test_kernel_crops_leaving_the_grid_fall_back_to_the_gather(dtype):
    full = (torch.rand(3, 40, 50, generator=torch.Generator().manual_seed(3)) * 40).to(dtype)
    corner = torch.tensor([[-1, 0], [30, 40], [12, 7]])
    assert crop_at_kernel(full, corner, (10, 10)) is None
    assert torch.equal(crop_at(full, corner, (10, 10), backend="kernel"),
                       crop_at(full, corner, (10, 10), backend="torch"))


def test_a_bad_backend_is_named():
    depth, semantic = frame_of(SMALL, {})
    with pytest.raises(ValueError, match="'numba'"):
        project_frame(depth, semantic, torch.zeros(1, 3), SMALL, 0.1, torch.zeros(1, 2), backend="numba")
    labels, obstacle, explored = empty_maps()
    with pytest.raises(ValueError, match="'fast'"):
        fuse_window(labels, obstacle, explored, window({(0, 0): (WALL, True)}, (0, 0)), backend="fast")
    with pytest.raises(ValueError, match="'gpu'"):
        crop_at(labels, torch.zeros(1, 2, dtype=torch.long), (2, 2), backend="gpu")


def test_kernel_refuses_frames_out_of_env_order():
    win = torch.ones(2, 3, 3, dtype=torch.uint8)
    frame = FrameProjection.from_maps(win, win > 1, win > 0, torch.zeros(2, 2, dtype=torch.long))
    shuffled = FrameProjection(frame.cells.flip(0), frame.keys, frame.corner, frame.size)
    with pytest.raises(ValueError, match="env order"):
        fuse_window(*empty_maps(2), shuffled, backend="kernel")
