"""The command line every entry point shares (sea_torchrl.cli): one-line errors, no silent keys, --help from
the dataclasses, no hydra folders, the files written listed, kernels compiled once per machine."""

import dataclasses
import os
import subprocess
import sys
import textwrap

import pytest
import torch

from sea_torchrl import bench, cli, evaluate, train, viz
from sea_torchrl.config_errors import ConfigError
from sea_torchrl.config_help import (
    DOCS_FILE,
    GENERATED_MARK,
    field_docs,
    help_text,
    literal,
    plain_text,
    reference_markdown,
)
from sea_torchrl.curves_plot import mean_band
from sea_torchrl.torch_files import read_torch_file


def _refused(capsys, main, *args):
    """The one line ``main(args)`` printed when refusing them with exit status 2."""
    with pytest.raises(SystemExit) as exit_:
        main(list(args))
    err = capsys.readouterr().err
    assert exit_.value.code == 2, err
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: ") and "Traceback" not in err, err
    return lines[0]


@pytest.mark.parametrize(
    ("main", "args", "line"),
    [
        (evaluate.main, ["policy=nope"], "error: policy: got 'nope'; allowed: one of ('random', "),
        (evaluate.main, ["episodes=-3"], "error: episodes: got -3; allowed: >= 1"),
        (evaluate.main, ["split=banana"], "error: split: got 'banana'; allowed: one of ('train', 'val', "),
        (evaluate.main, ["env.num_envs=0"], "error: env.num_envs: got 0; allowed: an int >= 1"),
        (evaluate.main, ["env.num_envs=many"], "error: env.num_envs: got 'many'; allowed: int"),
        (bench.main, ["suite=nope"], "error: suite: got 'nope'; allowed: one of ('sim', 'render', "),
        (train.main, [], "error: recipe: missing (recipe=<name>); allowed: one of completion, impact, sac, "),
        (train.main, ["recipe=nope"], "error: recipe: got 'nope'; allowed: one of completion, impact, sac, "),
        (train.main, ["recipe=sac", "recipe.optim.lr=0"], "error: recipe.optim.lr: got 0.0; allowed: > 0"),
    ],
)
def test_a_bad_value_is_one_line_and_exit_status_2(capsys, tmp_path, monkeypatch, main, args, line):
    monkeypatch.chdir(tmp_path)
    assert _refused(capsys, main, *args).startswith(line)
    assert list(tmp_path.iterdir()) == []  # no outputs/<date>/<time>/, no .hydra, no log, no out_dir


@pytest.mark.parametrize("key", ["episdes=2", "+episdes=2", "++episdes=2"])
def test_an_unknown_key_is_refused_with_or_without_plus(capsys, key):
    line = _refused(capsys, evaluate.main, key)
    assert line == "error: episdes: no such key; did you mean episodes? (--help lists every key)"


def test_the_did_you_mean_finds_a_key_in_another_node(capsys):
    assert "did you mean env.num_envs" in _refused(capsys, bench.main, "num_envs=2")
    assert "did you mean env.num_envs" in _refused(capsys, bench.main, "env.num_env=2")


def test_plus_on_a_known_key_sets_it(capsys):
    seen = []
    main = cli.command("bench", out_dir=lambda cfg: None)(seen.append)
    main(["+suite=render", "++steps=5"])
    assert seen[0].suite == "render" and seen[0].steps == 5


def test_debug_shows_the_traceback(capsys, monkeypatch):
    with pytest.raises(ConfigError, match="episodes: got -3"):
        evaluate.main(["episodes=-3", "--debug"])
    monkeypatch.setenv(cli.DEBUG_ENV, "1")
    with pytest.raises(cli.UsageError, match="episdes: no such key"):
        evaluate.main(["episdes=2"])


def _boom(cfg):
    raise RuntimeError("boom")


def test_an_unexpected_exception_keeps_its_traceback(capsys):
    main = cli.command("bench", out_dir=lambda cfg: None)(_boom)
    with pytest.raises(SystemExit) as exit_:
        main([])
    err = capsys.readouterr().err
    assert exit_.value.code == 1 and "Traceback" in err and "RuntimeError: boom" in err


