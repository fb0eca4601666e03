"""``python -m sea_torchrl.compare`` and its statistics, on hand-made evaluate JSONs: a run against itself,
intervals against hand and brute-force computations, Holm by hand, refused files."""

import itertools
import json
import math
import subprocess
import sys

import numpy as np
import pytest

from sea_torchrl.compare import CompareConfig, run
from sea_torchrl.paired_stats import bootstrap_means, bootstrap_p, holm, percentile_interval, tail_count

#: Episodes of the shipped val file: val-0000 and val-0050 are both in house 0, the others in houses 1-3.
IDS = ["val-0000", "val-0050", "val-0001", "val-0002", "val-0003"]
HOUSES = [0, 0, 1, 2, 3]


def _doc(method, covp, ascp, *, ids=IDS, training_seed=None, **config):
    """An evaluate JSON as ``evaluate`` writes it, with hand-chosen per-episode finals."""
    cfg = {"policy": method, "seed": 0, "split": "val", "episodes": len(ids), "out_dir": f"out/{method}",
           "checkpoint": "", "env": {"num_envs": 2, "num_scenes": 50}}
    for key, value in config.items():
        node, name = (cfg["env"], key[4:]) if key.startswith("env_") else (cfg, key)
        node[name] = value
    metric = {m: {"mean": float(np.mean(v)), "ci95": 0.0, "curve": [float(np.mean(v))], "episodes": list(v)}
              for m, v in (("covp", covp), ("ascp", ascp))}
    scenes = [int(i[4:]) % 50 for i in ids]  # the val file's houses: episode i is in house i mod 50
    return {"method": method, "training_seed": training_seed, "episode_ids": list(ids),
            "episode_scenes": scenes, "episode_file": "val_v1", "config": cfg, **metric}


def _write(tmp_path, name, doc):
    path = tmp_path / f"{name}.json"
    path.write_text(json.dumps(doc))
    return str(path)


def _compare(tmp_path, baseline, runs, **kw):
    cfg = CompareConfig(baseline=baseline, runs=runs, out_dir=str(tmp_path / "cmp"), **kw)
    table = run(cfg)
    return table, json.loads((tmp_path / "cmp" / "compare.json").read_text())["rows"]


BASE = _doc("nearest_frontier", [10.0, 20.0, 30.0, 40.0, 50.0], [4.0, 8.0, 12.0, 16.0, 20.0])


def test_a_run_against_itself_is_exactly_zero_and_not_resolved(tmp_path):
    path = _write(tmp_path, "base", BASE)
    table, rows = _compare(tmp_path, path, [path])
    assert [r["metric"] for r in rows] == ["covp", "ascp", "ratio"]
    for r in rows:
        assert r["difference"] == 0.0 and r["interval"] == [0.0, 0.0] and r["verdict"] == "not resolved"
        assert r["p"] == 1.0 and r["p_holm"] == 1.0 and r["level"] == pytest.approx(0.95)
    assert table.count("| not resolved |") == 3 and (tmp_path / "cmp" / "compare.md").exists()


