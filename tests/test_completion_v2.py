"""Completion v2 (issue 15): the one-trunk net, its checkpoint, the decoding rule, the imbalance losses,
incremental CovC / ASCC, the per-house bootstrap."""

from __future__ import annotations

import copy
import math

import pytest
import torch

from sea_torchrl.completion.evaluation import auroc
from sea_torchrl.completion.house_stats import BINS, HouseCounts, binned_auroc, bootstrap
from sea_torchrl.completion.trainer import class_weights, exact_inputs
from sea_torchrl.mapping.confidence_fusion import fuse_confidence
from sea_torchrl.models.checkpoint import load_completion_checkpoint, save_completion_checkpoint
from sea_torchrl.models.completion_ops import completion_loss
from sea_torchrl.models.completion_v2 import CompletionNetV2, TrunkConfidence, UNetSpec
from sea_torchrl.transforms.completed_metrics import cell_scores, change_box

SMALL = UNetSpec(embed=4, widths=(4, 8, 8), dilations=(2,), conf_width=4)


def _net(seed: int = 0) -> CompletionNetV2:
    torch.manual_seed(seed)
    net = CompletionNetV2(SMALL)
    # Non-trivial batch-norm statistics and weights, so that fusion and checkpoints have something to keep.
    with torch.no_grad():
        for m in net.modules():
            if isinstance(m, torch.nn.BatchNorm2d):
                m.running_mean.uniform_(-0.5, 0.5)
                m.running_var.uniform_(0.5, 2.0)
                m.weight.uniform_(0.5, 1.5)
                m.bias.uniform_(-0.2, 0.2)
    return net.eval()


