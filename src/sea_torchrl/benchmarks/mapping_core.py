"""Speed of the mapping core (project, fuse, crop) against naive versions, measured in the same run.

The frames are analytic: each env stands in its own box room (walls, floor, ceiling) at a random pose, so the
points have the spatial coherence of real frames (neighbouring pixels land in neighbouring cells), which
random depth would not have. Sizes are the paper's: 128 x 128 depth, 5 m range, 3.75 cm cells, a 1280-cell
full map and a 128-cell local map.

Naive versions, each the obvious alternative a reader might write:

- project: :func:`~sea_torchrl.mapping.projection.depth_to_camera_points`, then
  :func:`~sea_torchrl.mapping.projection.camera_to_world`, then cells and an int64 (height, class) key per
  pixel, scattered into int64 windows and decoded into dense labels, obstacle and explored windows.
- fuse: a whole-map update: the window pasted into full-size maps, then ``torch.where`` over the full maps.
- crop: a Python loop over envs, copying each crop's part on the map into a zero crop.

Examples:
    >>> table = run(sizes=(2,), repeats=1, map_size=400, warm_up_s=0.0)
    >>> table.splitlines()[0].split(" | ")[:4], len(table.splitlines())
    (['| N', 'project_frame ms', 'naive ms', 'ratio'], 3)
"""

from __future__ import annotations

import math
import statistics
import time
from collections.abc import Callable

import torch

from sea_torchrl import mapping
from sea_torchrl.camera import Camera, pixel_ray_slopes
from sea_torchrl.categories import CEILING, FLOOR, WALL

#: Paper sizes: full map 1280 cells = 48 m, so 3.75 cm cells; local map 128 cells.
RESOLUTION = 0.0375
FULL_MAP = 1280
LOCAL_MAP = 128
#: Box rooms of the benchmark frames: 8 x 6 m, 2.7 m high (the wall height of categories.CLASS_HEIGHT).
ROOM = (8.0, 6.0, 2.7)


