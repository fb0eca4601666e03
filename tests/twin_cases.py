"""Inputs for the bit-identity walk of :data:`sea_torchrl.twins.TWINS` (``tests/test_twins.py``).

``CASES[name](seed)`` returns ``(args, kwargs, outputs)`` for the twin called ``name``: a small random input
drawn from ``seed``, and ``outputs(result, args, kwargs)``, what to compare after the call (the return
value, and for in-place stages the arguments they mutate). Each twin's body is called on its own deep copy
of the input, so in-place stages see identical starting buffers.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from dataclasses import replace
from typing import Any

import torch


def returned(result: Any, args: tuple, kwargs: dict) -> Any:
    """Compare the return value only (the default for pure stages)."""
    return result


Case = Callable[[int], tuple[tuple, dict, Callable[[Any, tuple, dict], Any]]]

#: twin name -> case builder. Sections per subpackage, as in sea_torchrl/twins.py.
CASES: dict[str, Case] = {}
# --- sim


def _step_agents(seed: int):
    """One action per agent on random navigable grids: cell sizes, forward steps and turns by seed, some
    headings at +-pi (every 5th seed), some poses on cell borders (every 7th)."""
    g = torch.Generator().manual_seed(seed)
    p, h, w, n = 3, 60, 70, 64
    res = (0.05, 0.0375, 0.1, 0.025)[seed % 4]
    nav = torch.rand(p, h, w, generator=g) > 0.3
    pose = torch.rand(n, 3, generator=g) * torch.tensor([w * res, h * res, 2 * math.pi])
    pose[:, 2] -= math.pi
    if seed % 5 == 0:
        pose[:, 2] = torch.tensor([math.pi, -math.pi, math.pi - 1e-7, -math.pi + 1e-7] * (n // 4))
    if seed % 7 == 0:
        pose[:, :2] = torch.round(pose[:, :2] / res) * res
    action, scene = torch.randint(3, (n,), generator=g), torch.randint(p, (n,), generator=g)
    kwargs = {"forward_step": (0.25, 0.1, 0.3)[seed % 3], "turn_angle": math.radians((30, 10, 45)[seed % 3])}
    return (pose, action, nav, scene, res), kwargs, returned


def _render(seed: int):
    """Seven views in two walled rooms of other sizes and wall heights (padding in the batch): random boxes
    of furniture heights, a void patch, decorated wall bands; a 40 x 32 camera, blocks of 3 envs."""
    from sea_torchrl.camera import Camera  # noqa: PLC0415
    from sea_torchrl.categories import CLASS_INDEX, FLOOR, VOID, WALL  # noqa: PLC0415
    from sea_torchrl.sim.render import RayCaster  # noqa: PLC0415
    from sea_torchrl.sim.scene import Scene, SceneTensors  # noqa: PLC0415

    g = torch.Generator().manual_seed(seed)
    res, scenes = 0.05, []
    for (rows, cols), wall_height in (((80, 80), 2.5), ((110, 90), 2.9)):
        semantic = torch.full((rows, cols), FLOOR, dtype=torch.uint8)
        height = torch.zeros(rows, cols)
        for _ in range(8):  # boxes from knee to above the camera
            r = int(torch.randint(2, rows - 12, (1,), generator=g))
            c = int(torch.randint(2, cols - 12, (1,), generator=g))
            semantic[r : r + 10, c : c + 10] = int(torch.randint(3, 40, (1,), generator=g))
            height[r : r + 10, c : c + 10] = float(torch.rand(1, generator=g)) * 2.0
        semantic[rows // 2 : rows // 2 + 6, :8] = VOID
        semantic[[0, -1]], semantic[:, [0, -1]] = WALL, WALL
        height[semantic == WALL] = wall_height
        decor = torch.zeros_like(semantic)
        decor[0, 10:40], decor[:, -1][20:50] = CLASS_INDEX["picture"], CLASS_INDEX["window"]
        scene = Scene.from_grids(semantic.numpy(), height.numpy(), res, wall_height=wall_height)
        scenes.append(replace(scene, decor_class=decor.numpy(),
                              decor_bottom=torch.full((rows, cols), 0.8).numpy(),
                              decor_top=torch.full((rows, cols), 1.6).numpy()))
    batch, n = SceneTensors.stack(scenes), 7
    idx = torch.randint(2, (n,), generator=g)
    pose = torch.rand(n, 3, generator=g) * torch.tensor([3.5, 3.5, 2 * math.pi])
    pose += torch.tensor([0.2, 0.2, -math.pi])
    caster = RayCaster(Camera(image_width=40, image_height=32), res, block_envs=3)
    depth, semantic = torch.empty(n, 32, 40), torch.empty(n, 32, 40, dtype=torch.uint8)
    tables, grids = caster._tables_for(torch.device("cpu")), caster._grids_for(batch)
    args = (caster, tables, grids, batch, idx, pose, depth, semantic)
    return args, {}, lambda result, args, kwargs: args[-2:]


def _corrupt_labels(seed: int):
    """The label-noise draws on odd-sized frames (both image edges, a partial last tile): region misreads
    (off every 4th seed), confusions (off every 3rd), the bleed from each frame's side (all four over four
    seeds) at a threshold of 77, 256 (every pixel), 1, 255 or 0 (none) by seed."""
    from sea_torchrl.categories import NUM_CLASSES  # noqa: PLC0415
    from sea_torchrl.sim import _uniform_noise as seg  # noqa: PLC0415

    g = torch.Generator().manual_seed(seed)
    n, h, w, size = 3, 21, 37, 5
    semantic = torch.randint(0, NUM_CLASSES, (n, h, w), generator=g, dtype=torch.uint8)
    semantic[:, 4:9, 10:20] = 0  # void stays void under misreads
    regions = None if seed % 4 == 3 else seg._draw_regions(semantic, 0.5, size, g)
    confusion = None if seed % 3 == 2 else seg._draw_confusion(n, 0.6, g, semantic.device)
    threshold = (77, 256, 1, 255, 0)[seed % 5]
    coins = None if threshold == 256 else torch.randint(0, 256, (n, h, w), generator=g, dtype=torch.uint8)
    sides = (seed + torch.arange(n)) % 4
    return (semantic, regions, confusion, (sides, coins, threshold), size), {}, returned


def _random_words(seed: int):
    """Words from a CPU generator at another place of its engine by seed: fresh, mid-block (odd and even
    places), about to twist, a block just begun; counts within, on and across block boundaries."""
    before, count = ((0, 313), (311, 1249), (624, 1), (1247, 625), (1, 5), (625, 1000))[seed % 6]
    g = torch.Generator().manual_seed(seed)
    torch.empty(before, dtype=torch.int32).random_(generator=g)  # one engine output per int32
    return (count, g), {}, lambda result, args, kwargs: (result, args[1].get_state())


def _viewpoint_noise(seed: int):
    """Viewpoint noise on odd-sized frames (21 x 37: partial blobs at both edges) of tilted planes with
    steps, holes (no reading) and far readings, random labels with a void patch, random frame keys; by seed
    misreads (off every 4th), blob size 5, 16 or 1, the bleed threshold 77, 256, 1 or 0, missing pixels
    (off every 3rd), depth noise (off every 5th) with or without a range cut, the persistent world field
    off, at 0.7 or alone (patches of 0.25, 0.1 or 0.4 m, poses about the origin: at 0.1 m a frame's box of
    patches holds more than its 777 pixels, so the kernel takes its one-entry-per-pixel table)."""
    from sea_torchrl.camera import Camera  # noqa: PLC0415
    from sea_torchrl.categories import NUM_CLASSES  # noqa: PLC0415
    from sea_torchrl.sim._viewpoint_noise import world_frames  # noqa: PLC0415
    from sea_torchrl.sim.segmentation import SegmentationNoise  # noqa: PLC0415

    g = torch.Generator().manual_seed(seed)
    n, h, w = 4, 21, 37
    camera = Camera(image_width=w, image_height=h, hfov_deg=(79.0, 60.0, 100.0)[seed % 3])
    rows, cols = torch.arange(h, dtype=torch.float32)[:, None], torch.arange(w, dtype=torch.float32)
    tilt = torch.rand(n, 3, generator=g) * torch.tensor([3.0, 0.1, 0.1]) + torch.tensor([0.5, -0.05, 0.0])
    depth = tilt[:, :1, None] + tilt[:, 1:2, None] * cols + tilt[:, 2:, None] * rows  # (n, h, w)
    depth[:, :, w // 2 :] += 1.0  # a step: a depth edge
    depth[torch.rand(n, h, w, generator=g) < 0.05] = 0.0
    depth[:, :3, :5] = 6.0  # past the range cut
    semantic = torch.randint(0, NUM_CLASSES, (n, h // 3, w // 3 + 1), generator=g, dtype=torch.uint8)
    semantic = semantic.repeat_interleave(3, 1).repeat_interleave(3, 2)[:, :h, :w].contiguous()
    semantic[:, 5:9, 10:20] = 0
    keys = torch.randint(-(2**62), 2**62, (n,), generator=g) * 2 + 1
    misread = (0.0, 0.0, 0.0) if seed % 4 == 3 else (0.15, 0.6, 0.7)
    noise = SegmentationNoise(misread_near=misread[0], misread_far=misread[1], misread_grazing=misread[2],
                              blob_size=(5, 16, 1)[seed % 3], boundary_prob=(0.3, 1.0, 0.002, 0.0)[seed % 4],
                              missing_prob=0.0 if seed % 3 == 2 else 0.1,
                              depth_noise_far=0.0 if seed % 5 == 4 else 0.05,
                              persistence=(0.0, 0.7, 1.0)[seed % 3], patch_size=(0.25, 0.1, 0.4)[seed % 3])
    knobs = noise.viewpoint_knobs(max_depth=(None, 5.0)[seed % 2])
    # Poses around the origin (negative world patches too), headings anywhere.
    pose = (torch.rand(n, 3, generator=g) - 0.5) * torch.tensor([6.0, 6.0, 12.0])
    world = world_frames(torch.randint(-(2**62), 2**62, (n,), generator=g), pose)
    return (depth[:, None], semantic, camera, keys, knobs, world), {}, returned


CASES["sim.viewpoint_noise"] = _viewpoint_noise
CASES["sim.step_agents"] = _step_agents
CASES["sim.render"] = _render
CASES["sim.corrupt_labels"] = _corrupt_labels
CASES["sim.random_words"] = _random_words
# --- mapping
@functools.cache
def _house_frames():
    """30 noisy frames (default depth and label noise) of 6 agents at 5 poses each in generated houses, with
    the ground truth of each agent's scene: (depth, semantic, pose, scene semantic, scene size)."""
    from sea_torchrl.sim.env import IndoorExplorationEnv  # noqa: PLC0415
    from sea_torchrl.sim.scenes import load_split  # noqa: PLC0415

    env = IndoorExplorationEnv(load_split("train", 2), num_envs=6, seed=3)
    td, gen, frames = env.reset(), torch.Generator().manual_seed(0), []
    for _ in range(5):
        td = env.step(td.set("action", torch.randint(3, (6,), generator=gen)))["next"]
        frames.append(td.select("depth", "semantic", "pose").clone())
    frames, scene = torch.cat(frames), env.scene_idx.repeat(5)
    truth, size = env.scenes.semantic[scene], env.scenes.size[scene]
    return frames["depth"], frames["semantic"], frames["pose"], truth, size


