"""SEA's map completion and confidence networks (paper III.B): SSCNav's ResNet fully convolutional net.

:class:`ResNetFCN` is the backbone; :class:`CompletionNet` maps a projected map ``m_proj`` to class logits
``m_pred`` and :class:`ConfidenceNet` maps ``m_pred`` (and ``m_proj``) to confidence logits. Depth and width
come from an :class:`FCNSpec`; :data:`PRESETS` holds a small ``"default"`` that trains on a CPU in minutes
and ``"sscnav"``, SSCNav's stage depths. The equations around the networks (``m_cmplt``, the losses, the
accuracy target) are pure functions in :mod:`sea_torchrl.models.completion_ops`.

**Layout** (the paper's: "1 maxpooling layer, 4 down-sample residual blocks, and 5 up-sample residual
blocks"), for an ``M x M`` input::

    stage                      output   default: width x blocks   sscnav: width x blocks
    stem  7x7 conv, stride 2   M/2      16                         64
    max-pool 3x3, stride 2     M/4
    down1 (stride 1)           M/4      16 x 1                     64 x 12
    down2 (stride 2)           M/8      32 x 1                     128 x 16
    down3 (stride 2)           M/16     64 x 1                     256 x 24
    down4 (stride 2)           M/32     64 x 1                     512 x 12
    up1   (2x upsampling)      M/16     64 x 1                     512 x 12
    up2   (2x upsampling)      M/8      64 x 1                     256 x 24
    up3   (2x upsampling)      M/4      32 x 1                     128 x 16
    up4   (2x upsampling)      M/2      16 x 1                     64 x 12
    up5   (2x upsampling)      M        16 x 1                     64 x 4
    head  1x1 conv             M        out_channels               out_channels

The five halvings (stem, max-pool, down2..down4) are undone by the five up stages, so the output has the
input's size, and **M (height and width) must be a multiple of 32** (:data:`SIZE_MULTIPLE`); anything else
raises a ``ValueError`` (pad or crop your maps first; the paper's local maps are 128). A down stage's first
block carries the stride; an up stage is a 2x nearest-neighbour upsampling followed by its blocks. Every
block is residual (batch norm, ReLU; a 1x1 projection shortcut where width or stride change): a basic
block (two 3x3 convolutions, ResNet-18's) or SSCNav's bottleneck (1x1, 3x3, 1x1, all of the stage's width:
no 4x expansion as in ResNet-50). There are no skip connections between down and up stages, as in SSCNav.

Departures from SSCNav's code (``models/ResNet.py``), which the paper describes by the stage count alone:
SSCNav strides only its first down stage (its deepest features sit at M/8, here at M/32) and upsamples
with stride-2 transposed convolutions in its last two up stages plus one extra up block on top; its up
stages keep their input width until their last block; it uses LeakyReLU. Here the stages follow the
paper's count literally (four down, five up, each up stage doubling), which puts the wide stages on small
grids: the ``sscnav`` preset costs about 18.5 GMAC per 128 x 128 map (``default``: 0.32).

Weights: Kaiming-normal convolutions (fan-out), batch norm 1 / 0 with the last batch norm of each residual
branch zeroed (every block starts as its shortcut), PyTorch's default for the head. Construction draws from
the global RNG only, so ``torch.manual_seed`` before it gives the same weights bit for bit; the same code
runs on CPU and CUDA. In training mode batch norm needs more than one value per channel at the M/32 grid:
``B * (M / 32)^2 >= 2``.

Examples:
    >>> import torch
    >>> from sea_torchrl.models.completion_ops import complete
    >>> _ = torch.manual_seed(0)
    >>> cnet, fnet = CompletionNet().eval(), ConfidenceNet().eval()
    >>> m_proj = torch.zeros(2, 64, 64, dtype=torch.uint8); m_proj[:, :, :32] = 2   # left half floor
    >>> with torch.no_grad():
    ...     m_pred = cnet(m_proj)
    ...     m_conf = torch.sigmoid(fnet(m_pred, m_proj))
    >>> m_pred.shape, m_conf.shape, complete(m_proj, m_pred).dtype
    (torch.Size([2, 41, 64, 64]), torch.Size([2, 64, 64]), torch.uint8)
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import torch
from torch import nn

from sea_torchrl.categories import NUM_CLASSES
from sea_torchrl.models.completion_ops import check_label_map, check_logits

#: Map height and width must be multiples of this: the five halvings of stem, max-pool and down2..down4.
SIZE_MULTIPLE: int = 32
#: Strides of the four down stages; the stem and the max-pool halve before them.
DOWN_STRIDES: tuple[int, int, int, int] = (1, 2, 2, 2)


@dataclass(frozen=True)
class FCNSpec:
    """Depth and width of a :class:`ResNetFCN`, stage by stage.

    Sequences (lists, hydra ``ListConfig``) are stored as tuples.

    Raises:
        TypeError: a width or block count is not an int, a tuple field not a sequence, or ``bottleneck``
            not a bool.
        ValueError: a tuple field has the wrong length, or a width or block count is < 1.

    Examples:
        >>> FCNSpec(8, [8, 8, 16, 16], [1, 1, 1, 1], [16, 16, 8, 8, 8], [1, 1, 1, 1, 1], False).down_widths
        (8, 8, 16, 16)
        >>> FCNSpec(8, (8, 8, 16), (1, 1, 1, 1), (16, 16, 8, 8, 8), (1, 1, 1, 1, 1), False)
        Traceback (most recent call last):
        ...
        ValueError: down_widths must hold 4 ints >= 1 (one per down stage), got (8, 8, 16)
    """

    stem_width: int
    """Channels of the 7x7 stride-2 stem convolution."""
    down_widths: tuple[int, int, int, int]
    """Channels of the four down stages (strides 1, 2, 2, 2)."""
    down_blocks: tuple[int, int, int, int]
    """Residual blocks in each down stage, >= 1."""
    up_widths: tuple[int, int, int, int, int]
    """Channels of the five up stages (each doubles the grid); the head reads the last."""
    up_blocks: tuple[int, int, int, int, int]
    """Residual blocks in each up stage, >= 1."""
    bottleneck: bool
    """True: SSCNav's bottleneck blocks (1x1, 3x3, 1x1); False: basic blocks (3x3, 3x3)."""

    def __post_init__(self) -> None:
        _check_count("stem_width", self.stem_width)
        for name, length, what in (
            ("down_widths", 4, "down stage"),
            ("down_blocks", 4, "down stage"),
            ("up_widths", 5, "up stage"),
            ("up_blocks", 5, "up stage"),
        ):
            value = getattr(self, name)
            if isinstance(value, str) or not isinstance(value, Sequence):
                raise TypeError(f"{name} must be a tuple of {length} ints, got {value!r}")
            value = tuple(value)
            for v in value:
                _check_count(name, v, whole=value)
            if len(value) != length:
                raise ValueError(f"{name} must hold {length} ints >= 1 (one per {what}), got {value!r}")
            object.__setattr__(self, name, value)
        if not isinstance(self.bottleneck, bool):
            raise TypeError(f"bottleneck must be a bool, got {self.bottleneck!r}")


