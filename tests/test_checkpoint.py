"""The completion checkpoint format: round trip, sidecar, and refusals that name the file."""

from __future__ import annotations

import json

import pytest
import torch

from sea_torchrl.models import checkpoint as ckpt
from sea_torchrl.models.checkpoint import (
    DEFAULT_CHECKPOINT,
    FORMAT,
    load_completion_checkpoint,
    save_completion_checkpoint,
)
from sea_torchrl.models.resnet_fcn import CompletionNet, ConfidenceNet

META = {"recipe": "completion", "seed": 3, "data": {"pairs": 10}, "metrics": {"val_acc": 0.5}}


def _nets(seed=0):
    torch.manual_seed(seed)
    return CompletionNet(), ConfidenceNet()


@pytest.fixture
def saved(tmp_path):
    completion, confidence = _nets()
    path = save_completion_checkpoint(tmp_path / "c.pt", completion, confidence, META)
    return path, completion.eval(), confidence.eval()


def test_round_trip_gives_identical_outputs(saved):
    path, completion, confidence = saved
    loaded_c, loaded_f, meta = load_completion_checkpoint(str(path))
    assert meta == META
    assert not loaded_c.training and not loaded_f.training
    assert not any(p.requires_grad for p in [*loaded_c.parameters(), *loaded_f.parameters()])
    m_proj = torch.randint(0, 41, (2, 32, 32), generator=torch.Generator().manual_seed(1), dtype=torch.uint8)
    with torch.no_grad():
        m_pred = completion(m_proj)
        assert torch.equal(loaded_c(m_proj), m_pred)
        assert torch.equal(loaded_f(m_pred, m_proj), confidence(m_pred, m_proj))


def test_sidecar_is_valid_json_with_specs_and_counts(saved):
    path = saved[0]
    side = json.loads(path.with_suffix(".json").read_text())
    assert side["format"] == FORMAT and side["meta"] == META and side["checkpoint"] == "c.pt"
    assert side["completion"]["parameters"] > 0 and side["confidence"]["with_proj"] is True
    assert side["completion"]["spec"]["down_widths"] == [16, 32, 64, 64]
    payload = torch.load(path, weights_only=True)  # plain data only
    assert payload["format"] == FORMAT and payload["num_classes"] == 41


def test_missing_files_name_the_path_and_the_default_says_how_to_make_it(tmp_path, monkeypatch):
    with pytest.raises(FileNotFoundError, match="nope.pt"):
        load_completion_checkpoint(tmp_path / "nope.pt")
    monkeypatch.setattr(ckpt, "DEFAULT_CHECKPOINT", tmp_path / "completion_default.pt")
    with pytest.raises(FileNotFoundError, match=r"completion_default\.pt.*recipe=completion"):
        load_completion_checkpoint("")
    assert DEFAULT_CHECKPOINT.name == "completion_default.pt" and DEFAULT_CHECKPOINT.parent.name == "assets"


@pytest.mark.parametrize("how", ["garbage", "truncated"])
def test_corrupt_files_are_refused_naming_the_file(saved, how):
    path = saved[0]
    data = path.read_bytes()
    path.write_bytes(b"\x00not a torch file" * 10 if how == "garbage" else data[: len(data) // 2])
    with pytest.raises(ValueError, match=r"c\.pt is not a readable completion checkpoint"):
        load_completion_checkpoint(path)


def test_other_torch_files_are_refused_as_the_wrong_format(tmp_path):
    path = tmp_path / "weights.pt"
    torch.save({"state_dict": {}}, path)
    with pytest.raises(
        ValueError, match=r"weights\.pt is not a completion checkpoint.*sea_torchrl\.completion"
    ):
        load_completion_checkpoint(path)


def test_mismatches_name_the_file_the_key_and_expected_vs_found(saved):
    path = saved[0]
    payload = torch.load(path, weights_only=True)
    head = "completion.state_dict.fcn.head.weight"
    payload["completion"]["state_dict"]["fcn.head.weight"] = torch.zeros(3, 16, 1, 1)
    torch.save(payload, path)
    with pytest.raises(
        ValueError, match=rf"c\.pt: key '{head}' expected \(41, 16, 1, 1\).*found \(3, 16, 1, 1\)"
    ):
        load_completion_checkpoint(path)
    del payload["completion"]["state_dict"]["fcn.head.weight"]
    torch.save(payload, path)
    with pytest.raises(ValueError, match=rf"c\.pt: key '{head}' expected by the spec, not found"):
        load_completion_checkpoint(path)
    for key, value, found in (("version", 3, "3"), ("num_classes", 40, "40")):  # 1 and 2 are formats
        bad = dict(payload, **{key: value})
        torch.save(bad, path)
        with pytest.raises(ValueError, match=rf"c\.pt: key '{key}' expected .*, found {found}"):
            load_completion_checkpoint(path)


def test_an_interrupted_save_leaves_the_previous_files_intact(saved, monkeypatch):
    path = saved[0]
    before, sidecar = path.read_bytes(), path.with_suffix(".json").read_text()

    def broken_save(obj, f):
        f.write(b"half a checkpoint")
        raise KeyboardInterrupt

    monkeypatch.setattr(torch, "save", broken_save)
    completion, confidence = _nets(seed=1)
    with pytest.raises(KeyboardInterrupt):
        save_completion_checkpoint(path, completion, confidence, {"recipe": "other"})
    assert path.read_bytes() == before and path.with_suffix(".json").read_text() == sidecar
    assert sorted(p.name for p in path.parent.iterdir()) == ["c.json", "c.pt"]  # no temporary left


def test_bad_save_arguments_are_refused(tmp_path):
    completion, confidence = _nets()
    with pytest.raises(ValueError, match=r"\.pt"):
        save_completion_checkpoint(tmp_path / "c.json", completion, confidence, {})
    with pytest.raises(TypeError, match=r"meta\.metrics\.curve"):
        save_completion_checkpoint(
            tmp_path / "c.pt", completion, confidence, {"metrics": {"curve": torch.ones(2)}}
        )
    with pytest.raises(TypeError, match="ConfidenceNet"):
        save_completion_checkpoint(tmp_path / "c.pt", completion, completion, {})
