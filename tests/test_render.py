"""RayCaster: exact values on hand-made scenes, invariants, and agreement with a brute-force marcher."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
import torch

from sea_torchrl.benchmarks.render import reference_render
from sea_torchrl.camera import Camera, pixel_ray_slopes
from sea_torchrl.categories import CEILING, CLASS_INDEX, FLOOR, VOID, WALL
from sea_torchrl.sim.render import RayCaster, pack_height_code
from sea_torchrl.sim.scene import Scene, SceneTensors

RES = 0.05  # metres per cell of the hand-made scenes
WALL_H = 2.5
CAM = Camera()  # 0.88 m high, 79 deg HFOV, 128 x 128, 5 m range
_, UP = pixel_ray_slopes(CAM)
CABINET, TABLE, PICTURE = CLASS_INDEX["cabinet"], CLASS_INDEX["table"], CLASS_INDEX["picture"]


def grid_scene(art: str, heights: dict[str, float], classes: dict[str, int], cells: int = 1) -> Scene:
    """A scene from ASCII art (first line = north, largest y), each character ``cells`` x ``cells`` cells."""
    lines = art.strip("\n").splitlines()[::-1]
    chars = np.array([list(line) for line in lines])
    chars = chars.repeat(cells, axis=0).repeat(cells, axis=1)
    semantic = np.vectorize(classes.__getitem__)(chars).astype(np.uint8)
    height = np.vectorize(heights.__getitem__)(chars).astype(np.float32)
    return Scene.from_grids(semantic, height, RES, wall_height=WALL_H)


def box_room(size: int, wall_col: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(size, size) floor grid, with a full-height wall on columns >= ``wall_col`` if given."""
    semantic = np.full((size, size), FLOOR, np.uint8)
    height = np.zeros((size, size), np.float32)
    if wall_col is not None:
        semantic[:, wall_col:], height[:, wall_col:] = WALL, WALL_H
    return semantic, height


def render(scenes: list[Scene] | SceneTensors, poses, scene_idx=None, camera: Camera = CAM, **kw):
    batch = scenes if isinstance(scenes, SceneTensors) else SceneTensors.stack(scenes)
    pose = torch.tensor(poses, dtype=torch.float32).view(-1, 3)
    idx = torch.zeros(len(pose), dtype=torch.int64) if scene_idx is None else torch.tensor(scene_idx)
    return RayCaster(camera, batch.resolution, **kw)(batch, idx, pose)


def row_of(up: float) -> int:
    """The image row whose ray rises ``up`` metres per forward metre (nearest)."""
    return int(round(CAM.cy - 0.5 - up * CAM.fy))


# ------------------------------------------------------------------------------------------------- geometry
def test_wall_depth_is_the_forward_distance_at_every_column():
    # Wall face at x = 3.0 m, camera at x = 1.0 m facing +x: 2.0 m forward at every column (a plane
    # perpendicular to the optical axis), within one cell.
    semantic, height = box_room(200, wall_col=60)
    depth, label = render([Scene.from_grids(semantic, height, RES, wall_height=WALL_H)], [1.0, 5.0, 0.0])
    horizon = [63, 64]
    for col in (64, 10, 117, 0, 127):
        for row in horizon:
            assert abs(float(depth[0, 0, row, col]) - 2.0) <= RES, (row, col)
            assert int(label[0, row, col]) == WALL
    # Every pixel of the wall reads the same forward distance, however far off-axis.
    wall = label[0] == WALL
    assert wall.sum() > 5000
    assert torch.allclose(depth[0, 0][wall], torch.full_like(depth[0, 0][wall], 2.0), atol=RES)


def test_floor_depth_is_mount_height_over_slope():
    # A huge floor, no walls: every pixel below the horizon whose floor point lies within range.
    semantic, height = box_room(400)
    depth, label = render([Scene.from_grids(semantic, height, RES, wall_height=WALL_H)], [10.0, 10.0, 0.3])
    for row in range(64, 128):
        expected = CAM.mount_height / -float(UP[row])
        got = depth[0, 0, row]
        if expected < CAM.max_depth - RES:  # the range edge is resolved to one sample step
            assert torch.allclose(got, torch.full_like(got, expected), rtol=1e-4), row
            assert (label[0, row] == FLOOR).all()
        elif expected > CAM.max_depth:
            assert (got == 0).all() and (label[0, row] == VOID).all(), row
    # The first rows below the horizon see the floor 136 m away: out of range.
    assert float(depth[0, 0, 64].abs().max()) == 0.0