def _maps(b: int = 2, m: int = 32, seed: int = 1) -> torch.Tensor:
    g = torch.Generator().manual_seed(seed)
    m_proj = torch.randint(0, 41, (b, m, m), generator=g, dtype=torch.uint8)
    m_proj[:, :, m // 2 :] = 0  # right half unseen
    return m_proj


# ------------------------------------------------------------------------------------------------- the net
def test_infer_is_forward_joint_argmax_and_forward_is_its_first_output():
    net, m_proj = _net(), _maps()
    with torch.no_grad():
        m_pred, conf = net.forward_joint(m_proj)
        labels, conf2 = net.infer(m_proj)
        plain = net(m_proj)
    assert m_pred.shape == (2, 41, 32, 32) and conf.shape == (2, 32, 32) and labels.dtype == torch.uint8
    assert torch.equal(labels, m_pred.argmax(1).to(torch.uint8))
    assert torch.equal(conf, conf2) and torch.equal(plain, m_pred)
    # The logits repeat over each 2 x 2 block (the head predicts at M/2).
    assert torch.equal(m_pred[..., ::2, ::2], m_pred[..., 1::2, 1::2])


def test_fused_net_matches_unfused_and_refuses_training_mode():
    net, m_proj = _net(), _maps()
    fused = copy.deepcopy(net).fuse_()
    with torch.no_grad():
        a, b = net.forward_joint(m_proj), fused.forward_joint(m_proj)
    assert (a[0] - b[0]).abs().max() < 1e-4 and (a[1] - b[1]).abs().max() < 1e-4
    assert not any(isinstance(m, torch.nn.BatchNorm2d) for m in fused.modules())
    with pytest.raises(RuntimeError, match="eval mode"):
        CompletionNetV2(SMALL).train().fuse_()


def test_confidence_loss_moves_only_the_head():
    net = CompletionNetV2(SMALL).eval()
    _, conf = net.forward_joint(_maps())
    conf.sum().backward()
    head = {id(p) for p in net.conf.parameters()}
    for p in net.parameters():
        assert (p.grad is not None) == (id(p) in head)
    assert net.conf[-1].weight.grad.abs().sum() > 0  # the zero-initialised last layer learns first
    assert float(conf.abs().max()) == 0.0  # the head starts at confidence 0.5


def test_map_size_must_be_a_multiple_of_8():
    with pytest.raises(ValueError, match="multiples of 8"):
        CompletionNetV2(SMALL)(torch.zeros(1, 36, 36, dtype=torch.uint8))


# ---------------------------------------------------------------------------------------------- checkpoint
def test_v2_checkpoint_round_trip_and_fuse_flag(tmp_path):
    net, m_proj = _net(), _maps()
    path = save_completion_checkpoint(tmp_path / "v2.pt", net, TrunkConfidence(net), {"recipe": "t"})
    completion, confidence, meta = load_completion_checkpoint(path)
    assert isinstance(completion, CompletionNetV2) and isinstance(confidence, TrunkConfidence)
    assert meta == {"recipe": "t"} and confidence.completion is completion
    with torch.no_grad():
        want = net.forward_joint(m_proj)
        got = completion.forward_joint(m_proj)
        assert torch.equal(want[0], got[0]) and torch.equal(want[1], confidence(got[0], m_proj))
        fused = load_completion_checkpoint(path, fuse=True)[0]
        assert fused.fused and (fused.forward_joint(m_proj)[1] - want[1]).abs().max() < 1e-4
    with pytest.raises(TypeError, match="TrunkConfidence"):
        save_completion_checkpoint(tmp_path / "bad.pt", net, TrunkConfidence(_net(1)), {})


def test_recipe_model_init_starts_the_nets_from_a_checkpoint_of_their_preset(tmp_path):
    from sea_torchrl.completion.trainer import start_from

    saved = _net(3)
    path = save_completion_checkpoint(tmp_path / "v2.pt", saved, TrunkConfidence(saved), {})
    fresh = CompletionNetV2(SMALL)
    start_from(str(path), fresh, TrunkConfidence(fresh), "small")
    assert all(torch.equal(a, b) for a, b in zip(fresh.state_dict().values(), saved.state_dict().values(),
                                                 strict=True))
    other = CompletionNetV2(UNetSpec(embed=4, widths=(4, 8, 16), dilations=(2,), conf_width=4))
    with pytest.raises(ValueError, match=r"recipe.model.init: .*v2.pt does not hold nets of preset 'wider'"):
        start_from(str(path), other, TrunkConfidence(other), "wider")


def test_shipped_v1_checkpoint_still_loads():
    from sea_torchrl.models.resnet_fcn import CompletionNet, ConfidenceNet

    completion, confidence, _ = load_completion_checkpoint(
        __import__("pathlib").Path(__file__).parent.parent / "src/sea_torchrl/assets/completion_v1.pt"
    )
    assert isinstance(completion, CompletionNet) and isinstance(confidence, ConfidenceNet)


# ------------------------------------------------------------------------------------------ decoding rule
def test_min_confidence_keeps_low_confidence_cells_out_of_the_guess():
    guess = torch.zeros(1, 3, 3, dtype=torch.uint8)
    conf = torch.zeros_like(guess)
    m_cmplt = torch.tensor([[[5, 6], [1, 2]]], dtype=torch.uint8)
    m_conf = torch.tensor([[[0.39, 0.4], [1.0, 0.0]]])
    mask = fuse_confidence(guess, conf, m_cmplt, m_conf, torch.tensor([[1, 1]]), min_confidence=0.4)
    assert mask.tolist() == [[[False, True], [True, False]]]
    assert guess.tolist() == [[[0, 0, 0], [0, 0, 6], [0, 1, 0]]]
    assert conf[0, 1, 1].item() == 0 and conf[0, 2, 2].item() == 0  # unwritten cells keep M_conf
    with pytest.raises(ValueError, match="min_confidence"):
        fuse_confidence(guess, conf, m_cmplt, m_conf, torch.tensor([[0, 0]]), min_confidence=1.5)


# -------------------------------------------------------------------------------------------------- losses
def test_weighted_and_focal_losses_reduce_to_plain_ce_and_match_hand_values():
    m_proj = torch.tensor([[[0, 0, 1]]], dtype=torch.uint8)
    truth = torch.tensor([[[0, 1, 1]]], dtype=torch.uint8)
    m_pred = torch.tensor([[[[2.0, 0.0, 5.0]], [[0.0, 0.0, -5.0]]]])  # (1, 2, 1, 3)
    plain = completion_loss(m_pred, m_proj, truth)
    ce = [math.log(1 + math.exp(-2.0)), math.log(2.0)]  # cells 0 and 1; cell 2 is observed
    assert plain.item() == pytest.approx(sum(ce) / 2, rel=1e-6)
    assert completion_loss(m_pred, m_proj, truth, weight=torch.ones(2)).item() == pytest.approx(plain.item())
    assert completion_loss(m_pred, m_proj, truth, gamma=0.0).item() == pytest.approx(plain.item())
    weighted = completion_loss(m_pred, m_proj, truth, weight=torch.tensor([1.0, 3.0]))
    assert weighted.item() == pytest.approx((ce[0] + 3 * ce[1]) / 4, rel=1e-6)
    p = [math.exp(-c) for c in ce]
    focal = completion_loss(m_pred, m_proj, truth, gamma=2.0)
    want = sum((1 - q) ** 2 * c for q, c in zip(p, ce, strict=True)) / 2
    assert focal.item() == pytest.approx(want, rel=1e-5)


def test_class_weights_and_exact_inputs():
    w = class_weights(torch.tensor([1000, 10, 0, 1]), 1.0)
    assert w.tolist() == pytest.approx([0.1, 1.0, 1.0, 10.0])
    m_proj = torch.tensor([[[0, 4, 4, 9]]], dtype=torch.uint8)
    truth = torch.tensor([[[3, 4, 2, 0]]], dtype=torch.uint8)
    assert exact_inputs(m_proj, truth).tolist() == [[[0, 4, 2, 9]]]


# ------------------------------------------------------------------------------------- incremental metrics
def test_cell_scores_and_change_box():
    completed = torch.tensor([[0, 1, 2, 2]], dtype=torch.uint8)
    truth = torch.tensor([[1, 1, 0, 3]], dtype=torch.uint8)
    assert cell_scores(completed, truth).tolist() == [[0, 2, 1, 1]]
    low, high = change_box(torch.tensor([[0, 50]]), torch.tensor([[5, 90]]), 10, 60)
    assert low.tolist() == [[0, 60]] and high.tolist() == [[11, 60]]  # rows clipped; no column can change


@pytest.mark.slow
def test_incremental_completed_metrics_equal_a_full_recount():
    from sea_torchrl.config import EnvConfig, MappingConfig, RunConfig
    from sea_torchrl.envs import add_completion, completion_change_radius, make_env
    from sea_torchrl.mapping.metrics import accurate_semantic_coverage, coverage_area
    from sea_torchrl.planning.frontier import RandomGoal
    from sea_torchrl.transforms.full_maps import completed_full_map, full_maps

    cfg = RunConfig(env=EnvConfig(num_envs=3, num_scenes=2, max_steps=100),
                    mapping=MappingConfig(map_size=384, local_size=64))
    env = make_env(cfg)
    net = _net()
    radius = completion_change_radius(cfg, env.base_env.scenes.resolution)
    add_completion(env, net, TrunkConfidence(net), change_radius=radius)
    policy = RandomGoal(seed=0)
    td = env.reset()
    for _ in range(4):
        td = env.step(policy(td))["next"]
        maps = full_maps(env)
        completed = completed_full_map(maps)
        covc = coverage_area(completed, maps.resolution)
        ascc = accurate_semantic_coverage(completed, maps.ground_truth, maps.resolution)
        assert torch.allclose(td["covc"].squeeze(-1).double(), covc.double(), atol=1e-3)
        assert torch.allclose(td["ascc"].squeeze(-1).double(), ascc.double(), atol=1e-3)
    assert float(td["covc"].min()) > 0


# ------------------------------------------------------------------------------------------------ bootstrap
def test_house_counts_and_bootstrap_against_the_exact_figures():
    g = torch.Generator().manual_seed(0)
    counts = HouseCounts()
    all_conf, all_right, all_cover = [], [], []
    for house in range(4):
        truth = torch.randint(0, 3, (2, 8, 8), generator=g, dtype=torch.uint8)
        pred = torch.where(torch.rand(2, 8, 8, generator=g) < 0.6, truth, 1).to(torch.uint8)
        unseen = torch.rand(2, 8, 8, generator=g) < 0.7
        conf = torch.where(pred == truth, 0.7, 0.4) + 0.2 * torch.rand(2, 8, 8, generator=g)
        scene = torch.full((2,), house)
        counts.add_predictions("completion", pred, truth, unseen, scene)
        counts.add_predictions("most_frequent", torch.ones_like(pred), truth, unseen, scene)
        counts.add_confidence(conf, pred, truth, unseen, scene)
        all_conf.append(conf[unseen])
        all_right.append((pred == truth)[unseen])
        all_cover.append((pred != 0)[unseen])
    conf, right, cover = torch.cat(all_conf), torch.cat(all_right), torch.cat(all_cover)
    b = bootstrap(counts, resolution=0.5, resamples=200)
    assert b["houses"] == 4 and b["best_trivial"] == "most_frequent"
    assert b["auroc"]["value"] == pytest.approx(auroc(conf, right), abs=1e-3)
    assert b["auroc"]["low"] <= b["auroc"]["value"] <= b["auroc"]["high"]
    assert b["accuracy"]["completion"]["value"] == pytest.approx(float(right.float().mean()))
    # Precision of non-void completed cells written at threshold 0.5 and their area per pair.
    written = (conf >= 0.5) & cover
    j = b["thresholds"].index(0.5)
    want = float((written & right).sum()) / float(written.sum())
    assert b["precision"]["value"][j] == pytest.approx(want)
    assert b["area_per_pair"]["value"][j] == pytest.approx(float(written.sum()) * 0.25 / 8)
    r, w = torch.tensor([[0.0, 2.0]]), torch.tensor([[2.0, 0.0]])
    assert float(binned_auroc(r, w)[0]) == 1.0 and BINS == 1000