def _check_count(name: str, value: object, whole: object = None) -> None:
    shown = value if whole is None else whole
    if isinstance(value, bool) or not isinstance(value, int):
        raise TypeError(f"{name} must hold ints, got {shown!r}")
    if value < 1:
        raise ValueError(f"{name} must be >= 1, got {shown!r}")


#: Named specs. ``default``: basic blocks, one per stage, about 0.37 M parameters; a forward and backward
#: pass of 16 maps of 128 x 128 takes a fraction of a second on two CPU cores. ``sscnav``: SSCNav's
#: bottleneck stage depths (12/16/24/12 down, 12/24/16/12/4 up) and ResNet's widths 64..512, about 111 M
#: parameters: a GPU network. ``docs/models.md`` lists the measured counts.
PRESETS: dict[str, FCNSpec] = {
    "default": FCNSpec(
        stem_width=16,
        down_widths=(16, 32, 64, 64),
        down_blocks=(1, 1, 1, 1),
        up_widths=(64, 64, 32, 16, 16),
        up_blocks=(1, 1, 1, 1, 1),
        bottleneck=False,
    ),
    "sscnav": FCNSpec(
        stem_width=64,
        down_widths=(64, 128, 256, 512),
        down_blocks=(12, 16, 24, 12),
        up_widths=(512, 256, 128, 64, 64),
        up_blocks=(12, 24, 16, 12, 4),
        bottleneck=True,
    ),
}