def test_ceiling_class_and_depth_above_the_horizon():
    semantic, height = box_room(400)
    depth, label = render([Scene.from_grids(semantic, height, RES, wall_height=WALL_H)], [10.0, 10.0, 1.0])
    rise = WALL_H - CAM.mount_height
    for row in range(0, 64):
        expected = rise / float(UP[row])
        if expected < CAM.max_depth - RES:
            assert (label[0, row] == CEILING).all(), row
            assert torch.allclose(depth[0, 0, row], torch.full((128,), expected), rtol=1e-5), row
        elif expected > CAM.max_depth:
            assert (label[0, row] == VOID).all() and (depth[0, 0, row] == 0).all(), row
    assert (label[0, :20] == CEILING).all()


def test_nothing_hit_over_void_reads_zero():
    # An all-void grid (exterior): no ceiling above void, so upper rays hit nothing; the floor of void cells
    # is still a surface, of class void.
    semantic = np.full((400, 400), VOID, np.uint8)
    height = np.zeros((400, 400), np.float32)
    depth, label = render([Scene.from_grids(semantic, height, RES, wall_height=WALL_H)], [10.0, 10.0, -2.0])
    assert (depth[0, 0, :64] == 0).all() and (label[0, :64] == 0).all()
    assert (label == 0).all()
    assert torch.allclose(depth[0, 0, 127], torch.full((128,), CAM.mount_height / -float(UP[127])), rtol=1e-4)


def test_outside_the_grid_is_empty():
    # Camera on the east edge looking out: beyond the grid there is no floor, no ceiling, nothing.
    semantic, height = box_room(40)
    scene = Scene.from_grids(semantic, height, RES, wall_height=WALL_H)
    depth, label = render([scene], [40 * RES - 0.01, 1.0, 0.0])
    assert (depth == 0).all() and (label == 0).all()


# --------------------------------------------------------------------------------------------------- objects
ART = """
##########
#........#
#........#
#...C....#
#........#
##########
"""


def test_tall_cabinet_straight_ahead():
    # Camera 1.0 m west of a 1.5 m tall cabinet cell block: it fills the centre of the image.
    cells = 10  # each character is a 0.5 m square
    scene = grid_scene(ART, {"#": WALL_H, ".": 0.0, "C": 1.5}, {"#": WALL, ".": FLOOR, "C": CABINET}, cells)
    depth, label = render([scene], [0.75, 1.25, 0.0])  # the cabinet spans x in [2.0, 2.5), y in [1.0, 1.5)
    assert int(label[0, 64, 64]) == CABINET and int(label[0, 63, 64]) == CABINET
    assert abs(float(depth[0, 0, 64, 64]) - 1.25) <= RES
    # Rows rising more than 0.62 m over 1.25 m pass over the cabinet top, then meet the ceiling 3 m ahead,
    # before the back wall at 3.75 m.
    over = row_of(0.62 / 1.25) - 3
    assert int(label[0, over, 64]) == CEILING
    assert abs(float(depth[0, 0, over, 64]) - (WALL_H - CAM.mount_height) / float(UP[over])) < 1e-4


def test_one_sees_over_a_low_table():
    # A 0.75 m table from x = 1.5 to 2.0 m, a wall at x = 3.0 m, the camera at x = 1.0 m.
    semantic, height = box_room(120, wall_col=60)
    semantic[:, 30:40], height[:, 30:40] = TABLE, 0.75
    depth, label = render([Scene.from_grids(semantic, height, RES, wall_height=WALL_H)], [1.0, 3.0, 0.0])
    col = 64
    # Just below the horizon the ray passes 0.88 - 0.5 * 0.5/fy m high over the table: it sees the wall.
    assert int(label[0, 64, col]) == WALL and abs(float(depth[0, 0, 64, col]) - 2.0) <= RES
    # Row 70 drops 0.084 m per metre: 0.80 m high at the table's far edge, still over it.
    assert int(label[0, 70, col]) == WALL
    # Row 80 comes down onto the table top 0.611 m ahead: a top-surface hit, exact (not quantised).
    top = (CAM.mount_height - 0.75) / -float(UP[80])
    assert 0.5 < top < 1.0
    assert int(label[0, 80, col]) == TABLE and abs(float(depth[0, 0, 80, col]) - top) < 1e-4
    # Row 100 is already below the top at the front edge: the front face, 0.5 m ahead.
    assert int(label[0, 100, col]) == TABLE and abs(float(depth[0, 0, 100, col]) - 0.5) <= RES


