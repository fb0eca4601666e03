"""The local mapper's equations: m_cmplt, the completion and confidence losses, the accuracy target."""

from __future__ import annotations

import math

import pytest
import torch

from sea_torchrl.models.completion_ops import (
    accuracy_target,
    complete,
    completion_loss,
    confidence_loss,
    unseen_mask,
)

C = 41


def _batch(seed: int = 0, b: int = 3, m: int = 16) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Random m_proj (about half unseen), m_pred logits and ground truth."""
    g = torch.Generator().manual_seed(seed)
    truth = torch.randint(0, C, (b, m, m), generator=g, dtype=torch.uint8)
    observed = torch.rand(b, m, m, generator=g) < 0.5
    noise = torch.randint(1, C, (b, m, m), generator=g, dtype=torch.uint8)  # observed classes, never 0
    m_proj = torch.where(observed, noise, 0)
    m_pred = torch.randn(b, C, m, m, generator=g)
    return m_proj, m_pred, truth


def _scramble_observed(m_pred: torch.Tensor, m_proj: torch.Tensor, seed: int, finite: bool) -> torch.Tensor:
    """m_pred with arbitrary values at the observed cells (huge; with ``finite=False`` also inf and nan),
    unseen cells untouched."""
    g = torch.Generator().manual_seed(seed)
    junk = torch.randn(m_pred.shape, generator=g) * 1e6
    if not finite:
        junk[:, 0] = float("inf")
        junk[:, 1] = float("nan")
        junk[:, 2] = -float("inf")
    return torch.where((m_proj != 0)[:, None], junk, m_pred)


def test_unseen_mask_is_the_unknown_cells() -> None:
    m_proj, _, _ = _batch()
    assert torch.equal(unseen_mask(m_proj), m_proj == 0)
    assert unseen_mask(m_proj).dtype == torch.bool


@pytest.mark.parametrize("seed", range(5))
def test_observed_cells_of_the_completed_map_equal_m_proj(seed: int) -> None:
    m_proj, m_pred, _ = _batch(seed)
    m_cmplt = complete(m_proj, m_pred)
    assert m_cmplt.dtype == torch.uint8 and m_cmplt.shape == m_proj.shape
    observed = m_proj != 0
    assert torch.equal(m_cmplt[observed], m_proj[observed])
    assert torch.equal(m_cmplt[~observed], m_pred.argmax(1).to(torch.uint8)[~observed])
    # whatever the logits say at observed cells
    assert torch.equal(complete(m_proj, _scramble_observed(m_pred, m_proj, seed, finite=False)), m_cmplt)


@pytest.mark.parametrize("seed", range(3))
def test_completion_loss_ignores_any_change_at_observed_cells(seed: int) -> None:
    m_proj, m_pred, truth = _batch(seed)
    loss = completion_loss(m_pred, m_proj, truth)
    assert torch.isfinite(loss)
    nonfinite = _scramble_observed(m_pred, m_proj, seed + 100, finite=False)
    assert torch.equal(completion_loss(nonfinite, m_proj, truth), loss)
    observed_truth = torch.where(m_proj != 0, (truth + 7) % C, truth)  # the truth under observed cells too
    assert torch.equal(completion_loss(m_pred, m_proj, observed_truth), loss)
    scrambled = _scramble_observed(m_pred, m_proj, seed + 200, finite=True).requires_grad_()
    loss2 = completion_loss(scrambled, m_proj, truth)
    assert torch.equal(loss, loss2.detach())
    loss2.backward()
    grad = scrambled.grad.permute(0, 2, 3, 1)  # (B, M, M, C)
    observed = m_proj != 0
    assert torch.equal(grad[observed], torch.zeros_like(grad[observed]))  # exactly 0, not just small
    assert (grad[~observed].abs().sum(-1) > 0).all()


def test_completion_loss_by_hand_on_2x2_maps() -> None:
    # Map 0: wall, unseen / unseen, floor. Map 1: one unseen cell. 3 classes.
    m_proj = torch.tensor([[[1, 0], [0, 2]], [[0, 1], [1, 1]]], dtype=torch.uint8)
    truth = torch.tensor([[[1, 2], [0, 2]], [[1, 1], [1, 1]]], dtype=torch.uint8)
    m_pred = torch.full((2, 3, 2, 2), 99.0)  # observed cells: anything
    m_pred[0, :, 0, 1] = torch.tensor([0.0, 1.0, 2.0])  # truth 2
    m_pred[0, :, 1, 0] = torch.tensor([1.0, 0.0, 0.0])  # truth 0
    m_pred[1, :, 0, 0] = torch.tensor([0.0, 0.0, 0.0])  # truth 1
    e = math.e
    ce = [
        -math.log(e**2 / (1 + e + e**2)),
        -math.log(e / (e + 2)),
        math.log(3),
    ]
    expected = sum(ce) / 3  # mean over the 3 unseen cells of the batch
    assert completion_loss(m_pred, m_proj, truth).item() == pytest.approx(expected, rel=1e-6)
    first = completion_loss(m_pred[:1], m_proj[:1], truth[:1])
    assert first.item() == pytest.approx(sum(ce[:2]) / 2, rel=1e-6)


def test_completion_loss_without_unseen_cells_is_zero_with_a_grad_path() -> None:
    m_proj = torch.ones(2, 4, 4, dtype=torch.uint8)
    m_pred = torch.randn(2, C, 4, 4, requires_grad=True)
    loss = completion_loss(m_pred, m_proj, m_proj)
    assert loss.item() == 0.0 and loss.requires_grad
    loss.backward()
    assert torch.equal(m_pred.grad, torch.zeros_like(m_pred))


def test_accuracy_target_is_argmax_equals_truth() -> None:
    m_proj, m_pred, truth = _batch()
    acc = accuracy_target(m_pred, truth)
    assert acc.dtype == torch.bool
    assert torch.equal(acc, m_pred.argmax(1) == truth.long())
    m_pred = torch.zeros(1, 3, 1, 3)
    m_pred[0, 2, 0, 0] = m_pred[0, 1, 0, 1] = m_pred[0, 0, 0, 2] = 1.0  # classes 2, 1, 0
    assert accuracy_target(m_pred, torch.tensor([[[2, 0, 0]]], dtype=torch.uint8)).tolist() == [
        [[True, False, True]]
    ]


def test_confidence_loss_by_hand_and_only_on_unseen_cells() -> None:
    conf = torch.tensor([[[0.0, 2.0], [-1.0, 5.0]]])
    target = torch.tensor([[[True, False], [True, True]]])
    unseen = torch.tensor([[[True, True], [False, False]]])
    # BCE(x, 1) = log(1 + e^-x), BCE(x, 0) = log(1 + e^x)
    expected = (math.log(2) + math.log(1 + math.exp(2))) / 2
    assert confidence_loss(conf, target, unseen).item() == pytest.approx(expected, rel=1e-6)
    nonfinite = conf.clone()
    nonfinite[0, 1] = torch.tensor([float("nan"), float("inf")])
    assert confidence_loss(nonfinite, target, unseen).item() == pytest.approx(expected, rel=1e-6)
    scrambled = conf.clone()
    scrambled[0, 1] = torch.tensor([-1e6, 3e4])
    scrambled.requires_grad_()
    loss = confidence_loss(scrambled, torch.where(unseen, target, ~target), unseen)  # seen targets flipped
    assert loss.item() == pytest.approx(expected, rel=1e-6)
    loss.backward()
    assert torch.equal(scrambled.grad[0, 1], torch.zeros(2))
    assert (scrambled.grad[0, 0] != 0).all()


def test_confidence_loss_without_unseen_cells_is_zero_with_a_grad_path() -> None:
    conf = torch.randn(2, 4, 4, requires_grad=True)
    seen_all = torch.zeros(2, 4, 4, dtype=torch.bool)
    loss = confidence_loss(conf, ~seen_all, seen_all)
    assert loss.item() == 0.0 and loss.requires_grad
    loss.backward()
    assert torch.equal(conf.grad, torch.zeros_like(conf))


def test_bad_inputs_name_what_was_given() -> None:
    m_proj, m_pred, truth = _batch(b=2, m=4)
    with pytest.raises(TypeError, match="m_proj must be a uint8.*torch.float32"):
        unseen_mask(m_proj.float())
    with pytest.raises(ValueError, match=r"m_proj must be \(B, M, M\), got shape \(4, 4\)"):
        complete(m_proj[0], m_pred)
    with pytest.raises(TypeError, match="m_pred must be a floating-point.*torch.int64"):
        complete(m_proj, m_pred.long())
    with pytest.raises(ValueError, match=r"= \(2, C >= 2, 4, 4\), got \(2, 41, 4, 3\)"):
        complete(m_proj, m_pred[..., :3])
    with pytest.raises(ValueError, match="257 classes"):
        complete(m_proj, torch.zeros(2, 257, 4, 4))
    with pytest.raises(ValueError, match="truth holds class 41"):
        completion_loss(m_pred, m_proj, torch.full_like(truth, 41))
    with pytest.raises(TypeError, match="truth must be a uint8"):
        completion_loss(m_pred, m_proj, truth.long())
    with pytest.raises(ValueError, match=r"m_pred must be \(B, C, M, M\) = \(3, C >= 2, 4, 4\)"):
        accuracy_target(m_pred, torch.zeros(3, 4, 4, dtype=torch.uint8))
    conf, mask = torch.zeros(2, 4, 4), torch.zeros(2, 4, 4, dtype=torch.bool)
    with pytest.raises(TypeError, match="target must be a bool tensor.*torch.float32"):
        confidence_loss(conf, mask.float(), mask)
    with pytest.raises(ValueError, match=r"unseen must have shape \(2, 4, 4\), got \(2, 4, 5\)"):
        confidence_loss(conf, mask, torch.zeros(2, 4, 5, dtype=torch.bool))
    with pytest.raises(ValueError, match=r"conf_logits must be \(B, M, M\)"):
        confidence_loss(conf[:, None], mask, mask)
    with pytest.raises(TypeError, match="conf_logits must be a floating-point"):
        confidence_loss(mask, mask, mask)