def _mapping_frames(seed: int, steps_back: int = 0):
    """House frames by seed: one env (seed 0 mod 3), all 30, or 7 of them with a few pixels' depth made
    negative, NaN or beyond range; map origins 1.5 m south-west of the agents (windows cross every border of
    a 6 m map). ``steps_back``: the same agents' frames that many steps earlier (cyclically)."""
    from sea_torchrl.camera import Camera  # noqa: PLC0415

    depth, semantic, pose, truth, size = _house_frames()
    envs = (torch.arange(1), torch.arange(30), torch.arange(30)[seed % 5 :: 4])[seed % 3]
    envs = (envs - 6 * steps_back) % 30  # 6 agents per step
    depth, semantic, pose = depth[envs].clone(), semantic[envs], pose[envs]
    if seed % 3 == 2:
        g = torch.Generator().manual_seed(seed)
        odd = torch.rand(depth.shape, generator=g)
        depth[odd < 0.01], depth[odd > 0.99], depth[(odd > 0.5) & (odd < 0.51)] = -1.0, math.nan, 9.0
    res = 0.0375
    origin = torch.floor(pose[:, :2] / res - 40) * res
    return depth, semantic, pose, Camera(), res, origin, truth[envs], size[envs]


def _project_frame(seed: int):
    """House frames without the cells' view quality, with it at a near range of 1 m, or at 0.3 m (seed 2:
    the frames with negative, NaN and out-of-range depths)."""
    from sea_torchrl.mapping import HeightBands  # noqa: PLC0415

    depth, semantic, pose, camera, res, origin, _, _ = _mapping_frames(seed)
    near_range = (None, 1.0, 0.3)[seed % 3]
    return (depth, semantic[:, None], pose, camera, res, origin, HeightBands(), near_range), {}, returned


