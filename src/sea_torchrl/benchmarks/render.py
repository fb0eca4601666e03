"""Ray caster speed: batched :class:`~sea_torchrl.sim.render.RayCaster` renders vs naive references.

Three references run in the same call: the same images from the caster's vectorised torch ops (what the
compiled CPU kernel buys; on CUDA both columns are the torch ops), the caster looped over the envs one at
a time (what batching buys), and :func:`reference_render`, a brute-force per-pixel 3-D ray marcher (what
the column algorithm buys). A second table times the label noise, kernel against torch ops. Scenes come
from the procedural house generator.
"""

from __future__ import annotations

import math
import time

import numpy as np
import torch

from sea_torchrl.camera import Camera, pixel_ray_slopes
from sea_torchrl.categories import CEILING
from sea_torchrl.sim.render import RayCaster
from sea_torchrl.sim.scene import Scene, SceneTensors
from sea_torchrl.sim.segmentation import SegmentationNoise, corrupt_observation


def reference_render(
    scenes: SceneTensors, scene_idx: torch.Tensor, pose: torch.Tensor, camera: Camera, step: float
) -> tuple[torch.Tensor, torch.Tensor]:
    """Brute-force renderer: every pixel's 3-D ray marched in forward steps of ``step`` metres, one env at a
    time. Slow and memory hungry (``h * w * max_depth / step`` points per env); an oracle for small images.

    A point hits when it lies inside a cell's column (below its height; floors are columns of height 0) or
    above the ceiling of an interior cell; out-of-grid points are empty. Depth is the forward distance of the
    first hitting point, so it errs by up to ``step`` (always long).

    Args:
        scenes: the scene batch.
        scene_idx: (N,) int64 scene of each env.
        pose: (N, 3) float32 ``x, y`` metres, ``theta`` radians.
        camera: the camera.
        step: forward marching step, metres.

    Returns:
        depth (N, 1, h, w) float32 metres (0 = no hit) and semantic (N, h, w) uint8, like ``RayCaster``.

    Examples:
        >>> from sea_torchrl.categories import FLOOR, WALL
        >>> sem = np.full((40, 40), FLOOR, np.uint8); sem[:, 30:] = WALL
        >>> scene = Scene.from_grids(sem, np.where(sem == WALL, 2.5, 0.0).astype(np.float32), resolution=0.1)
        >>> depth, semantic = reference_render(SceneTensors.stack([scene]), torch.tensor([0]),
        ...     torch.tensor([[1.0, 2.0, 0.0]]), Camera(image_width=8, image_height=8), step=0.01)
        >>> round(float(depth[0, 0, 4, 4]), 2), int(semantic[0, 4, 4])  # the wall face at x = 3 m
        (2.0, 1)
    """
    left, up = pixel_ray_slopes(camera)
    forward = (torch.arange(int(camera.max_depth / step)) + 0.5) * step  # (m,)
    res = scenes.resolution
    depths, labels = [], []
    for i in range(pose.shape[0]):
        x, y, theta = (float(v) for v in pose[i])
        p = int(scene_idx[i])
        rows, cols = (int(v) for v in scenes.size[p])
        heading = torch.tensor([math.cos(theta), math.sin(theta)])
        lateral = torch.tensor([-math.sin(theta), math.cos(theta)])
        direction = heading + left[:, None] * lateral  # (w, 2) per unit forward distance
        px = x + forward * direction[:, None, 0:1]  # (w, 1, m)
        py = y + forward * direction[:, None, 1:2]
        pz = camera.mount_height + forward * up[None, :, None]  # (1, h, m)
        col, row = torch.floor(px / res).long(), torch.floor(py / res).long()
        inside = (col >= 0) & (col < cols) & (row >= 0) & (row < rows)
        r, c = row.clamp(0, rows - 1), col.clamp(0, cols - 1)
        top = torch.where(inside, scenes.height[p, r, c], -math.inf)
        cls = torch.where(inside, scenes.semantic[p, r, c].long(), 0)
        solid = pz < top  # (w, h, m)
        ceiling = (pz >= float(scenes.wall_height[p])) & (cls != 0)
        hit = solid | ceiling
        seen = hit.any(-1)
        first = hit.to(torch.uint8).argmax(-1, keepdim=True)  # (w, h, 1)
        depth = torch.where(seen, forward[first[..., 0]], 0.0)
        z = camera.mount_height + depth * up[None, :]
        # The first hitting point's class, cell and kind, per pixel.
        label, decor, hr, hc, up_hit, solid_hit = (
            t.expand_as(solid).gather(-1, first)[..., 0]
            for t in (cls, scenes.decor_class[p, r, c].long(), r, c, ceiling, solid)
        )
        band = (decor > 0) & (z >= scenes.decor_bottom[p, hr, hc]) & (z <= scenes.decor_top[p, hr, hc])
        label = torch.where(band, decor, label)
        label = torch.where(up_hit & ~solid_hit, CEILING, label)
        label = torch.where(seen, label, 0)
        depths.append(depth.T)
        labels.append(label.T.to(torch.uint8))
    return torch.stack(depths)[:, None].contiguous(), torch.stack(labels).contiguous()


