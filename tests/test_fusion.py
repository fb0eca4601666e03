"""Evidence fusion (``fuse_window`` with ``ViewEvidence``) on hand-made scenes: frontal walls seen from near
and far, with labels made wrong by hand at rates that rise with range."""

from __future__ import annotations

import pytest
import torch

from sea_torchrl.camera import Camera
from sea_torchrl.categories import CLASS_INDEX, WALL
from sea_torchrl.mapping import (
    FUSION_MODES,
    FrameProjection,
    ViewEvidence,
    fuse_window,
    project_frame,
    view_quality,
    vote_weight,
)
from sea_torchrl.mapping.frame import CLASS_MASK

CAM = Camera(image_width=16, image_height=16, hfov_deg=60.0, max_depth=5.0)
RES = 0.1
MAP = 120  # 12 m: the agent at (2, 6) m, walls up to 4.5 m east of it
NEAR, FAR = 1.0, 4.5  # metres to the wall
WALL_X = 6.55  # world x of every wall face, mid-cell: the views from near and far see the same cells
#: Label error rates (of a whole frame: errors are coherent) near and far: a segmenter at 1 m and 4.5 m.
WRONG_NEAR, WRONG_FAR = 0.2, 0.6
CHAIR, TABLE = CLASS_INDEX["chair"], CLASS_INDEX["table"]
BACKENDS = ("torch", "kernel")


def wall_frame(n: int, distance: float, labels: torch.Tensor, backend: str) -> FrameProjection:
    """``n`` agents at (WALL_X - distance, 6.05) m facing +x, each before the frontal wall at ``WALL_X``
    whose every pixel reads ``labels[i]``, projected with the view quality (near range 1 m)."""
    depth = torch.full((n, 1, CAM.image_height, CAM.image_width), distance)
    semantic = labels.to(torch.uint8).view(n, 1, 1).expand(n, CAM.image_height, CAM.image_width).contiguous()
    pose = torch.tensor([[WALL_X - distance, 6.05, 0.0]]).expand(n, 3)
    return project_frame(depth, semantic, pose, CAM, RES, torch.zeros(n, 2), backend=backend, near_range=1.0)


def empty_maps(n: int, fusion: str):
    grid = (n, MAP, MAP)
    maps = (torch.zeros(grid, dtype=torch.uint8), torch.zeros(grid, dtype=torch.bool),
            torch.zeros(grid, dtype=torch.bool))
    return maps, ViewEvidence.empty(fusion, grid, torch.device("cpu"))


def wall_cells(frame: FrameProjection) -> torch.Tensor:
    """(n, H, W) bool: the map cells a frame's wall points (the obstacle band, under the camera) fall in."""
    cells = torch.zeros(frame.corner.shape[0], MAP, MAP, dtype=torch.bool)
    obstacle = frame.obstacle
    for i in range(len(cells)):
        rows, cols = obstacle[i].nonzero().unbind(1)
        cells[i, rows + frame.corner[i, 0], cols + frame.corner[i, 1]] = True
    return cells


def noisy_labels(n: int, wrong: float, generator: torch.Generator) -> torch.Tensor:
    """(n,) per-frame labels: WALL, or with probability ``wrong`` another class (not void, not wall)."""
    other = torch.randint(3, 41, (n,), generator=generator)
    return torch.where(torch.rand(n, generator=generator) < wrong, other, WALL)


def accuracy(labels: torch.Tensor, cells: torch.Tensor) -> float:
    return float((labels[cells] == WALL).float().mean())


@pytest.mark.parametrize("backend", BACKENDS)
def test_quality_ranks_near_head_on_views_above_far_ones(backend):
    near, far = (wall_frame(1, d, torch.tensor([WALL]), backend) for d in (NEAR, FAR))
    assert near.quality.min() > far.quality.max()
    assert int(near.quality.max()) > 200 and int(far.quality.max()) < 60  # about 255 / range in m


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("fusion", ["best_view", "votes"])
def test_five_near_views_are_more_often_right_than_one_far_view(fusion, backend):
    # 200 walls seen five times from 1 m, then once from 4.5 m; 200 others once from 4.5 m.
    g, n = torch.Generator().manual_seed(0), 200
    revisited, evidence = empty_maps(n, fusion)
    for _ in range(5):
        near = wall_frame(n, NEAR, noisy_labels(n, WRONG_NEAR, g), backend)
        fuse_window(*revisited, near, backend, evidence)
    far = wall_frame(n, FAR, noisy_labels(n, WRONG_FAR, g), backend)
    fuse_window(*revisited, far, backend, evidence)
    once, once_evidence = empty_maps(n, fusion)
    fuse_window(*once, wall_frame(n, FAR, noisy_labels(n, WRONG_FAR, g), backend), backend, once_evidence)
    cells = wall_cells(far) & wall_cells(near)  # the cells the near views saw too
    assert int(cells[0].sum()) >= 3
    assert accuracy(once[0], cells) < 1 - WRONG_FAR + 0.1
    # best view: the last near view decides (about 1 - WRONG_NEAR); votes: the majority of five near views.
    assert accuracy(revisited[0], cells) > (1 - WRONG_NEAR - 0.1 if fusion == "best_view" else 0.9)
    assert int(evidence.views[cells].min()) == 6 and int(once_evidence.views[cells].max()) == 1


