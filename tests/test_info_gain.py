"""The information gain's ray casts and weights (sea_torchrl.planning.info_gain) on hand-made maps, and the
visible-area cast against the renderer on an exact map."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from sea_torchrl.camera import Camera, pixel_ray_slopes
from sea_torchrl.categories import CLASS_INDEX, FLOOR, WALL
from sea_torchrl.planning.info_gain import (
    camera_rays,
    cell_weights,
    coarsen,
    first_hits,
    heading_gains,
    heading_masks,
    predicted_occluders,
    ring_rays,
    union_gain,
    view_cells,
    view_masks,
)
from sea_torchrl.sim.render import RayCaster
from sea_torchrl.sim.scene import Scene, SceneTensors


def walled_scene(seed: int = 0, size: int = 90, resolution: float = 0.1) -> Scene:
    """A closed box of walls 2.5 m high with a few wall pillars and an inner wall with a door."""
    rng = np.random.default_rng(seed)
    sem = np.full((size, size), FLOOR, np.uint8)
    sem[[0, -1], :] = WALL
    sem[:, [0, -1]] = WALL
    sem[40:42, 5:70] = WALL
    sem[40:42, 30:38] = FLOOR  # a door
    for _ in range(8):
        r, c = rng.integers(3, size - 6, 2)
        sem[r : r + rng.integers(1, 4), c : c + rng.integers(1, 4)] = WALL
    return Scene.from_grids(sem, np.where(sem == WALL, 2.5, 0.0).astype(np.float32), resolution=resolution)


def test_camera_ray_cast_equals_the_renderer_on_an_exact_map():
    """Every image column's first hit in the cast is the renderer's: the depth of the row just above the
    horizon (it sees walls only, never floor or ceiling within range) is the near face of the cast's first
    occluder sample times the column's cosine, and 0 exactly where the cast meets no occluder in range."""
    scene = walled_scene()
    camera = Camera()
    res = scene.resolution
    caster = RayCaster(camera, res)
    rng = np.random.default_rng(1)
    free = np.argwhere(scene.semantic == FLOOR)
    picks = free[rng.choice(len(free), 12, replace=False)]
    pose = torch.tensor([[(c + rng.uniform(0.05, 0.95)) * res, (r + rng.uniform(0.05, 0.95)) * res,
                          rng.uniform(-math.pi, math.pi)] for r, c in picks], dtype=torch.float32)
    n = len(pose)
    depth, _ = caster(SceneTensors.stack([scene]), torch.zeros(n, dtype=torch.long), pose)
    row = camera.image_height // 2 - 1  # up = 0.5 / fy > 0: rises 3.5 cm over 5.4 m
    # The renderer's grid has a one-cell empty border and adds 1 to the agent's cell coordinates first.
    occluder = torch.nn.functional.pad(torch.from_numpy(scene.semantic == WALL), (1, 1, 1, 1))[None]
    occluder = occluder.expand(n, -1, -1).contiguous()
    start = torch.stack((pose[:, 0] / res + 1.0, pose[:, 1] / res + 1.0), -1)[:, None]
    fan = camera_rays(camera, res)
    hits = first_hits(occluder, start, pose[:, 2:3], fan)[:, 0]  # (n, w)
    cos_alpha = 1.0 / torch.sqrt(1.0 + pixel_ray_slopes(camera)[0].double() ** 2)
    d = (torch.arange(fan.sample_cells.shape[0], dtype=torch.float64) + 0.5) * res
    near = torch.cat([d[:1], d[1:] - 0.5 * res])
    front = (near[:, None] * cos_alpha[None, :]).float()  # (K, w), the renderer's table
    expected = torch.where(hits >= 0, front.gather(0, hits.clamp(min=0)), 0.0)
    assert (hits >= 0).float().mean() > 0.5  # most columns meet a wall within range
    assert torch.equal(depth[:, 0, row], expected)


def test_cast_sees_up_to_and_including_the_first_occluder_only():
    occ = torch.zeros(1, 9, 9, dtype=torch.bool)
    occ[0, 4, 6] = True
    fan = camera_rays(Camera(hfov_deg=1.0, image_width=1, max_depth=20.0), 1.0)
    mask = view_masks(occ, torch.tensor([[[2.5, 4.5]]]), 0.0, fan)[0, 0].view(9, 9)
    # The first sample lies half a cell ahead (col 3), as the renderer's; the wall at col 6 is seen, not past.
    assert mask[4].int().tolist() == [0, 0, 0, 1, 1, 1, 1, 0, 0]
    assert mask.sum() == 4
    # Facing west it runs off the map after cols 2, 1, 0; nothing wraps around.
    west = view_masks(occ, torch.tensor([[[2.5, 4.5]]]), math.pi, fan)[0, 0].view(9, 9)
    assert west[4].int().tolist() == [1, 1, 1, 0, 0, 0, 0, 0, 0] and west.sum() == 3