def test_decoration_band_on_the_right_rows():
    semantic, height = box_room(200, wall_col=60)
    scene = Scene.from_grids(semantic, height, RES, wall_height=WALL_H)
    decor = np.where(semantic == WALL, PICTURE, 0).astype(np.uint8)
    bottom, top = np.full(semantic.shape, 1.0, np.float32), np.full(semantic.shape, 1.6, np.float32)
    scene = replace(scene, decor_class=decor, decor_bottom=bottom, decor_top=top)
    depth, label = render([scene], [1.0, 5.0, 0.0])
    rows = torch.arange(128)
    z = CAM.mount_height + UP * depth[0, 0, :, 64]  # hit height of each row of the centre column
    wall_rows = (label[0, :, 64] != FLOOR) & (label[0, :, 64] != CEILING)
    in_band = (z >= 1.0) & (z <= 1.6)
    assert in_band.sum() > 10
    assert (label[0, :, 64][wall_rows & in_band] == PICTURE).all()
    assert (label[0, :, 64][wall_rows & ~in_band] == WALL).all()
    # Analytically: band rows are those whose ray at 2.0 m is 0.12 to 0.72 m above the camera.
    rise = UP * 2.0
    analytic = (rise >= 1.0 - CAM.mount_height + 0.01) & (rise <= 1.6 - CAM.mount_height - 0.01)
    assert (label[0, rows[analytic], 64] == PICTURE).all()


# ------------------------------------------------------------------------------------------------ invariants
def test_quarter_turn_in_a_symmetric_room_gives_the_same_image():
    # A square room centred on the camera, at cell boundaries: rotating by 90 degrees maps it to itself.
    semantic, height = box_room(80)
    semantic[:4], semantic[-4:], semantic[:, :4], semantic[:, -4:] = WALL, WALL, WALL, WALL
    height[semantic == WALL] = WALL_H
    semantic[20:26, 30:50], height[20:26, 30:50] = TABLE, 0.75  # and one table on each side
    semantic[54:60, 30:50], height[54:60, 30:50] = TABLE, 0.75
    semantic[30:50, 20:26], height[30:50, 20:26] = TABLE, 0.75
    semantic[30:50, 54:60], height[30:50, 54:60] = TABLE, 0.75
    scene = Scene.from_grids(semantic, height, RES, wall_height=WALL_H)
    theta = 0.3
    depth, label = render([scene], [[2.0, 2.0, theta + k * math.pi / 2] for k in range(4)], scene_idx=[0] * 4)
    for k in range(1, 4):
        same = label[k] == label[0]
        assert same.float().mean() > 0.995
        assert (depth[k, 0][same] - depth[0, 0][same]).abs().max() <= RES


def test_batch_equals_each_env_alone_and_blocks_do_not_matter():
    small_sem, small_h = box_room(60, wall_col=45)
    big_sem, big_h = box_room(150, wall_col=100)
    big_sem[70:80, 50:70], big_h[70:80, 50:70] = CABINET, 0.9
    scenes = [Scene.from_grids(s, h, RES, wall_height=w) for s, h, w in
              ((small_sem, small_h, 2.5), (big_sem, big_h, 2.8))]
    poses = [[1.0, 1.5, 0.2], [2.0, 4.0, -0.1], [1.2, 2.5, 2.5], [4.0, 3.7, 3.0], [0.5, 0.5, 0.8]]
    idx = [0, 1, 0, 1, 1]
    batch = SceneTensors.stack(scenes)
    depth, label = render(batch, poses, idx, block_envs=2, backend="torch")
    whole_depth, whole_label = render(batch, poses, idx, block_envs=None, backend="torch")
    assert torch.equal(depth, whole_depth) and torch.equal(label, whole_label)
    for i, (p, s) in enumerate(zip(poses, idx, strict=True)):
        alone_depth, alone_label = render([scenes[s]], p)  # its own batch: no padding from the other scene
        assert torch.equal(depth[i], alone_depth[0]) and torch.equal(label[i], alone_label[0])