@pytest.mark.parametrize("backend", BACKENDS)
def test_last_mode_lets_the_later_far_view_win(backend):
    g, n = torch.Generator().manual_seed(1), 200
    maps, evidence = empty_maps(n, "last")
    assert evidence is None
    for _ in range(5):
        fuse_window(*maps, wall_frame(n, NEAR, noisy_labels(n, WRONG_NEAR, g), backend), backend)
    far_labels = noisy_labels(n, WRONG_FAR, g)
    far = wall_frame(n, FAR, far_labels, backend)
    fuse_window(*maps, far, backend)
    cells = wall_cells(far)
    assert torch.equal(maps[0][cells], far_labels.view(n, 1, 1).expand(n, MAP, MAP)[cells].to(torch.uint8))


@pytest.mark.parametrize("backend", BACKENDS)
def test_best_view_keeps_a_near_label_against_a_later_far_view_but_takes_a_better_one(backend):
    maps, evidence = empty_maps(1, "best_view")
    cells = wall_cells(wall_frame(1, FAR, torch.tensor([WALL]), backend))[0]
    fuse_window(*maps, wall_frame(1, FAR, torch.tensor([TABLE]), backend), backend, evidence)
    assert bool((maps[0][0][cells] == TABLE).all())
    near = wall_frame(1, NEAR, torch.tensor([CHAIR]), backend)  # the same wall cells from nearer
    fuse_window(*maps, near, backend, evidence)
    near_cells = wall_cells(near)[0]
    assert bool((maps[0][0][near_cells & cells] == CHAIR).all()) and bool((near_cells & cells).any())
    held = evidence.score[0][near_cells & cells].clone()
    fuse_window(*maps, wall_frame(1, FAR, torch.tensor([TABLE]), backend), backend, evidence)  # worse
    assert bool((maps[0][0][near_cells & cells] == CHAIR).all())
    assert torch.equal(evidence.score[0][near_cells & cells], held)


@pytest.mark.parametrize("backend", BACKENDS)
def test_best_view_ties_go_to_the_newest_view_and_void_changes_nothing(backend):
    maps, evidence = empty_maps(1, "best_view")
    for label in (TABLE, CHAIR):
        fuse_window(*maps, wall_frame(1, NEAR, torch.tensor([label]), backend), backend, evidence)
    cells = wall_cells(wall_frame(1, NEAR, torch.tensor([WALL]), backend))[0]
    assert bool((maps[0][0][cells] == CHAIR).all())
    fuse_window(*maps, wall_frame(1, NEAR, torch.tensor([0]), backend), backend, evidence)  # void
    assert bool((maps[0][0][cells] == CHAIR).all())
    assert int(evidence.views[0][cells].min()) == 3  # void views count as views


def relabelled(frame: FrameProjection, label: int, quality: int | None = None) -> FrameProjection:
    """``frame`` with every cell's class set to ``label`` (and its quality to ``quality``)."""
    quality = frame.quality if quality is None else torch.full_like(frame.quality, quality)
    return FrameProjection(frame.cells, (frame.keys & ~CLASS_MASK) + label, frame.corner, frame.size, quality)


