"""SegmentationNoise / corrupt_observation, the uniform model (model="uniform"): identity when off, each knob
alone, seeding, the Mersenne Twister kernel. The viewpoint model's tests are in tests/test_perception.py."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
import torch

from sea_torchrl.categories import CLASS_INDEX, FLOOR, NUM_CLASSES, WALL
from sea_torchrl.sim import _torch_random_kernel as torch_random_kernel
from sea_torchrl.sim.segmentation import (
    SIMILAR_CLASS_GROUPS,
    SIMILAR_COUNT,
    SIMILAR_TABLE,
    SegmentationNoise,
    bernoulli_positions,
    corrupt_observation,
    random_words,
)
from sea_torchrl.twins import TWINS
from tests.twin_cases import CASES

N, H, W = 6, 48, 64
OFF = {"model": "uniform", "confusion_prob": 0.0, "boundary_prob": 0.0, "flip_prob": 0.0, "missing_prob": 0.0,
       "depth_noise_std": 0.0, "region_prob": 0.0}


UNIFORM = SegmentationNoise(model="uniform")  # the uniform model's defaults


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
    noise = SegmentationNoise(model="uniform", confusion_prob=0.5, boundary_prob=0.5, flip_prob=0.1,
                              missing_prob=0.1, depth_noise_std=0.1)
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
    {"boundary_prob": 0.001}, {"region_prob": 0.5, "boundary_prob": 0.3},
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
    # Below 1/512 the bleed rounds to no pixel at all (its bytes are still drawn).
    assert torch.equal(out[0], semantic) == (knobs == {"boundary_prob": 0.001})


def test_label_kernel_matches_the_torch_ops_on_every_bleed_side_and_threshold():
    # The walk of tests/test_twins.py checks three seeds of this case; twenty bleed from every side at every
    # threshold (on odd-sized images: both edges and the tile grid's last partial tile).
    twin = next(t for t in TWINS if t.name == "sim.corrupt_labels")
    seen = set()
    for seed in range(20):
        args, _, _ = CASES[twin.name](seed)
        assert torch.equal(twin.torch_impl(*args), twin.kernel_impl(*args)), seed
        sides, _, threshold = args[3]
        seen |= {(int(side), threshold) for side in sides}
    assert len(seen) == 4 * 5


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
    noise = SegmentationNoise(model="uniform", depth_noise_std=0.02)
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
        corrupt_observation(depth, semantic.long(), UNIFORM, gen)
    with pytest.raises(TypeError, match="depth"):
        corrupt_observation(depth[:, 0], semantic, UNIFORM, gen)
    with pytest.raises(TypeError, match="noise"):
        corrupt_observation(depth, semantic, {"flip_prob": 0.1}, gen)


def from_to_words(count: int, generator: torch.Generator) -> torch.Tensor:
    """The reference: torch's own from-to draw that random_words reproduces."""
    return torch.empty(count, dtype=torch.int64).random_(-(2**63), 2**63 - 1, generator=generator)


def engine_counters(generator: torch.Generator) -> tuple[int, int]:
    """(left, next) of a CPU generator's Mersenne Twister (bytes 8:12 and 16:24 of its state)."""
    raw = generator.get_state().numpy()
    return int(raw[8:12].view(np.int32)[0]), int(raw[16:24].view(np.uint64)[0])


@pytest.mark.parametrize("backend", ["auto", "torch"])
def test_random_words_are_the_from_to_draw_and_leave_the_same_generator_state(backend):
    for count in (1, 7, 4096, 131072):
        fast_gen, ref_gen = torch.Generator().manual_seed(count), torch.Generator().manual_seed(count)
        fast = random_words(count, fast_gen, backend, mt_kernel=True)
        ref = from_to_words(count, ref_gen)
        assert torch.equal(fast, ref)
        assert torch.equal(fast_gen.get_state(), ref_gen.get_state())


def test_random_words_kernel_matches_torch_from_any_engine_position():
    # Engine outputs drawn before (one per int32): 0 leaves a fresh generator (left 1, next 0), 1 and 625
    # a block just begun (left 624), 624 the last word of a block drawn (left 1: the next output twists),
    # the others odd and even places mid-block. Counts (words, 2 outputs each) of 0, 1, ending on and
    # crossing block boundaries (624 outputs per block).
    befores = (0, 1, 624, 625, 311, 312, 1247)
    counts = (0, 1, 2, 311, 312, 313, 623, 624, 625, 1249, 5001)
    lefts = set()
    for seed in (0, 1, 2**40 + 3):
        for before in befores:
            for count in counts:
                ours, ref = torch.Generator().manual_seed(seed), torch.Generator().manual_seed(seed)
                for gen in (ours, ref):
                    torch.empty(before, dtype=torch.int32).random_(generator=gen)
                lefts.add(engine_counters(ours)[0])
                words = torch_random_kernel.int64_words(count, ours)
                assert torch.equal(words, from_to_words(count, ref)), (seed, before, count)
                assert torch.equal(ours.get_state(), ref.get_state()), (seed, before, count)
    assert {1, 624, 2} <= lefts  # the positions the comment promises were reached
    # random_words takes this path on a CPU with mt_kernel.
    gen, ref = torch.Generator().manual_seed(5), torch.Generator().manual_seed(5)
    assert torch.equal(random_words(999, gen, "kernel", mt_kernel=True), from_to_words(999, ref))
    assert torch.equal(gen.get_state(), ref.get_state())