def test_smaller_batches_reuse_the_buffers_of_larger_ones():
    semantic, height = box_room(100, wall_col=70)
    semantic[40:50, 40:50], height[40:50, 40:50] = CABINET, 0.9
    batch = SceneTensors.stack([Scene.from_grids(semantic, height, RES, wall_height=WALL_H)])
    pose = torch.tensor([[1.0, 2.5, 0.1], [1.5, 1.0, 0.9], [0.6, 4.0, -0.7], [2.0, 2.0, 3.0]])
    idx = torch.zeros(4, dtype=torch.int64)
    caster = RayCaster(CAM, RES, block_envs=3, backend="torch")
    depth, label = caster(batch, idx, pose)
    part_depth, part_label = caster(batch, idx[1:3], pose[1:3])  # a partial reset renders a subset
    assert torch.equal(part_depth, depth[1:3]) and torch.equal(part_label, label[1:3])


def test_agrees_with_a_brute_force_marcher():
    rng = np.random.default_rng(0)
    semantic, height = box_room(120)
    semantic[[0, -1]], semantic[:, [0, -1]] = WALL, WALL
    for _ in range(12):  # random boxes of random classes and heights
        r, c = rng.integers(5, 100, 2)
        cls = int(rng.choice([CABINET, TABLE, CLASS_INDEX["bed"], CLASS_INDEX["shelving"]]))
        semantic[r : r + rng.integers(4, 20), c : c + rng.integers(4, 20)] = cls
    height = np.where(semantic == WALL, WALL_H, 0.0).astype(np.float32)
    for cls, h in ((CABINET, 0.9), (TABLE, 0.75), (CLASS_INDEX["bed"], 0.6), (CLASS_INDEX["shelving"], 1.8)):
        height[semantic == cls] = h
    poses = torch.tensor([[1.0, 1.0, 0.7], [3.0, 4.5, -1.5], [5.0, 2.0, 2.8], [2.2, 0.6, 1.57]])
    for x, y, _ in poses.tolist():  # clear the floor around each camera
        r, c = int(y / RES), int(x / RES)
        semantic[r - 4 : r + 5, c - 4 : c + 5], height[r - 4 : r + 5, c - 4 : c + 5] = FLOOR, 0.0
    decor = np.zeros_like(semantic)
    decor[0, 30:60] = PICTURE
    scene = replace(Scene.from_grids(semantic, height, RES, wall_height=WALL_H), decor_class=decor,
                    decor_bottom=np.full(semantic.shape, 1.0, np.float32),
                    decor_top=np.full(semantic.shape, 1.5, np.float32))
    batch = SceneTensors.stack([scene])
    camera = Camera(image_width=48, image_height=48)
    idx = torch.zeros(4, dtype=torch.int64)
    depth, label = RayCaster(camera, RES)(batch, idx, poses)
    ref_depth, ref_label = reference_render(batch, idx, poses, camera, step=RES / 5)
    depth, ref_depth = depth[:, 0], ref_depth[:, 0]
    assert (label == ref_label).float().mean() > 0.98
    assert ((depth > 0) == (ref_depth > 0)).float().mean() > 0.985
    both = (depth > 0) & (ref_depth > 0) & (label == ref_label)
    assert ((depth - ref_depth).abs()[both] <= RES).float().mean() > 0.99


def test_kernel_and_torch_backends_render_the_same_images():
    # The compiled column loop and the vectorised torch ops do the same float32 arithmetic: the same
    # depths and labels, bit for bit, on generated houses (furniture, decorations, ceilings, doorways).
    from sea_torchrl.sim.scenes import generate_house

    scenes = [generate_house(seed) for seed in (3, 4)]
    batch = SceneTensors.stack(scenes)
    gen = torch.Generator().manual_seed(0)
    idx = torch.randint(2, (48,), generator=gen)
    cells = torch.cat([torch.nonzero(batch.navigable[int(i)])[
        torch.randint(int(batch.navigable[int(i)].sum()), (1,), generator=gen)] for i in idx])
    pose = torch.cat([(cells.flip(-1).float() + 0.5) * batch.resolution,
                      (torch.rand(48, 1, generator=gen) * 2 - 1) * math.pi], 1)
    slow = RayCaster(CAM, batch.resolution, backend="torch")(batch, idx, pose)
    threads = torch.get_num_threads()
    try:
        for count in (1, 2):  # the kernel runs on torch's thread count, and leaves it as it was
            torch.set_num_threads(count)
            fast = RayCaster(CAM, batch.resolution, backend="kernel")(batch, idx, pose)
            assert torch.equal(fast[0], slow[0]) and torch.equal(fast[1], slow[1])
            assert torch.get_num_threads() == count
    finally:
        torch.set_num_threads(threads)
    assert {CEILING, WALL, FLOOR} <= set(fast[1].unique().tolist())  # the comparison covers all stages


