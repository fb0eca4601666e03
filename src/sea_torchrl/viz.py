"""Pictures with OpenCV: top-down scenes in the class palette, egocentric frames, trajectories.

Command line (hydra ``key=value`` overrides over ``recipes/viz.yaml``)::

    python -m sea_torchrl.viz what=scene seed=3 count=3   # three houses -> outputs/viz/scene_3.png
    python -m sea_torchrl.viz what=frame seed=3           # depth and semantic view from a random start
    python -m sea_torchrl.viz what=rollout seed=3 steps=200   # a bounce walk, its trajectory and last view
    python -m sea_torchrl.viz what=episode seed=3 steps=500   # MP4: egocentric views and the growing map
    python -m sea_torchrl.viz what=map seed=3 steps=500       # the full projected map beside the ground truth

Images are RGB ``uint8`` arrays; :func:`write_png` converts to OpenCV's BGR on the way out.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
from hydra.core.config_store import ConfigStore

from sea_torchrl.categories import CLASS_NAMES, PALETTE, VOID, colorize
from sea_torchrl.cli import command
from sea_torchrl.config import RunConfig, check
from sea_torchrl.planning.bounce import BouncePolicy
from sea_torchrl.sim.scene import Scene

WHATS = ("scene", "frame", "rollout", "episode", "map")


@dataclass
class VizConfig(RunConfig):
    """``python -m sea_torchrl.viz``: what to draw and where."""

    what: str = "scene"  # scene | frame | rollout (walk on the plan) | episode (MP4) | map (M_proj vs truth)
    count: int = 3  # what=scene: houses drawn side by side, seeds seed..seed+count-1
    steps: int = 200  # what=rollout/episode/map: steps of the walk
    fps: int = 10  # what=episode: video frames per second
    out_dir: str = "outputs/viz"  # where PNGs go

    def __post_init__(self) -> None:
        super().__post_init__()
        check(self.what in WHATS, f"what must be one of {WHATS}; got {self.what!r}")
        check(self.count >= 1, f"count must be >= 1; got {self.count}")
        check(self.steps >= 1, f"steps must be >= 1; got {self.steps}")


ConfigStore.instance().store(name="viz_schema", node=VizConfig)


def write_png(path: str | Path, rgb: np.ndarray) -> Path:
    """Write an (H, W, 3) uint8 RGB image; parent folders are created."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    if not cv2.imwrite(str(path), cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR)):
        raise OSError(f"could not write {path}")
    return path


def scene_image(scene: Scene, *, labels: bool = True) -> np.ndarray:
    """Top-down picture of a scene, north up, one pixel per cell.

    Wall-face decorations (windows, pictures, mirrors) are drawn over their wall cells, and room types are
    written at room centres, so the picture reads as a floor plan.

    Returns:
        (H, W, 3) uint8 RGB; exterior white.

    Examples:
        >>> import numpy as np
        >>> from sea_torchrl.categories import FLOOR
        >>> scene = Scene.from_grids(np.full((20, 30), FLOOR, np.uint8), np.zeros((20, 30), np.float32), 0.05)
        >>> scene_image(scene).shape
        (20, 30, 3)
    """
    classes = np.where(scene.decor_class > 0, scene.decor_class, scene.semantic)
    rgb = colorize(classes)
    rgb[classes == VOID] = 255
    rgb = np.ascontiguousarray(rgb[::-1])  # rows grow with y: flip so that north is up
    if labels:
        h = scene.shape[0]
        for room in scene.rooms:
            cx, cy = room.polygon.mean(0) / scene.resolution
            _put_text(rgb, room.kind.replace("_", " "), (int(cx), int(h - 1 - cy)), centred=True)
    return rgb