def test_ring_headings_see_the_camera_field_of_view_and_range():
    camera = Camera()
    ring = ring_rays(camera, 0.15, views=8, rays_per_view=8)
    a = ring.fan.angle.shape[0]
    assert a == 64 and ring.fov.shape == (8, 15)  # 14 ray gaps of 5.625 deg = 78.75 deg <= 79 deg
    offsets = ((ring.fov - ring.fov[:, 7:8] + a // 2) % a) - a // 2
    assert offsets[0].tolist() == list(range(-7, 8))
    reach = ring.fan.sample_cells[ring.in_view[0].any(1)].max() * 0.15
    assert 5.0 < reach <= 5.0 / math.cos(math.radians(39.5)) + 0.15  # the edge rays reach farther
    # Heading masks of the open plane: the field of view of heading d, a 79 degree sector about d * 45 deg.
    side = 101  # the longest ray, 43.3 cells, stays on the map
    occ = torch.zeros(1, side, side, dtype=torch.bool)
    flat, seen = view_cells(occ, torch.tensor([[[50.5, 50.5]]]), 0.0, ring.fan)
    masks = heading_masks(flat, seen, ring, side * side)[0, 0]  # (8, C)
    centred = torch.arange(side) + 0.5 - 50.5
    rows, cols = torch.meshgrid(centred, centred, indexing="ij")
    bearing = torch.atan2(rows, cols).flatten()
    for d in range(8):
        far = masks[d] & (rows.flatten() ** 2 + cols.flatten() ** 2 > 9)  # cell centres near the origin aside
        off = torch.remainder(bearing[far] - d * math.pi / 4 + math.pi, 2 * math.pi) - math.pi
        assert off.abs().max() < math.radians(39.5) + 0.35 and masks[d].sum() > 0.9 * masks[0].sum()
    # The area integral of a uniform density over a heading's view: sum over its rays of range^2 / 2 times
    # the ray spacing, the same at every heading on the open plane.
    gains = heading_gains(flat, seen, torch.ones(1, side * side), ring, 1.0)[0, 0]
    spacing = 2 * math.pi / a
    reach = 5.0 / 0.15 / torch.cos(torch.arange(-7, 8, dtype=torch.float64) * spacing)  # cells
    expected = float((reach**2 / 2).sum() * spacing)
    assert torch.allclose(gains, gains[0]) and abs(gains[0].item() / expected - 1) < 0.03


def test_union_gain_counts_a_cell_once_and_is_at_least_the_endpoint():
    masks = torch.tensor([[[1, 1, 0, 0], [0, 1, 1, 0], [0, 0, 0, 1]]], dtype=torch.bool)  # (1, U=3, C=4)
    weight = torch.tensor([[1.0, 2.0, 4.0, 8.0]])
    own = torch.tensor([[[0, 1, 0, 0], [0, 0, 0, 0]]], dtype=torch.bool)  # (1, K=2, C)
    incidence = torch.tensor([[[1, 1, 0], [0, 0, 0]]], dtype=torch.bool)
    gain = union_gain(masks, incidence, own, weight)
    assert gain.tolist() == [[7.0, 0.0]]  # cells 0, 1, 2 once each (cell 1 is seen three times)
    assert (gain >= (own * weight[:, None]).sum(-1)).all()


def test_cell_weights_and_occluders():
    explored = torch.tensor([[[True, False, False, False]]])
    m_conf = torch.tensor([[[1.0, 0.5, 0.5, 0.5]]])
    labels = torch.tensor([[[2, 2, 0, 3]]], dtype=torch.uint8)  # floor, floor, void (exterior), chair
    cov = cell_weights(explored, 0.5, m_conf=m_conf, labels=labels)
    sem = cell_weights(explored, 0.5, kind="semantic", m_conf=m_conf, labels=labels, semantic_weight=2.0)
    assert cov.tolist() == [[[0.0, 0.125, 0.0, 0.125]]]  # area 0.25 * uncertainty 0.5; void is worth 0
    assert sem.tolist() == [[[0.0, 0.125, 0.0, 0.375]]]  # the chair counts 1 + 2 times
    classes = [[[WALL, FLOOR, CLASS_INDEX["table"], CLASS_INDEX["chair"]]]]
    occ = predicted_occluders(torch.tensor(classes, dtype=torch.uint8), Camera().mount_height)
    assert occ.tolist() == [[[True, False, False, True]]]  # wall, floor, table (0.75 m), chair (0.9 m)
    with pytest.raises(ValueError, match="kind must be one of"):
        cell_weights(explored, 0.5, kind="area")
    with pytest.raises(ValueError, match="uncertainty_weight must lie in"):
        cell_weights(explored, 0.5, uncertainty_weight=1.5)
    o, w = coarsen(torch.eye(4, dtype=torch.bool)[None], torch.ones(1, 4, 4), 2)
    assert o.tolist() == [[[True, False], [False, True]]] and w.tolist() == [[[4.0, 4.0], [4.0, 4.0]]]
