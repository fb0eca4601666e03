"""Confidence-aware accumulation (SEA III.D) on hand-made crops of a small full map."""

from __future__ import annotations

import pytest
import torch

from sea_torchrl.mapping import (
    completed_map,
    dequantize_confidence,
    fuse_confidence,
    gate_projected,
    quantize_confidence,
    window_cells,
)

U8 = torch.uint8


def _maps(n=1, f=5):
    return torch.zeros(n, f, f, dtype=U8), torch.zeros(n, f, f, dtype=U8)


# Crop A (label 3) at corner (0, 0), crop B (label 7) at corner (1, 1) of a 5 x 5 map: they overlap on the
# full-map cells (1..2, 1..2).
A_CONF = torch.tensor([[0.2, 0.2, 0.2], [0.2, 0.9, 0.5], [0.2, 0.5, 0.1]])
B_CONF = torch.tensor([[0.5, 0.5, 0.8], [0.2, 0.8, 0.8], [0.8, 0.8, 0.8]])


def _fuse_a_then_b(guess, conf):
    a = fuse_confidence(guess, conf, torch.full((1, 3, 3), 3, dtype=U8), A_CONF[None], torch.tensor([[0, 0]]))
    b = fuse_confidence(guess, conf, torch.full((1, 3, 3), 7, dtype=U8), B_CONF[None], torch.tensor([[1, 1]]))
    return a, b


def test_overlapping_crops_keep_the_higher_confidence_cell_by_cell():
    guess, conf = _maps()
    mask_a, mask_b = _fuse_a_then_b(guess, conf)
    assert mask_a.all()  # nothing was covered before: every cell of A is stitched
    # Overlap: (1,1) A 0.9 > B 0.5 keeps 3; (1,2) A 0.5 = B 0.5 ties keep the earlier 3; (2,1) A 0.5 > B 0.2
    # keeps 3; (2,2) B 0.8 > A 0.1 takes 7. B's other cells were never covered: 7.
    expected = torch.tensor(
        [
            [3, 3, 3, 0, 0],
            [3, 3, 3, 7, 0],
            [3, 3, 7, 7, 0],
            [0, 7, 7, 7, 0],
            [0, 0, 0, 0, 0],
        ],
        dtype=U8,
    )
    assert torch.equal(guess[0], expected)
    expected_mask_b = torch.tensor([[False, False, True], [False, True, True], [True, True, True]])
    assert torch.equal(mask_b[0], expected_mask_b)
    expected_conf = torch.tensor(
        [
            [0.2, 0.2, 0.2, 0.0, 0.0],
            [0.2, 0.9, 0.5, 0.8, 0.0],
            [0.2, 0.5, 0.8, 0.8, 0.0],
            [0.0, 0.8, 0.8, 0.8, 0.0],
            [0.0, 0.0, 0.0, 0.0, 0.0],
        ]
    )
    covered = expected > 0
    assert torch.equal(conf[0] > 0, covered)  # never-covered cells stay at level 0
    torch.testing.assert_close(dequantize_confidence(conf)[0], expected_conf, atol=1 / 508, rtol=0)


def test_a_confident_label_is_never_overwritten_by_a_later_weaker_one():
    guess, conf = _maps(f=3)
    corner = torch.tensor([[0, 0]])
    fuse_confidence(guess, conf, torch.full((1, 3, 3), 2, dtype=U8), torch.ones(1, 3, 3), corner)
    mask = fuse_confidence(
        guess, conf, torch.full((1, 3, 3), 9, dtype=U8), torch.full((1, 3, 3), 0.99), corner
    )
    assert not mask.any() and (guess == 2).all() and (conf == 255).all()


def test_zero_confidence_still_fills_never_covered_cells():
    guess, conf = _maps(f=3)
    mask = fuse_confidence(
        guess, conf, torch.full((1, 2, 2), 4, dtype=U8), torch.zeros(1, 2, 2), torch.tensor([[1, 1]])
    )
    assert mask.all() and int((guess == 4).sum()) == 4 and int((conf == 1).sum()) == 4