def _put_text(
    img: np.ndarray, text: str, at: tuple[int, int], centred: bool = False, scale: float = 0.4
) -> None:
    (tw, th), _ = cv2.getTextSize(text, cv2.FONT_HERSHEY_SIMPLEX, scale, 1)
    x, y = (at[0] - tw // 2, at[1] + th // 2) if centred else at
    cv2.putText(img, text, (x, y), cv2.FONT_HERSHEY_SIMPLEX, scale, (0, 0, 0), 1, cv2.LINE_AA)


def legend_image(classes: np.ndarray, height: int) -> np.ndarray:
    """A column of colour swatches and names for the given class indices, (height, 170, 3) uint8."""
    img = np.full((height, 170, 3), 255, np.uint8)
    for i, c in enumerate(sorted(set(int(c) for c in classes) - {VOID})):
        y = 8 + 16 * i
        if y + 12 > height:
            break
        img[y : y + 12, 6:18] = PALETTE[c]
        _put_text(img, CLASS_NAMES[c], (24, y + 10))
    return img


def depth_image(depth: np.ndarray, max_depth: float) -> np.ndarray:
    """(h, w) float metres -> (h, w, 3) uint8, near bright, far dark, no return black."""
    d = np.clip(depth / max_depth, 0.0, 1.0)
    grey = np.where(depth > 0, 255 * (1.0 - 0.85 * d), 0).astype(np.uint8)
    return cv2.applyColorMap(grey, cv2.COLORMAP_BONE)[..., ::-1].copy()


def frame_image(depth: np.ndarray, semantic: np.ndarray, max_depth: float) -> np.ndarray:
    """The semantic view beside the depth view: (h, w) and (h, w) -> (h, 2w + 4, 3) uint8."""
    h = semantic.shape[0]
    gap = np.full((h, 4, 3), 255, np.uint8)
    return np.concatenate([colorize(semantic), gap, depth_image(depth, max_depth)], axis=1)


def draw_trajectory(img: np.ndarray, xy: np.ndarray, resolution: float, colour=(220, 30, 30)) -> np.ndarray:
    """Draw a path of world points (T, 2) metres on a north-up scene picture (in place; returns it)."""
    h = img.shape[0]
    pts = np.stack([xy[:, 0] / resolution, h - 1 - xy[:, 1] / resolution], -1).round().astype(np.int32)
    cv2.polylines(img, [pts.reshape(-1, 1, 2)], False, colour, 1, cv2.LINE_AA)
    cv2.circle(img, tuple(int(v) for v in pts[-1]), 4, colour, -1, cv2.LINE_AA)
    return img


def hstack_padded(images: list[np.ndarray], gap: int = 10) -> np.ndarray:
    """Side by side, top-aligned, white padding."""
    h = max(i.shape[0] for i in images)
    cols = []
    for k, im in enumerate(images):
        pad = np.full((h - im.shape[0], im.shape[1], 3), 255, np.uint8)
        cols.append(np.concatenate([im, pad], 0))
        if k < len(images) - 1:
            cols.append(np.full((h, gap, 3), 255, np.uint8))
    return np.concatenate(cols, 1)


def draw_houses(seeds: list[int], spec) -> np.ndarray:
    """Generated houses side by side with a legend of the classes they hold."""
    from sea_torchrl.sim.scenes import generate_house

    scenes = [generate_house(s, spec) for s in seeds]
    present = np.unique(
        np.concatenate([np.unique(s.semantic) for s in scenes] + [np.unique(s.decor_class) for s in scenes])
    )
    images = [scene_image(s) for s in scenes]
    return hstack_padded(images + [legend_image(present, max(i.shape[0] for i in images))])


def map_image(
    labels: np.ndarray,
    box: tuple[int, int, int, int],
    trajectory: np.ndarray | None = None,
    agent: np.ndarray | None = None,
    goal: np.ndarray | None = None,
    scale: int = 1,
) -> np.ndarray:
    """A map (classes, 0 = unknown drawn white) cropped to ``box``, north up, with path, agent and goal.

    Args:
        labels: (F, F) uint8 full map.
        box: ``(row0, row1, col0, col1)`` cells to show.
        trajectory: (T, 2) float map cells ``(row, col)`` (fractional), drawn as a red line.
        agent: (3,) ``row, col, theta``: a red disc with a heading tick.
        goal: (2,) map cell ``row, col``: a green cross.
        scale: pixels per cell.

    Returns:
        (rows * scale, cols * scale, 3) uint8 RGB.
    """
    r0, r1, c0, c1 = box
    crop = labels[r0:r1, c0:c1][::-1]  # rows grow with y: flip so that north is up
    img = colorize(crop)
    img[crop == VOID] = 255
    if scale > 1:
        img = cv2.resize(img, None, fx=scale, fy=scale, interpolation=cv2.INTER_NEAREST)
    h = img.shape[0]

    def px(rc: np.ndarray) -> np.ndarray:  # map cell (row, col) -> north-up pixel (x, y)
        return np.stack([(rc[..., 1] - c0 + 0.5) * scale, h - (rc[..., 0] - r0 + 0.5) * scale], -1)

    if trajectory is not None and len(trajectory) > 1:
        cv2.polylines(
            img,
            [px(trajectory).round().astype(np.int32).reshape(-1, 1, 2)],
            False,
            (220, 30, 30),
            1,
            cv2.LINE_AA,
        )
    if agent is not None:
        x, y = px(np.asarray(agent[:2]))
        tip = (x + 8 * np.cos(agent[2]), y - 8 * np.sin(agent[2]))
        cv2.circle(img, (int(x), int(y)), 4, (220, 30, 30), -1, cv2.LINE_AA)
        cv2.line(img, (int(x), int(y)), (int(tip[0]), int(tip[1])), (220, 30, 30), 2, cv2.LINE_AA)
    if goal is not None:
        x, y = px(np.asarray(goal, dtype=np.float64))
        cv2.drawMarker(img, (int(x), int(y)), (20, 170, 40), cv2.MARKER_CROSS, 10, 2)
    return img


def scene_box(ground_truth: np.ndarray, margin: int = 8) -> tuple[int, int, int, int]:
    """The cells of a ground-truth map holding the house, plus ``margin``: ``(row0, row1, col0, col1)``."""
    rows, cols = np.nonzero(ground_truth)
    f = ground_truth.shape[0]
    return (
        max(0, rows.min() - margin),
        min(f, rows.max() + margin + 1),
        max(0, cols.min() - margin),
        min(f, cols.max() + margin + 1),
    )


def _episode_frame(td, mapping, ground_truth: np.ndarray, box, trajectory, max_depth: float) -> np.ndarray:
    view = frame_image(td["depth"][0, 0].cpu().numpy(), td["semantic"][0].cpu().numpy(), max_depth)
    agent = np.array([*trajectory[-1], float(td["pose"][0, 2])])
    proj = map_image(mapping.state.labels[0].cpu().numpy(), box, trajectory, agent)
    gt = map_image(ground_truth, box, trajectory, agent)
    maps = hstack_padded([proj, gt], gap=6)
    maps = cv2.resize(
        maps,
        (view.shape[1], int(maps.shape[0] * view.shape[1] / maps.shape[1])),
        interpolation=cv2.INTER_AREA,
    )
    return np.concatenate([view, np.full((6, view.shape[1], 3), 255, np.uint8), maps], 0)


def _map_cell(td, mapping) -> np.ndarray:
    """Env 0's position in fractional full-map cells ``(row, col)``, cell centres at whole numbers."""
    return ((td["pose"][0, :2] - mapping.state.origin[0]) / mapping.resolution).flip(-1).cpu().numpy() - 0.5


def write_video(path: str | Path, frames: list[np.ndarray], fps: int) -> Path:
    """Write RGB frames (all of one size) as an MP4 (OpenCV's mp4v codec); parent folders are created."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    h, w = frames[0].shape[:2]
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), fps, (w, h))
    if not writer.isOpened():
        raise OSError(f"could not open a video writer for {path}")
    for frame in frames:
        writer.write(cv2.cvtColor(frame, cv2.COLOR_RGB2BGR))
    writer.release()
    return path


def period_frame(env, td) -> np.ndarray:
    """A video frame of env 0 of a :func:`~sea_torchrl.envs.make_env` pipeline after a goal period: its
    last view, M_proj beside the ground truth, the agent and the period's goal."""
    from sea_torchrl.transforms import full_maps

    mapping = env.transform[0]
    truth = full_maps(env).ground_truth[0].cpu().numpy()
    cell = _map_cell(td, mapping)
    return _episode_frame(td, mapping, truth, scene_box(truth), cell[None], env.base_env.camera.max_depth)


def run_episode(cfg: VizConfig, video_path: Path | None) -> tuple[np.ndarray, dict]:
    """Walk one episode with the mapping pipeline; optionally write the MP4; return the final map picture."""
    import torch

    from sea_torchrl.envs import make_low_level_env
    from sea_torchrl.sim.scenes import generate_house
    from sea_torchrl.transforms import full_maps

    scene = generate_house(cfg.seed, cfg.env.house, name=f"seed/{cfg.seed}")
    env = make_low_level_env(cfg, num_envs=1, scenes=[scene])
    mapping = env.transform[0]
    td = env.reset()
    ground_truth = full_maps(env).ground_truth[0].cpu().numpy()
    box = scene_box(ground_truth)
    policy = BouncePolicy(1, torch.Generator().manual_seed(cfg.seed))

    trajectory, frames = [_map_cell(td, mapping)], []
    for _ in range(cfg.steps):
        td = env.step(td.set("action", policy(td["collision"])))["next"]
        trajectory.append(_map_cell(td, mapping))
        if video_path is not None:
            path = np.stack(trajectory)
            frames.append(_episode_frame(td, mapping, ground_truth, box, path, env.base_env.camera.max_depth))
    if video_path is not None:
        write_video(video_path, frames, cfg.fps)
    path = np.stack(trajectory)
    agent = np.array([*path[-1], float(td["pose"][0, 2])])
    picture = hstack_padded(
        [
            map_image(mapping.state.labels[0].cpu().numpy(), box, path, agent),
            map_image(ground_truth, box, path, agent),
            legend_image(np.unique(ground_truth), box[1] - box[0]),
        ]
    )
    stats = {"covp": float(td["covp"][0, 0]), "ascp": float(td["ascp"][0, 0])}
    return picture, stats


def run(cfg: VizConfig) -> list[Path]:
    """Draw what ``cfg.what`` asks; returns the files written."""
    import torch

    from sea_torchrl.envs import make_sim_env
    from sea_torchrl.sim.scenes import generate_house

    out = Path(cfg.out_dir)
    if cfg.what == "scene":
        seeds = list(range(cfg.seed, cfg.seed + cfg.count))
        return [write_png(out / f"scene_{cfg.seed}.png", draw_houses(seeds, cfg.env.house))]
    if cfg.what in ("episode", "map"):
        video = out / f"episode_{cfg.seed}.mp4" if cfg.what == "episode" else None
        picture, stats = run_episode(cfg, video)
        print(
            f"{cfg.steps} steps in house seed={cfg.seed}: "
            f"CovP {stats['covp']:.1f} m^2, ASCP {stats['ascp']:.1f} m^2"
        )
        files = [write_png(out / f"map_{cfg.seed}.png", picture)]
        return files + ([video] if video else [])
    scene = generate_house(cfg.seed, cfg.env.house, name=f"seed/{cfg.seed}")
    env = make_sim_env(cfg, num_envs=1, scenes=[scene])
    td = env.reset()
    if cfg.what == "frame":
        img = frame_image(
            td["depth"][0, 0].cpu().numpy(), td["semantic"][0].cpu().numpy(), env.camera.max_depth
        )
        return [write_png(out / f"frame_{cfg.seed}.png", img)]
    policy = BouncePolicy(1, torch.Generator().manual_seed(cfg.seed))
    poses, collisions = [td["pose"][0].cpu().numpy()], 0
    start = time.perf_counter()
    for _ in range(cfg.steps):
        td = env.step(td.set("action", policy(td["collision"])))["next"]
        poses.append(td["pose"][0].cpu().numpy())
        collisions += int(td["collision"].sum())
    elapsed = time.perf_counter() - start
    plan = draw_trajectory(scene_image(scene), np.stack(poses)[:, :2], scene.resolution)
    view = frame_image(td["depth"][0, 0].cpu().numpy(), td["semantic"][0].cpu().numpy(), env.camera.max_depth)
    files = [
        write_png(out / f"rollout_{cfg.seed}_map.png", plan),
        write_png(out / f"rollout_{cfg.seed}_view.png", view),
    ]
    print(
        f"{cfg.steps} bounce-walk steps in house seed={cfg.seed} ({len(scene.rooms)} rooms): "
        f"{collisions} collisions, "
        f"{cfg.steps / elapsed:.0f} steps/s (one env, unbatched)"
    )
    return files


@command("viz")
def main(cfg: VizConfig) -> None:
    run(cfg)  # the command lists the files written


if __name__ == "__main__":
    main()
