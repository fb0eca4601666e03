"""Smoke tests of the command-line entry points with tiny overrides (the real runs are long)."""

import subprocess
import sys

import cv2
import pytest

from sea_torchrl.config import EnvConfig, MappingConfig, RunConfig
from sea_torchrl.viz import WHATS


def _run(module, *overrides, cwd):
    out = subprocess.run([sys.executable, "-m", module, *overrides, "hydra.run.dir=."], cwd=cwd,
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    return out.stdout


def test_viz_scene_writes_a_floor_plan(tmp_path):
    _run("sea_torchrl.viz", "what=scene", "seed=1", "count=2", f"out_dir={tmp_path}", cwd=tmp_path)
    img = cv2.imread(str(tmp_path / "scene_1.png"))
    assert img is not None and img.shape[0] > 100 and img.shape[1] > 200


def test_viz_episode_writes_a_video_and_a_map(tmp_path):
    _run("sea_torchrl.viz", "what=episode", "seed=2", "steps=6", f"out_dir={tmp_path}", cwd=tmp_path)
    video = cv2.VideoCapture(str(tmp_path / "episode_2.mp4"))
    assert video.get(cv2.CAP_PROP_FRAME_COUNT) == 6
    assert cv2.imread(str(tmp_path / "map_2.png")) is not None


def test_bad_override_is_refused_before_work(tmp_path):
    out = subprocess.run([sys.executable, "-m", "sea_torchrl.viz", "what=movie"],
                         cwd=tmp_path, capture_output=True, text=True, timeout=120)
    errors = [line for line in out.stderr.splitlines() if line.startswith("error: ")]
    assert out.returncode == 2 and "Traceback" not in out.stderr, out.stderr[-2000:]
    assert errors == ["error: what: got 'movie'; allowed: one of " + str(WHATS)]
    assert list(tmp_path.iterdir()) == []  # nothing written: no outputs/<date>/<time>/, no .hydra, no log


def test_bench_sim_suite_prints_ratios():
    from sea_torchrl.benchmarks import sim

    cfg = RunConfig(env=EnvConfig(num_scenes=1))
    table = sim.run(cfg, sizes=(2,), steps=3, serial_sizes=(2,))
    assert "batched / serial" in table and table.strip().splitlines()[-1].endswith("x |")


@pytest.mark.slow
def test_bench_mapping_pipeline_table():
    from sea_torchrl.benchmarks import sim

    cfg = RunConfig(env=EnvConfig(num_scenes=1), mapping=MappingConfig(map_size=512))
    assert "mapping adds" in sim.run_mapping(cfg, sizes=(2,), steps=3)


def test_calibrate_compares_exact_and_noisy_maps(tmp_path):
    out = _run("sea_torchrl.calibrate", "episodes=1", "steps=4", cwd=tmp_path)
    lines = [line for line in out.splitlines() if line.startswith(("| exact", "| configured"))]
    assert len(lines) == 2


def test_planner_episode_bench_fields_match_scikit_fmm():
    from sea_torchrl.benchmarks import planner_episodes

    cfg = RunConfig(env=EnvConfig(num_scenes=1), mapping=MappingConfig(map_size=384, local_size=96))
    m = planner_episodes.measure(cfg, n=2, periods=1)
    assert m["steps"] == cfg.planner.goal_period and m["solves"] >= 1
    ref_ms, err = planner_episodes._skfmm_per_step(m["log"], repeats=1)
    assert ref_ms > 0 and err < 1e-3  # warm re-solves included, the controller plans on exact fields


def test_completion_bench_times_the_seeded_recipe_nets():
    import torch

    from sea_torchrl.benchmarks.completion import network_ms
    from sea_torchrl.models.resnet_fcn import CompletionNet, ConfidenceNet, count_parameters

    r = network_ms("default", 2, 64, torch.device("cpu"), repeats=1)
    assert r["ms"] > 0
    assert r["completion_params"] == count_parameters(CompletionNet("default"))
    assert r["confidence_params"] == count_parameters(ConfidenceNet("default"))
