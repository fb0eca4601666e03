"""Completion v2: one small U-shaped trunk with features at M/8, skip connections and a confidence head.

:class:`CompletionNetV2` maps a projected map ``m_proj`` to class logits ``m_pred`` like
:class:`~sea_torchrl.models.resnet_fcn.CompletionNet`, and its :meth:`~CompletionNetV2.forward_joint` also
returns the confidence logits, computed by a small head on the trunk's last features (one trunk for both
networks, instead of a second FCN on the softmax). :class:`TrunkConfidence` is the confidence network's
face of the same module, with :class:`~sea_torchrl.models.resnet_fcn.ConfidenceNet`'s call
``(m_pred, m_proj) -> logits``, so code written for the v1 pair runs unchanged.

**Layout** for an ``M x M`` input (M a multiple of 8), ``widths = (w1, w2, w3)``::

    stage                                   grid    default widths
    embed   class -> E channels (lookup)    M       E = 16           a 1x1 conv on the one-hot, as a lookup
    enc1    3x3 conv stride 2, basic block  M/2     w1 = 16
    enc2    basic block, stride 2           M/4     w2 = 32
    enc3    basic block, stride 2           M/8     w3 = 64          the deepest features: 30 cm cells
    context basic blocks, dilation d        M/8     d = (2, 4)       receptive field past the 128-cell map
    dec2    up 2x + 1x1(w3 -> w2) + enc2    M/4     w2               skip connection (sum)
    dec1    up 2x + 1x1(w2 -> w1) + enc1    M/2     w1               skip connection (sum)
    head    1x1 conv -> C, nearest 2x       M       C = 41
    conf    3x3 conv, ReLU, 1x1 -> 1        M/2     conf_width 16     reads dec1 and the top softmax
            bilinear 2x                     M                         probability; one logit per cell

SSCNav keeps its deepest features at M/8 (its ResNet strides only once); the v1 net here went to M/32
(1.2 m cells) with no skips, which blurred every object smaller than a room. The head predicts at M/2
(7.5 cm cells), repeated over each 2 x 2 block: observed cells keep their class anyway, and furniture is
several cells wide at M/2.

**Inference.** :meth:`CompletionNetV2.fuse_` folds every batch norm into the convolution before it (eval
mode only; the net can no longer be trained): one pass less over each feature map. Activations run
channels-last (oneDNN's fast layout on CPU).

Examples:
    >>> import torch
    >>> _ = torch.manual_seed(0)
    >>> net = CompletionNetV2().eval()
    >>> m_proj = torch.zeros(2, 64, 64, dtype=torch.uint8); m_proj[:, :, :32] = 2
    >>> with torch.no_grad():
    ...     m_pred, conf = net.forward_joint(m_proj)
    >>> m_pred.shape, conf.shape
    (torch.Size([2, 41, 64, 64]), torch.Size([2, 64, 64]))
    >>> confidence = TrunkConfidence(net)
    >>> bool(torch.equal(confidence(m_pred, m_proj), conf))
    True
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import nn
from torch.nn.utils.fusion import fuse_conv_bn_eval

from sea_torchrl.categories import NUM_CLASSES
from sea_torchrl.models.completion_ops import check_label_map, check_logits

#: v2 maps must be multiples of this: three halvings (enc1..enc3).
V2_SIZE_MULTIPLE: int = 8
#: Name of the architecture in checkpoints.
ARCHITECTURE = "unet8"


@dataclass(frozen=True)
class UNetSpec:
    """Widths of a :class:`CompletionNetV2`.

    Raises:
        TypeError / ValueError: a width or dilation that is not an int >= 1, or a tuple of the wrong length.

    Examples:
        >>> UNetSpec(embed=8, widths=[8, 16, 32], dilations=[2], conf_width=8).widths
        (8, 16, 32)
    """

    embed: int = 16
    """Channels of the class embedding at M."""
    widths: tuple[int, int, int] = (16, 32, 64)
    """Channels at M/2, M/4 and M/8 (encoder and decoder alike)."""
    dilations: tuple[int, ...] = (2, 4)
    """One residual block at M/8 per entry, with this dilation (the receptive field)."""
    conf_width: int = 16
    """Channels of the confidence head's hidden layer."""

    def __post_init__(self) -> None:
        for name in ("embed", "conf_width"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ValueError(f"{name} must be an int >= 1, got {v!r}")
        for name, length in (("widths", 3), ("dilations", None)):
            v = getattr(self, name)
            if isinstance(v, str) or not isinstance(v, Sequence):
                raise TypeError(f"{name} must be a sequence of ints, got {v!r}")
            v = tuple(v)
            if (length is not None and len(v) != length) or not all(
                isinstance(x, int) and not isinstance(x, bool) and x >= 1 for x in v
            ):
                want = f"{length} ints >= 1" if length else "ints >= 1"
                raise ValueError(f"{name} must hold {want}, got {v!r}")
            object.__setattr__(self, name, v)


#: Named v2 specs: ``unet8`` (the default, about 0.2 M parameters) and ``unet8_wide`` (twice the widths).
V2_PRESETS: dict[str, UNetSpec] = {
    "unet8": UNetSpec(),
    "unet8_wide": UNetSpec(embed=24, widths=(24, 48, 96), dilations=(2, 4, 8), conf_width=24),
}


def resolve_v2_spec(spec: UNetSpec | str) -> UNetSpec:
    """The :class:`UNetSpec` itself or the preset of that name (ValueError naming the presets)."""
    if isinstance(spec, UNetSpec):
        return spec
    if spec not in V2_PRESETS:
        raise ValueError(f"unknown v2 preset {spec!r}; presets: {sorted(V2_PRESETS)}")
    return V2_PRESETS[spec]


class _ConvBN(nn.Sequential):
    """Conv (no bias) then batch norm; :meth:`CompletionNetV2.fuse_` folds the pair into one conv."""

    def __init__(self, cin: int, cout: int, k: int, stride: int = 1, dilation: int = 1) -> None:
        pad = dilation * (k // 2)
        super().__init__(
            nn.Conv2d(cin, cout, k, stride=stride, padding=pad, dilation=dilation, bias=False),
            nn.BatchNorm2d(cout),
        )


class _Block(nn.Module):
    """Residual basic block ``relu(cbn(relu(cbn(x))) + shortcut(x))``; the first conv carries the stride."""

    def __init__(self, cin: int, cout: int, stride: int = 1, dilation: int = 1) -> None:
        super().__init__()
        self.a = _ConvBN(cin, cout, 3, stride, dilation)
        self.b = _ConvBN(cout, cout, 3, 1, dilation)
        self.shortcut = nn.Identity() if cin == cout and stride == 1 else _ConvBN(cin, cout, 1, stride)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return torch.relu(self.b(torch.relu(self.a(x))) + self.shortcut(x))


def _up(x: torch.Tensor) -> torch.Tensor:
    """Nearest 2x upsampling (B, C, H, W) -> (B, C, 2H, 2W)."""
    return F.interpolate(x, scale_factor=2.0, mode="nearest")


def _smooth_up(c: torch.Tensor) -> torch.Tensor:
    """(B, 1, H, W) logits -> (B, 2H, 2W), bilinear."""
    return F.interpolate(c, scale_factor=2.0, mode="bilinear", align_corners=False).squeeze(1).contiguous()


class CompletionNetV2(nn.Module):
    """Completion v2 (module docstring): ``m_proj`` to ``m_pred`` logits, and confidence logits jointly.

    Args:
        spec: a :class:`UNetSpec` or the name of one of :data:`V2_PRESETS`.
        num_classes: classes of the maps and logits, 2..256.

    Forward:
        m_proj: (B, M, M) uint8, 0 = unknown, M a multiple of 8.
        Returns m_pred: (B, num_classes, M, M) float32 logits. :meth:`forward_joint` also returns the
        confidence logits (B, M, M) float32, computed on detached trunk features (the confidence loss never
        moves the trunk).
    """

    shares_trunk = True

    def __init__(self, spec: UNetSpec | str = "unet8", num_classes: int = NUM_CLASSES) -> None:
        super().__init__()
        if isinstance(num_classes, bool) or not isinstance(num_classes, int) or not 2 <= num_classes <= 256:
            raise ValueError(f"num_classes must be an int in [2, 256] (uint8 maps), got {num_classes!r}")
        self.spec = s = resolve_v2_spec(spec)
        self.num_classes = num_classes
        w1, w2, w3 = s.widths
        self.embed = nn.Embedding(num_classes, s.embed)
        self.enc1 = nn.Sequential(_ConvBN(s.embed, w1, 3, stride=2), nn.ReLU(inplace=True), _Block(w1, w1))
        self.enc2 = _Block(w1, w2, stride=2)
        self.enc3 = _Block(w2, w3, stride=2)
        self.context = nn.Sequential(*(_Block(w3, w3, dilation=d) for d in s.dilations))
        self.lat2 = _ConvBN(w3, w2, 1)
        self.dec2 = _Block(w2, w2)
        self.lat1 = _ConvBN(w2, w1, 1)
        self.dec1 = _Block(w1, w1)
        self.head = nn.Conv2d(w1, num_classes, 1)
        self.conf = nn.Sequential(
            nn.Conv2d(w1 + 1, s.conf_width, 3, padding=1),
            nn.ReLU(inplace=True),
            nn.Conv2d(s.conf_width, 1, 1),
        )
        for m in self.modules():
            if isinstance(m, nn.Conv2d) and m is not self.head:
                nn.init.kaiming_normal_(m.weight, mode="fan_out", nonlinearity="relu")
        for m in self.modules():
            if isinstance(m, _Block):
                nn.init.zeros_(m.b[1].weight)  # each block starts as its shortcut
        # The confidence head starts at logit 0 (confidence 0.5, BCE log 2): drawn by Kaiming like the rest
        # (the trunk's draws do not depend on this line), then zeroed; a Kaiming-scaled last layer started
        # the BCE at 1.6 nats and 64 steps only brought it to 0.71, above a constant's 0.67.
        nn.init.zeros_(self.conf[-1].weight)
        nn.init.zeros_(self.conf[-1].bias)
        self.fused = False

    def _check(self, m_proj: torch.Tensor) -> None:
        check_label_map(m_proj, "m_proj")
        h, w = m_proj.shape[-2:]
        if h == 0 or w == 0 or h % V2_SIZE_MULTIPLE or w % V2_SIZE_MULTIPLE:
            raise ValueError(
                f"map size {h} x {w}: height and width must be positive multiples of {V2_SIZE_MULTIPLE}"
            )

    def _trunk(self, m_proj: torch.Tensor) -> torch.Tensor:
        """(B, w1, M/2, M/2) decoder features."""
        x = self.embed(m_proj.long()).permute(0, 3, 1, 2)  # (B, E, M, M) with channels-last strides
        f1 = self.enc1(x)
        f2 = self.enc2(f1)
        f3 = self.context(self.enc3(f2))
        d2 = self.dec2(torch.relu(self.lat2(_up(f3)) + f2))
        return self.dec1(torch.relu(self.lat1(_up(d2)) + f1))

    def _conf_half(self, d1: torch.Tensor, logits_half: torch.Tensor) -> torch.Tensor:
        """(B, 1, M/2, M/2) confidence logits from detached features and the top softmax probability."""
        top = torch.softmax(logits_half.detach().float(), dim=1).amax(1, keepdim=True)
        return self.conf(torch.cat((d1.detach(), top.to(d1.dtype)), dim=1))

    def forward(self, m_proj: torch.Tensor) -> torch.Tensor:
        self._check(m_proj)
        return _up(self.head(self._trunk(m_proj))).contiguous()

    def forward_joint(self, m_proj: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """``(m_pred (B, C, M, M), confidence logits (B, M, M))``, one trunk pass.

        ``m_pred`` is the M/2 head's logits repeated over each 2 x 2 block (nearest upsampling), so its
        argmax is :meth:`infer`'s class map exactly; the confidence is upsampled bilinearly.
        """
        self._check(m_proj)
        d1 = self._trunk(m_proj)
        logits_half = self.head(d1)
        conf = _smooth_up(self._conf_half(d1, logits_half))
        return _up(logits_half).contiguous(), conf

    def infer(self, m_proj: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """The pipeline's pass: ``(argmax m_pred (B, M, M) uint8, confidence logits (B, M, M) float32)``.

        Equal to :meth:`forward_joint` followed by an argmax, without ever making the (B, C, M, M) logits
        (2.7 MB per 128 x 128 map: most of the time of a full-resolution head on a CPU).
        """
        self._check(m_proj)
        d1 = self._trunk(m_proj)
        logits_half = self.head(d1)
        conf = _smooth_up(self._conf_half(d1, logits_half))
        labels = logits_half.argmax(1).to(torch.uint8)
        labels = labels.repeat_interleave(2, dim=-2).repeat_interleave(2, dim=-1)
        return labels, conf.float()

    def trunk_parameters(self) -> list[nn.Parameter]:
        """Everything but the confidence head (what the completion phase trains)."""
        head = {id(p) for p in self.conf.parameters()}
        return [p for p in self.parameters() if id(p) not in head]

    @torch.no_grad()
    def fuse_(self) -> CompletionNetV2:
        """Fold each batch norm into its convolution, in place (eval mode; the net is inference-only after).

        The outputs equal the unfused net's up to float rounding (the tests bound the difference).
        """
        if self.training:
            raise RuntimeError("fuse_ needs eval mode: call .eval() first (it folds the running statistics)")
        for m in self.modules():
            if isinstance(m, _ConvBN) and isinstance(m[1], nn.BatchNorm2d):
                m[0] = fuse_conv_bn_eval(m[0], m[1])
                m[1] = nn.Identity()
        self.to(memory_format=torch.channels_last)  # weights in the activations' layout: no reorder per call
        self.fused = True
        return self


class TrunkConfidence(nn.Module):
    """The confidence network of a :class:`CompletionNetV2`: its head, called like a ``ConfidenceNet``.

    It holds the completion net without registering it (its weights are saved once, with the completion
    net). ``forward(m_pred, m_proj)`` reruns the trunk on ``m_proj`` (``m_pred`` is only checked); the
    pipeline's :class:`~sea_torchrl.transforms.ConfidenceEstimation` reads the confidence that
    :class:`~sea_torchrl.transforms.MapCompletion` computed in the same pass instead.

    Args:
        completion: the :class:`CompletionNetV2` whose head this is.
    """

    shares_trunk = True
    with_proj = True

    def __init__(self, completion: CompletionNetV2) -> None:
        super().__init__()
        if not isinstance(completion, CompletionNetV2):
            raise TypeError(f"completion must be a CompletionNetV2, got {type(completion).__name__}")
        self._completion = (completion,)  # a tuple: not a submodule, so no second copy of the weights
        self.num_classes = completion.num_classes

    @property
    def completion(self) -> CompletionNetV2:
        return self._completion[0]

    def forward(self, m_pred: torch.Tensor, m_proj: torch.Tensor | None = None) -> torch.Tensor:
        if m_proj is None:
            raise ValueError("m_proj is required: the confidence head reads the trunk's features of m_proj")
        check_logits(m_pred, "m_pred", like=m_proj, num_classes=self.num_classes)
        return self.completion.forward_joint(m_proj)[1]
