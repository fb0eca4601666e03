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
