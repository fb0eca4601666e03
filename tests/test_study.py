"""``python -m sea_torchrl.study``: the smoke plan end to end (interrupted, resumed, skipped when done, done
on a fresh clone from the committed files alone), the plans' declarations, status and its time left."""

import json
import shutil

import pytest

from sea_torchrl.cli import compose_config, config_module
from sea_torchrl.config import to_config
from sea_torchrl.runs import STATE_FILE, TrainingInterrupted
from sea_torchrl.study import PLANS, RunSpec, StudyConfig, run_plan, status
from sea_torchrl.study.__main__ import main
from sea_torchrl.study.execute import evaluate_overrides, train_overrides
from sea_torchrl.study.plans import ABLATIONS, MAX_TUNING_CONFIGS


def smoke(tmp, **extra):
    return StudyConfig(plan="smoke", results_dir=str(tmp / "results"), work_dir=str(tmp / "work"),
                       **extra).settings()


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    """The smoke plan killed after semexp's first rollout, then rerun to the end."""
    tmp = tmp_path_factory.mktemp("study")
    with pytest.raises(TrainingInterrupted):
        run_plan(smoke(tmp, stop_after=4))
    interrupted = status(smoke(tmp))
    state = (tmp / "work/smoke/semexp/seed0" / STATE_FILE).is_file()
    result = run_plan(smoke(tmp))
    return tmp, interrupted, state, result


def test_an_interrupted_plan_says_so_and_keeps_the_runs_state(study):
    _, interrupted, state, _ = study
    assert state
    assert "| semexp | 0 | interrupted |" in interrupted and "| random | 0 | to do |" in interrupted
    assert "0 done, 0 running, 1 interrupted, 1 to do" in interrupted


def test_the_rerun_resumes_and_finishes_every_run_with_its_small_outputs(study, capsys):
    tmp, _, _, result = study
    assert result["ran"] == ["semexp/seed0", "random/seed0"] and result["skipped"] == []
    semexp, random = (tmp / "results/smoke" / m / "seed0" for m in ("semexp", "random"))
    for name in ("config.yaml", "metrics.json", "learning_curve.csv", "semexp_val_seed0.json"):
        assert (semexp / name).is_file(), name
    assert not (semexp / STATE_FILE).exists() and not list(semexp.glob("**/*.memmap"))
    metrics = json.loads((semexp / "metrics.json").read_text())
    assert (metrics["decisions"], metrics["study"]["env_steps"]) == (8, 200)  # the budget, whole
    assert len((semexp / "learning_curve.csv").read_text().splitlines()) == 1 + 4  # 2 envs x 2 episodes
    doc = json.loads((random / "random_val_seed0.json").read_text())
    assert (doc["method"], doc["training_seed"], len(doc["episode_ids"])) == ("random", 0, 2)
    assert not (random / "test_ledger.txt").exists()  # val: no look at test
    assert (tmp / "results/smoke/compare/compare.md").is_file() and "random" in result["compare"]


def test_the_learning_curve_figure_is_written_once_the_runs_are_done(study):
    tmp, _, _, result = study
    assert result["curves"] == tmp / "results/smoke/learning_curves.png"
    assert result["curves"].read_bytes()[:4] == b"\x89PNG"


def test_a_learning_curve_bins_episodes_by_env_steps_and_carries_the_last_value():
    from sea_torchrl.study.curves import binned_curve

    # bins of 50 env-steps over 200: (0, 50] holds 20 and 50, (50, 100] nothing, (100, 150] 120, then none
    assert binned_curve([20, 50, 120], [1.0, 2.0, 6.0], budget=200, bins=4) == [1.5, 1.5, 6.0, 6.0]
    assert binned_curve([150], [4.0], budget=200, bins=4) == [4.0, 4.0, 4.0, 4.0]  # leading bins: the first


def test_a_done_plan_rerun_skips_every_run(study):
    tmp, *_ = study
    again = run_plan(smoke(tmp))
    assert again["ran"] == [] and again["skipped"] == ["semexp/seed0", "random/seed0"]


def test_a_fresh_clone_counts_runs_done_from_the_committed_files_alone(study, tmp_path, capsys):
    tmp, *_ = study
    shutil.copytree(tmp / "results", tmp_path / "results")  # no work folder: no state.pt, no buffer
    assert run_plan(smoke(tmp_path))["ran"] == []
    main(["status", "plan=smoke", f"results_dir={tmp_path / 'results'}", f"work_dir={tmp_path / 'work'}"])
    out = capsys.readouterr().out
    assert "2 done, 0 running, 0 interrupted, 0 to do" in out
    # a run whose evaluation is gone is to do again, and its time left is the measured one
    (tmp_path / "results/smoke/random/seed0/random_val_seed0.json").unlink()
    text = status(smoke(tmp_path))
    assert "| random | 0 | to do |" in text and "unknown" not in text.split("\n")[-1]


def test_a_run_asked_another_budget_is_not_done(study):
    tmp, *_ = study
    text = status(smoke(tmp, budget=400))
    assert "| semexp | 0 | interrupted |" in text or "| semexp | 0 | to do |" in text
    assert "| random | 0 | done |" in text  # a control has no budget


def test_the_budget_becomes_whole_batches_of_decisions():
    s = StudyConfig(plan="table1").settings()
    for name, batch in (("sea", 16), ("semexp", 80)):  # sac: frames_per_batch; semexp: 4 envs x 20
        method = s.plan.method(name)
        line = train_overrides(s, method, RunSpec("table1", name, 1))
        assert line[-1] == "recipe.total_frames=8000" and 8000 % batch == 0  # 200k / 25 env-steps


def test_tables_evaluate_test_with_final_and_tuning_never_touches_test():
    s = StudyConfig(plan="table1").settings()
    line = evaluate_overrides(s, s.plan.method("sea"), RunSpec("table1", "sea", 0))
    assert "split=test" in line and "final=true" in line and "completion.enabled=true" in line
    for name, plan in PLANS.items():
        if name.startswith("tune_"):
            assert plan.split == "val" and plan.seeds == (0,) and len(plan.methods) <= MAX_TUNING_CONFIGS


@pytest.mark.parametrize("method", ABLATIONS, ids=lambda m: m.name)
def test_every_table2_ablation_is_a_real_key_of_recipe_sac(method):
    with config_module():
        cfg = to_config(compose_config("train", ["recipe=sac", *method.overrides]))
    key, value = method.overrides[0].split("=")
    node = cfg
    for part in key.split("."):
        node = getattr(node, part)
    assert str(node).lower() == value.lower() or float(node) == float(value)


def test_a_bad_plan_is_refused_naming_the_plans():
    with pytest.raises(ValueError, match="plan must be one of"):
        StudyConfig(plan="table3")


def test_the_examples_of_docs_study_md_run():
    import doctest
    from pathlib import Path

    text = (Path(__file__).parent.parent / "docs" / "study.md").read_text()
    test = doctest.DocTestParser().get_doctest(text, {}, "docs/study.md", None, 0)
    runner = doctest.DocTestRunner()
    runner.run(test)
    assert test.examples and runner.failures == 0