def resolve_spec(spec: FCNSpec | str) -> FCNSpec:
    """The :class:`FCNSpec` itself, or the preset of that name.

    Raises:
        TypeError: ``spec`` is neither an :class:`FCNSpec` nor a str.
        ValueError: no preset has that name.

    Examples:
        >>> resolve_spec("sscnav").down_blocks
        (12, 16, 24, 12)
    """
    if isinstance(spec, FCNSpec):
        return spec
    if not isinstance(spec, str):
        raise TypeError(f"spec must be an FCNSpec or a preset name, got {type(spec).__name__}")
    if spec not in PRESETS:
        raise ValueError(f"unknown preset {spec!r}; presets: {sorted(PRESETS)}")
    return PRESETS[spec]


def one_hot_map(
    labels: torch.Tensor, num_classes: int = NUM_CLASSES, dtype: torch.dtype = torch.float32
) -> torch.Tensor:
    """Expand a class map to one channel per class, on the fly (maps are stored as indices, never one-hot).

    Args:
        labels: (B, M, M) uint8 class indices in [0, num_classes).
        num_classes: channels of the result.
        dtype: floating dtype of the result.

    Returns:
        (B, num_classes, M, M) ``dtype``, 1 in the channel of each cell's class, else 0.

    Examples:
        >>> one_hot_map(torch.tensor([[[0, 2]]], dtype=torch.uint8), 3)[0, :, 0]
        tensor([[1., 0.],
                [0., 0.],
                [0., 1.]])
    """
    check_label_map(labels, "labels", num_classes)
    b, h, w = labels.shape
    out = torch.zeros(b, h, w, num_classes, dtype=dtype, device=labels.device)
    # Scattered along the last axis and viewed (B, C, M, M): channels-last strides, as convolutions like.
    return out.scatter_(-1, labels.long().unsqueeze(-1), 1.0).permute(0, 3, 1, 2)


def _shortcut(in_width: int, width: int, stride: int) -> nn.Module:
    """Identity where shapes match, else ResNet's projection: a 1x1 conv carrying the stride, batch norm."""
    if in_width == width and stride == 1:
        return nn.Identity()
    return nn.Sequential(nn.Conv2d(in_width, width, 1, stride=stride, bias=False), nn.BatchNorm2d(width))


class BasicBlock(nn.Module):
    """ResNet-18's residual block: ``relu(bn(conv3x3(relu(bn(conv3x3(x))))) + shortcut(x))``.

    Args:
        in_width: input channels.
        width: output channels.
        stride: 1 or 2, on the first convolution and the shortcut.
    """

    def __init__(self, in_width: int, width: int, stride: int = 1) -> None:
        super().__init__()
        self.branch = nn.Sequential(
            nn.Conv2d(in_width, width, 3, stride=stride, padding=1, bias=False),
            nn.BatchNorm2d(width),
            nn.ReLU(inplace=True),
            nn.Conv2d(width, width, 3, padding=1, bias=False),
            nn.BatchNorm2d(width),
        )
        self.shortcut = _shortcut(in_width, width, stride)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return torch.relu(self.branch(x) + self.shortcut(x))


class Bottleneck(nn.Module):
    """SSCNav's bottleneck block: 1x1, 3x3 (carrying the stride), 1x1 convolutions, all ``width`` wide.

    Args:
        in_width: input channels.
        width: channels of all three convolutions and of the output.
        stride: 1 or 2, on the 3x3 convolution and the shortcut.
    """

    def __init__(self, in_width: int, width: int, stride: int = 1) -> None:
        super().__init__()
        self.branch = nn.Sequential(
            nn.Conv2d(in_width, width, 1, bias=False),
            nn.BatchNorm2d(width),
            nn.ReLU(inplace=True),
            nn.Conv2d(width, width, 3, stride=stride, padding=1, bias=False),
            nn.BatchNorm2d(width),
            nn.ReLU(inplace=True),
            nn.Conv2d(width, width, 1, bias=False),
            nn.BatchNorm2d(width),
        )
        self.shortcut = _shortcut(in_width, width, stride)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return torch.relu(self.branch(x) + self.shortcut(x))


def _stage(block: type[nn.Module], in_width: int, width: int, blocks: int, stride: int) -> list[nn.Module]:
    """``blocks`` residual blocks; the first changes the width and carries the stride."""
    return [block(in_width, width, stride)] + [block(width, width) for _ in range(blocks - 1)]


