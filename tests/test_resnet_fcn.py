"""The completion and confidence networks: shapes for both presets, sizes, errors, seeding, training."""

from __future__ import annotations

import pytest
import torch

from sea_torchrl.categories import NUM_CLASSES
from sea_torchrl.models.completion_ops import completion_loss
from sea_torchrl.models.resnet_fcn import (
    PRESETS,
    SIZE_MULTIPLE,
    CompletionNet,
    ConfidenceNet,
    FCNSpec,
    ResNetFCN,
    count_parameters,
    one_hot_map,
    resolve_spec,
)


@pytest.fixture(autouse=True)
def one_thread():
    """One torch thread: on a CPU other jobs keep busy, two-thread convolutions on these small maps wait for
    their second thread and run many times slower (as in tests/test_controller.py)."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


def _random_maps(b: int, m: int, seed: int = 0) -> torch.Tensor:
    g = torch.Generator().manual_seed(seed)
    return torch.randint(0, NUM_CLASSES, (b, m, m), generator=g, dtype=torch.uint8)


@pytest.mark.parametrize("training", [False, True])
def test_default_completion_net_maps_uint8_to_logits(training: bool) -> None:
    torch.manual_seed(0)
    net = CompletionNet().train(training)
    m_pred = net(_random_maps(2, 64))
    assert m_pred.shape == (2, NUM_CLASSES, 64, 64)
    assert m_pred.dtype == torch.float32
    assert m_pred.is_contiguous()
    assert torch.isfinite(m_pred).all()


@pytest.fixture(scope="module")
def sscnav_net() -> CompletionNet:
    """One ``sscnav`` CompletionNet (111 M parameters, about 3 s to build) for the tests that need it."""
    torch.manual_seed(0)
    return CompletionNet("sscnav").eval()


def test_sscnav_completion_net_maps_uint8_to_logits_at_smallest_size(sscnav_net: CompletionNet) -> None:
    with torch.no_grad():
        m_pred = sscnav_net(_random_maps(1, SIZE_MULTIPLE))
    assert m_pred.shape == (1, NUM_CLASSES, SIZE_MULTIPLE, SIZE_MULTIPLE)
    assert m_pred.dtype == torch.float32
    assert torch.isfinite(m_pred).all()


@pytest.mark.parametrize("with_proj", [True, False])
def test_confidence_net_maps_logits_to_one_logit_per_cell(with_proj: bool) -> None:
    torch.manual_seed(0)
    net = ConfidenceNet(with_proj=with_proj)
    assert net.fcn.in_channels == (2 * NUM_CLASSES if with_proj else NUM_CLASSES)  # SSCNav's 82 channels
    m_pred = torch.randn(2, NUM_CLASSES, 32, 64)
    m_proj = _random_maps(2, 64)[:, :32]
    out = net(m_pred, m_proj) if with_proj else net(m_pred)
    assert out.shape == (2, 32, 64)
    assert out.dtype == torch.float32


def test_confidence_net_keeps_the_completion_net_frozen() -> None:
    torch.manual_seed(0)
    cnet, fnet = CompletionNet(), ConfidenceNet()
    m_proj = _random_maps(2, 32)
    fnet(cnet(m_proj), m_proj).sum().backward()
    assert all(p.grad is None for p in cnet.parameters())
    assert all(p.grad is not None for p in fnet.parameters())


def test_parameter_counts_of_the_presets(sscnav_net: CompletionNet) -> None:
    counts = {"default": (count_parameters(CompletionNet()), count_parameters(ConfidenceNet()))}
    with torch.device("meta"):  # no memory, no init: counting only
        counts["sscnav"] = (count_parameters(sscnav_net), count_parameters(ConfidenceNet("sscnav")))
    print("parameters (completion, confidence):", counts)
    assert all(c > 0 for pair in counts.values() for c in pair)
    assert counts["default"][0] < counts["sscnav"][0]
    assert 100_000 <= counts["default"][0] <= 500_000
    assert 100_000_000 <= counts["sscnav"][0] <= 120_000_000
    # ConfidenceNet: 41 more stem input channels (7x7), a 1-channel head instead of 41.
    for name, (completion, confidence) in counts.items():
        spec = PRESETS[name]
        extra = NUM_CLASSES * 49 * spec.stem_width - (NUM_CLASSES - 1) * (spec.up_widths[-1] + 1)
        assert confidence - completion == extra


def test_presets_have_the_issue_depths() -> None:
    s = PRESETS["sscnav"]
    assert s.down_blocks == (12, 16, 24, 12) and s.up_blocks == (12, 24, 16, 12, 4) and s.bottleneck
    assert s.down_widths == (64, 128, 256, 512) and s.stem_width == 64
    d = PRESETS["default"]
    assert not d.bottleneck and max(d.down_blocks + d.up_blocks) == 1


def test_seeded_construction_repeats_bit_for_bit() -> None:
    m_proj = _random_maps(2, 32)
    outs, states = [], []
    for _ in range(2):
        torch.manual_seed(7)
        cnet, fnet = CompletionNet(), ConfidenceNet()
        m_pred = cnet(m_proj)
        outs.append((m_pred, fnet(m_pred, m_proj)))
        states.append({**cnet.state_dict(), **{"f." + k: v for k, v in fnet.state_dict().items()}})
    assert states[0].keys() == states[1].keys()
    assert all(torch.equal(states[0][k], states[1][k]) for k in states[0])
    assert torch.equal(outs[0][0], outs[1][0]) and torch.equal(outs[0][1], outs[1][1])
    torch.manual_seed(8)
    assert not torch.equal(CompletionNet()(m_proj), outs[0][0])


def test_one_hot_map_is_the_class_indicator() -> None:
    labels = _random_maps(2, 8)
    oh = one_hot_map(labels)
    assert oh.shape == (2, NUM_CLASSES, 8, 8) and oh.dtype == torch.float32
    assert torch.equal(oh.argmax(1), labels.long())
    assert torch.equal(oh.sum(1), torch.ones(2, 8, 8))


def test_bad_inputs_name_what_was_given() -> None:
    net = CompletionNet().eval()
    with pytest.raises(TypeError, match="uint8.*torch.int64"):
        net(torch.zeros(1, 32, 32, dtype=torch.long))
    with pytest.raises(TypeError, match="uint8"):
        net(torch.zeros(1, 32, 32))
    with pytest.raises(ValueError, match=r"\(B, M, M\).*\(1, 1, 32, 32\)"):
        net(torch.zeros(1, 1, 32, 32, dtype=torch.uint8))
    with pytest.raises(ValueError, match="48 x 48.*multiples of 32"):
        net(torch.zeros(1, 48, 48, dtype=torch.uint8))
    with pytest.raises(ValueError, match="class 41"):
        net(torch.full((1, 32, 32), 41, dtype=torch.uint8))
    with pytest.raises(ValueError, match="batch norm"):
        CompletionNet().train()(torch.zeros(1, 32, 32, dtype=torch.uint8))
    fcn = ResNetFCN(3, 2)
    with pytest.raises(TypeError, match="floating-point"):
        fcn(torch.zeros(2, 3, 32, 32, dtype=torch.uint8))
    with pytest.raises(ValueError, match=r"\(B, 3, M, M\).*\(2, 4, 32, 32\)"):
        fcn(torch.zeros(2, 4, 32, 32))
    fnet = ConfidenceNet()
    with pytest.raises(ValueError, match="m_proj is required"):
        fnet(torch.zeros(2, NUM_CLASSES, 32, 32))
    with pytest.raises(ValueError, match=r"m_pred must be \(B, C, M, M\) = \(2, 41, 32, 64\)"):
        fnet(torch.zeros(2, NUM_CLASSES, 32, 32), torch.zeros(2, 32, 64, dtype=torch.uint8))
    with pytest.raises(ValueError, match="41"):
        fnet(torch.zeros(2, 40, 32, 32), torch.zeros(2, 32, 32, dtype=torch.uint8))
    with pytest.raises(TypeError, match="floating-point"):
        fnet(torch.zeros(2, NUM_CLASSES, 32, 32, dtype=torch.long), torch.zeros(2, 32, 32, dtype=torch.uint8))


def test_bad_specs_are_refused() -> None:
    good = dict(
        stem_width=8,
        down_widths=(8, 8, 16, 16),
        down_blocks=(1, 1, 1, 1),
        up_widths=(16, 16, 8, 8, 8),
        up_blocks=(1, 1, 1, 1, 1),
        bottleneck=False,
    )
    assert FCNSpec(**{**good, "up_blocks": [1, 2, 1, 1, 1]}).up_blocks == (1, 2, 1, 1, 1)
    with pytest.raises(ValueError, match="down_widths must hold 4"):
        FCNSpec(**{**good, "down_widths": (8, 8, 16)})
    with pytest.raises(ValueError, match="up_blocks must hold 5"):
        FCNSpec(**{**good, "up_blocks": (1, 1, 1, 1)})
    with pytest.raises(ValueError, match="stem_width must be >= 1, got 0"):
        FCNSpec(**{**good, "stem_width": 0})
    with pytest.raises(ValueError, match="down_blocks must be >= 1"):
        FCNSpec(**{**good, "down_blocks": (1, 0, 1, 1)})
    with pytest.raises(TypeError, match="up_widths must hold ints"):
        FCNSpec(**{**good, "up_widths": (16, 16, 8.0, 8, 8)})
    with pytest.raises(TypeError, match="down_widths must be a tuple"):
        FCNSpec(**{**good, "down_widths": 8})
    with pytest.raises(TypeError, match="bottleneck must be a bool"):
        FCNSpec(**{**good, "bottleneck": "yes"})
    with pytest.raises(ValueError, match="unknown preset 'big'.*default"):
        resolve_spec("big")
    with pytest.raises(TypeError, match="FCNSpec or a preset name"):
        CompletionNet(3)
    with pytest.raises(ValueError, match="num_classes"):
        CompletionNet(num_classes=300)
    with pytest.raises(TypeError, match="with_proj"):
        ConfidenceNet(with_proj=1)
    net = ResNetFCN(2, 3, FCNSpec(**good))
    assert net(torch.rand(2, 2, 32, 32)).shape == (2, 3, 32, 32)


def test_a_few_adam_steps_reduce_the_completion_loss() -> None:
    # 8 maps, each a left-half class and a right-half class; half the cells observed at random. An unseen
    # cell's class is the class of the observed cells of its half.
    g = torch.Generator().manual_seed(0)
    classes = torch.randint(1, NUM_CLASSES, (8, 2), generator=g, dtype=torch.uint8)
    truth = classes[:, None, :].repeat_interleave(16, 2).expand(8, 32, 32).clone()
    observed = torch.rand(8, 32, 32, generator=g) < 0.5
    m_proj = torch.where(observed, truth, 0)
    torch.manual_seed(0)
    net = CompletionNet()
    opt = torch.optim.Adam(net.parameters(), lr=1e-2)
    losses = []
    for _ in range(30):
        loss = completion_loss(net(m_proj), m_proj, truth)
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(loss.item())
    assert losses[0] > 3.0  # about log(41) at the start
    assert sum(losses[-3:]) / 3 < 0.5 * losses[0], losses


@pytest.mark.gpu
@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs CUDA")
def test_same_code_on_cuda() -> None:
    torch.manual_seed(0)
    cnet, fnet = CompletionNet().eval(), ConfidenceNet().eval()
    m_proj = _random_maps(2, 64)
    with torch.no_grad():
        cpu = fnet(cnet(m_proj), m_proj)
        cnet, fnet = cnet.cuda(), fnet.cuda()
        gpu = fnet(cnet(m_proj.cuda()), m_proj.cuda())
    assert gpu.shape == (2, 64, 64)
    torch.testing.assert_close(gpu.cpu(), cpu, atol=1e-3, rtol=1e-3)
