"""Batched 2.5-D ray caster: egocentric depth and semantic images of the simulator's grid worlds.

The world is a grid of columns: cell ``(row, col)`` is a solid box from the floor (0 m) up to its ``height``,
labelled with its class; the ceiling is a plane at the scene's ``wall_height`` over interior (non-void)
cells. A pinhole :class:`~sea_torchrl.camera.Camera` at ``mount_height`` looks horizontally along the heading.

Algorithm (no Python loop over envs, columns, rows or samples; ``docs/rendering.md`` has the details):

1. Every image column ``c`` is a vertical plane through the camera. Its horizontal ray is sampled at fixed
   distances ``d_k = (k + 0.5) * step`` (``step <= resolution``) out to the column's range
   ``max_depth / cos(alpha_c)``: one batched gather reads every sample's cell height and class (packed in
   one float32 per cell, see :func:`pack_height_code`).
2. Pixel ``(r, c)`` has the elevation slope ``s = up_r * cos(alpha_c)`` (rise per metre of horizontal
   distance); it is below the top of sample ``k`` when ``s <= (height_k - mount_height) / d_k``. Rows are
   equally spaced in ``up``, so that holds exactly for the rows ``r >= q_k``, one integer threshold per
   sample. The first sample that hits row ``r`` is ``min{k : q_k <= r}``: a scatter-min of ``k`` into the
   bins ``q_k``, then a running minimum down the rows (log2(h) vectorised steps). Low furniture only
   occludes the rows it reaches, so one sees over a table to the wall behind it.
3. Depth is the forward (z) distance of the entry point: the near face of the hit sample's interval, or its
   top surface ``(height - mount_height) / up_r`` when the ray comes down onto it (floors and table tops are
   exact, not quantised to the sample step). Upward rays that reach the ceiling plane before their hit see
   class ``ceiling`` at depth ``(wall_height - mount_height) / up_r``. A hit on a decorated cell takes the
   decoration's class when the hit height lies in ``[decor_bottom, decor_top]``.

Examples:
    >>> import numpy as np
    >>> from sea_torchrl.categories import FLOOR, WALL
    >>> from sea_torchrl.sim.scene import Scene, SceneTensors
    >>> sem = np.full((40, 40), FLOOR, np.uint8); sem[:, 30:] = WALL
    >>> scene = Scene.from_grids(sem, np.where(sem == WALL, 2.5, 0.0).astype(np.float32), resolution=0.1)
    >>> caster = RayCaster(Camera(image_width=32, image_height=32), resolution=0.1)
    >>> pose = torch.tensor([[1.0, 2.0, 0.0]])  # facing +x, the wall face is at x = 3.0 m
    >>> depth, semantic = caster(SceneTensors.stack([scene]), torch.tensor([0]), pose)
    >>> depth.shape, semantic.dtype, round(float(depth[0, 0, 16, 16]), 1), int(semantic[0, 16, 16])
    (torch.Size([1, 1, 32, 32]), torch.uint8, 2.0, 1)
"""

from __future__ import annotations

import math
from dataclasses import fields

import torch
import torch.nn.functional as F

from sea_torchrl.backend import check_backend, use_kernel
from sea_torchrl.camera import Camera, pixel_ray_slopes
from sea_torchrl.categories import CEILING, NUM_CLASSES
from sea_torchrl.sim._render_tables import (
    DECOR_FLAG,
    FAR_CELLS,
    HEIGHT_TOLERANCE,
    CameraTables,
    SceneGrids,
    pack_height_code,
)
from sea_torchrl.sim.scene import SceneTensors

