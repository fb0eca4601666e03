"""Information gain of viewpoints over a predicted map: what the camera would see there, and how unsure the
map is of it (the gain of :class:`~sea_torchrl.planning.mapex.MapExExplorer` and of
:class:`~sea_torchrl.planning.pipe.PipeExplorer`).

Pure steps, batched over N maps and V viewpoints:

1. :func:`view_cells`: rays from each viewpoint over an occluder grid (the predicted cells that stand above
   the camera), as the renderer casts them: sampled every cell out to the camera's range, stopping at the
   first occluder (which is seen). :func:`camera_rays` gives the camera's own column rays (on an exact map
   the first hit of every column is the renderer's: tests/test_info_gain.py checks it against
   :class:`~sea_torchrl.sim.render.RayCaster`); :func:`ring_rays` a full circle shared by ``D`` headings,
   each heading seeing the rays within the camera's field of view, out to its range.
2. :func:`heading_gains`: the weight each heading sees, as an area integral over its rays (MapEx's gain);
   :func:`scatter_masks` / :func:`view_masks`: the seen samples as cell masks, so that a cell seen by several
   rays or from several viewpoints counts once (:func:`union_gain`, PIPE's gain).
3. :func:`cell_weights`: what seeing each cell is worth, m^2: unknown cells, weighted by the uncertainty
   ``1 - m_conf`` of the completed map (``gain="coverage"``), and for ``gain="semantic"`` object classes,
   where accurate semantic coverage is lost, ``1 + semantic_weight`` times.

Examples:
    >>> import torch
    >>> from sea_torchrl.camera import Camera
    >>> occ = torch.zeros(1, 12, 12, dtype=torch.bool); occ[0, :, 9] = True      # a wall 3 cells east
    >>> rays = camera_rays(Camera(hfov_deg=10.0, image_width=2, max_depth=8.0), 1.0)
    >>> start = torch.tensor([[[6.5, 6.5]]])                                     # (col, row) in cells
    >>> masks = view_masks(occ, start, 0.0, rays)                                # facing +x (east)
    >>> masks[0, 0].view(12, 12)[6].int().tolist()                               # row 6: up to the wall
    [0, 0, 0, 0, 0, 0, 1, 1, 1, 1, 0, 0]
"""

from __future__ import annotations

import functools
import math
from typing import NamedTuple

import torch

from sea_torchrl.camera import Camera, pixel_ray_slopes
from sea_torchrl.categories import CLASS_NAMES, DOOR, FLOOR, HEIGHTS, VOID, WALL

#: The gain kinds: ``coverage`` (MapEx: visible area weighted by uncertainty) and ``semantic`` (the same,
#: object classes weighted up, for accurate semantic coverage).
GAIN_KINDS = ("coverage", "semantic")
#: Classes whose cells count plainly in the semantic gain: void, structure and floor (a misread among these
#: costs little ASC: they are large and the completion gets them right most often).
PLAIN_CLASSES = (VOID, WALL, FLOOR, DOOR, CLASS_NAMES.index("ceiling"))


class RayFan(NamedTuple):
    """Horizontal rays and their samples, as the renderer casts them.

    Attributes:
        angle: (A,) float32 radians, counter-clockwise, relative to the heading the fan is cast at.
        sample_cells: (K,) float32, each sample's distance along a ray in cells, ``(k + 0.5) * step``.
        in_range: (K, A) bool, the samples within each ray's range.
    """

    angle: torch.Tensor
    sample_cells: torch.Tensor
    in_range: torch.Tensor


def _check_grid(resolution: float, step: float | None) -> float:
    if not resolution > 0:
        raise ValueError(f"resolution must be > 0 metres per cell; got {resolution!r}")
    step = float(resolution if step is None else step)
    if not 0 < step <= resolution:
        raise ValueError(f"step must lie in (0, resolution={resolution}] metres; got {step!r}")
    return step


def _samples(reach: torch.Tensor, resolution: float, step: float) -> tuple[torch.Tensor, torch.Tensor]:
    """Sample distances (K,) float32 cells and in-range (K, A) of rays of ``reach`` (A,) float64 metres, the
    renderer's count ``floor(max reach / step - 0.5) + 1``."""
    k = int(torch.floor(reach.max() / step - 0.5).item()) + 1
    d = (torch.arange(k, dtype=torch.float64) + 0.5) * step  # (K,) metres
    return (d / resolution).float(), d[:, None] <= reach[None, :]