@pytest.mark.parametrize("backend", BACKENDS)
def test_votes_weigh_views_by_quality_and_ties_keep_the_leader(backend):
    maps, evidence = empty_maps(1, "votes")
    near = wall_frame(1, NEAR, torch.tensor([CHAIR]), backend)
    cells = wall_cells(near)[0]
    fuse_window(*maps, near, backend, evidence)
    assert int(evidence.score[0][cells].max()) == int(vote_weight(near.quality).max()) == 16
    assert int(evidence.runner[0].max()) == 0
    fuse_window(*maps, relabelled(near, TABLE), backend, evidence)  # as much weight for TABLE: a tie
    assert bool((maps[0][0][cells] == CHAIR).all()) and bool((evidence.runner[0][cells] == TABLE).all())
    fuse_window(*maps, relabelled(near, TABLE, quality=16), backend, evidence)  # one more small vote
    assert bool((maps[0][0][cells] == TABLE).all()) and bool((evidence.runner[0][cells] == CHAIR).all())
    # Four far views of a third class (weight 4 each at 4.5 m) push the runner-up out, not the leader.
    far_weight = int(vote_weight(wall_frame(1, FAR, torch.tensor([WALL]), backend).quality).max())
    assert far_weight == 4
    for _ in range(4):
        fuse_window(*maps, relabelled(near, WALL, quality=48), backend, evidence)
    assert bool((maps[0][0][cells] == TABLE).all()) and bool((evidence.runner[0][cells] == WALL).all())


def test_vote_weights_stay_in_a_byte_halving_both():
    maps, evidence = empty_maps(1, "votes")
    frame = wall_frame(1, NEAR, torch.tensor([CHAIR]), "torch")
    cells = wall_cells(frame)[0]
    for _ in range(40):
        fuse_window(*maps, frame, "torch", evidence)
    assert int(evidence.score[0][cells].max()) <= 255 and int(evidence.score[0][cells].min()) > 100
    assert int(evidence.views[0][cells].min()) == 40


def test_views_saturate_at_255():
    maps, evidence = empty_maps(1, "best_view")
    evidence.views.fill_(254)
    frame = wall_frame(1, NEAR, torch.tensor([CHAIR]), "torch")
    for _ in range(2):
        fuse_window(*maps, frame, "kernel", evidence)
    assert int(evidence.views[0][wall_cells(frame)[0]].min()) == 255


def test_a_cell_listed_twice_counts_once():
    win = torch.zeros(1, 3, 3, dtype=torch.uint8)
    win[0, 1, 1] = CHAIR
    frame = FrameProjection.from_maps(win, win > 0, win > 0, torch.tensor([[0, 0]]),
                                      quality=torch.full((1, 3, 3), 200, dtype=torch.uint8))
    twice = FrameProjection(frame.cells.repeat(2), frame.keys.repeat(2), frame.corner, 3,
                            frame.quality.repeat(2))
    for backend in BACKENDS:
        maps, evidence = empty_maps(1, "votes")
        fuse_window(*maps, twice, backend, evidence)
        assert int(evidence.views[0, 1, 1]) == 1 and int(evidence.score[0, 1, 1]) == int(vote_weight(
            torch.tensor(200, dtype=torch.uint8)))


def test_view_quality_of_no_reading_is_zero_and_grows_closer():
    # Seven frontal walls (one per env) seen by a narrow camera: the centre pixel's quality.
    depth = torch.tensor([0.0, -1.0, float("nan"), 4.0, 2.0, 1.0, 0.5]).view(7, 1, 1, 1).expand(7, 1, 7, 7)
    quality = view_quality(depth.contiguous(), Camera(image_width=7, image_height=7, hfov_deg=1.0), 1.0)
    centre = quality[:, 3, 3].tolist()
    assert centre[:3] == [0, 0, 0]
    assert centre[3:] == [64, 128, 255, 255]  # 255 / range in m, closer than near_range alike


def test_bad_modes_and_missing_quality_are_refused():
    modes = r"\('last', 'best_view', 'votes'\)"
    with pytest.raises(ValueError, match=rf"fusion must be one of {modes}; got 'vote'"):
        ViewEvidence.empty("vote", (1, 2, 2), torch.device("cpu"))
    maps, evidence = empty_maps(1, "best_view")
    win = torch.ones(1, 3, 3, dtype=torch.uint8)
    frame = FrameProjection.from_maps(win, win > 1, win > 0, torch.tensor([[0, 0]]))
    with pytest.raises(ValueError, match="near_range"):
        fuse_window(*maps, frame, evidence=evidence)
    with pytest.raises(ValueError, match="evidence.data"):
        fuse_window(*maps, frame, evidence=ViewEvidence(evidence.data[:, :2].contiguous()))
    with pytest.raises(ValueError, match="near_range must be a finite number of metres > 0; got 0"):
        view_quality(torch.ones(1, 1, 16, 16), CAM, 0)
    assert FUSION_MODES == ("last", "best_view", "votes")
