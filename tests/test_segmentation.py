"""SegmentationNoise / corrupt_observation: identity when off, each knob alone, seeding."""

from __future__ import annotations

import math

import pytest
import torch

from sea_torchrl.categories import CLASS_INDEX, FLOOR, NUM_CLASSES, WALL
from sea_torchrl.sim.segmentation import (
    SIMILAR_CLASS_GROUPS,
    SIMILAR_COUNT,
    SIMILAR_TABLE,
    SegmentationNoise,
    bernoulli_positions,
    corrupt_observation,
    random_words,
)

N, H, W = 6, 48, 64
OFF = {"confusion_prob": 0.0, "boundary_prob": 0.0, "flip_prob": 0.0, "missing_prob": 0.0,
       "depth_noise_std": 0.0, "region_prob": 0.0}


def only(**knobs: float) -> SegmentationNoise:
    return SegmentationNoise(**{**OFF, **knobs})


def frames(seed: int = 0) -> tuple[torch.Tensor, torch.Tensor]:
    """Blocky label images (rectangles of several classes) and depths with some zeros (no reading)."""
    gen = torch.Generator().manual_seed(seed)
    coarse = torch.randint(0, NUM_CLASSES, (N, H // 8, W // 8), generator=gen, dtype=torch.uint8)
    semantic = coarse.repeat_interleave(8, 1).repeat_interleave(8, 2).contiguous()
    depth = torch.rand((N, 1, H, W), generator=gen) * 5.0
    depth[:, :, :5] = 0.0
    return depth, semantic


def similar_sets() -> list[set[int]]:
    out = [set() for _ in range(NUM_CLASSES)]
    for group in SIMILAR_CLASS_GROUPS:
        ids = {CLASS_INDEX[n] for n in group}
        for c in ids:
            out[c] |= ids - {c}
    return out


def test_all_knobs_zero_is_the_identity():
    depth, semantic = frames()
    d, s = corrupt_observation(depth, semantic, SegmentationNoise.exact(), torch.Generator().manual_seed(0))
    assert torch.equal(d, depth) and torch.equal(s, semantic)


def test_inputs_are_never_modified():
    depth, semantic = frames()
    d0, s0 = depth.clone(), semantic.clone()
    noise = SegmentationNoise(confusion_prob=0.5, boundary_prob=0.5, flip_prob=0.1, missing_prob=0.1,
                              depth_noise_std=0.1)
    corrupt_observation(depth, semantic, noise, torch.Generator().manual_seed(0))
    assert torch.equal(depth, d0) and torch.equal(semantic, s0)


def test_confusion_relabels_whole_segments_within_their_groups():
    depth, semantic = frames()
    d, s = corrupt_observation(depth, semantic, only(confusion_prob=0.5), torch.Generator().manual_seed(3))
    assert torch.equal(d, depth)
    similar = similar_sets()
    changed = 0
    for i in range(N):
        for c in semantic[i].unique().tolist():
            new = s[i][semantic[i] == c].unique().tolist()
            assert len(new) == 1, "a segment is relabelled as a whole"
            assert new[0] == c or new[0] in similar[c], (c, new)
            changed += new[0] != c
    assert changed > 0
    # Classes without look-alikes are never confused.
    for c in (0, FLOOR, CLASS_INDEX["ceiling"], CLASS_INDEX["door"]):
        assert (s[semantic == c] == c).all()


def test_region_misreads_paint_whole_tiles_one_class_and_keep_void():
    depth, _ = frames()
    semantic = torch.full((N, H, W), FLOOR, dtype=torch.uint8)
    semantic[:, :, :5] = 0  # a void band (no reading) stays void
    size = 8
    d, s = corrupt_observation(depth, semantic, only(region_prob=0.5, region_size=size),
                               torch.Generator().manual_seed(2))
    assert torch.equal(d, depth) and (s[:, :, :5] == 0).all()
    changed = (s != semantic) & (semantic > 0)
    assert ((s[changed] >= 1) & (s[changed] <= 40)).all()
    # Every frame is uniform on the tiles of one shifted size x size grid (searched over all shifts), and
    # about region_prob of those tiles changed.
    tiles = total = 0
    for i in range(N):
        grids = [_tile_ids(oy, ox, size) for oy in range(size) for ox in range(size)]
        uniform = [g for g in grids if all(len(s[i][(g == t) & (semantic[i] > 0)].unique()) <= 1
                                           for t in g.unique().tolist())]
        assert uniform, f"frame {i}: no tile grid on which every tile has one class"
        g = uniform[0]
        ids = g[semantic[i] > 0].unique().tolist()
        tiles += sum(bool(changed[i][g == t].any()) for t in ids)
        total += len(ids)
    assert 0.3 * total < tiles < 0.7 * total  # about region_prob (a misread may draw floor itself)


def _tile_ids(oy: int, ox: int, size: int) -> torch.Tensor:
    """(H, W) int64 tile index of every pixel on the grid shifted by ``(oy, ox)``."""
    rows = (torch.arange(H) + oy) // size
    cols = (torch.arange(W) + ox) // size
    return rows[:, None] * (W // size + 2) + cols[None, :]


@pytest.mark.parametrize("knobs", [
    {"region_prob": 0.5}, {"confusion_prob": 0.7}, {"boundary_prob": 0.4}, {"boundary_prob": 1.0},
    {"region_prob": 0.5, "confusion_prob": 0.3, "boundary_prob": 0.3, "flip_prob": 0.05,
     "missing_prob": 0.05},
])
def test_kernel_and_torch_backends_give_the_same_labels(knobs):
    # Both draw the same numbers in the same order; the compiled pass must compose the stages as the torch
    # ops do (misread, then confuse, then bleed from the confused neighbour).
    depth, semantic = frames(seed=4)
    out = []
    for backend in ("torch", "kernel"):
        _, labels = corrupt_observation(depth, semantic, only(**knobs), torch.Generator().manual_seed(9),
                                        backend=backend)
        out.append(labels)
    assert torch.equal(out[0], out[1])
    assert not torch.equal(out[0], semantic)


def test_similar_table_matches_the_groups():
    similar = similar_sets()
    for c in range(NUM_CLASSES):
        count = int(SIMILAR_COUNT[c])
        assert set(SIMILAR_TABLE[c, :count].tolist()) == similar[c]
        assert (SIMILAR_TABLE[c, count:] == c).all()
    assert CLASS_INDEX["window"] in similar[CLASS_INDEX["picture"]] and WALL not in similar[FLOOR]


def test_boundary_bleeds_labels_across_edges_only():
    depth, semantic = frames()
    d, s = corrupt_observation(depth, semantic, only(boundary_prob=1.0), torch.Generator().manual_seed(0))
    assert torch.equal(d, depth)
    changed = s != semantic
    assert changed.any()
    # A changed pixel took the label of one of its 4 neighbours, which differed from its own.
    pad = torch.nn.functional.pad(semantic.float(), (1, 1, 1, 1), value=-1)
    neighbours = torch.stack([pad[:, 1:-1, :-2], pad[:, 1:-1, 2:], pad[:, :-2, 1:-1], pad[:, 2:, 1:-1]])
    took_neighbour = (neighbours == s.float()).any(0)
    assert took_neighbour[changed].all()
    # Pixels inside uniform 8x8 blocks (away from block edges) never change.
    inner = (torch.arange(8) > 0) & (torch.arange(8) < 7)
    interior = inner.repeat(H // 8)[:, None] & inner.repeat(W // 8)[None, :]
    assert not changed[:, interior].any()
    # With probability 1 each frame is its own image shifted one pixel in one direction (edges repeat).
    shifts = [torch.cat([semantic[:, :, :1], semantic[:, :, :-1]], 2),
              torch.cat([semantic[:, :, 1:], semantic[:, :, -1:]], 2),
              torch.cat([semantic[:, :1], semantic[:, :-1]], 1),
              torch.cat([semantic[:, 1:], semantic[:, -1:]], 1)]
    for i in range(N):
        assert any(torch.equal(s[i], shifted[i]) for shifted in shifts)
    uniform = torch.full((1, H, W), 7, dtype=torch.uint8)
    _, same = corrupt_observation(torch.ones(1, 1, H, W), uniform, only(boundary_prob=1.0),
                                  torch.Generator().manual_seed(1))
    assert torch.equal(same, uniform)


def test_boundary_probability_scales_the_changes():
    depth, semantic = frames()
    full = (corrupt_observation(depth, semantic, only(boundary_prob=1.0), torch.Generator().manual_seed(5))[1]
            != semantic).sum()
    half = (corrupt_observation(depth, semantic, only(boundary_prob=0.5), torch.Generator().manual_seed(5))[1]
            != semantic).sum()
    assert 0.35 < half / full < 0.65


def test_flips_change_about_flip_prob_of_pixels():
    semantic = torch.full((32, 64, 64), 5, dtype=torch.uint8)
    depth = torch.ones(32, 1, 64, 64)
    p = 0.05
    d, s = corrupt_observation(depth, semantic, only(flip_prob=p), torch.Generator().manual_seed(0))
    assert torch.equal(d, depth)
    changed = (s != semantic).float().mean().item()
    expected = p * (NUM_CLASSES - 2) / (NUM_CLASSES - 1)  # a flip may land on the same class
    sd = math.sqrt(expected * (1 - expected) / semantic.numel())
    assert abs(changed - expected) < 5 * sd
    assert ((s >= 1) & (s <= 40)).all()


def test_missing_pixels_become_void():
    semantic = torch.full((32, 64, 64), 5, dtype=torch.uint8)
    p = 0.1
    _, s = corrupt_observation(torch.ones(32, 1, 64, 64), semantic, only(missing_prob=p),
                               torch.Generator().manual_seed(0))
    assert set(s.unique().tolist()) == {0, 5}
    frac = (s == 0).float().mean().item()
    assert abs(frac - p) < 5 * math.sqrt(p * (1 - p) / s.numel())


def test_depth_noise_keeps_zeros_and_sign_and_scales_with_std():
    depth, semantic = frames()
    std = 0.05
    d, s = corrupt_observation(depth, semantic, only(depth_noise_std=std), torch.Generator().manual_seed(0))
    assert torch.equal(s, semantic)
    assert (d[depth == 0] == 0).all() and (d >= 0).all()
    ratio = d[depth > 0] / depth[depth > 0] - 1
    assert abs(ratio.std().item() - std) < 0.1 * std and abs(ratio.mean().item()) < 0.1 * std
    # Huge noise: the factor is clamped at 0, never negative; max_depth turns far readings into 0.
    d, _ = corrupt_observation(depth, semantic, only(depth_noise_std=3.0), torch.Generator().manual_seed(0),
                               max_depth=5.0)
    assert (d >= 0).all() and (d <= 5.0).all() and (d[depth == 0] == 0).all()


def test_same_seed_same_noise_other_seed_other_noise():
    depth, semantic = frames()
    noise = SegmentationNoise(depth_noise_std=0.02)
    a = corrupt_observation(depth, semantic, noise, torch.Generator().manual_seed(11))
    b = corrupt_observation(depth, semantic, noise, torch.Generator().manual_seed(11))
    c = corrupt_observation(depth, semantic, noise, torch.Generator().manual_seed(12))
    assert torch.equal(a[0], b[0]) and torch.equal(a[1], b[1])
    assert not torch.equal(a[0], c[0]) and not torch.equal(a[1], c[1])


def test_bernoulli_positions_are_uniform_and_independent():
    gen = torch.Generator().manual_seed(0)
    n, p = 200_000, 0.03
    hits = bernoulli_positions(n, p, gen)
    assert abs(hits.numel() - n * p) < 5 * math.sqrt(n * p * (1 - p))
    assert (hits.diff() > 0).all() and int(hits.min()) >= 0 and int(hits.max()) < n
    halves = torch.bincount((hits >= n // 2).long(), minlength=2)
    assert abs(int(halves[0]) - int(halves[1])) < 5 * math.sqrt(n * p)
    assert bernoulli_positions(10, 0.0, gen).numel() == 0
    assert torch.equal(bernoulli_positions(10, 1.0, gen), torch.arange(10))


def test_bernoulli_gaps_are_the_numbers_geometric_draws():
    # The inverse-transform gaps must be Tensor.geometric_'s numbers, so that seeds keep their noise.
    for p in (0.01, 0.02, 0.3):
        ours, torchs = torch.Generator().manual_seed(5), torch.Generator().manual_seed(5)
        hits = bernoulli_positions(200_000, p, ours)
        gaps = torch.empty(hits.numel() + 64).geometric_(p, generator=torchs).long()
        assert torch.equal(hits, (torch.cumsum(gaps, 0) - 1)[: hits.numel()])


def test_bad_knobs_and_inputs_raise():
    with pytest.raises(ValueError, match="confusion_prob"):
        SegmentationNoise(confusion_prob=-0.1)
    with pytest.raises(ValueError, match="depth_noise_std"):
        SegmentationNoise(depth_noise_std=float("inf"))
    with pytest.raises(ValueError, match="missing_prob"):
        SegmentationNoise(missing_prob=True)
    depth, semantic = frames()
    gen = torch.Generator().manual_seed(0)
    with pytest.raises(TypeError, match="semantic"):
        corrupt_observation(depth, semantic.long(), SegmentationNoise(), gen)
    with pytest.raises(TypeError, match="depth"):
        corrupt_observation(depth[:, 0], semantic, SegmentationNoise(), gen)
    with pytest.raises(TypeError, match="noise"):
        corrupt_observation(depth, semantic, {"flip_prob": 0.1}, gen)


def test_random_words_are_the_from_to_draw_and_leave_the_same_generator_state():
    for count in (1, 7, 4096, 131072):
        fast_gen, ref_gen = torch.Generator().manual_seed(count), torch.Generator().manual_seed(count)
        fast = random_words(count, fast_gen, torch.device("cpu"))
        ref = torch.empty(count, dtype=torch.int64).random_(-(2**63), 2**63 - 1, generator=ref_gen)
        assert torch.equal(fast, ref)
        assert torch.equal(fast_gen.get_state(), ref_gen.get_state())