#: Envs rendered per vectorised block on a CPU (cache blocking): a block of 16 keeps its ~12 MB of
#: per-sample buffers in cache. Measured on a 2-core Xeon, generated houses, N = 64: 27% faster than one
#: block of 64 on one thread, within 10% of the best block size (16 to 32) on two. CUDA devices render the
#: whole batch at once.
CPU_BLOCK_ENVS = 16
class RayCaster:
    """Batched 2.5-D ray caster: ``(scenes, scene_idx, pose) -> (depth, semantic)``.

    The per-camera tables are built once; the lookup grids of the last :class:`SceneTensors` seen are cached
    (rebuilt when its tensors are replaced or edited in place); work buffers are allocated once per block
    size, so a steady stream of calls allocates little beyond its outputs. Runs on the device of its inputs.

    Args:
        camera: the pinhole camera (mount height, field of view, image size, ``max_depth``).
        resolution: metres per grid cell of the scenes it will render.
        device: device of the precomputed tables (others are built on first use).
        sample_step: horizontal distance between ray samples, metres, in ``(0, resolution]``; default
            ``resolution``, which never misses a wall one cell thick.
        block_envs: envs per vectorised block of the ``torch`` backend on a CPU (see
            :data:`CPU_BLOCK_ENVS`); None renders the whole batch at once. CUDA devices always render the
            whole batch at once.
        backend: one of :data:`~sea_torchrl.backend.BACKENDS`. Both compute the same float32
            arithmetic and the same images; ``kernel`` stops each column once it is covered and writes each
            pixel once.

    Call args:
        scenes: the scene batch (``P`` scenes of one ``resolution``).
        scene_idx: (N,) int64, which scene each env is in, in ``[0, P)``.
        pose: (N, 3) float32, ``x, y`` metres and ``theta`` radians (CCW from +x) in the world frame.
        out: optional contiguous ``(depth, semantic)`` tensors of the output shapes to write into.

    Returns:
        depth: (N, 1, h, w) float32, metres of forward (z) distance; 0 where nothing lies within
            ``max_depth`` (surfaces in the last sample step of a column's range may also read 0).
        semantic: (N, h, w) uint8 class indices; 0 (void) where depth is 0, and on the exterior floor.

    Examples:
        >>> import numpy as np
        >>> from sea_torchrl.categories import FLOOR
        >>> from sea_torchrl.sim.scene import Scene, SceneTensors
        >>> floor = Scene.from_grids(np.full((100, 100), FLOOR, np.uint8), np.zeros((100, 100), np.float32),
        ...                          resolution=0.1, wall_height=2.5)
        >>> caster = RayCaster(Camera(image_width=8, image_height=8), resolution=0.1)
        >>> pose = torch.tensor([[5.0, 5.0, 0.0]])
        >>> depth, semantic = caster(SceneTensors.stack([floor]), torch.tensor([0]), pose)
        >>> semantic[0, :, 4].tolist()  # ceiling above the horizon, floor below, nothing within 5 m between
        [17, 17, 0, 0, 0, 2, 2, 2]
        >>> up = 3.5 / caster.camera.fy  # the bottom row's ray drops 3.5 pixels per focal length
        >>> abs(float(depth[0, 0, 7, 4]) - 0.88 / up) < 1e-4  # floor depth: mount height / |up|
        True
    """

    def __init__(
        self,
        camera: Camera,
        resolution: float,
        device: torch.device | str = "cpu",
        sample_step: float | None = None,
        block_envs: int | None = CPU_BLOCK_ENVS,
        backend: str = "auto",
    ) -> None:
        if not isinstance(camera, Camera):
            raise TypeError(f"camera must be a Camera; got {type(camera).__name__}")
        if not resolution > 0:
            raise ValueError(f"resolution must be > 0 metres per cell; got {resolution}")
        step = float(resolution if sample_step is None else sample_step)
        if not 0 < step <= resolution:
            raise ValueError(f"sample_step must lie in (0, resolution={resolution}] m; got {sample_step}")
        if block_envs is not None and (not isinstance(block_envs, int) or block_envs < 1):
            raise ValueError(f"block_envs must be None or an int >= 1; got {block_envs!r}")
        self.backend = check_backend(backend)
        self.camera = camera
        self.resolution = float(resolution)
        self.step = step
        self.block_envs = block_envs
        left, up = pixel_ray_slopes(camera)
        left, up = left.double(), up.double()
        cos_alpha = 1.0 / torch.sqrt(1.0 + left**2)
        # Horizontal range of each column: a forward distance of max_depth is max_depth / cos(alpha) away.
        reach = camera.max_depth / cos_alpha
        self.num_samples = int(torch.floor(reach.max() / step - 0.5).item()) + 1
        if self.num_samples >= 2**15:
            raise ValueError(f"max_depth / sample_step is too large: {self.num_samples} samples per column")
        # Hit indices live in the smallest integer type holding 0..K (K = no hit).
        self._hit_dtype = torch.uint8 if self.num_samples < 256 else torch.int16
        self._base = self._make_tables(left, up, cos_alpha, reach)
        self._tables: dict[torch.device, CameraTables] = {}
        self._tables_for(torch.device(device))
        self._grids: SceneGrids | None = None
        self._work: dict[torch.device, dict[str, torch.Tensor]] = {}

    # ------------------------------------------------------------------------------------ tables, grids
    def _make_tables(
        self, left: torch.Tensor, up: torch.Tensor, cos_alpha: torch.Tensor, reach: torch.Tensor
    ) -> CameraTables:
        """The per-camera tables, computed in float64 on the CPU and stored in float32."""
        cam, step, k_max = self.camera, self.step, self.num_samples
        d = (torch.arange(k_max, dtype=torch.float64) + 0.5) * step  # (K,) metres
        sample_cells = torch.where(d[:, None] <= reach[None, :], d[:, None] / self.resolution, FAR_CELLS)
        sentinel = torch.full((1, cam.image_width), FAR_CELLS, dtype=torch.float64)
        # Sample 0 contains the camera's own cell: a camera inside a solid cell sees it half a step ahead.
        near_edge = torch.cat([d[:1], d[1:] - 0.5 * step])
        sample_cells = torch.cat([sample_cells, sentinel]).float()  # (K+1, w)
        row_gain = (-cam.fy / (cos_alpha[None, :] * d[:, None])).float()  # (K, w)
        front = (near_edge[:, None] * cos_alpha[None, :]).float()  # (K, w)
        return CameraTables(
            sample_cells=sample_cells[None],
            row_gain=row_gain[None],
            front=front[None],
            inv_up=(1.0 / up[up < 0])[:, None].float(),
            in_range=(d[:, None] <= reach[None, :]).sum(0),
            by_column=torch.stack([sample_cells.T, *(F.pad(t.T, (0, 1)) for t in (row_gain, front))]),
            ceil_gain=(1.0 / (cos_alpha * step))[None, None].float(),
            up=up.float(),
            column_angle=torch.atan(left).float(),
            row_shift=torch.tensor(cam.cy + 0.5),
            column=torch.arange(cam.image_width, dtype=torch.float32)[None, None],
            width=torch.tensor(float(cam.image_width)),
            half=torch.tensor(-0.5),
            flag_word=torch.full((8,), DECOR_FLAG, dtype=torch.uint8).view(torch.int64)[0],
            byte_offsets=torch.arange(8),
        )

    def _tables_for(self, device: torch.device) -> CameraTables:
        """The per-camera tables on ``device`` (copied there on first use)."""
        if device not in self._tables:
            self._tables[device] = CameraTables(**{f.name: getattr(self._base, f.name).to(device)
                                              for f in fields(CameraTables)})
        return self._tables[device]

    def _grids_for(self, scenes: SceneTensors) -> SceneGrids:
        """Bordered, flattened lookup grids of ``scenes`` (cached while its tensors stay the same); a
        ValueError if the caster cannot render them (resolution, size, wall height, classes)."""
        parts = (scenes.semantic, scenes.height, scenes.decor_class, scenes.decor_bottom, scenes.decor_top,
                 scenes.size, scenes.wall_height)
        source = tuple((t, t._version) for t in parts)
        cached = self._grids
        if cached is not None and all(
            a is b and va == vb for (a, va), (b, vb) in zip(cached.source, source, strict=True)
        ):
            return cached
        if abs(scenes.resolution - self.resolution) > 1e-9:
            raise ValueError(f"scenes have resolution {scenes.resolution} m; this caster renders "
                             f"{self.resolution} m cells")
        p, h, w = scenes.semantic.shape
        if p * (h + 2) * (w + 2) >= 2**31 or (h + 2) * (w + 2) >= 2**24:
            raise ValueError(f"scene batch of {p} x {h} x {w} cells is too large: a bordered scene must "
                             f"have < 2**24 cells and the batch < 2**31")
        cam = self.camera
        min_wall = float(scenes.wall_height.min())
        if min_wall <= cam.mount_height:
            raise ValueError(f"every wall_height must exceed the camera mount_height {cam.mount_height} m; "
                             f"got {min_wall} m")
        top_class = int(scenes.semantic.max())
        if top_class >= NUM_CLASSES:
            raise ValueError(f"scene classes must lie in [0, {NUM_CLASSES}); got {top_class}")
        dev = scenes.semantic.device
        rows = torch.arange(h, device=dev)[None, :, None]
        cols = torch.arange(w, device=dev)[None, None, :]
        # Cells past a scene's own size are padding: empty, like the world outside the grid.
        inside = (rows < scenes.size[:, 0, None, None]) & (cols < scenes.size[:, 1, None, None])
        decorated = inside & (scenes.decor_class > 0)
        code = torch.where(inside, scenes.semantic | torch.where(decorated, DECOR_FLAG, 0).to(torch.uint8), 0)
        rel = torch.where(inside, scenes.height - cam.mount_height, -math.inf)
        cells = torch.full((p, h + 2, w + 2), -math.inf, device=dev)
        cells[:, 1:-1, 1:-1] = pack_height_code(rel, code)
        decor_id = torch.zeros((p, h + 2, w + 2), dtype=torch.int32, device=dev)
        number = torch.cumsum(decorated.view(-1), 0, dtype=torch.int32).view(p, h, w) - 1
        decor_id[:, 1:-1, 1:-1] = torch.where(decorated, number, 0)
        decor = torch.stack([scenes.decor_bottom[decorated], scenes.decor_top[decorated],
                             scenes.decor_class[decorated].float()], dim=1)
        ceiling_rows = int((self._base.up > (min_wall - cam.mount_height) / cam.max_depth).sum())
        self._grids = SceneGrids(source=source, cells=cells.view(-1), decor_id=decor_id.view(-1), decor=decor,
                             shape=(h + 2, w + 2), width=torch.tensor(float(w + 2), device=dev),
                             ceiling_rows=ceiling_rows)
        return self._grids

    def _buffers(self, n: int, device: torch.device) -> dict[str, torch.Tensor]:
        """Work buffers for a block of ``n`` envs: views of the first ``n`` envs of buffers allocated for
        the largest block seen on ``device`` (a smaller block, such as a partial reset, reuses them)."""
        held = self._work.get(device)
        if held is None or len(held["cell"]) < n:
            k1, h, w = self.num_samples + 1, self.camera.image_height, self.camera.image_width
            low = int((self._base.up < 0).sum())
            f32, i32, i64 = (
                {"dtype": dt, "device": device} for dt in (torch.float32, torch.int32, torch.int64))
            held = self._work[device] = {
                "row": torch.empty(n, k1, w, **f32),  # grid rows, then thresholds, then face distances
                "col": torch.empty(n, k1, w, **f32),  # grid columns, then flat cell indices
                "cell": torch.empty(n, k1, w, **i32),
                "sample": torch.empty(n, k1, w, **f32),
                "thresh": torch.empty(n, k1 - 1, w, **i64),
                "bins": torch.empty(n, h + 1, w, dtype=self._hit_dtype, device=device),
                "scan": torch.empty(n, h, w, dtype=self._hit_dtype, device=device),
                "flat": torch.empty(n, h, w, **i32),
                "pixel": torch.empty(n, h, w, **f32),
                "top": torch.empty(n, low, w, **f32),
                # The semantic image as it is built, each row padded to whole int64 words for _decorate.
                "labels": torch.zeros(n, h, -(-w // 8) * 8, dtype=torch.uint8, device=device),
                # Flat index of sample 0 of column c of env i in the (n, K+1, w) sample tables.
                "base": (torch.arange(n, device=device, dtype=torch.int32)[:, None, None] * (k1 * w)
                         + torch.arange(w, device=device, dtype=torch.int32)),
                "payload": torch.arange(k1 - 1, dtype=self._hit_dtype, device=device)[None, :, None]
                .expand(n, k1 - 1, w).reshape(n, -1),
            }
        return {name: t[:n] for name, t in held.items()}

    # -------------------------------------------------------------------------------------------- call
    def __call__(
        self,
        scenes: SceneTensors,
        scene_idx: torch.Tensor,
        pose: torch.Tensor,
        out: tuple[torch.Tensor, torch.Tensor] | None = None,
    ) -> tuple[torch.Tensor, torch.Tensor]:
        n = self._check_inputs(scenes, scene_idx, pose)
        cam, dev = self.camera, pose.device
        tables, grids = self._tables_for(dev), self._grids_for(scenes)
        if out is None:
            depth = torch.empty(n, 1, cam.image_height, cam.image_width, device=dev)
            semantic = torch.empty(n, cam.image_height, cam.image_width, dtype=torch.uint8, device=dev)
        else:
            depth, semantic = self._check_out(out, n, dev)
        depth3 = depth.view(n, cam.image_height, cam.image_width)
        args = (tables, grids, scenes, scene_idx, pose, depth3, semantic)
        if use_kernel(self.backend, dev):
            from sea_torchrl.sim._render_kernel import render_kernel  # noqa: PLC0415 - numba loads slowly

            render_kernel(self, *args)
        else:
            self._render_torch(*args)
        return depth, semantic

    def _render_torch(
        self, tables: CameraTables, grids: SceneGrids, scenes: SceneTensors, scene_idx: torch.Tensor,
        pose: torch.Tensor, depth: torch.Tensor, semantic: torch.Tensor,
    ) -> None:
        """Render every env with torch ops (any device), in blocks of envs on a CPU, into ``depth`` (n, h, w)
        float32 and ``semantic`` (n, h, w) uint8."""
        n = pose.shape[0]
        block = n if self.block_envs is None or pose.device.type != "cpu" else self.block_envs
        for i in range(0, n, block):
            envs = slice(i, min(i + block, n))
            self._render_block(scenes, scene_idx[envs], pose[envs], tables, grids, depth[envs],
                               semantic[envs])

    def _render_block(
        self, scenes: SceneTensors, scene_idx: torch.Tensor, pose: torch.Tensor, tables: CameraTables,
        grids: SceneGrids, depth: torch.Tensor, semantic: torch.Tensor,
    ) -> None:
        """Render one block of envs into ``depth`` (n, h, w) and ``semantic`` (n, h, w)."""
        buf = self._buffers(pose.shape[0], pose.device)
        labels = buf["labels"][..., : self.camera.image_width]
        self._sample_columns(scene_idx, pose, tables, grids, buf)
        self._first_hits(tables, buf)
        self._shade(tables, buf, depth, labels)
        if grids.decor.shape[0]:
            self._decorate(tables, grids, buf, depth, labels)
        if grids.ceiling_rows:
            self._ceiling(scenes, scene_idx, tables, grids, buf, depth, labels)
        semantic.copy_(labels)

    def _check_inputs(self, scenes: SceneTensors, scene_idx: torch.Tensor, pose: torch.Tensor) -> int:
        if not isinstance(scenes, SceneTensors):
            raise TypeError(f"scenes must be a SceneTensors; got {type(scenes).__name__}")
        if not (isinstance(pose, torch.Tensor) and pose.dtype == torch.float32 and pose.ndim == 2
                and pose.shape[1] == 3):
            raise TypeError(f"pose must be a (N, 3) float32 tensor; got {getattr(pose, 'dtype', type(pose))} "
                            f"{tuple(getattr(pose, 'shape', ()))}")
        n = pose.shape[0]
        if not (isinstance(scene_idx, torch.Tensor) and scene_idx.dtype == torch.int64
                and scene_idx.shape == (n,)):
            raise TypeError(f"scene_idx must be a ({n},) int64 tensor; got "
                            f"{getattr(scene_idx, 'dtype', type(scene_idx))} "
                            f"{tuple(getattr(scene_idx, 'shape', ()))}")
        if scene_idx.device != pose.device or scenes.semantic.device != pose.device:
            raise ValueError(f"scenes, scene_idx and pose must share a device; got {scenes.semantic.device}, "
                             f"{scene_idx.device}, {pose.device}")
        if n == 0:
            raise ValueError("need at least one pose")
        lo, hi = int(scene_idx.min()), int(scene_idx.max())
        if lo < 0 or hi >= scenes.num_scenes:
            raise ValueError(f"scene_idx must lie in [0, {scenes.num_scenes}); got range [{lo}, {hi}]")
        return n

    def _check_out(
        self, out: tuple[torch.Tensor, torch.Tensor], n: int, dev: torch.device
    ) -> tuple[torch.Tensor, torch.Tensor]:
        h, w = self.camera.image_height, self.camera.image_width
        depth, semantic = out
        if (depth.shape != (n, 1, h, w) or depth.dtype != torch.float32 or semantic.shape != (n, h, w)
                or semantic.dtype != torch.uint8 or not depth.is_contiguous() or not semantic.is_contiguous()
                or depth.device != dev or semantic.device != dev):
            raise ValueError(
                f"out must be contiguous ((N={n}, 1, {h}, {w}) float32, ({n}, {h}, {w}) uint8) on {dev}; "
                f"got {depth.dtype} {tuple(depth.shape)}, {semantic.dtype} {tuple(semantic.shape)}")
        return depth, semantic

    # ------------------------------------------------------------------------------------------ stages
    # Each stage writes into the block's buffers with in-place / out= ops: on a CPU the render is bound by
    # memory traffic, and fresh allocations of several MB each cost page faults.
    def _sample_columns(
        self, scene_idx: torch.Tensor, pose: torch.Tensor, tables: CameraTables, grids: SceneGrids,
        buf: dict[str, torch.Tensor],
    ) -> None:
        """Every ray sample's cell (``buf['cell']``) and packed height and code (``buf['sample']``)."""
        hp, wp = grids.shape
        row, col = buf["row"], buf["col"]
        phi = pose[:, 2:3] + tables.column_angle  # (n, w) world angle of each column's ray
        # Grid cells (shifted by the one-cell border); anything outside a scene clamps onto its empty
        # border. Index arithmetic runs in float32, exact below 2**24 cells per scene (checked in
        # _grids_for), where it is several times faster than in int32 or int64 on CPUs.
        for coord, trig, size, dst in ((1, torch.sin(phi), hp, row), (0, torch.cos(phi), wp, col)):
            start = (pose[:, coord : coord + 1] / self.resolution + 1.0)[:, None, :]
            torch.addcmul(start, tables.sample_cells, trig[:, None, :], out=dst)
            dst.clamp_(0.0, size - 1.0).trunc_()
        torch.addcmul(col, row, grids.width, out=col)
        cell = buf["cell"]
        cell.copy_(col)
        cell.add_((scene_idx.to(torch.int32) * (hp * wp))[:, None, None])
        torch.index_select(grids.cells, 0, cell.view(-1), out=buf["sample"].view(-1))
        # The last sample is the no-hit sentinel: depth 0, code 0 (-0.0, so that times 1/up < 0 it is +0.0).
        buf["sample"][:, -1] = -0.0

    def _first_hits(self, tables: CameraTables, buf: dict[str, torch.Tensor]) -> None:
        """Index of the first sample each pixel hits (``K`` = none), as (n, h, w) ``buf['scan']`` and as a
        flat index into the (n, K+1, w) sample tables in ``buf['flat']``."""
        k_max, h, w = self.num_samples, self.camera.image_height, self.camera.image_width
        n = buf["sample"].shape[0]
        rel = buf["sample"][:, :k_max]
        # Sample k covers the rows r >= q_k = ceil(cy - 0.5 - fy rel_k / (cos(alpha) d_k)), clamped to
        # [0, h], computed as floor(cy + 0.5 - ...) (the two differ only on exact integers).
        q = buf["row"][:, :k_max]
        torch.addcmul(tables.row_shift, rel, tables.row_gain, out=q)
        q.clamp_(0.0, float(h)).trunc_()
        # Bin q_k * w + c of the env's (h+1, w) bins, exact in float32; one scatter per env row.
        torch.addcmul(tables.column, q, tables.width, out=q)
        thresh = buf["thresh"]
        thresh.copy_(q)
        bins = buf["bins"]
        bins.fill_(k_max)
        bins.view(n, -1).scatter_reduce_(1, thresh.view(n, -1), buf["payload"], "amin")
        # Running minimum down the rows (bin h, "no row", is dropped): log2(h) doubling steps.
        a, b = bins[:, :h], buf["scan"]
        shift = 1
        while shift < h:
            b[:, :shift].copy_(a[:, :shift])
            torch.minimum(a[:, shift:], a[:, :-shift], out=b[:, shift:])
            a, b = b, a
            shift *= 2
        if a.data_ptr() != buf["scan"].data_ptr():
            buf["scan"].copy_(a)
        flat = buf["flat"]
        flat.copy_(buf["scan"])
        torch.add(buf["base"], flat, alpha=w, out=flat)

    def _shade(
        self, tables: CameraTables, buf: dict[str, torch.Tensor], depth: torch.Tensor, labels: torch.Tensor
    ) -> None:
        """Depth and class code of every pixel's hit, into ``depth`` (n, h, w) and ``labels`` (n, h, w)."""
        k_max = self.num_samples
        rel = buf["sample"]
        # A ray enters sample k through its near face when k is higher than k-1 (by more than the packing's
        # rounding); otherwise it can only come down onto k's top: face distance 0, the top term wins.
        front = buf["row"]
        face = torch.sub(rel[:, 1:k_max], rel[:, : k_max - 1], out=front[:, 1:k_max])
        face.gt_(HEIGHT_TOLERANCE).mul_(tables.front[:, 1:])
        front[:, 0] = tables.front[:, 0]
        front[:, k_max].zero_()
        flat = buf["flat"].view(-1)
        torch.index_select(front.view(-1), 0, flat, out=depth.view(-1))
        pixel = buf["pixel"]
        torch.index_select(rel.view(-1), 0, flat, out=pixel.view(-1))
        low = tables.inv_up.shape[0]  # rows below the horizon, where rays can come down onto a top
        top = torch.mul(pixel[:, -low:], tables.inv_up, out=buf["top"])
        torch.maximum(depth[:, -low:], top, out=depth[:, -low:])
        # The low byte of the packed code: the class, with DECOR_FLAG set on decorated cells.
        labels.copy_(pixel.view(torch.int32))

    def _decorate(
        self, tables: CameraTables, grids: SceneGrids, buf: dict[str, torch.Tensor], depth: torch.Tensor,
        labels: torch.Tensor,
    ) -> None:
        """Resolve the flagged labels: the decoration's class inside its band of heights, the cell's class
        outside. Sparse: only the 8-label words that hold a flag are visited."""
        n, h, w = depth.shape
        words = buf["labels"]  # (n, h, w rounded up to 8): labels is its first w columns
        hot = torch.nonzero(words.view(n, h, -1).view(torch.int64) & tables.flag_word)
        if hot.numel() == 0:
            return
        env, row, word = hot.unbind(1)
        # The 8 pixels of each word; bytes past the image width are read as its last pixel, whose result
        # they then write again, identically.
        col = (word[:, None] * 8 + tables.byte_offsets).clamp_(max=w - 1)
        line = env * h + row  # image row over the block
        pixel = (line[:, None] * w + col).view(-1)
        slot = (line[:, None] * words.shape[-1] + col).view(-1)
        up = tables.up.index_select(0, row)[:, None].expand(-1, 8).reshape(-1)
        code = words.view(-1).index_select(0, slot)
        sample = buf["flat"].view(-1).index_select(0, pixel)
        cell = buf["cell"].view(-1).index_select(0, sample)
        decor = grids.decor.index_select(0, grids.decor_id.index_select(0, cell))  # (M, 3) bottom, top, class
        z = depth.view(-1).index_select(0, pixel).mul_(up).add_(self.camera.mount_height)
        in_band = (z >= decor[:, 0]) & (z <= decor[:, 1])
        resolved = torch.where(in_band, decor[:, 2].to(torch.uint8), code - DECOR_FLAG)
        words.view(-1).index_copy_(0, slot, torch.where(code >= DECOR_FLAG, resolved, code))

    def _ceiling(
        self, scenes: SceneTensors, scene_idx: torch.Tensor, tables: CameraTables, grids: SceneGrids,
        buf: dict[str, torch.Tensor], depth: torch.Tensor, labels: torch.Tensor,
    ) -> None:
        """Class ``ceiling`` and its depth where an upward ray meets the ceiling plane over an interior cell
        before its hit (only the top ``grids.ceiling_rows`` rows can)."""
        rows = grids.ceiling_rows
        rise = (scenes.wall_height[scene_idx] - self.camera.mount_height)[:, None, None]
        dist = rise / tables.up[:rows, None]  # (n, rows, 1) forward distance to the ceiling plane
        # The first sample whose centre lies at or past the ceiling point: within range when valid.
        j = torch.addcmul(tables.half, dist, tables.ceil_gain).ceil_().clamp_(0.0, float(self.num_samples))
        j = j.to(self._hit_dtype)
        flat = torch.add(buf["base"], j, alpha=self.camera.image_width)
        code = torch.index_select(buf["sample"].view(-1), 0, flat.view(-1)).view(torch.int32) & 255
        seen = (code != 0).view(j.shape) & (j < buf["scan"][:, :rows])
        labels[:, :rows].masked_fill_(seen, CEILING)
        torch.where(seen, dist, depth[:, :rows], out=depth[:, :rows])


__all__ = ["RayCaster", "CPU_BLOCK_ENVS", "DECOR_FLAG", "HEIGHT_TOLERANCE", "pack_height_code"]