def _fuse_inputs(seed: int):
    """A projected frame and the maps it goes into: random labelled 160-cell maps (windows across the border),
    fused by votes with random evidence (saturated counts and weights included) on seed 0 and last-wins on
    seed 2, or on seed 1 zero 1280-cell maps centred on 4 agents (every window on its map), by best view."""
    from sea_torchrl.mapping import ViewEvidence, project_frame  # noqa: PLC0415

    depth, semantic, pose, camera, res, origin, _, _ = _mapping_frames(seed)
    f, fusion = 160, ("votes", "best_view", "last")[seed % 3]
    if seed % 3 == 1:
        depth, semantic, pose, f = depth[::8], semantic[::8], pose[::8], 1280
        origin = torch.floor(pose[:, :2] / res - f // 2) * res
    near_range = None if fusion == "last" else 1.0
    frame = project_frame(depth, semantic, pose, camera, res, origin, backend="torch", near_range=near_range)
    g, n = torch.Generator().manual_seed(seed), depth.shape[0]
    maps = (torch.randint(0, 41, (n, f, f), generator=g, dtype=torch.uint8),
            torch.rand(n, f, f, generator=g) < 0.2, torch.rand(n, f, f, generator=g) < 0.4)
    if f == 1280:
        maps = tuple(torch.zeros_like(m) for m in maps)
    evidence = None
    if fusion != "last":
        views, score, runner, runner_score = (
            torch.randint(low, high, (n, f, f), generator=g, dtype=torch.uint8)
            for low, high in ((250, 256), (0, 256), (0, 41), (0, 256))
        )
        runners = () if fusion == "best_view" else (runner, runner_score.minimum(score))
        evidence = ViewEvidence.from_maps(views, score, *runners)
        if f == 1280:
            evidence.data.zero_()
    return (*maps, frame, evidence), {}, lambda result, args, kwargs: (result, args[:3], args[4])


def _coverage_deltas(seed: int):
    """The cells one fusion wrote into maps that already hold two earlier frames, counted against the scenes'
    ground truth in the maps' frame (some cells listed twice, windows across the border)."""
    from sea_torchrl.mapping import fuse_window, ground_truth_in_map_frame, project_frame  # noqa: PLC0415

    *_, camera, res, origin, truth, size = _mapping_frames(seed)
    n, f = origin.shape[0], 160
    maps = [torch.zeros(n, f, f, dtype=dtype) for dtype in (torch.uint8, torch.bool, torch.bool)]
    for steps_back in (2, 1, 0):
        depth, semantic, pose, *_ = _mapping_frames(seed, steps_back)
        frame = project_frame(depth, semantic, pose, camera, res, origin, backend="torch")
        fused = fuse_window(*maps, frame, backend="torch")
    truth = ground_truth_in_map_frame(truth, origin, res, f, sizes=size)
    scratch = torch.empty(n * frame.size**2, dtype=torch.int32)
    return (fused, truth, frame.corner, frame.size, scratch), {}, returned


def _mark_near_floor(seed: int):
    """Some envs into some of 40 maps in another order, agents 0.5 m from the maps' south-west corner (some
    samples fall off the map)."""
    from sea_torchrl.mapping import blind_floor_distance  # noqa: PLC0415

    depth, _, pose, camera, res, _, _, _ = _mapping_frames(1)
    envs = torch.arange(30).flip(0)[seed % 3 :: 3]
    origin = torch.floor(pose[envs, :2] / res - 13) * res
    explored = torch.rand(40, 64, 64, generator=torch.Generator().manual_seed(seed + 2)) < 0.1
    args = (explored, depth[envs], pose[envs], camera, res, origin, blind_floor_distance(camera), envs)
    return args, {}, lambda result, args, kwargs: args[0]


def _crop_at(seed: int):
    """Crops of 10 x 10 (or 1 x 37, a whole row) that lie on uint8 or bool grids, corners on every edge."""
    g = torch.Generator().manual_seed(seed)
    full = (torch.rand(3, 40, 50, generator=g) * 40).to((torch.uint8, torch.bool)[seed % 2])
    size = ((10, 10), (1, 37))[seed // 2 % 2]
    corner = torch.tensor([[0, 0], [40 - size[0], 50 - size[1]], [12, 7]])
    return (full, corner, size), {}, returned


CASES["mapping.project_frame"] = _project_frame
CASES["mapping.fuse_window"] = _fuse_inputs
CASES["mapping.coverage_deltas"] = _coverage_deltas
CASES["mapping.mark_near_floor"] = _mark_near_floor
CASES["mapping.crop_at"] = _crop_at
# --- planning


def _fmm_sweeps(seed: int):
    """A sweep job of ``fmm_distance``: a warm subset of 17 indoor maps (two chunks of maps at 2 threads),
    random grids swept whole with a sweep cap, or a thin odd-shaped batch with a tolerance."""
    from sea_torchrl.benchmarks.fmm import add_obstacles, indoor_maps  # noqa: PLC0415
    from sea_torchrl.planning.fmm import fmm_distance, sweep_job  # noqa: PLC0415

    g = torch.Generator().manual_seed(seed)
    init, bbox, max_sweeps, tol = None, True, None, 0.0
    if seed % 3 == 0:
        free, goal = indoor_maps(17, size=48, goal_distance=16.0, seed=seed)
        init = fmm_distance(free, goal, backend="torch")
        free = add_obstacles(free, goal, cells=6, maps=9, seed=seed + 1)
    else:
        shape = (9, 21, 17) if seed % 3 == 1 else (9, 5, 23)
        free = torch.rand(shape, generator=g) > 0.3
        goal = torch.zeros(shape, dtype=torch.bool)
        rows, cols = torch.randint(shape[1], (9,), generator=g), torch.randint(shape[2], (9,), generator=g)
        goal[torch.arange(9), rows, cols] = True
        bbox, max_sweeps, tol = (False, 3, 0.0) if seed % 3 == 1 else (True, None, 0.05)
    _, job = sweep_job(free, goal, init, bbox)
    return (job, max_sweeps, tol), {}, lambda result, args, kwargs: args[0].field


def _or_window(seed: int):
    g = torch.Generator().manual_seed(seed)
    src = torch.rand(6, 9, 11, generator=g) < 0.3
    offset = torch.randint(-8, 10, (6, 2), generator=g)
    dst = torch.rand(6, 7, 6, generator=g) < 0.2
    return (dst, src, offset), {}, lambda result, args, kwargs: args[0]


def _stamp_new_obstacles(seed: int):
    """Windows inflated by a disk of 2 cells that gain a few raw cells (the scatter), or many (seed 1: the
    torch body's dense pass), some of them fresh (their raw cells replaced)."""
    from sea_torchrl.planning.dilate import dilate_disk, disk_offsets  # noqa: PLC0415

    g = torch.Generator().manual_seed(seed)
    n, size, radius = 6, 40, 2
    raw = torch.rand(n, size, size, generator=g) < 0.02
    now = raw | (torch.rand(n, size, size, generator=g) < (0.002, 0.05, 0.01)[seed % 3])
    fresh = torch.rand(n, generator=g) < 0.3
    now[fresh] = torch.rand(int(fresh.sum()), size, size, generator=g) < 0.03  # raw may lose cells there
    collision = now & (torch.rand(n, size, size, generator=g) < 0.3)
    free = ~dilate_disk(raw, radius)
    args = (now & ~collision, collision, raw, free, fresh, disk_offsets(radius), radius)
    return args, {}, lambda result, args, kwargs: (args[2], args[3])


def _pending_changes(seed: int):
    g = torch.Generator().manual_seed(seed)
    plan_free = torch.rand(6, 40, 40, generator=g) < 0.9
    free = plan_free & (torch.rand(6, 40, 40, generator=g) < 0.99)
    free[2] = plan_free[2]  # a map without pending change
    field = torch.rand(6, 40, 40, generator=g) * 50
    field[torch.rand(6, 40, 40, generator=g) < 0.1] = math.inf
    return (plan_free, free, field), {}, returned


def _lowest_reachable(seed: int):
    """Waypoint searches on random inflated maps, agents near or past the border, escape radius 0, 2 or 3.5
    cells by seed."""
    from sea_torchrl.planning.dilate import dilate_disk  # noqa: PLC0415
    from sea_torchrl.planning.fmm import fmm_distance  # noqa: PLC0415
    from sea_torchrl.planning.waypoints import waypoint_candidates, waypoint_offsets  # noqa: PLC0415

    g = torch.Generator().manual_seed(seed)
    n, m = 32, 40
    obstacle = torch.rand(n, m, m, generator=g) < 0.03
    free = ~dilate_disk(obstacle, 1)
    goal = torch.zeros_like(free)
    goal[torch.arange(n), torch.randint(m, (n,), generator=g), torch.randint(m, (n,), generator=g)] = True
    field = fmm_distance(free, goal, backend="torch")
    pos = torch.rand(n, 2, generator=g) * (m + 6) - 3
    cand, t = waypoint_candidates(pos, waypoint_offsets(4.0))
    return (field, free, obstacle, pos, cand, t, (0.0, 2.0, 3.5)[seed % 3]), {}, returned


CASES["planning.fmm_sweeps"] = _fmm_sweeps
CASES["planning.or_window"] = _or_window
CASES["planning.stamp_new_obstacles"] = _stamp_new_obstacles
CASES["planning.pending_changes"] = _pending_changes
CASES["planning.lowest_reachable"] = _lowest_reachable
