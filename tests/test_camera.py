"""view_geometry against the analytic range and incidence of planes seen by the pinhole camera."""

import math

import pytest
import torch

from sea_torchrl.camera import Camera, pixel_ray_slopes, view_geometry


@pytest.mark.parametrize("tilt_deg", [0.0, 30.0, 60.0])
def test_tilted_wall_matches_the_analytic_cosine(tilt_deg: float) -> None:
    # A vertical plane x cos(t) + y sin(t) = d, camera frame (x forward, y left): z = d / (cos t + a sin t).
    cam, t, d = Camera(), math.radians(tilt_deg), 2.0
    a, b = pixel_ray_slopes(cam)
    facing = math.cos(t) + a * math.sin(t)
    z = torch.where(facing > 0.3, d / facing.clamp(min=0.3), 0.0)  # columns that see the plane
    z = z.expand(cam.image_height, -1).contiguous()
    rng, cos = view_geometry(z[None, None], cam)
    ray = torch.sqrt(1 + a[None, :] ** 2 + b[:, None] ** 2)
    expected = facing[None, :].abs() / ray
    inner = torch.zeros_like(z, dtype=torch.bool)
    inner[:, 1:-1] = (z[:, :-2] > 0) & (z[:, 2:] > 0)  # both column neighbours on the plane
    assert inner.sum() > 0.5 * z.numel()
    assert torch.allclose(cos[0][inner], expected[inner], atol=2e-3)
    assert torch.allclose(rng[0], z * ray, rtol=1e-6)


def test_floor_reads_the_sine_of_the_depression_and_missing_depth_reads_zero() -> None:
    cam = Camera()
    a, b = pixel_ray_slopes(cam)
    z = torch.where(b[:, None] < -0.2, cam.mount_height / (-b[:, None]).clamp(min=1e-6), 0.0)
    z = z.expand(-1, cam.image_width).contiguous()
    rng, cos = view_geometry(z[None, None], cam)
    ray = torch.sqrt(1 + a[None, :] ** 2 + b[:, None] ** 2)
    rows = (b < -0.25) & (torch.arange(cam.image_height) < cam.image_height - 1)  # central differences
    assert torch.allclose(cos[0][rows], (-b[:, None] / ray).expand_as(cos[0])[rows], atol=5e-3)
    assert bool((cos[0][b >= -0.2] == 0).all()) and bool((rng[0][b >= -0.2] == 0).all())
    near, far = cos[0, -1, 64], cos[0, int(torch.nonzero(rows)[0]), 64]
    assert near > far  # the floor is seen more obliquely farther away


def test_bad_depth_is_refused_naming_the_shape() -> None:
    with pytest.raises(ValueError, match=r"\(N, 1, 128, 128\) float32"):
        view_geometry(torch.ones(1, 1, 64, 64), Camera())