def test_edits_in_place_are_seen():
    semantic, height = box_room(120)
    batch = SceneTensors.stack([Scene.from_grids(semantic, height, RES, wall_height=WALL_H)])
    caster = RayCaster(CAM, RES)
    pose, idx = torch.tensor([[1.0, 3.0, 0.0]]), torch.tensor([0])
    before = caster(batch, idx, pose)[1]
    assert int(before[0, 64, 64]) == VOID  # the floor straight ahead is out of range
    batch.semantic[:, :, 60:] = WALL
    batch.height[:, :, 60:] = WALL_H
    after_depth, after = caster(batch, idx, pose)
    assert int(after[0, 64, 64]) == WALL and abs(float(after_depth[0, 0, 64, 64]) - 2.0) <= RES


def test_writes_into_given_tensors():
    semantic, height = box_room(100, wall_col=60)
    batch = SceneTensors.stack([Scene.from_grids(semantic, height, RES, wall_height=WALL_H)])
    caster = RayCaster(CAM, RES)
    pose, idx = torch.tensor([[1.0, 2.0, 0.1], [1.5, 3.0, -0.4]]), torch.tensor([0, 0])
    out = (torch.full((2, 1, 128, 128), -1.0), torch.full((2, 128, 128), 255, dtype=torch.uint8))
    depth, label = caster(batch, idx, pose, out=out)
    assert depth is out[0] and label is out[1]
    expected = caster(batch, idx, pose)
    assert torch.equal(depth, expected[0]) and torch.equal(label, expected[1])


# ------------------------------------------------------------------------------------------------ validation
def test_bad_inputs_raise_clear_errors():
    semantic, height = box_room(40)
    batch = SceneTensors.stack([Scene.from_grids(semantic, height, RES, wall_height=WALL_H)])
    caster = RayCaster(CAM, RES)
    pose, idx = torch.tensor([[1.0, 1.0, 0.0]]), torch.tensor([0])
    with pytest.raises(TypeError, match="pose"):
        caster(batch, idx, pose.double())
    with pytest.raises(TypeError, match="scene_idx"):
        caster(batch, idx.int(), pose)
    with pytest.raises(ValueError, match=r"scene_idx must lie in \[0, 1\)"):
        caster(batch, torch.tensor([1]), pose)
    with pytest.raises(ValueError, match="resolution"):
        RayCaster(CAM, 0.1)(batch, idx, pose)
    with pytest.raises(ValueError, match="sample_step"):
        RayCaster(CAM, RES, sample_step=2 * RES)
    with pytest.raises(ValueError, match="block_envs"):
        RayCaster(CAM, RES, block_envs=0)
    with pytest.raises(ValueError, match="backend must be one of"):
        RayCaster(CAM, RES, backend="numpy")
    with pytest.raises(ValueError, match="out must be"):
        caster(batch, idx, pose, out=(torch.empty(1, 128, 128), torch.empty(1, 128, 128, dtype=torch.uint8)))
    low = SceneTensors.stack([Scene.from_grids(semantic, height, RES, wall_height=0.5)])
    with pytest.raises(ValueError, match="mount_height"):
        caster(low, idx, pose)


def test_packed_heights_keep_their_code_and_value():
    rel = torch.tensor([-0.88, 0.0, 1.62, 0.37, -math.inf])
    code = torch.tensor([2, 1, 129, 40, 0])
    packed = pack_height_code(rel, code)
    assert (packed.view(torch.int32) & 255).tolist() == code.tolist()
    assert torch.allclose(packed[:4], rel[:4], atol=1e-4) and packed[4] == -math.inf