def camera_rays(camera: Camera, resolution: float, *, column_stride: int = 1, step: float | None = None,
                device: torch.device | str = "cpu") -> RayFan:
    """The rays of ``camera``'s image columns ``stride // 2, stride // 2 + stride, ...`` on a grid of
    ``resolution`` metres, sampled every ``step`` metres (default: ``resolution``, the renderer's default),
    each out to its column's range ``max_depth / cos(angle)``.

    The tables are computed as :class:`~sea_torchrl.sim.render.RayCaster` computes its own (float64, then
    float32), so that ``column_stride=1`` and the renderer's ``sample_step`` give its very samples.

    Raises:
        ValueError: a resolution or step that is not > 0, a step above the resolution, a stride < 1.
    """
    step = _check_grid(resolution, step)
    if not (isinstance(column_stride, int) and column_stride >= 1):
        raise ValueError(f"column_stride must be an int >= 1; got {column_stride!r}")
    left = pixel_ray_slopes(camera)[0].double()[column_stride // 2 :: column_stride]
    reach = camera.max_depth * torch.sqrt(1.0 + left**2)  # max_depth / cos(angle)
    cells, in_range = _samples(reach, float(resolution), step)
    return RayFan(torch.atan(left).float().to(device), cells.to(device), in_range.to(device))


class RingRays(NamedTuple):
    """A full circle of rays shared by ``D`` headings: heading ``d`` (``2 pi d / D``) sees the rays
    ``fov[d]`` (D, F) long, each out to the camera's range at that ray's angle off the heading: the samples
    ``in_view`` (D, K, A) bool; ``fan`` the rays (``A = D * rays_per_view`` of them, ray ``a`` at
    ``2 pi a / A``); ``member`` (J, A) long, the headings whose field of view holds each ray (a ray lies in
    at most J of them; ``D`` pads)."""

    fan: RayFan
    fov: torch.Tensor
    in_view: torch.Tensor
    member: torch.Tensor


def ring_rays(camera: Camera, resolution: float, views: int, rays_per_view: int,
              device: torch.device | str = "cpu") -> RingRays:
    """``views * rays_per_view`` rays around the viewpoint, sampled every cell, and which of them (and how
    far) the camera sees at each of ``views`` headings: the rays within half the horizontal field of view
    of the heading, out to ``max_depth / cos(angle off the heading)``.

    Raises:
        ValueError: ``views`` or ``rays_per_view`` not an int >= 1, or ``rays_per_view`` odd (a heading's
            field of view is made of whole ray pairs).
    """
    for name, value in (("views", views), ("rays_per_view", rays_per_view)):
        if not (isinstance(value, int) and value >= 1):
            raise ValueError(f"{name} must be an int >= 1; got {value!r}")
    if rays_per_view % 2:
        raise ValueError(f"rays_per_view must be even; got {rays_per_view}")
    return RingRays(*_ring_table(camera.hfov_deg, camera.max_depth, float(resolution), views, rays_per_view,
                                 str(device)))


@functools.lru_cache(maxsize=16)
def _ring_table(hfov: float, max_depth: float, resolution: float, views: int, per_view: int,
                device: str) -> tuple:
    a = views * per_view
    half = math.radians(hfov) / 2.0
    spacing = 2.0 * math.pi / a
    wide = int(math.floor(half / spacing + 1e-9))  # rays on each side of the heading's own ray
    offsets = torch.arange(-wide, wide + 1)  # (F,)
    reach = max_depth / torch.cos(offsets.double() * spacing)  # (F,) metres
    cells, in_range = _samples(reach, resolution, resolution)  # (K,), (K, F)
    fov = (torch.arange(views)[:, None] * per_view + offsets[None, :]) % a  # (D, F)
    in_view = torch.zeros(views, len(cells), a, dtype=torch.bool)
    in_view.scatter_(2, fov[:, None, :].expand(-1, len(cells), -1), in_range[None].expand(views, -1, -1))
    angle = (torch.arange(a, dtype=torch.float64) * spacing).float()
    holds = in_view.any(1)  # (D, A): heading d sees ray a
    count = int(holds.sum(0).max())
    # The j-th heading holding each ray (D where it has fewer than j + 1).
    order = torch.where(holds, torch.arange(views)[:, None], views).sort(0).values[:count]  # (J, A)
    everywhere = torch.ones(len(cells), a, dtype=torch.bool, device=device)
    fan = RayFan(angle.to(device), cells.to(device), everywhere)
    return fan, fov.to(device), in_view.to(device), order.to(device)


def headings(count: int) -> torch.Tensor:
    """(count,) float32 world headings ``2 pi h / count`` radians, counter-clockwise from +x."""
    if not (isinstance(count, int) and count >= 1):
        raise ValueError(f"headings must be an int >= 1; got {count!r}")
    return torch.arange(count, dtype=torch.float64).mul(2.0 * math.pi / count).float()


def view_cells(occluder: torch.Tensor, start: torch.Tensor, heading: torch.Tensor | float,
               fan: RayFan) -> tuple[torch.Tensor, torch.Tensor]:
    """The cells each ray sample falls in, and whether the camera sees it (no occluder before it).

    A sample's cell is ``floor(start + sample_cells * (cos, sin)(heading + angle))`` in float32, the
    renderer's arithmetic. Samples past the map or the ray's range are not seen; the first occluder along a
    ray is seen, the samples behind it are not.

    Args:
        occluder: (N, H, W) bool, cells that block the view (e.g. predicted walls).
        start: (N, V, 2) float32 viewpoints as continuous ``(col, row)`` cell coordinates (the centre of cell
            ``(r, c)`` is ``(c + 0.5, r + 0.5)``).
        heading: (N, V) float32 world headings (or one float), radians counter-clockwise from +x (the +col
            axis; +row is +y).
        fan: the rays (:func:`camera_rays`, :func:`ring_rays`), on the maps' device.

    Returns:
        ``(cell, seen)``: (N, V, K, A) int64 flat cell indices ``row * W + col`` (-1 off the map) and
        (N, V, K, A) bool.
    """
    if occluder.dtype != torch.bool or occluder.ndim != 3:
        raise TypeError(f"occluder must be (N, H, W) bool, got {occluder.dtype} {tuple(occluder.shape)}")
    n, h, w = occluder.shape
    if start.dtype != torch.float32 or start.ndim != 3 or start.shape[0] != n or start.shape[2] != 2:
        raise TypeError(f"start must be ({n}, V, 2) float32, got {start.dtype} {tuple(start.shape)}")
    if isinstance(heading, torch.Tensor):
        phi = heading.to(torch.float32)[..., None] + fan.angle  # (N, V, A)
    else:
        phi = (fan.angle + float(heading)).expand(n, start.shape[1], -1)
    d = fan.sample_cells[:, None]  # (K, 1)
    col = torch.addcmul(start[..., 0, None, None], d, torch.cos(phi)[:, :, None, :]).floor_()
    row = torch.addcmul(start[..., 1, None, None], d, torch.sin(phi)[:, :, None, :]).floor_()
    on_map = (col >= 0) & (col < w) & (row >= 0) & (row < h) & fan.in_range  # (N, V, K, A)
    flat = torch.where(on_map, row.long() * w + col.long(), -1)
    blocked = occluder.view(n, -1).gather(1, flat.clamp(min=0).view(n, -1)).view(flat.shape) & on_map
    # Seen: on the map, and no occluder at an earlier sample of the ray (a ray leaving the map never comes
    # back: the map is convex).
    before = blocked.cumsum(2, dtype=torch.int32) - blocked.to(torch.int32)
    return flat, on_map & (before == 0)


def first_hits(occluder: torch.Tensor, start: torch.Tensor, heading: torch.Tensor | float,
               fan: RayFan) -> torch.Tensor:
    """(N, V, A) int64: the index of each ray's first occluder sample, -1 where it meets none in range."""
    flat, seen = view_cells(occluder, start, heading, fan)
    n = occluder.shape[0]
    hit = occluder.view(n, -1).gather(1, flat.clamp(min=0).view(n, -1)).view(flat.shape) & seen
    k = hit.to(torch.int8).argmax(2)
    return torch.where(hit.any(2), k, -1)


def scatter_masks(flat: torch.Tensor, seen: torch.Tensor, cells: int) -> torch.Tensor:
    """Seen samples (N, V, K, A) as masks (N, V, cells) bool, each cell once."""
    n, v = flat.shape[:2]
    index = torch.where(seen, flat, cells).view(n * v, -1)  # unseen: a spare last column
    masks = torch.zeros(n * v, cells + 1, dtype=torch.bool, device=flat.device)
    masks.scatter_(1, index, True)
    return masks[:, :cells].view(n, v, cells)


def heading_masks(flat: torch.Tensor, seen: torch.Tensor, ring: RingRays, cells: int) -> torch.Tensor:
    """(N, V, D, cells) bool: what each heading of ``ring`` sees (its rays, out to their range), from
    :func:`view_cells`'s samples cast with ``ring.fan`` at heading 0; one scatter per heading a ray can
    belong to (a ray lies in one or two 79 degree fields of view 45 degrees apart), not one per heading."""
    n, v = flat.shape[:2]
    views = ring.in_view.shape[0]
    masks = torch.zeros(n * v, views * cells + 1, dtype=torch.bool, device=flat.device)
    padded = torch.cat((ring.in_view, torch.zeros_like(ring.in_view[:1])))  # (D + 1, K, A)
    arange = torch.arange(flat.shape[-1], device=flat.device)
    for member in ring.member:  # (A,) the j-th heading of each ray
        keep = seen & padded[member, :, arange].T  # (N, V, K, A)
        index = torch.where(keep, flat + member * cells, views * cells).view(n * v, -1)
        masks.scatter_(1, index, True)
    return masks[:, : views * cells].view(n, v, views, cells)


def view_masks(occluder: torch.Tensor, start: torch.Tensor, heading: torch.Tensor | float,
               fan: RayFan) -> torch.Tensor:
    """(N, V, H * W) bool: the cells the camera sees from each viewpoint (:func:`view_cells`'s seen
    samples, each cell once)."""
    flat, seen = view_cells(occluder, start, heading, fan)
    return scatter_masks(flat, seen, occluder.shape[1] * occluder.shape[2])


def heading_gains(flat: torch.Tensor, seen: torch.Tensor, density: torch.Tensor, ring: RingRays,
                  resolution: float) -> torch.Tensor:
    """(N, V, D) float32 m^2: the weight each heading's field of view sees, as an area integral.

    Each seen sample at ``d`` metres stands for the ring sector ``d * dtheta * dd`` around it, so the gain
    is ``sum density(cell) * d * dtheta * dd`` over the heading's rays: the weight over the visible region,
    without counting cells twice where rays crowd near the viewpoint.

    Args:
        flat, seen: :func:`view_cells`'s, cast with ``ring.fan`` at heading 0.
        density: (N, C) float32 weight per m^2 of each cell.
        ring: :func:`ring_rays`'s; resolution: metres per cell of ``density``'s grid.
    """
    n = flat.shape[0]
    value = density.gather(1, flat.clamp(min=0).view(n, -1)).view(flat.shape) * seen
    dtheta = 2.0 * math.pi / ring.fan.angle.shape[0]
    area = (ring.fan.sample_cells * resolution) * dtheta * resolution  # (K,) m^2 per sample
    per_sample = value * area[:, None]
    return torch.einsum("nvka,dka->nvd", per_sample, ring.in_view.to(per_sample.dtype))


def tall_classes(mount_height: float) -> torch.Tensor:
    """(41,) bool: the classes whose cells block the camera's horizontal view (their typical top,
    :data:`~sea_torchrl.categories.HEIGHTS`, at or above the camera); the camera sees over the others, as the
    renderer does."""
    return torch.from_numpy(mount_height <= HEIGHTS)


def predicted_occluders(labels: torch.Tensor, mount_height: float) -> torch.Tensor:
    """(N, M, M) bool: the cells of a class map (``m_cmplt``, or ``m_proj`` without completion: unknown
    cells are then free) whose class stands above the camera."""
    if labels.dtype != torch.uint8 or labels.ndim != 3:
        raise TypeError(f"labels must be (N, M, M) uint8 class indices, got {labels.dtype} "
                        f"{tuple(labels.shape)}")
    return tall_classes(mount_height).to(labels.device)[labels.long()]


def cell_weights(explored: torch.Tensor, resolution: float, *, kind: str = "coverage",
                 m_conf: torch.Tensor | None = None, labels: torch.Tensor | None = None,
                 uncertainty_weight: float = 1.0, semantic_weight: float = 1.0) -> torch.Tensor:
    """What seeing each cell is worth, m^2: ``area * unknown * ((1 - a) + a * u) * s``.

    ``u = 1 - m_conf`` (1 without ``m_conf``), ``a = uncertainty_weight`` (1: MapEx, uncertainty only; 0:
    the unknown area alone), ``s = 1 + semantic_weight`` on cells whose (predicted) class in ``labels`` is an
    object class for ``kind="semantic"``, else 1. Cells ``labels`` predicts as void (exterior) are worth 0.

    Args:
        explored: (N, M, M) bool, cells seen (worth 0).
        resolution: metres per cell (``area = resolution ** 2``).
        kind: one of :data:`GAIN_KINDS`.
        m_conf: (N, M, M) float32 in [0, 1] or None.
        labels: (N, M, M) uint8 class map (``m_cmplt``) or None.
        uncertainty_weight: in [0, 1].
        semantic_weight: >= 0.

    Returns:
        (N, M, M) float32 m^2.

    Examples:
        >>> explored = torch.tensor([[[True, False, False]]])
        >>> m_conf = torch.tensor([[[1.0, 0.75, 0.0]]])
        >>> cell_weights(explored, 1.0, m_conf=m_conf).tolist()
        [[[0.0, 0.25, 1.0]]]
        >>> cell_weights(explored, 1.0, m_conf=m_conf, uncertainty_weight=0.0).tolist()
        [[[0.0, 1.0, 1.0]]]
    """
    if kind not in GAIN_KINDS:
        raise ValueError(f"kind must be one of {GAIN_KINDS}; got {kind!r}")
    if not 0.0 <= uncertainty_weight <= 1.0:
        raise ValueError(f"uncertainty_weight must lie in [0, 1]; got {uncertainty_weight!r}")
    if not semantic_weight >= 0.0:
        raise ValueError(f"semantic_weight must be >= 0; got {semantic_weight!r}")
    if explored.dtype != torch.bool or explored.ndim != 3:
        raise TypeError(f"explored must be (N, M, M) bool, got {explored.dtype} {tuple(explored.shape)}")
    if m_conf is None:
        u = torch.ones_like(explored, dtype=torch.float32)
    else:
        u = (1.0 - m_conf.float()).clamp(0, 1)
    weight = ((1.0 - uncertainty_weight) + uncertainty_weight * u) * (~explored) * (resolution * resolution)
    if labels is not None:
        weight = weight * (labels != VOID)
        if kind == "semantic":
            plain = torch.zeros(256, dtype=torch.bool, device=labels.device)
            plain[list(PLAIN_CLASSES)] = True
            weight = weight * torch.where(plain[labels.long()], 1.0, 1.0 + semantic_weight)
    return weight


def coarsen(occluder: torch.Tensor, weight: torch.Tensor, factor: int) -> tuple[torch.Tensor, torch.Tensor]:
    """Occluders and weights on a grid ``factor`` times coarser: a coarse cell blocks when any of its cells
    does, and is worth the sum of their weights. (N, M, M) -> (N, M // factor, M // factor) each (M a
    multiple of ``factor``)."""
    n, m, _ = occluder.shape
    if m % factor:
        raise ValueError(f"the map side {m} must be a multiple of coarsen={factor}")
    g = m // factor
    blocks = (n, g, factor, g, factor)
    return occluder.view(blocks).any(4).any(2), weight.view(blocks).sum((2, 4))


def union_gain(masks: torch.Tensor, incidence: torch.Tensor, own: torch.Tensor,
               weight: torch.Tensor) -> torch.Tensor:
    """Gain of the union of several views per candidate: ``sum_c weight_c * [c seen by any of its views]``.

    Args:
        masks: (N, U, C) bool, the views (e.g. waypoint viewpoint x heading) that paths may use.
        incidence: (N, K, U) bool, which views candidate ``k``'s path takes.
        own: (N, K, C) bool, each candidate's own view (its endpoint), always in its union.
        weight: (N, C) float32 m^2 per cell.

    Returns:
        (N, K) float32 m^2; at least ``own``'s gain, and a cell seen from several views counts once.
    """
    hits = torch.bmm(incidence.to(torch.float32), masks.to(torch.float32))  # (N, K, C) views seeing c
    seen = (hits > 0) | own
    return (seen.to(torch.float32) * weight[:, None, :]).sum(-1)