def _scenes_and_poses(num_scenes: int, n: int, seed: int) -> tuple[list[Scene], torch.Tensor, torch.Tensor]:
    """Generated houses and ``n`` random navigable poses in them."""
    from sea_torchrl.sim.scenes import generate_house

    scenes = [generate_house(seed + i) for i in range(num_scenes)]
    rng = np.random.default_rng(seed)
    scene_idx = rng.integers(0, num_scenes, n)
    poses = []
    for i in scene_idx:
        free = np.argwhere(scenes[i].navigable)
        r, c = free[rng.integers(len(free))]
        res = scenes[i].resolution
        poses.append(((c + 0.5) * res, (r + 0.5) * res, rng.uniform(-math.pi, math.pi)))
    return scenes, torch.tensor(scene_idx), torch.tensor(poses, dtype=torch.float32)


def _seconds(fn, device: torch.device, min_time: float = 1.4, rounds: int = 7) -> float:
    """Best mean seconds per call of ``fn`` over ``rounds`` rounds of at least ``min_time`` / ``rounds``."""
    fn()
    if device.type == "cuda":
        torch.cuda.synchronize(device)
    best = math.inf
    for _ in range(rounds):
        calls, start = 0, time.perf_counter()
        while True:
            fn()
            calls += 1
            if device.type == "cuda":
                torch.cuda.synchronize(device)
            elapsed = time.perf_counter() - start
            if elapsed >= min_time / rounds:
                break
        best = min(best, elapsed / calls)
    return best


def run(device: str = "cpu") -> str:
    """Markdown table: ms per batched render and frames/s at N = 1, 16, 64, 256 (128x128 images, the paper's
    0.0375 m cells, 8 generated houses), and the speed-up over the per-env loop and the per-pixel marcher.

    Examples:
        >>> callable(run)  # a full run takes about a minute on two CPU cores
        True
    """
    dev = torch.device(device)
    camera = Camera()
    scenes, scene_idx, pose = _scenes_and_poses(num_scenes=8, n=256, seed=0)
    batch = SceneTensors.stack(scenes, dev)
    caster = RayCaster(camera, batch.resolution, device=dev)
    torch_ops = RayCaster(camera, batch.resolution, device=dev, backend="torch")
    scene_idx, pose = scene_idx.to(dev), pose.to(dev)
    # The marcher is far slower: time it on two frames on the CPU and compare per frame.
    cpu_batch = batch.to("cpu")
    ref_frames = 2
    ref = _seconds(lambda: reference_render(cpu_batch, scene_idx[:ref_frames].cpu(), pose[:ref_frames].cpu(),
                                            camera, batch.resolution / 4), torch.device("cpu"), rounds=1)
    ref_per_frame = ref / ref_frames
    rows = [
        f"RayCaster, {camera.image_width}x{camera.image_height} images, {batch.resolution} m cells, "
        f"{caster.num_samples} samples per column, device={device}, torch threads={torch.get_num_threads()}",
        "",
        "| N | ms / render | frames/s | torch ops ms | vs torch ops | per-env loop ms | batched / loop "
        "| batched / per-pixel marcher |",
        "|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for n in (1, 16, 64, 256):
        idx, p = scene_idx[:n], pose[:n]
        batched = _seconds(lambda idx=idx, p=p: caster(batch, idx, p), dev)
        ops = _seconds(lambda idx=idx, p=p: torch_ops(batch, idx, p), dev)
        loop = _seconds(lambda idx=idx, p=p, n=n: [caster(batch, idx[i : i + 1], p[i : i + 1])
                                                   for i in range(n)], dev)
        rows.append(
            f"| {n} | {batched * 1e3:.2f} | {n / batched:.0f} | {ops * 1e3:.2f} | {ops / batched:.1f}x | "
            f"{loop * 1e3:.2f} | {loop / batched:.1f}x | {ref_per_frame * n / batched:.0f}x |"
        )
    rows.append("")
    rows.append(f"Per-pixel marcher (forward step {batch.resolution / 4} m): {ref_per_frame * 1e3:.0f} ms "
                "per frame.")
    rows += ["", "Label noise (corrupt_observation, default SegmentationNoise) on the same frames:", "",
             "| N | ms | torch ops ms | vs torch ops |", "|---:|---:|---:|---:|"]
    noise, gen = SegmentationNoise(), torch.Generator(device=dev).manual_seed(0)
    for n in (16, 64, 256):
        frame = caster(batch, scene_idx[:n], pose[:n])
        keys = {"camera": camera, "episode_seed": torch.arange(n, device=dev),  # the viewpoint model's keys
                "step": torch.zeros(n, dtype=torch.long, device=dev), "pose": pose[:n]}
        fast, ops = (_seconds(lambda f=frame, b=b, k=keys: corrupt_observation(*f, noise, gen, backend=b,
                                                                               **k), dev)
                     for b in ("auto", "torch"))
        rows.append(f"| {n} | {fast * 1e3:.2f} | {ops * 1e3:.2f} | {ops / fast:.1f}x |")
    return "\n".join(rows)


__all__ = ["reference_render", "run"]