def test_only_the_packages_own_refusals_are_input_errors(tmp_path):
    from sea_torchrl.runs import truncate_csv_logs

    with pytest.raises(ValueError) as refused:  # a raise statement of the package: a refusal
        read_torch_file(__file__, "policy file")
    (tmp_path / "loss.csv").write_text("step,value\n")
    with pytest.raises(ValueError) as bug:  # int("step") inside the package: not a refusal
        truncate_csv_logs(tmp_path, 3)
    with pytest.raises(ValueError) as outside:
        raise ValueError("not the package's")
    assert cli.is_input_error(refused.value) and cli.is_input_error(FileNotFoundError(2, "x", "a.pt"))
    assert not cli.is_input_error(bug.value) and not cli.is_input_error(outside.value)
    assert cli.error_line(FileNotFoundError(2, "No such file or directory", "a.pt")) == (
        "error: a.pt: No such file or directory"
    )


def _leaves(cls, prefix=""):
    """(key path, owning dataclass, field) of every leaf field under ``cls``."""
    for f in dataclasses.fields(cls):
        default = f.default_factory() if f.default_factory is not dataclasses.MISSING else f.default
        if dataclasses.is_dataclass(default):
            yield from _leaves(type(default), f"{prefix}{f.name}.")
        else:
            yield f"{prefix}{f.name}", cls, f


def test_help_lists_every_key_with_its_doc_type_default_and_allowed(capsys):
    evaluate.main(["--help"])
    out = capsys.readouterr().out
    flat = " ".join(out.split())
    for key, cls, f in _leaves(evaluate.EvaluateConfig):
        doc = field_docs(cls)[f.name]
        assert doc, f"{cls.__name__}.{f.name} has no doc comment"
        assert f"\n  {key} = " in out and f"({f.type}" in out, key
        assert " ".join(plain_text(doc).split()) in flat, key
    assert "\n  env.num_envs = 10  (int; allowed: an int >= 1)\n" in out  # evaluate.yaml's default
    assert "\n  episodes = 20  (int; allowed: >= 1)\n" in out
    assert "\n  env.house.min_rooms = 3  (int; allowed: in [3, 16])\n" in out


def test_help_of_a_recipe_lists_its_keys():
    text = help_text("train", "sea_torchrl.train", ["recipe=sac"])
    assert "\n  recipe.optim.lr = 0.0003  (float; allowed: > 0)\n" in text
    assert f"recipe=<{'|'.join(sorted(train.RECIPES))}>" in help_text("train", "sea_torchrl.train", [])


def test_the_configuration_docs_are_the_generated_reference():
    generated = reference_markdown()
    written = DOCS_FILE.read_text()
    assert GENERATED_MARK in written, "run: python -m sea_torchrl.config_help"
    assert written[written.index(GENERATED_MARK):] == generated, "run: python -m sea_torchrl.config_help"
    assert "| `env.num_envs` | `4` | int | an int >= 1 | N, envs stepped as one batch |" in generated
    assert literal("") == "''" and literal([1, 16]) == "[1,16]" and literal(None) == "null"