def test_two_hand_made_files_give_the_hand_computed_interval(tmp_path):
    """One seed: a paired bootstrap over the 4 houses, recomputed here by drawing the same resamples with
    numpy and averaging the drawn houses' episodes in a loop; Holm over the 3 metrics by hand."""
    other = _doc("utility_frontier", [12.0, 21.0, 33.0, 40.0, 55.0], [5.0, 8.0, 14.0, 16.0, 24.0])
    _, rows = _compare(tmp_path, _write(tmp_path, "base", BASE), [_write(tmp_path, "run", other)],
                       resamples=2000, seed=3)
    diffs = {"covp": [2.0, 1.0, 3.0, 0.0, 5.0], "ascp": [1.0, 0.0, 2.0, 0.0, 4.0]}
    diffs["ratio"] = [5 / 12 - 0.4, 8 / 21 - 0.4, 14 / 33 - 0.4, 0.0, 24 / 55 - 0.4]
    assert rows[0]["difference"] == pytest.approx(11 / 5) and rows[1]["difference"] == pytest.approx(7 / 5)
    # The resamples: 4 houses drawn with replacement (multinomial counts), 2000 times, generator seed 3.
    counts = np.random.default_rng(3).multinomial(4, [0.25] * 4, size=2000)
    replicates, ps = {}, []
    for metric, d in diffs.items():
        means = []
        for row in counts:
            drawn = [d[e] for h in range(4) for _ in range(row[h]) for e in range(5) if HOUSES[e] == h]
            means.append(sum(drawn) / len(drawn))
        replicates[metric] = sorted(means)
        below, above = sum(m <= 0 for m in means), sum(m >= 0 for m in means)
        ps.append(min(1.0, 2 * (1 + min(below, above)) / 2001))
    # Holm by hand: sort the three p's, multiply by 3, 2, 1, keep the running maximum.
    order = sorted(range(3), key=lambda i: ps[i])
    adjusted, running = [0.0] * 3, 0.0
    for rank, i in enumerate(order):
        running = max(running, (3 - rank) * ps[i])
        adjusted[i] = min(1.0, running)
    for i, (metric, row) in enumerate(zip(diffs, rows, strict=True)):
        alpha = 0.05 * ps[i] / adjusted[i]
        k = math.floor(alpha * 2001 / 2 + 1e-9)
        assert row["p"] == pytest.approx(ps[i]) and row["p_holm"] == pytest.approx(adjusted[i])
        assert row["interval"] == pytest.approx([replicates[metric][k - 1], replicates[metric][2000 - k]])
    assert rows[0]["verdict"] == "better" and rows[0]["interval"][0] > 0  # every house gains CovP or ties


def test_interval_equals_the_enumeration_of_every_resample():
    """The ideal bootstrap: all 5^5 ordered house draws times all 2^2 seed draws, each equally likely,
    enumerated by hand and compared with bootstrap_means on their counts."""
    house = np.array([0, 0, 1, 2, 3, 3, 4])
    diff = np.array([[0.5, -1.0, 2.0, 0.0, 3.0, 1.0, -0.5], [1.5, 0.0, -2.0, 1.0, 2.5, 0.5, 4.0]])
    hand, house_counts, seed_counts = [], [], []
    for houses in itertools.product(range(5), repeat=5):
        for seeds in itertools.product(range(2), repeat=2):
            values = [diff[s, e] for s in seeds for h in houses for e in range(7) if house[e] == h]
            hand.append(sum(values) / len(values))
            house_counts.append(np.bincount(houses, minlength=5))
            seed_counts.append(np.bincount(seeds, minlength=2))
    replicates = bootstrap_means(diff, house, np.array(house_counts), np.array(seed_counts))
    assert replicates == pytest.approx(hand, rel=1e-12, abs=1e-12)
    hand.sort()
    k = math.floor(0.05 * 12501 / 2)  # 312
    assert percentile_interval(replicates, 0.05) == pytest.approx((hand[k - 1], hand[12500 - k]), abs=1e-12)
    all_ones = bootstrap_means(diff, house, np.ones((1, 5)), np.ones((1, 2)))
    assert all_ones[0] == pytest.approx(diff.mean())


def test_holm_against_a_hand_worked_example():
    # Sorted: 0.005 x 4 = 0.02; 0.01 x 3 = 0.03; 0.03 x 2 = 0.06; 0.04 x 1 = 0.04, raised to the running 0.06.
    assert holm([0.01, 0.04, 0.03, 0.005]) == pytest.approx([0.03, 0.06, 0.06, 0.02])
    assert holm([0.3, 0.6]) == pytest.approx([0.6, 0.6]) and holm([0.9, 0.8]) == [1.0, 1.0]
    # At alpha 0.05 the step-down rejects 0.005 (<= 0.05 / 4), 0.01 (<= 0.05 / 3), stops at 0.03 (> 0.05 / 2).
    assert [p <= 0.05 for p in holm([0.01, 0.04, 0.03, 0.005])] == [True, False, False, True]


