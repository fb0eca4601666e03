"""The one checkpoint format of the completion and confidence networks (SEA III.B), saved as a pair.

A checkpoint is one ``torch.save`` file (``.pt``) that ``torch.load(..., weights_only=True)`` reads: only
tensors, dicts, lists, tuples, str, int, float, bool and None, no pickled classes, so loading runs no code.
Its payload::

    format        "sea_torchrl.completion"   (FORMAT)
    version       1                          (two ResNet FCNs, :mod:`~sea_torchrl.models.resnet_fcn`)
    num_classes   41
    completion    {"spec": FCNSpec fields, "state_dict": {name: tensor}}
    confidence    {"spec": FCNSpec fields, "with_proj": bool, "state_dict": {name: tensor}}
    meta          JSON-serialisable dict: recipe, seed, data, metrics, ...

or, for completion v2 (one trunk with a confidence head, :mod:`~sea_torchrl.models.completion_v2`)::

    version       2
    architecture  "unet8"
    completion    {"spec": UNetSpec fields, "state_dict": {name: tensor}}   (the head's weights included)
    confidence    {"shared_trunk": True}

Beside it, :func:`save_completion_checkpoint` writes a JSON sidecar (``path.with_suffix(".json")``) with the
meta, the specs and the parameter counts, for people and tools that should not load torch files. Both files
are written atomically (:func:`sea_torchrl.atomic.atomic_write`): an interrupted save leaves the previous
files whole. The ``.pt`` file is the truth; the sidecar only describes it.

:func:`load_completion_checkpoint` checks everything before building a network: the file exists, is a
readable torch file, carries this format and version, has 41 classes, and every state-dict key and shape
matches the spec; each failure names the file, the key and what was expected.

Examples:
    >>> import tempfile
    >>> from pathlib import Path
    >>> _ = torch.manual_seed(0)
    >>> path = Path(tempfile.mkdtemp()) / "completion.pt"
    >>> _ = save_completion_checkpoint(path, CompletionNet(), ConfidenceNet(), {"recipe": "example"})
    >>> completion, confidence, meta = load_completion_checkpoint(path)
    >>> meta, completion.training, path.with_suffix(".json").exists()
    ({'recipe': 'example'}, False, True)
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict
from pathlib import Path
from typing import Any

import torch
from torch import nn

from sea_torchrl.atomic import atomic_write
from sea_torchrl.categories import NUM_CLASSES
from sea_torchrl.models.completion_v2 import ARCHITECTURE, CompletionNetV2, TrunkConfidence, UNetSpec
from sea_torchrl.models.resnet_fcn import CompletionNet, ConfidenceNet, FCNSpec, count_parameters
from sea_torchrl.torch_files import read_torch_file

#: Format tag of a completion checkpoint's payload.
FORMAT = "sea_torchrl.completion"
#: Version of the v1 payload layout (two ResNet FCNs).
VERSION = 1
#: Version of the v2 payload (:class:`CompletionNetV2` with its confidence head).
VERSION_V2 = 2
#: Versions the loader reads.
VERSIONS = (VERSION, VERSION_V2)
#: The shipped checkpoint, made by ``python -m sea_torchrl.train recipe=completion``.
DEFAULT_CHECKPOINT: Path = Path(__file__).resolve().parent.parent / "assets" / "completion_default.pt"


def save_completion_checkpoint(
    path: str | Path, completion: CompletionNet, confidence: ConfidenceNet, meta: dict[str, Any]
) -> Path:
    """Save the network pair and ``meta`` atomically to ``path`` (``.pt``) and its JSON sidecar.

    Args:
        path: destination, ending in ``.pt`` (the sidecar takes ``.json``); missing folders are created.
        completion: the completion network (any device; weights are stored on CPU).
        confidence: the confidence network, of the same ``num_classes``.
        meta: JSON-serialisable (str keys; str, int, float, bool, None, lists, dicts), e.g. ``recipe``,
            ``seed``, ``data``, ``metrics``; tuples are stored as lists.

    Returns:
        The checkpoint's path.

    Raises:
        TypeError: a network of the wrong class, or ``meta`` not JSON-serialisable (naming the entry).
        ValueError: ``path`` does not end in ``.pt``, or the nets' ``num_classes`` is not 41.
    """
    path = Path(path)
    if path.suffix != ".pt":
        raise ValueError(f"a completion checkpoint path must end in .pt (its sidecar is .json); got {path}")
    if isinstance(completion, CompletionNetV2):
        return _save_v2(path, completion, confidence, meta)
    if not isinstance(completion, CompletionNet):
        raise TypeError(f"completion must be a CompletionNet; got {type(completion).__name__}")
    if not isinstance(confidence, ConfidenceNet):
        raise TypeError(f"confidence must be a ConfidenceNet; got {type(confidence).__name__}")
    for name, net in (("completion", completion), ("confidence", confidence)):
        if net.num_classes != NUM_CLASSES:
            raise ValueError(f"{name} net has num_classes={net.num_classes}; checkpoints hold {NUM_CLASSES}")
    if not isinstance(meta, dict):
        raise TypeError(f"meta must be a dict; got {type(meta).__name__}")
    _check_json(meta, "meta")
    meta = json.loads(json.dumps(meta))  # tuples -> lists: the payload's meta equals the sidecar's
    specs = {"completion": _spec_dict(completion), "confidence": _spec_dict(confidence)}
    payload = {
        "format": FORMAT,
        "version": VERSION,
        "num_classes": NUM_CLASSES,
        "completion": {"spec": specs["completion"], "state_dict": _cpu_state(completion)},
        "confidence": {
            "spec": specs["confidence"],
            "with_proj": bool(confidence.with_proj),
            "state_dict": _cpu_state(confidence),
        },
        "meta": meta,
    }
    sidecar = {
        "format": FORMAT,
        "version": VERSION,
        "checkpoint": path.name,
        "num_classes": NUM_CLASSES,
        "completion": {"spec": specs["completion"], "parameters": count_parameters(completion)},
        "confidence": {
            "spec": specs["confidence"],
            "with_proj": bool(confidence.with_proj),
            "parameters": count_parameters(confidence),
        },
        "meta": meta,
    }
    return _write_checkpoint(path, payload, sidecar)


def _write_checkpoint(path: Path, payload: dict[str, Any], sidecar: dict[str, Any]) -> Path:
    """Write ``payload`` to ``path`` and its JSON ``sidecar`` beside it, each atomically; returns ``path``."""
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write(path, lambda f: torch.save(payload, f))
    text = json.dumps(sidecar, indent=1).encode()
    atomic_write(path.with_suffix(".json"), lambda f: f.write(text))
    return path


def load_completion_checkpoint(
    path: str | Path | None = None, device: str | torch.device = "cpu", fuse: bool = False
) -> tuple[nn.Module, nn.Module, dict[str, Any]]:
    """Load a checkpoint written by :func:`save_completion_checkpoint` (version 1 or 2).

    Args:
        path: the ``.pt`` file; None or ``""`` means :data:`DEFAULT_CHECKPOINT`.
        device: where the networks go.
        fuse: for a v2 checkpoint, fold batch norms into the convolutions
            (:meth:`CompletionNetV2.fuse_`: faster, inference only); ignored for v1.

    Returns:
        ``(completion, confidence, meta)``: both networks in eval mode with ``requires_grad`` False, on
        ``device``, and the saved meta. v1: a :class:`CompletionNet` and a :class:`ConfidenceNet`; v2: a
        :class:`CompletionNetV2` and its :class:`TrunkConfidence` (called like a ``ConfidenceNet``).

    Raises:
        FileNotFoundError: no file at ``path`` (for the default, how to make it).
        ValueError: the file is unreadable or not this format, or its version, classes, specs, state-dict
            keys or shapes do not match, naming the file, the key, and expected vs found.
    """
    default = path is None or str(path) == ""
    path = DEFAULT_CHECKPOINT if default else Path(path)
    if not path.is_file():
        how = (
            "; the shipped default is made by `python -m sea_torchrl.train recipe=completion` "
            "(or set completion.checkpoint=<file.pt>)"
            if default
            else ""
        )
        raise FileNotFoundError(f"no completion checkpoint at {path}{how}")
    payload = read_torch_file(path, "completion checkpoint (a .pt file of save_completion_checkpoint)")
    found = payload.get("format") if isinstance(payload, dict) else type(payload).__name__
    if found != FORMAT:
        raise ValueError(f"{path} is not a completion checkpoint: format is {found!r}, expected {FORMAT!r}")
    if payload.get("version") == VERSION_V2:
        return _load_v2(path, payload, device, fuse)
    _expect(path, "version", VERSION, payload.get("version"))
    _expect(path, "num_classes", NUM_CLASSES, payload.get("num_classes"))
    completion = CompletionNet(_spec(path, payload, "completion"), num_classes=NUM_CLASSES)
    with_proj = _entry(path, payload, "confidence").get("with_proj")
    if not isinstance(with_proj, bool):
        raise ValueError(f"{path}: key 'confidence.with_proj' must be a bool; found {with_proj!r}")
    confidence = ConfidenceNet(
        _spec(path, payload, "confidence"), with_proj=with_proj, num_classes=NUM_CLASSES
    )
    for name, net in (("completion", completion), ("confidence", confidence)):
        state = _entry(path, payload, name).get("state_dict")
        _check_state(path, name, net, state)
        net.load_state_dict(state)
        net.eval().requires_grad_(False).to(device)
    meta = payload.get("meta")
    if not isinstance(meta, dict):
        raise ValueError(f"{path}: key 'meta' must be a dict; found {type(meta).__name__}")
    return completion, confidence, meta


# --------------------------------------------------------------------------------------------------- v2
def _save_v2(path: Path, completion: CompletionNetV2, confidence: nn.Module, meta: dict[str, Any]) -> Path:
    if not (isinstance(confidence, TrunkConfidence) and confidence.completion is completion):
        raise TypeError("a CompletionNetV2 is saved with its own TrunkConfidence(completion) as confidence")
    if completion.fused:
        raise ValueError("a fused CompletionNetV2 (fuse_) cannot be saved: save the unfused net")
    if completion.num_classes != NUM_CLASSES:
        raise ValueError(
            f"completion net has num_classes={completion.num_classes}; checkpoints hold {NUM_CLASSES}"
        )
    if not isinstance(meta, dict):
        raise TypeError(f"meta must be a dict; got {type(meta).__name__}")
    _check_json(meta, "meta")
    meta = json.loads(json.dumps(meta))
    spec = {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(completion.spec).items()}
    head = {"version": VERSION_V2, "architecture": ARCHITECTURE, "num_classes": NUM_CLASSES}
    payload = {
        "format": FORMAT,
        **head,
        "completion": {"spec": spec, "state_dict": _cpu_state(completion)},
        "confidence": {"shared_trunk": True},
        "meta": meta,
    }
    sidecar = {
        "format": FORMAT,
        **head,
        "checkpoint": path.name,
        "completion": {"spec": spec, "parameters": count_parameters(completion),
                       "confidence_head_parameters": count_parameters(completion.conf)},
        "confidence": {"shared_trunk": True},
        "meta": meta,
    }
    return _write_checkpoint(path, payload, sidecar)


def _load_v2(
    path: Path, payload: dict, device: str | torch.device, fuse: bool
) -> tuple[CompletionNetV2, TrunkConfidence, dict[str, Any]]:
    _expect(path, "architecture", ARCHITECTURE, payload.get("architecture"))
    _expect(path, "num_classes", NUM_CLASSES, payload.get("num_classes"))
    fields = _entry(path, payload, "completion").get("spec")
    try:
        spec = UNetSpec(**fields)
    except (TypeError, ValueError) as err:
        raise ValueError(
            f"{path}: key 'completion.spec' is not a UNetSpec ({err}); found {fields!r}"
        ) from None
    completion = CompletionNetV2(spec, num_classes=NUM_CLASSES)
    state = _entry(path, payload, "completion").get("state_dict")
    _check_state(path, "completion", completion, state)
    completion.load_state_dict(state)
    completion.eval().requires_grad_(False).to(device)
    if fuse:
        completion.fuse_()
    meta = payload.get("meta")
    if not isinstance(meta, dict):
        raise ValueError(f"{path}: key 'meta' must be a dict; found {type(meta).__name__}")
    return completion, TrunkConfidence(completion), meta


# ------------------------------------------------------------------------------------------------ helpers
def _spec_dict(net: nn.Module) -> dict[str, Any]:
    """The net's :class:`FCNSpec` as a dict of ints, lists and a bool."""
    spec = getattr(net, "spec", None) or net.fcn.spec
    return {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(spec).items()}


