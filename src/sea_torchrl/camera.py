"""Pinhole camera model shared by the renderer and the map projection.

Frames: the camera looks along the agent's heading. A pixel ``(r, c)`` has its centre at
``(c + 0.5, r + 0.5)``; its ray in the camera frame is
``(forward, left, up) = (1, (cx - c - 0.5) / fx, (cy - r - 0.5) / fy)``. A depth image stores, per pixel,
the *forward* distance in metres (z-depth, Habitat's convention), 0 where nothing was hit within
``max_depth``.

Examples:
    >>> cam = Camera()
    >>> round(cam.fx, 3), cam.cx
    (77.638, 64.0)
    >>> left, up = pixel_ray_slopes(cam)
    >>> left.shape, up.shape
    (torch.Size([128]), torch.Size([128]))
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch


@dataclass
class Camera:
    """Egocentric RGB-D camera (defaults: SemExp's 79 degree HFOV, 128x128, 0.88 m high, 5 m range).

    Args:
        mount_height: camera height above the floor, metres.
        hfov_deg: horizontal field of view, degrees, in (0, 180).
        image_width: pixels.
        image_height: pixels; pixels are square, so the vertical FOV follows from the aspect.
        max_depth: depth range, metres; farther surfaces read 0.
    """

    mount_height: float = 0.88
    hfov_deg: float = 79.0
    image_width: int = 128
    image_height: int = 128
    max_depth: float = 5.0

    # Not frozen: hydra uses this dataclass as a structured-config node, and frozen nodes refuse overrides.

    def __post_init__(self) -> None:
        if not 0.0 < self.hfov_deg < 180.0:
            raise ValueError(f"hfov_deg must lie in (0, 180) degrees; got {self.hfov_deg}")
        for name in ("image_width", "image_height"):
            value = getattr(self, name)
            if not isinstance(value, int) or value < 1:
                raise ValueError(f"{name} must be a positive int; got {value!r}")
        if self.mount_height <= 0.0 or self.max_depth <= 0.0:
            raise ValueError(
                f"mount_height and max_depth must be > 0 metres; got {self.mount_height}, {self.max_depth}"
            )

    @property
    def fx(self) -> float:
        """Focal length in pixels (horizontal and vertical: square pixels)."""
        return (self.image_width / 2.0) / math.tan(math.radians(self.hfov_deg) / 2.0)

    @property
    def fy(self) -> float:
        return self.fx

    @property
    def cx(self) -> float:
        return self.image_width / 2.0

    @property
    def cy(self) -> float:
        return self.image_height / 2.0


def pixel_ray_slopes(
    camera: Camera, device: torch.device | str | None = None
) -> tuple[torch.Tensor, torch.Tensor]:
    """Per-column and per-row slopes of pixel rays in the camera frame.

    Returns:
        left: (image_width,) float32, ``left / forward`` of each column's ray (positive = left of the axis).
        up: (image_height,) float32, ``up / forward`` of each row's ray (positive = above the axis); rows
            go top to bottom, so ``up`` decreases with the row index.
    """
    cols = torch.arange(camera.image_width, dtype=torch.float32, device=device) + 0.5
    rows = torch.arange(camera.image_height, dtype=torch.float32, device=device) + 0.5
    return (camera.cx - cols) / camera.fx, (camera.cy - rows) / camera.fy


def ray_lengths(camera: Camera, device: torch.device | str | None = None) -> torch.Tensor:
    """(image_height, image_width) float32 length ``sqrt(1 + left**2 + up**2)`` of each pixel's ray
    ``(1, left, up)`` (:func:`pixel_ray_slopes`), as :func:`view_geometry` computes it (a CPU kernel that
    repeats view_geometry takes this table rather than its own square roots: see :func:`sqrt32`).

    Examples:
        >>> round(float(ray_lengths(Camera(image_width=2, image_height=2, hfov_deg=90.0))[0, 0]), 4)
        1.2247
    """
    a, b = pixel_ray_slopes(camera, device=device)
    return torch.sqrt(1.0 + a[None, :] ** 2 + b[:, None] ** 2)


def sqrt32(x: torch.Tensor) -> torch.Tensor:
    """The correctly rounded square root of float32 ``x`` (as IEEE ``sqrtss``, numba's ``np.sqrt``).

    torch's CPU float32 ``sqrt`` (MKL's vector math) is off by one unit in the last place on about 16 % of
    inputs (measured on uniform draws), so a compiled kernel could not repeat it; the float64 root rounded
    to float32 is the correctly rounded one (a float64 root within one of its units lies closer to the true
    root than any float32 rounding boundary can: those are at least 2**-50.5 of it away).

    Examples:
        >>> float(sqrt32(torch.tensor([2.0]))[0]) == float(torch.tensor(2.0 ** 0.5, dtype=torch.float32))
        True
    """
    return torch.sqrt(x.double()).float()


def view_geometry(depth: torch.Tensor, camera: Camera) -> tuple[torch.Tensor, torch.Tensor]:
    """Range and obliquity of the surface seen by each pixel, from a depth image alone.

    The surface normal comes from the depth image's central differences (one-sided where a neighbour is
    missing or off the image). With ``r = (1, a, b)`` a pixel's ray (:func:`pixel_ray_slopes`), ``z`` its
    forward depth and ``p = dz/da``, ``q = dz/db`` the depth derivatives per unit slope, the normal of the
    surface ``z * r`` is parallel to ``(z + p a + q b, -p, -q)`` and meets the ray with
    ``cos = z / (|(z + p a + q b, -p, -q)| |r|)``: 1 head-on, 0 grazing. A frontal wall gives the ray's
    off-axis cosine, the floor the sine of the ray's depression. Depth edges (an object in front of a
    wall) read as grazing: a segmenter errs there too.

    Args:
        depth: (N, 1, h, w) float32 forward depth, metres, 0 = no reading; ``h, w`` the camera's.
        camera: the intrinsics.

    Returns:
        ``(range, cos)``: (N, h, w) float32 each: distance along the ray, metres (0 where no reading), and
        the cosine of the angle between the ray and the surface normal, in [0, 1] (0 where no reading).

    Examples:
        >>> cam = Camera(image_width=4, image_height=4, hfov_deg=90.0)
        >>> rng, cos = view_geometry(torch.full((1, 1, 4, 4), 2.0), cam)  # a frontal wall at 2 m
        >>> round(float(rng[0, 1, 1]), 4), round(float(cos[0, 1, 1]), 4)  # ray slopes (0.25, 0.25)
        (2.1213, 0.9428)
    """
    if not (isinstance(depth, torch.Tensor) and depth.dtype == torch.float32 and depth.ndim == 4
            and tuple(depth.shape[1:]) == (1, camera.image_height, camera.image_width)):
        raise ValueError(
            f"depth must be (N, 1, {camera.image_height}, {camera.image_width}) float32; got "
            f"{getattr(depth, 'dtype', type(depth))} {tuple(getattr(depth, 'shape', ()))}"
        )
    a, b = pixel_ray_slopes(camera, device=depth.device)
    z = depth[:, 0]
    valid = z > 0
    ray = ray_lengths(camera, device=depth.device)
    p = _slope_derivative(z, valid, -1, 1.0 / camera.fx)  # along columns: a falls by 1 / fx per pixel
    q = _slope_derivative(z, valid, -2, 1.0 / camera.fy)
    normal = sqrt32((z + p * a[None, None, :] + q * b[None, :, None]) ** 2 + p * p + q * q)
    cos = torch.where(valid, z / (normal * ray).clamp(min=1e-12), 0.0).clamp_(max=1.0)
    return torch.where(valid, z * ray, 0.0), cos


def _slope_derivative(z: torch.Tensor, valid: torch.Tensor, dim: int, step: float) -> torch.Tensor:
    """``dz / d(slope)`` along ``dim`` of (N, h, w) depths: central differences over valid neighbours,
    one-sided where one is missing, 0 where both are; the slope falls by ``step`` per pixel."""
    n = z.shape[dim]
    idx = torch.arange(n, device=z.device)
    before, after = (idx - 1).clamp(min=0), (idx + 1).clamp(max=n - 1)
    zb, za = z.index_select(dim, before), z.index_select(dim, after)
    vb = valid.index_select(dim, before) & (before != idx).view(*([-1] if dim == -1 else [-1, 1]))
    va = valid.index_select(dim, after) & (after != idx).view(*([-1] if dim == -1 else [-1, 1]))
    zb, za = torch.where(vb, zb, z), torch.where(va, za, z)
    pixels = vb.to(z.dtype) + va.to(z.dtype)
    # The slope decreases with the index, so dz/d(slope) = -(dz/d(index)) / step.
    return torch.where(pixels > 0, (zb - za) / (pixels * step).clamp(min=step), 0.0)