def room_frames(
    n: int, camera: Camera, generator: torch.Generator, device: str = "cpu"
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Depth and semantic frames of ``n`` agents, each in a box room ``ROOM`` with its corner at world (0, 0).

    Args:
        n: envs.
        camera: intrinsics and range; surfaces beyond ``max_depth`` read 0.
        generator: draws the poses (inside the room, 0.5 m from the walls, any heading).
        device: where the tensors live.

    Returns:
        depth (n, 1, h, w) float32 metres, semantic (n, h, w) uint8, pose (n, 3) float32.
    """
    width, depth_y, height = ROOM
    u = torch.rand(n, 3, generator=generator)
    x, y, theta = 0.5 + u[:, 0] * (width - 1.0), 0.5 + u[:, 1] * (depth_y - 1.0), u[:, 2] * 2 * math.pi
    pose = torch.stack((x, y, theta), 1)
    left, up = pixel_ray_slopes(camera)
    cos, sin = torch.cos(pose[:, 2:3]), torch.sin(pose[:, 2:3])
    dx, dy = cos - sin * left, sin + cos * left  # (n, w): horizontal step per metre of forward depth
    big = torch.tensor(1e9)
    to_x = torch.where(dx > 0, (width - pose[:, 0:1]) / dx, torch.where(dx < 0, -pose[:, 0:1] / dx, big))
    to_y = torch.where(dy > 0, (depth_y - pose[:, 1:2]) / dy, torch.where(dy < 0, -pose[:, 1:2] / dy, big))
    wall = torch.minimum(to_x, to_y)[:, None, :]  # (n, 1, w) forward depth of the wall hit
    up = up[None, :, None]
    floor_hit = camera.mount_height / -up.clamp(max=-1e-9)
    plane = torch.where(up < 0, floor_hit, (height - camera.mount_height) / up)  # floor or ceiling
    plane_class = torch.where(up < 0, FLOOR, CEILING)
    hit_wall = wall <= plane
    depth = torch.where(hit_wall, wall, plane)
    semantic = torch.where(hit_wall, WALL, plane_class.expand_as(depth)).to(torch.uint8)
    depth = torch.where(depth <= camera.max_depth, depth, 0.0)
    return depth[:, None].to(device), semantic.to(device), pose.to(device)


def naive_project(
    depth: torch.Tensor, semantic: torch.Tensor, pose: torch.Tensor, camera: Camera, resolution: float,
    origin: torch.Tensor, bands: mapping.HeightBands,
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """The textbook way: the whole cloud in the world frame, cells, an int64 (height, class) key per point.

    Returns:
        labels (N, S, S) uint8, obstacle (N, S, S) bool, explored (N, S, S) bool, as :func:`project_frame`.
    """
    n = depth.shape[0]
    size = mapping.window_size(camera, resolution)
    world = mapping.camera_to_world(mapping.depth_to_camera_points(depth, camera), pose, camera)  # (N, P, 3)
    cells = torch.floor((world[..., :2] - origin[:, None]) / resolution).long().flip(-1)  # (N, P, 2) row, col
    agent = torch.floor((pose[:, :2] - origin) / resolution).long().flip(-1)
    local = cells - agent[:, None] + size // 2
    z = world[..., 2]
    d = depth.reshape(n, -1)
    inside = ((local >= 0) & (local < size)).all(-1)
    keep = (d > 0) & (d <= camera.max_depth) & (z < bands.obstacle_high) & inside
    key = ((z + 100.0) * 1e4).long() * 64 + semantic.reshape(n, -1).long()  # 0.1 mm levels, then class
    flat = torch.where(keep, local[..., 0] * size + local[..., 1], 0)
    top = torch.zeros(n, size * size, dtype=torch.int64).scatter_reduce_(1, flat, key * keep, reduce="amax")
    obstacle = torch.zeros(n, size * size, dtype=torch.bool)
    obstacle.scatter_reduce_(1, flat, keep & (z >= bands.obstacle_low), reduce="amax")
    shape = (n, size, size)
    return (top % 64).to(torch.uint8).view(shape), obstacle.view(shape), (top > 0).view(shape)


def naive_fuse(
    labels: torch.Tensor, obstacle: torch.Tensor, explored: torch.Tensor, frame: mapping.FrameProjection
) -> None:
    """Whole-map fusion: paste the window into full-size maps, then ``torch.where`` over every cell."""
    n, height, width = labels.shape
    size = frame.size
    env = torch.arange(n)[:, None, None]
    rows = frame.corner[:, 0, None, None] + torch.arange(size)[None, :, None]
    cols = frame.corner[:, 1, None, None] + torch.arange(size)[None, None, :]
    inside = (rows >= 0) & (rows < height) & (cols >= 0) & (cols < width)
    rows = rows.clamp(0, height - 1).expand(n, size, size)
    cols = cols.clamp(0, width - 1).expand(n, size, size)
    keep = inside & frame.explored
    where = (env.expand_as(rows)[keep], rows[keep], cols[keep])
    seen = torch.zeros_like(explored)
    seen[where] = True
    for full, window in ((labels, frame.labels), (obstacle, frame.obstacle), (explored, frame.explored)):
        pasted = torch.zeros_like(full)
        pasted[where] = window[keep]
        fused = full | pasted if full.dtype == torch.bool else torch.where(seen & (pasted > 0), pasted, full)
        full.copy_(fused)


def naive_crop(full: torch.Tensor, center: torch.Tensor, size: int) -> torch.Tensor:
    """A Python loop over envs, copying each crop's part on the map into a zero crop."""
    n, height, width = full.shape
    out = torch.zeros(n, size, size, dtype=full.dtype)
    for i, (r, c) in enumerate((center - size // 2).tolist()):
        r0, c0, r1, c1 = max(r, 0), max(c, 0), min(r + size, height), min(c + size, width)
        if r0 < r1 and c0 < c1:
            out[i, r0 - r : r1 - r, c0 - c : c1 - c] = full[i, r0:r1, c0:c1]
    return out


#: Seconds of untimed calls first: first-call allocations, and waking the intra-op thread pool, which on a
#: 2-vCPU VM can take about 8 ms per op while the second vCPU idles (measured on a 0.1 ms multiply).
WARM_UP_S = 0.5


def time_batch(
    n: int,
    device: str = "cpu",
    repeats: int = 15,
    map_size: int = FULL_MAP,
    seed: int = 0,
    warm_up_s: float = WARM_UP_S,
) -> dict[str, float]:
    """Median milliseconds per call of the fast and naive versions at batch size ``n``.

    Three groups, each warmed up for ``warm_up_s`` then timed in rounds of one call per entry, so that a slow
    spell of the machine hits a group's entries alike: the fast versions in pipeline order (project, fuse,
    crop: one mapping step), the naive projection and crop, and the naive fusion last, ``repeats // 5``
    rounds: its full-map temporaries evict everything else from the caches.

    Returns:
        ``{"project", "naive_project", "fuse", "naive_fuse", "crop", "naive_crop"}`` -> ms.
    """
    camera = Camera()
    bands = mapping.HeightBands()
    depth, semantic, pose = room_frames(n, camera, torch.Generator().manual_seed(seed))
    # The map's corner 20 m south-west of the rooms (2 m for small test maps): windows lie on the map.
    origin = torch.full((n, 2), -20.0 if map_size >= 1000 else -2.0)
    on_device = [t.to(device) for t in (depth, semantic, pose, origin)]
    frame = mapping.project_frame(*on_device[:3], camera, RESOLUTION, on_device[3], bands)
    dtypes = (torch.uint8, torch.bool, torch.bool)
    maps = [torch.zeros(n, map_size, map_size, dtype=dt, device=device) for dt in dtypes]
    cpu_frame = mapping.FrameProjection(frame.cells.cpu(), frame.keys.cpu(), frame.corner.cpu(), frame.size)
    cpu_maps = [m.cpu() for m in maps]
    center = frame.corner + mapping.window_size(camera, RESOLUTION) // 2
    sync = torch.cuda.synchronize if device.startswith("cuda") else (lambda: None)
    fast: dict[str, Callable[[], object]] = {  # one mapping step, in pipeline order
        "project": lambda: mapping.project_frame(*on_device[:3], camera, RESOLUTION, on_device[3], bands),
        "fuse": lambda: mapping.fuse_window(*maps, frame),
        "crop": lambda: mapping.local_crop(maps[0], center, LOCAL_MAP),
    }
    naive: dict[str, Callable[[], object]] = {
        "naive_project": lambda: naive_project(depth, semantic, pose, camera, RESOLUTION, origin, bands),
        "naive_crop": lambda: naive_crop(cpu_maps[0], center.cpu(), LOCAL_MAP),
    }
    slow = {"naive_fuse": lambda: naive_fuse(*cpu_maps, cpu_frame)}
    times: dict[str, list[float]] = {}
    for group, count in ((fast, repeats), (naive, repeats), (slow, max(1, repeats // 5))):
        start = time.perf_counter()
        while True:  # at least one untimed round: first-call allocations
            for fn in group.values():
                fn()
            if time.perf_counter() - start >= warm_up_s:
                break
        for name in group:
            times[name] = []
        for _ in range(count):
            for name, fn in group.items():
                begin = time.perf_counter()
                fn()
                sync()
                times[name].append(time.perf_counter() - begin)
    return {name: statistics.median(t) * 1e3 for name, t in times.items()}


def run(
    device: str = "cpu",
    sizes: tuple[int, ...] = (16, 64),
    repeats: int = 15,
    map_size: int = FULL_MAP,
    warm_up_s: float = WARM_UP_S,
) -> str:
    """Time project_frame, fuse_window and local_crop against their naive versions, one row per N.

    Args:
        device: torch device of the fast versions (the naive ones run on the CPU).
        sizes: batch sizes N.
        repeats: timed calls per entry (:func:`time_batch`); the median is reported.
        map_size: full map side F, cells.
        warm_up_s: untimed calls before each entry, seconds (:data:`WARM_UP_S`).

    Returns:
        A markdown table: median milliseconds per call, and naive / fast ratios.
    """
    names = ("project_frame", "fuse_window", "local_crop")
    head = "| N | " + " | ".join(f"{name} ms | naive ms | ratio" for name in names) + " |"
    lines = [head, "|" + "---|" * 10]
    for n in sizes:
        ms = time_batch(n, device, repeats, map_size, warm_up_s=warm_up_s)
        cells = []
        for name in ("project", "fuse", "crop"):
            fast, naive = ms[name], ms[f"naive_{name}"]
            cells += [f"{fast:.2f}", f"{naive:.2f}", f"{naive / fast:.1f}x"]
        lines.append(f"| {n} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


if __name__ == "__main__":
    print(run())