def test_bootstrap_p_and_tail_count_by_hand():
    assert bootstrap_p(np.array([-1.0, 0.5, 1.0, 2.0])) == pytest.approx(2 * 2 / 5)
    assert bootstrap_p(np.array([-3.0, -1.0, 0.0])) == pytest.approx(2 * 2 / 4)  # one >= 0: the tie counts
    # 1 - 0.9 is 0.09999999999999998 in floats: (1 - 0.9) * 10000 / 2 = 499.99999999999994, still 500.
    assert tail_count(0.05, 9999) == 250 and tail_count(1 - 0.9, 9999) == 500
    with pytest.raises(ValueError, match="too few"):
        tail_count(0.05, 20)


def test_interval_excludes_zero_exactly_when_the_holm_p_is_below_alpha(tmp_path):
    rng = np.random.default_rng(0)
    ids = [f"val-{i:04d}" for i in range(50)]
    base = _doc("nearest_frontier", rng.uniform(50, 90, 50), rng.uniform(20, 40, 50), ids=ids)
    paths = [_write(tmp_path, "base", base)]
    for k, shift in enumerate((0.0, 0.8, 3.0, -2.0)):
        covp = np.asarray(base["covp"]["episodes"]) + shift + rng.normal(0, 3, 50)
        paths.append(_write(tmp_path, f"run{k}", _doc(f"method{k}", covp, rng.uniform(20, 40, 50), ids=ids)))
    _, rows = _compare(tmp_path, paths[0], paths[1:], resamples=3000)
    assert len(rows) == 12
    for r in rows:
        excludes = r["interval"][0] > 0 or r["interval"][1] < 0
        assert excludes == (r["p_holm"] <= 0.05) and (r["verdict"] != "not resolved") == excludes
        assert r["interval"][0] <= r["difference"] <= r["interval"][1]
    verdicts = {r["method"]: r["verdict"] for r in rows if r["metric"] == "covp"}
    assert verdicts["method2"] == "better" and verdicts["method3"] == "worse"


def test_seeds_of_one_method_are_resampled_with_the_houses(tmp_path):
    """Seed 0 gains 10 m^2 on every episode, seed 1 loses 10: the mean is 0 and the interval spans the
    seed-to-seed spread (a resample draws seed 0 twice with probability 1/4), whatever the houses."""
    covp = np.asarray(BASE["covp"]["episodes"])
    runs = [_write(tmp_path, f"sac{s}", _doc("sac", covp + gain, BASE["ascp"]["episodes"], training_seed=s,
                                             policy="sac", checkpoint=f"seed{s}/policy.pt"))
            for s, gain in ((0, 10.0), (1, -10.0))]
    _, rows = _compare(tmp_path, _write(tmp_path, "base", BASE), runs)
    covp_row = rows[0]
    assert covp_row["seeds"] == [0, 1] and covp_row["difference"] == pytest.approx(0.0)
    assert covp_row["interval"] == pytest.approx([-10.0, 10.0]) and covp_row["verdict"] == "not resolved"
    twice = _write(tmp_path, "sac0_again", json.loads((tmp_path / "sac0.json").read_text()))
    with pytest.raises(ValueError, match=r"sac0\.json and .*sac0_again\.json are both method 'sac' with "
                                         r"training_seed 0"):
        _compare(tmp_path, runs[0], [runs[0], twice])