def test_a_run_writes_only_its_outputs_and_lists_them(capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    viz.main(["what=scene", "count=1", "seed=1", "out_dir=pictures"])
    out = capsys.readouterr().out
    assert out.splitlines()[-2:] == ["wrote 1 file in pictures:", "  pictures/scene_1.png"]
    assert [p.name for p in tmp_path.iterdir()] == ["pictures"]
    assert (tmp_path / "pictures/scene_1.png").is_file()
    viz.main(["what=scene", "count=1", "seed=1", "out_dir=pictures"])  # rewritten: listed again
    assert capsys.readouterr().out.splitlines()[-1] == "  pictures/scene_1.png"


class _Net:
    """A Python object in a checkpoint: torch's weights_only loader refuses it."""


def test_a_corrupt_checkpoint_is_one_line_without_torchs_advice(capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    garbage, pickled = tmp_path / "garbage.pt", tmp_path / "pickled.pt"
    garbage.write_bytes(b"\x00not a torch file" * 10)
    torch.save({"nets": _Net()}, pickled)
    for path in (garbage, pickled):
        line = _refused(capsys, evaluate.main, "completion.enabled=true", f"completion.checkpoint={path}",
                        "episodes=1", "env.num_envs=1", "mapping.map_size=256", "mapping.local_size=64")
        assert line.startswith(f"error: {path} is not a readable completion checkpoint")
        assert "weights_only" not in line
    assert "holds a Python object (tests.test_cli._Net)" in line
    assert sorted(p.name for p in tmp_path.iterdir()) == ["garbage.pt", "pickled.pt"]


def test_a_corrupt_scene_file_is_not_blamed_on_pickles(tmp_path):
    from sea_torchrl.sim.scene_io import load_scene

    path = tmp_path / "house.npz"
    path.write_bytes(b"definitely not a zip file")
    with pytest.raises(ValueError, match=r"house\.npz: not a readable \.npz scene archive \(not a zip") as e:
        load_scene(path)
    assert "pickle" not in str(e.value)


def test_bench_tables_are_at_the_sizes_asked(monkeypatch):
    from sea_torchrl.benchmarks import mapping_core, mapping_kernels, sim, sim_stages

    asked = []

    def recorder(table):
        def run(*args, sizes, **kwargs):
            asked.append((table, sizes))
            return ""

        return run

    for module, name in ((sim, "run"), (sim_stages, "run"), (mapping_kernels, "run"), (mapping_core, "run"),
                         (sim, "run_mapping")):
        monkeypatch.setattr(module, name, recorder(f"{module.__name__}.{name}"))
    bench.run(bench.BenchConfig(suite="sim", sizes=[16]))
    bench.run(bench.BenchConfig(suite="mapping", sizes=[2, 8]))
    assert {sizes for _, sizes in asked[:2]} == {(16,)} and {sizes for _, sizes in asked[2:]} == {(2, 8)}
    asked.clear()
    bench.run(bench.BenchConfig(suite="sim"))
    assert dict(asked) == {"sea_torchrl.benchmarks.sim.run": (1, 16, 64, 256),
                           "sea_torchrl.benchmarks.sim_stages.run": (64,)}


def test_the_curves_band_is_the_95_percent_interval_of_the_mean():
    mean, half = mean_band(torch.tensor([[1.0, 3.0], [3.0, 7.0]]))
    assert mean == [2.0, 5.0]
    assert half == pytest.approx([1.96 * 2**0.5 / 2**0.5, 1.96 * 8**0.5 / 2**0.5])
    assert mean_band(torch.tensor([[4.0, 5.0]]))[1] == [0.0, 0.0]


def test_a_second_process_loads_the_kernels_instead_of_compiling(tmp_path):
    from sea_torchrl.kernel_compile import MESSAGE
    from sea_torchrl.planning.fmm import fmm_distance

    free = torch.ones(1, 8, 8, dtype=torch.bool)
    goal = torch.zeros_like(free)
    goal[0, 0, 0] = True
    fmm_distance(free, goal, backend="kernel")  # compiled (a cold cache) or loaded: now on disk
    script = textwrap.dedent("""
        import numba, torch
        from sea_torchrl.kernel_compile import compiled
        from sea_torchrl.planning.fmm import fmm_distance
        free = torch.ones(1, 8, 8, dtype=torch.bool)
        goal = torch.zeros_like(free)
        goal[0, 0, 0] = True
        fmm_distance(free, goal, backend="kernel")
        print("loaded:", compiled())
        exec("def probe(x):\\n    return x + 1", namespace := {"__name__": "sea_torchrl._probe"})
        numba.njit(namespace["probe"])(1)  # a function of the package that no cache holds: compiled
        print("then:", compiled())
    """)
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=300,
                         env={**os.environ, "PYTHONWARNINGS": "ignore"}, cwd=tmp_path)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.splitlines() == ["loaded: []", "then: ['sea_torchrl._probe.probe']"], out.stdout
    assert out.stderr.count(MESSAGE) == 1