def _cpu_state(net: nn.Module) -> dict[str, torch.Tensor]:
    return {k: v.detach().cpu().clone() for k, v in net.state_dict().items()}


def _check_json(value: Any, where: str) -> None:
    """Raise TypeError naming the first entry of ``value`` that JSON (and ``weights_only``) cannot hold."""
    if value is None or isinstance(value, (str, bool, int)):
        return
    if isinstance(value, float):
        if not math.isfinite(value):
            raise TypeError(f"{where} is {value}: JSON holds finite numbers only")
        return
    if isinstance(value, dict):
        for k, v in value.items():
            if not isinstance(k, str):
                raise TypeError(f"{where} has key {k!r}: JSON keys must be str")
            _check_json(v, f"{where}.{k}")
        return
    if isinstance(value, (list, tuple)):
        for i, v in enumerate(value):
            _check_json(v, f"{where}[{i}]")
        return
    raise TypeError(
        f"{where} is a {type(value).__name__}: meta holds only str, int, float, bool, None, lists and dicts"
    )


def _expect(path: Path, key: str, expected: Any, found: Any) -> None:
    if found != expected or type(found) is not type(expected):
        raise ValueError(f"{path}: key {key!r} expected {expected!r}, found {found!r}")


def _entry(path: Path, payload: dict, name: str) -> dict:
    entry = payload.get(name)
    if not isinstance(entry, dict):
        raise ValueError(
            f"{path}: key {name!r} must be a dict with spec and state_dict; found {type(entry).__name__}"
        )
    return entry


