"""The mapping step's CPU kernels against its torch ops, per stage, on the same frames in the same run.

For each N the low-level pipeline (generated houses, default noise, near floor on, the config's camera,
maps and fusion mode) runs a few random steps; then each stage is called again on that step's frames and
maps with ``backend="torch"`` and ``backend="kernel"`` in alternate rounds (so that a slow spell of the
machine hits both alike): :func:`~sea_torchrl.mapping.projection.project_frame` and ``fuse_window`` (with
the view quality and the evidence of the fusion mode), ``mark_near_floor``, the three ``crop_at`` of the
local maps, :func:`~sea_torchrl.mapping.metrics.coverage_deltas`, and the whole ``SemanticMapping._step`` +
``ExplorationMetrics._step`` of a low-level step. The two backends give the same maps (tested), so only the
time differs.

Examples:
    >>> from sea_torchrl.config import EnvConfig, MappingConfig, RunConfig
    >>> cfg = RunConfig(env=EnvConfig(num_scenes=1), mapping=MappingConfig(map_size=400))
    >>> table = run(cfg, sizes=(2,), warm_steps=1, repeats=1)
    >>> table.splitlines()[0], len(table.splitlines())
    ('| N | stage | torch ms | kernel ms | torch / kernel |', 8)
"""

from __future__ import annotations

from collections.abc import Callable

import torch

from sea_torchrl.benchmarks.backends import median_ms, table
from sea_torchrl.config import RunConfig
from sea_torchrl.envs import make_low_level_env
from sea_torchrl.mapping import (
    blind_floor_distance,
    coverage_deltas,
    crop_at,
    fuse_window,
    mark_near_floor,
    project_frame,
)
from sea_torchrl.transforms import full_maps


def time_stages(
    cfg: RunConfig, n: int, warm_steps: int = 10, repeats: int = 30
) -> dict[str, dict[str, float]]:
    """Median milliseconds per call of each stage and backend at batch size ``n``.

    Returns:
        ``{stage: {"torch": ms, "kernel": ms}}``.
    """
    env = make_low_level_env(cfg, n, near_floor=True)
    mapping, metric = env.transform[0], env.transform[1]
    td, gen = env.reset(), torch.Generator().manual_seed(cfg.seed)
    for _ in range(warm_steps):
        td = env.step(td.set("action", torch.randint(3, (n,), generator=gen)))["next"]
    state, camera, res = mapping.state, mapping.camera, mapping.resolution
    depth, semantic, pose = td["depth"], td["semantic"], td["pose"]
    frame, fused = state.last_update
    maps = (state.labels, state.obstacle, state.explored)
    m = mapping.local_size
    corner = (mapping.agent_cells(pose) - m // 2).clamp(0, mapping.map_size - m)  # as _write_outputs
    reach = blind_floor_distance(camera)
    truth, scratch = full_maps(env).ground_truth, torch.empty(n * frame.size**2, dtype=torch.int32)

    def step(backend: str) -> None:
        mapping.backend = backend  # the metrics follow the mapping's backend
        next_td = td.clone(False)
        mapping._step(td, next_td)
        metric._step(td, next_td)

    near_range = None if mapping.fusion == "last" else mapping.near_range  # the config's fusion mode
    stages: dict[str, Callable[[str], object]] = {
        "project_frame": lambda b: project_frame(depth, semantic, pose, camera, res, state.origin,
                                                 mapping.bands, b, near_range),
        "fuse_window": lambda b: fuse_window(*maps, frame, b, state.evidence),
        "mark_near_floor": lambda b: mark_near_floor(state.explored, depth, pose, camera, res, state.origin,
                                                     reach, backend=b),
        "crop_at x 3": lambda b: [crop_at(g, corner, (m, m), backend=b) for g in maps],
        "coverage_deltas": lambda b: coverage_deltas(fused, truth, frame.corner, frame.size, scratch, b),
        "mapping + metrics step": step,
    }
    times = median_ms(stages, repeats)
    mapping.backend = "auto"
    return times


def run(cfg: RunConfig, sizes: tuple[int, ...] = (16, 64), warm_steps: int = 10, repeats: int = 30) -> str:
    """Markdown table: milliseconds per call of each mapping stage with the torch ops and the CPU kernels.

    Args:
        cfg: the run config (camera, maps, scenes; CPU only: the kernels run on a CPU).
        sizes: batch sizes N.
        warm_steps: random low-level steps before timing (maps with content).
        repeats: timed rounds per stage; the median is reported.
    """
    rows = [(n, name, ms) for n in sizes for name, ms in time_stages(cfg, n, warm_steps, repeats).items()]
    return table(rows)