def untemper(y: int) -> int:
    """The MT19937 state word that tempers to ``y`` (each tempering step inverted)."""
    y ^= y >> 18
    y ^= (y << 15) & 0xEFC60000
    x = y
    for _ in range(5):  # y ^= (y << 7) & mask, inverted 7 bits at a time
        x = y ^ ((x << 7) & 0x9D2C5680)
    y = x & 0xFFFFFFFF
    x = y
    for _ in range(3):  # y ^= y >> 11, inverted 11 bits at a time
        x = y ^ (x >> 11)
    return x


def twisted_first(mt: list[int]) -> int:
    """Word 0 of MT19937's next block, from the current block ``mt`` (624 words)."""
    y = (mt[0] & 0x80000000) | (mt[1] & 0x7FFFFFFF)
    return mt[397] ^ (y >> 1) ^ (0x9908B0DF if y & 1 else 0)


@pytest.mark.parametrize(("left", "next_"), [(3, 622), (4, 621), (2, 623)])
def test_the_all_ones_draw_becomes_minus_two_to_the_63(left, next_):
    # The one draw where the from-to word is not the full-range word with its top bit flipped: r = 2**64 - 1
    # (two all-ones outputs in a row), whose word is -2**63 (the flip gives 2**63 - 1). A crafted state
    # makes the next two outputs all ones: at an even and an odd `next` (the kernel's two buffer offsets),
    # and across a twist (the last word of a block, then word 0 of the next, set through word 397).
    ones = untemper(0xFFFFFFFF)
    base = torch.Generator().manual_seed(11)
    torch.empty(5, dtype=torch.int32).random_(generator=base)
    state = base.get_state()
    raw = state.numpy()
    mt = raw[24 : 24 + 8 * 624].view(np.uint64)
    mt[next_:] = ones
    if left == 2:
        mt[397] = 0
        mt[397] = ones ^ twisted_first([int(v) for v in mt])
    raw[8:12].view(np.int32)[0], raw[16:24].view(np.uint64)[0] = left, next_
    expected = None
    for backend in ("torch", "auto"):
        ref, gen = torch.Generator(), torch.Generator()
        ref.set_state(state)
        gen.set_state(state)
        words = random_words(3, gen, backend, mt_kernel=True)
        expected = from_to_words(3, ref)
        assert torch.equal(words, expected), backend
        assert torch.equal(gen.get_state(), ref.get_state()), backend
    assert int(expected[0]) == -(2**63)


def test_word_assembly_is_the_from_to_arithmetic():
    # torch: word = -2**63 + (r % (2**64 - 1)), r = first << 32 | second (as uint64 bits here).
    gen = torch.Generator().manual_seed(2)
    pairs = torch.randint(0, 2**32, (200, 2), generator=gen).tolist()
    pairs += [[0xFFFFFFFF, 0xFFFFFFFF], [0xFFFFFFFF, 0xFFFFFFFE], [0x7FFFFFFF, 0xFFFFFFFF], [0, 0],
              [0x80000000, 0]]
    for first, second in pairs:
        r = first << 32 | second
        expected = (-(2**63) + r % (2**64 - 1)) % 2**64
        assert int(torch_random_kernel.word(np.uint32(first), np.uint32(second))) == expected
        # The same from two untempered state words read as one little-endian uint64.
        pair = np.uint64(untemper(first) | untemper(second) << 32)
        assert int(torch_random_kernel.word_of_pair(pair)) == expected


def test_random_words_leave_unknown_generator_states_to_torch():
    # A state off the engine's invariant (next + left == 625) is not one the kernel trusts: it draws
    # nothing and random_words falls back to torch's call.
    base = torch.Generator().manual_seed(4)
    state = base.get_state()
    raw = state.numpy()
    raw[8:12].view(np.int32)[0], raw[16:24].view(np.uint64)[0] = 5, 3
    gen, ref = torch.Generator(), torch.Generator()
    gen.set_state(state)
    ref.set_state(state)
    assert torch_random_kernel.int64_words(10, gen) is None
    assert torch.equal(gen.get_state(), state)
    assert torch.equal(random_words(700, gen, mt_kernel=True), from_to_words(700, ref))
    assert torch.equal(gen.get_state(), ref.get_state())
    assert not torch_random_kernel.fill_words(np.zeros(100, np.uint8), np.zeros(1, np.uint64))