def _spec(path: Path, payload: dict, name: str) -> FCNSpec:
    fields = _entry(path, payload, name).get("spec")
    try:
        return FCNSpec(**fields)
    except (TypeError, ValueError) as err:
        raise ValueError(f"{path}: key '{name}.spec' is not an FCNSpec ({err}); found {fields!r}") from None


def _check_state(path: Path, name: str, net: nn.Module, state: Any) -> None:
    """Raise ValueError unless ``state`` has exactly ``net``'s keys, shapes and dtypes."""
    if not isinstance(state, dict):
        raise ValueError(f"{path}: key '{name}.state_dict' must be a dict; found {type(state).__name__}")
    expected = net.state_dict()
    missing = [k for k in expected if k not in state]
    if missing:
        raise ValueError(f"{path}: key '{name}.state_dict.{missing[0]}' expected by the spec, not found")
    extra = [k for k in state if k not in expected]
    if extra:
        raise ValueError(f"{path}: key '{name}.state_dict.{extra[0]}' found, not expected by the spec")
    for key, want in expected.items():
        got = state[key]
        if not isinstance(got, torch.Tensor) or got.shape != want.shape or got.dtype != want.dtype:
            found = f"{tuple(got.shape)} {got.dtype}" if isinstance(got, torch.Tensor) else type(got).__name__
            raise ValueError(
                f"{path}: key '{name}.state_dict.{key}' expected {tuple(want.shape)} {want.dtype}, "
                f"found {found}"
            )
