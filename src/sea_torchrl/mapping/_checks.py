"""Input checks shared by the mapping's public functions: each raises a ValueError or TypeError that names
the bad value and what is allowed, before any work starts."""

from __future__ import annotations

import math

import torch

from sea_torchrl.camera import Camera
from sea_torchrl.categories import NUM_CLASSES


def check_classes(classes: torch.Tensor, name: str) -> None:
    """``classes`` (any shape, integer) lie in ``[0, NUM_CLASSES)``."""
    if classes.numel() and int(classes.max()) >= NUM_CLASSES:
        raise ValueError(f"{name} classes must lie in [0, {NUM_CLASSES}); got max {int(classes.max())}")


def check_resolution(resolution: float) -> None:
    """``resolution`` is a finite number of metres per cell, > 0."""
    if not (isinstance(resolution, (int, float)) and math.isfinite(resolution) and resolution > 0):
        raise ValueError(f"resolution must be a finite number > 0, metres per cell; got {resolution!r}")


def check_depth(depth: torch.Tensor, camera: Camera) -> None:
    """``depth`` is (N, 1, h, w) float with the camera's image size."""
    expected = (1, camera.image_height, camera.image_width)
    if depth.ndim != 4 or tuple(depth.shape[1:]) != expected:
        raise ValueError(f"depth must be (N, {', '.join(map(str, expected))}); got {tuple(depth.shape)}")
    if not depth.dtype.is_floating_point:
        raise TypeError(f"depth must be a float tensor of metres; got {depth.dtype}")


def check_float(tensor: torch.Tensor, name: str, width: int, n: int | None = None) -> None:
    """``tensor`` is (n, width) float (any number of rows when ``n`` is None)."""
    if tensor.ndim != 2 or tensor.shape[1] != width or (n is not None and tensor.shape[0] != n):
        rows = "N" if n is None else n
        raise ValueError(f"{name} must have shape ({rows}, {width}); got {tuple(tensor.shape)}")
    if not tensor.dtype.is_floating_point:
        raise TypeError(f"{name} must be a float tensor; got {tensor.dtype}")


def check_cells(tensor: torch.Tensor, name: str, n: int) -> None:
    """``tensor`` is (n, 2) integer cells ``(row, col)``."""
    if tuple(tensor.shape) != (n, 2) or tensor.dtype.is_floating_point or tensor.dtype == torch.bool:
        raise ValueError(f"{name} must be ({n}, 2) integer cells; got {tuple(tensor.shape)} {tensor.dtype}")