def test_random_words_fall_back_to_torch_when_the_self_check_fails(monkeypatch):
    monkeypatch.setattr(torch_random_kernel, "_available", False)

    def never(count, generator):
        raise AssertionError("the kernel ran although its self-check failed")

    monkeypatch.setattr(torch_random_kernel, "int64_words", never)
    gen, ref = torch.Generator().manual_seed(6), torch.Generator().manual_seed(6)
    assert torch.equal(random_words(1000, gen, "auto", mt_kernel=True), from_to_words(1000, ref))
    assert torch.equal(gen.get_state(), ref.get_state())
    depth, semantic = frames(seed=1)
    labels = [corrupt_observation(depth, semantic, UNIFORM, torch.Generator().manual_seed(3),
                                  backend=backend, mt_kernel=True)[1] for backend in ("auto", "torch")]
    assert torch.equal(labels[0], labels[1])


def test_the_self_check_runs_once_and_warns_once_when_it_fails(monkeypatch):
    calls = []

    def fails() -> bool:
        calls.append(1)
        return False

    monkeypatch.setattr(torch_random_kernel, "_available", None)
    monkeypatch.setattr(torch_random_kernel, "_reproduces_torch", fails)
    with pytest.warns(RuntimeWarning, match="does not reproduce"):
        assert not torch_random_kernel.available()
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert not torch_random_kernel.available()
    assert len(calls) == 1

    def raises() -> bool:
        raise RuntimeError("a new state layout")

    monkeypatch.setattr(torch_random_kernel, "_available", None)
    monkeypatch.setattr(torch_random_kernel, "_reproduces_torch", raises)
    with pytest.warns(RuntimeWarning, match="a new state layout"):
        assert not torch_random_kernel.available()


def test_the_self_check_passes_on_this_torch():
    assert torch_random_kernel.generator_state_bytes() == torch_random_kernel.STATE_BYTES
    assert torch_random_kernel._reproduces_torch()
    assert torch_random_kernel.available()


def test_auto_and_torch_backends_give_the_same_noise_and_generator_state(monkeypatch):
    # A realistic batch: 8 frames of 128 x 128 labels, every default knob on (the bleed draws its bytes
    # with random_words), depth noise on too; the kernel must be the path auto takes with mt_kernel.
    gen = torch.Generator().manual_seed(21)
    coarse = torch.randint(0, NUM_CLASSES, (8, 16, 16), generator=gen, dtype=torch.uint8)
    semantic = coarse.repeat_interleave(8, 1).repeat_interleave(8, 2).contiguous()
    depth = torch.rand((8, 1, 128, 128), generator=gen) * 5.0
    noise = SegmentationNoise(model="uniform", depth_noise_std=0.05)
    calls = []
    kernel_words = torch_random_kernel.int64_words

    def counted(count, generator):
        calls.append(count)
        return kernel_words(count, generator)

    monkeypatch.setattr(torch_random_kernel, "int64_words", counted)
    results = []
    for backend in ("auto", "torch"):
        g = torch.Generator().manual_seed(8)
        torch.rand(333, generator=g)  # the engine mid-block, as in a running simulation
        d, s = corrupt_observation(depth, semantic, noise, g, max_depth=4.5, backend=backend, mt_kernel=True)
        results.append((d, s, g.get_state()))
    assert calls == [8 * 128 * 128 // 8]
    (d0, s0, g0), (d1, s1, g1) = results
    assert torch.equal(s0, s1) and torch.equal(d0, d1) and torch.equal(g0, g1)
    assert not torch.equal(s0, semantic)


def test_random_words_reject_an_unknown_backend():
    with pytest.raises(ValueError, match="backend"):
        random_words(4, torch.Generator(), "numpy")


def test_the_mersenne_twister_kernel_is_off_by_default(monkeypatch):
    def never(count, generator):
        raise AssertionError("the Mersenne Twister kernel ran without mt_kernel")

    monkeypatch.setattr(torch_random_kernel, "int64_words", never)
    gen, ref = torch.Generator().manual_seed(6), torch.Generator().manual_seed(6)
    assert torch.equal(random_words(1000, gen, "kernel"), from_to_words(1000, ref))
    depth, semantic = frames(seed=2)
    corrupt_observation(depth, semantic, UNIFORM, torch.Generator(), backend="kernel")
