"""Reading the package's torch files (checkpoints, training states, policies): plain data, one-line refusals.

Every ``.pt`` file the package writes holds only tensors and plain values, so :func:`read_torch_file` loads
it with ``torch.load(..., weights_only=True)``, which runs no code from the file. When that fails, torch's
own message runs over many lines and advises loading with ``weights_only=False`` (running whatever the file
holds); :func:`read_torch_file` says instead, in one line, which file it is, what was expected and what is
wrong with it.

Examples:
    >>> import tempfile
    >>> from pathlib import Path
    >>> path = Path(tempfile.mkdtemp()) / "state.pt"
    >>> _ = path.write_bytes(b"not a checkpoint")
    >>> read_torch_file(path, "training state")
    Traceback (most recent call last):
    ...
    ValueError: .../state.pt is not a readable training state: not a torch.save file
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import torch
from torch import nn

from sea_torchrl.atomic import atomic_write


def unreadable_reason(err: BaseException) -> str:
    """What a failed ``torch.load(..., weights_only=True)`` says about the file, in a few words (never
    torch's advice to load it unsafely)."""
    text = str(err)
    if isinstance(err, EOFError) or "failed finding central directory" in text or "zip archive" in text:
        return "truncated or corrupt (not a whole torch.save archive)"
    if m := re.search(r"Unsupported global: GLOBAL ([\w.]+)", text):
        return f"it holds a Python object ({m[1]}), not only tensors and plain values"
    if "Weights only load failed" in text:
        return "not a torch.save file"
    first = text.splitlines()[0] if text else ""
    return first if first and "weights_only" not in first else type(err).__name__


def read_torch_file(path: str | Path, what: str) -> Any:
    """``torch.load(path, map_location="cpu", weights_only=True)``, refusing a bad file in one line.

    Args:
        path: the file (it exists: callers say how to make a missing one).
        what: what it should be, for the message (``"completion checkpoint (a .pt file written by
            save_completion_checkpoint)"``).

    Raises:
        ValueError: ``<path> is not a readable <what>: <what is wrong with it>``.
    """
    try:
        return torch.load(path, map_location="cpu", weights_only=True)
    except Exception as err:  # torch raises pickle, zip, EOF and runtime errors for bad files
        raise ValueError(f"{path} is not a readable {what}: {unreadable_reason(err)}") from None


def read_policy_file(path: str | Path, recipe: str, label: str, file_format: str,
                     local_size: int) -> dict[str, Any]:
    """The payload of a frozen policy file a ``recipe`` run wrote (``<out_dir>/policy.pt``), checked: it
    exists, is readable, carries ``file_format`` (``label`` names the policy kind in the error, e.g. "SAC")
    and was trained on ``local_size`` x ``local_size`` local maps; else one ValueError naming the file."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"{path}: no such policy file (a recipe={recipe} run writes <out_dir>/policy.pt)")
    payload = read_torch_file(path, f"policy file (a policy.pt of recipe={recipe})")
    if not isinstance(payload, dict) or payload.get("format") != file_format:
        raise ValueError(f"{path} is not a {label} policy of this package (expected format {file_format!r})")
    if payload["local_size"] != local_size:
        raise ValueError(
            f"{path} was trained on {payload['local_size']} x {payload['local_size']} local maps; this "
            f"run's mapping.local_size is {local_size}"
        )
    return payload


def write_policy_file(path: str | Path, file_format: str, policy: dict[str, Any], local_size: int,
                      recipe: str, seed: int | None, weights: str, module: nn.Module) -> None:
    """Write the frozen policy file :func:`read_policy_file` reads, atomically: ``file_format``, the policy
    config ``policy``, the local map size, the ``recipe`` that trained it, its training ``seed`` and the
    CPU weights of ``module`` under the key ``weights``."""
    payload = {
        "format": file_format,
        "policy": policy,
        "local_size": local_size,
        "recipe": recipe,
        "seed": seed,
        weights: {k: v.detach().cpu().clone() for k, v in module.state_dict().items()},
    }
    atomic_write(path, lambda f: torch.save(payload, f))