def test_batched_envs_fuse_independently_with_windows_at_the_map_border():
    guess, conf = _maps(n=3, f=4)
    corners = torch.tensor([[0, 0], [2, 2], [0, 2]])  # top-left, bottom-right and right border (F - M = 2)
    m_cmplt = torch.tensor([1, 2, 3], dtype=U8)[:, None, None].expand(3, 2, 2).contiguous()
    fuse_confidence(guess, conf, m_cmplt, torch.full((3, 2, 2), 0.5), corners)
    expected = torch.zeros(3, 4, 4, dtype=U8)
    expected[0, :2, :2] = 1
    expected[1, 2:, 2:] = 2
    expected[2, :2, 2:] = 3
    assert torch.equal(guess, expected)
    assert torch.equal(window_cells(corners, 2, 4)[1], torch.tensor([[16 + 10, 16 + 11], [16 + 14, 16 + 15]]))


def test_a_subset_of_envs_fuses_into_its_own_maps_only():
    guess, conf = _maps(n=3, f=4)
    mask = fuse_confidence(
        guess,
        conf,
        torch.full((1, 2, 2), 6, dtype=U8),
        torch.ones(1, 2, 2),
        torch.tensor([[1, 1]]),
        envs=torch.tensor([2]),
    )
    assert mask.shape == (1, 2, 2) and mask.all()
    assert not guess[:2].any() and int((guess[2, 1:3, 1:3] == 6).sum()) == 4 and int(guess[2].sum()) == 24
    with pytest.raises(ValueError, match=r"\[0, 3\); got \[3\]"):
        fuse_confidence(
            guess,
            conf,
            torch.zeros(1, 2, 2, dtype=U8),
            torch.ones(1, 2, 2),
            torch.tensor([[0, 0]]),
            envs=torch.tensor([3]),
        )


def test_completed_map_equals_the_labels_wherever_observed():
    gen = torch.Generator().manual_seed(0)
    labels = torch.randint(0, 41, (2, 16, 16), generator=gen, dtype=U8) * (
        torch.rand(2, 16, 16, generator=gen) < 0.4
    )
    guess = torch.randint(0, 41, (2, 16, 16), generator=gen, dtype=U8)
    done = completed_map(labels, guess)
    observed = labels > 0
    assert torch.equal(done[observed], labels[observed])
    assert torch.equal(done[~observed], guess[~observed])


def test_bad_inputs_are_refused_naming_the_value():
    guess, conf = _maps(f=4)
    with pytest.raises(ValueError, match=r"corner \[3, 0\]"):
        fuse_confidence(
            guess, conf, torch.zeros(1, 2, 2, dtype=U8), torch.zeros(1, 2, 2), torch.tensor([[3, 0]])
        )
    with pytest.raises(ValueError, match=r"\[0, 1\]"):
        quantize_confidence(torch.tensor([1.5]))
    with pytest.raises(TypeError, match="m_cmplt"):
        fuse_confidence(guess, conf, torch.zeros(1, 2, 2), torch.zeros(1, 2, 2), torch.tensor([[0, 0]]))
    with pytest.raises(TypeError, match="confidence"):
        fuse_confidence(
            guess, conf.float(), torch.zeros(1, 2, 2, dtype=U8), torch.zeros(1, 2, 2), torch.tensor([[0, 0]])
        )


# --- the confidence gate (SEA III.D read literally) --------------------------------------------------------