def test_mismatched_files_are_refused_naming_them(tmp_path):
    base = _write(tmp_path, "base", BASE)
    ids = ["val-0000", "val-0050", "val-0001", "val-0002", "val-0004"]
    other_ids = _write(tmp_path, "ids", _doc("random", [1.0] * 5, [1.0] * 5, ids=ids))
    with pytest.raises(ValueError, match=r"ids\.json and .*base\.json hold different episodes: 1 only in the "
                                         r"first \['val-0004'\], 1 only in the second \['val-0003'\]"):
        _compare(tmp_path, base, [other_ids])
    other_world = _write(tmp_path, "world", _doc("random", [1.0] * 5, [1.0] * 5, env_num_scenes=20))
    with pytest.raises(ValueError, match=r"world\.json and .*base\.json differ at config keys "
                                         r"\['env\.num_scenes'\]"):
        _compare(tmp_path, base, [other_world])
    # Another policy, its checkpoint, seed, output folder and explorer settings (a nested node): the same
    # world, compared.
    fine = _doc("sac", [1.0] * 5, [1.0] * 5, seed=3, checkpoint="p.pt", out_dir="x",
                prediction={"uncertainty_weight": 0.5, "views": 4})
    _compare(tmp_path, base, [_write(tmp_path, "fine", fine)])
    fine["episode_scenes"][2] = 7
    with pytest.raises(ValueError, match=r"moved\.json and .*base\.json put episodes \['val-0001'\] in "):
        _compare(tmp_path, base, [_write(tmp_path, "moved", fine)])
    unreadable = tmp_path / "bad.json"
    unreadable.write_text("{}")
    with pytest.raises(ValueError, match=r"bad\.json is not an evaluate JSON of this version: it lacks"):
        _compare(tmp_path, base, [str(unreadable)])
    with pytest.raises(ValueError, match="resamples must be an int >= 1"):
        CompareConfig(baseline=base, runs=[base], resamples=0)


def test_the_command_line_prints_and_writes_the_table(tmp_path):
    base = _write(tmp_path, "base", BASE)
    other = _write(tmp_path, "run", _doc("random", [9.0, 20.0, 31.0, 38.0, 50.0], [4.0, 7, 12, 15, 21]))
    out = subprocess.run([sys.executable, "-m", "sea_torchrl.compare", f"baseline={base}", f"runs=[{other}]",
                          f"out_dir={tmp_path / 'cmp'}", "resamples=1000"],
                         cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    assert "| random | 1 | CovP m^2 |" in out.stdout and "| random | 1 | ASCP / CovP |" in out.stdout
    assert (tmp_path / "cmp" / "compare.md").read_text().strip() in out.stdout
    assert not (tmp_path / ".hydra").exists()


def test_evaluate_files_compare_end_to_end(tmp_path):
    """The JSON keys evaluate writes are the ones compare reads: a tiny run, against itself and against a
    copy that gains 1 m^2 of CovP on every episode."""
    from sea_torchrl.config import EnvConfig, MappingConfig
    from sea_torchrl.evaluate import EvaluateConfig
    from sea_torchrl.evaluate import run as evaluate

    evaluate(EvaluateConfig(policy="nearest_frontier", episodes=2, out_dir=str(tmp_path),
                            env=EnvConfig(num_envs=2, max_steps=25), mapping=MappingConfig(map_size=512)))
    base = tmp_path / "nearest_frontier_val.json"
    better = json.loads(base.read_text())
    better["method"], better["config"]["policy"] = "random", "random"
    better["covp"]["episodes"] = [v + 1.0 for v in better["covp"]["episodes"]]
    _, rows = _compare(tmp_path, str(base), [str(base), _write(tmp_path, "better", better)], resamples=500)
    assert [(r["method"], r["metric"]) for r in rows[::3]] == [("nearest_frontier", "covp"),
                                                               ("random", "covp")]
    assert all(r["difference"] == 0.0 and r["verdict"] == "not resolved" for r in rows[:3])
    assert rows[3]["difference"] == pytest.approx(1.0) and rows[3]["interval"] == pytest.approx([1.0, 1.0])