class ResNetFCN(nn.Module):
    """SSCNav's ResNet fully convolutional net: ``(B, in_channels, M, M)`` to ``(B, out_channels, M, M)``.

    Stem, max-pool, four down stages, five up stages and a 1x1 head (layout in the module docstring).

    Args:
        in_channels: input channels, >= 1.
        out_channels: output channels of the 1x1 head, >= 1.
        spec: an :class:`FCNSpec` or the name of one of :data:`PRESETS`.

    Forward:
        x: (B, in_channels, M, M) float32, M a positive multiple of 32 (height and width; they may differ).
        Returns (B, out_channels, M, M) float32, unnormalised (logits).

    Raises:
        TypeError / ValueError: a bad argument or input, naming it and what is allowed.

    Examples:
        >>> net = ResNetFCN(3, 5).eval()
        >>> net(torch.rand(2, 3, 32, 64)).shape
        torch.Size([2, 5, 32, 64])
        >>> net(torch.rand(2, 3, 48, 48))
        Traceback (most recent call last):
        ...
        ValueError: map size 48 x 48: height and width must be positive multiples of 32 (pad or crop the maps)
    """

    def __init__(self, in_channels: int, out_channels: int, spec: FCNSpec | str = "default") -> None:
        super().__init__()
        _check_count("in_channels", in_channels)
        _check_count("out_channels", out_channels)
        self.spec = resolve_spec(spec)
        self.in_channels, self.out_channels = in_channels, out_channels
        s = self.spec
        block = Bottleneck if s.bottleneck else BasicBlock
        self.stem = nn.Sequential(
            nn.Conv2d(in_channels, s.stem_width, 7, stride=2, padding=3, bias=False),
            nn.BatchNorm2d(s.stem_width),
            nn.ReLU(inplace=True),
            nn.MaxPool2d(3, stride=2, padding=1),
        )
        widths = (s.stem_width, *s.down_widths)
        self.down = nn.Sequential(
            *(
                nn.Sequential(*_stage(block, widths[i], widths[i + 1], s.down_blocks[i], DOWN_STRIDES[i]))
                for i in range(4)
            )
        )
        widths = (s.down_widths[-1], *s.up_widths)
        self.up = nn.Sequential(
            *(
                nn.Sequential(
                    nn.Upsample(scale_factor=2, mode="nearest"),
                    *_stage(block, widths[i], widths[i + 1], s.up_blocks[i], 1),
                )
                for i in range(5)
            )
        )
        self.head = nn.Conv2d(s.up_widths[-1], out_channels, 1)
        self._init_weights()

    def _init_weights(self) -> None:
        for m in [*self.stem.modules(), *self.down.modules(), *self.up.modules()]:
            if isinstance(m, nn.Conv2d):
                nn.init.kaiming_normal_(m.weight, mode="fan_out", nonlinearity="relu")
            elif isinstance(m, nn.BatchNorm2d):
                nn.init.ones_(m.weight)
                nn.init.zeros_(m.bias)
        for m in self.modules():
            if isinstance(m, (BasicBlock, Bottleneck)):
                nn.init.zeros_(m.branch[-1].weight)  # each block starts as its shortcut

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if not isinstance(x, torch.Tensor) or not x.is_floating_point():
            raise TypeError(
                f"x must be a floating-point tensor (B, {self.in_channels}, M, M), "
                f"got {getattr(x, 'dtype', type(x).__name__)}"
            )
        if x.ndim != 4 or x.shape[1] != self.in_channels:
            raise ValueError(f"x must be (B, {self.in_channels}, M, M), got shape {tuple(x.shape)}")
        b, _, h, w = x.shape
        if h == 0 or w == 0 or h % SIZE_MULTIPLE or w % SIZE_MULTIPLE:
            raise ValueError(
                f"map size {h} x {w}: height and width must be positive multiples of {SIZE_MULTIPLE} "
                "(pad or crop the maps)"
            )
        if self.training and b * (h // SIZE_MULTIPLE) * (w // SIZE_MULTIPLE) < 2:
            raise ValueError(
                f"batch {b} of {h} x {w} maps leaves one value per channel at the {SIZE_MULTIPLE}x smaller "
                "grid, which batch norm cannot train on: use B * (M / 32)^2 >= 2, or call .eval()"
            )
        x = x.contiguous(memory_format=torch.channels_last)  # 1.6x faster convolutions on CPU (oneDNN)
        return self.head(self.up(self.down(self.stem(x)))).contiguous()


class CompletionNet(nn.Module):
    """The completion network: projected map ``m_proj`` to class logits ``m_pred`` at the same size.

    The uint8 map is expanded one-hot inside (``num_classes`` input channels). Fill the unseen cells with
    :func:`~sea_torchrl.models.completion_ops.complete` and train with
    :func:`~sea_torchrl.models.completion_ops.completion_loss`.

    Args:
        preset: an :class:`FCNSpec` or the name of one of :data:`PRESETS`.
        num_classes: classes of the maps and of the logits, 2..256.

    Forward:
        m_proj: (B, M, M) uint8 class indices, 0 = unknown, M a multiple of 32.
        Returns m_pred: (B, num_classes, M, M) float32 logits.

    Examples:
        >>> m_pred = CompletionNet().eval()(torch.zeros(1, 32, 32, dtype=torch.uint8))
        >>> m_pred.shape, m_pred.dtype
        (torch.Size([1, 41, 32, 32]), torch.float32)
    """

    def __init__(self, preset: FCNSpec | str = "default", num_classes: int = NUM_CLASSES) -> None:
        super().__init__()
        _check_num_classes(num_classes)
        self.num_classes = num_classes
        self.fcn = ResNetFCN(num_classes, num_classes, preset)

    def forward(self, m_proj: torch.Tensor) -> torch.Tensor:
        return self.fcn(one_hot_map(m_proj, self.num_classes))


class ConfidenceNet(nn.Module):
    """The confidence network: ``m_pred`` (and ``m_proj``) to one logit per cell, ``sigmoid`` -> ``m_conf``.

    The input is ``softmax(m_pred)`` over classes, preceded with ``with_proj`` by the one-hot ``m_proj``
    (SSCNav's 82 channels for 41 classes). ``m_pred`` is detached: the completion network stays frozen while
    this one trains (paper III.B). Train with
    :func:`~sea_torchrl.models.completion_ops.confidence_loss` against
    :func:`~sea_torchrl.models.completion_ops.accuracy_target` on the unseen cells.

    Args:
        preset: an :class:`FCNSpec` or the name of one of :data:`PRESETS`.
        with_proj: also feed the one-hot ``m_proj``.
        num_classes: classes of ``m_pred`` and ``m_proj``, 2..256.

    Forward:
        m_pred: (B, num_classes, M, M) float32 logits of the completion network.
        m_proj: (B, M, M) uint8 projected map; required with ``with_proj``, else ignored (checked if given).
        Returns (B, M, M) float32 logits of the probability that the completed cell is right.

    Examples:
        >>> fnet = ConfidenceNet(with_proj=False).eval()
        >>> fnet(torch.randn(1, 41, 32, 32)).shape
        torch.Size([1, 32, 32])
    """

    def __init__(
        self, preset: FCNSpec | str = "default", with_proj: bool = True, num_classes: int = NUM_CLASSES
    ) -> None:
        super().__init__()
        _check_num_classes(num_classes)
        if not isinstance(with_proj, bool):
            raise TypeError(f"with_proj must be a bool, got {with_proj!r}")
        self.num_classes, self.with_proj = num_classes, with_proj
        self.fcn = ResNetFCN(num_classes * (2 if with_proj else 1), 1, preset)

    def forward(self, m_pred: torch.Tensor, m_proj: torch.Tensor | None = None) -> torch.Tensor:
        check_logits(m_pred, "m_pred", num_classes=self.num_classes)
        if m_proj is None and self.with_proj:
            raise ValueError("m_proj is required: this ConfidenceNet was built with with_proj=True")
        if m_proj is not None:
            check_label_map(m_proj, "m_proj")
            check_logits(m_pred, "m_pred", like=m_proj, num_classes=self.num_classes)
        x = torch.softmax(m_pred.detach(), dim=1)
        if self.with_proj:
            x = torch.cat((one_hot_map(m_proj, self.num_classes, dtype=x.dtype), x), dim=1)
        return self.fcn(x).squeeze(1)


def _check_num_classes(num_classes: object) -> None:
    if isinstance(num_classes, bool) or not isinstance(num_classes, int):
        raise TypeError(f"num_classes must be an int, got {num_classes!r}")
    if not 2 <= num_classes <= 256:
        raise ValueError(f"num_classes must lie in [2, 256] (uint8 maps), got {num_classes}")


def count_parameters(module: nn.Module) -> int:
    """Number of scalar parameters of ``module`` (trainable or not; buffers such as batch-norm statistics
    excluded).

    Examples:
        >>> count_parameters(nn.Linear(3, 2))
        8
    """
    return sum(p.numel() for p in module.parameters())