def test_gate_projected_stitches_known_labels_where_the_mask_says():
    gated = torch.zeros(2, 4, 4, dtype=U8)
    gated[1, 0, 0] = 9
    m_proj = torch.tensor([[[5, 0], [6, 7]]], dtype=U8)
    mask = torch.tensor([[[True, True], [False, True]]])
    gate_projected(gated, m_proj, mask, torch.tensor([[0, 0]]), envs=torch.tensor([1]))
    assert gated[0].sum() == 0  # other envs untouched
    assert gated[1, :2, :2].tolist() == [[5, 0], [0, 7]]  # unknown never erases, the mask holds back 6
    gate_projected(gated, torch.zeros(1, 2, 2, dtype=U8), torch.ones(1, 2, 2, dtype=torch.bool),
                   torch.tensor([[0, 0]]), envs=torch.tensor([1]))
    assert gated[1, :2, :2].tolist() == [[5, 0], [0, 7]]
    with pytest.raises(ValueError, match="mask_conf"):
        gate_projected(gated, m_proj, mask.int(), torch.tensor([[0, 0]]), envs=torch.tensor([1]))
    with pytest.raises(TypeError, match="m_proj"):
        gate_projected(gated, m_proj.long(), mask, torch.tensor([[0, 0]]), envs=torch.tensor([1]))


class _SetConfidence(torch.nn.Module):
    """A confidence net whose logit the test sets: the same for every cell."""

    def __init__(self) -> None:
        super().__init__()
        self.logit = 4.0

    def forward(self, m_pred: torch.Tensor, m_proj: torch.Tensor) -> torch.Tensor:
        return torch.full(m_proj.shape, self.logit)


def test_the_gate_holds_observed_cells_until_a_more_confident_look():
    from torchrl.envs import Compose, TransformedEnv  # noqa: PLC0415

    from sea_torchrl.camera import Camera  # noqa: PLC0415
    from sea_torchrl.models.resnet_fcn import CompletionNet, FCNSpec  # noqa: PLC0415
    from sea_torchrl.sim.env import IndoorExplorationEnv  # noqa: PLC0415
    from sea_torchrl.sim.scenes import load_split  # noqa: PLC0415
    from sea_torchrl.transforms import (  # noqa: PLC0415
        ConfidenceAwareFullMapper,
        ConfidenceEstimation,
        MapCompletion,
        SemanticMapping,
        completed_full_map,
        full_maps,
    )

    scenes, confidence = load_split("train", 1), _SetConfidence()
    torch.manual_seed(0)
    tiny = FCNSpec(4, (4, 4, 4, 4), (1, 1, 1, 1), (4, 4, 4, 4, 4), (1, 1, 1, 1, 1), False)
    completion = CompletionNet(tiny)
    env = TransformedEnv(IndoorExplorationEnv(scenes, num_envs=1, seed=2), Compose(
        SemanticMapping(Camera(), scenes[0].resolution, map_size=256, local_size=64, fusion="last"),
        MapCompletion(completion), ConfidenceEstimation(confidence, trust_observed=False),
        ConfidenceAwareFullMapper(confidence_gate=True)))
    def window(td):  # the local map's cells on the full map
        row, col = (td["agent_cell"] - td["agent_local_cell"])[0].tolist()
        return 0, slice(row, row + 64), slice(col, col + 64)

    td = env.reset()
    maps = full_maps(env)
    assert bool((td["m_conf"] < 0.99).all())  # observed cells keep the net's confidence
    first = maps.gated_labels.clone()
    assert torch.equal(first[window(td)], maps.labels[window(td)])  # one look: all of the local map in
    outside = torch.ones_like(first, dtype=torch.bool)
    outside[window(td)] = False
    assert not (first[outside] > 0).any() and (maps.labels[outside] > 0).any()  # nothing outside it
    confidence.logit = -4.0  # less confident from now on
    for action in (0, 0, 1, 1):
        td = env.step(td.set("action", torch.tensor([action])))["next"]
    seen_first = first > 0
    assert torch.equal(maps.gated_labels[seen_first], first[seen_first])  # held
    assert not torch.equal(maps.labels[seen_first], first[seen_first])  # though the per-step map moved on
    assert bool((maps.gated_labels > 0).sum() > seen_first.sum())  # cells never covered come in
    assert torch.equal(completed_full_map(maps), maps.guess)  # M_cmplt is built on the gated M_proj
    confidence.logit = 6.0  # a more confident look takes the window's current labels
    td = env.step(td.set("action", torch.tensor([1])))["next"]
    known = maps.labels[window(td)] > 0
    assert torch.equal(maps.gated_labels[window(td)][known], maps.labels[window(td)][known])
