"""Benchmark harness: aggregates against a hand computation, determinism across workers, the output files."""

from __future__ import annotations

import json
import os

import pytest

from lics.bench import (
    BenchConfig,
    BenchError,
    aggregate_trials,
    expand_tasks,
    run_bench,
    trial_seed,
    write_outputs,
)
from lics.cli import main
from lics.executor import LocalProcessExecutor, SerialExecutor, make_executor


def rec(world, trial, outcome, time, score, max_v=1.4, policy="fsmt"):
    return {
        "policy": policy,
        "planner": "static",
        "max_v": max_v,
        "safety": False,
        "world_idx": world,
        "trial": trial,
        "success": outcome == "success",
        "collided": outcome == "collision",
        "timeout": outcome == "timeout",
        "time": time,
        "nav_metric": score,
    }


def test_aggregates_match_a_hand_computation_on_a_two_trial_example():
    trials = [
        rec(0, 0, "success", 10.0, 0.40),
        rec(0, 1, "collision", 5.0, 0.0),
        rec(6, 0, "timeout", 100.0, 0.0),
        rec(6, 1, "success", 8.0, 0.50),
        rec(0, 0, "success", 7.0, 0.45, max_v=2.0),
        rec(0, 1, "success", 9.0, 0.35, max_v=2.0),
    ]
    agg = {a["max_v"]: a for a in aggregate_trials(trials)}
    a = agg[1.4]
    # World 0: success 1/2, collision 1/2, time 10 (successes only), score (0.40 + 0) / 2 = 0.20.
    # World 6: success 1/2, timeout 1/2, time 8, score (0 + 0.50) / 2 = 0.25. Then the mean over worlds:
    assert a["success"] == pytest.approx(0.5)
    assert a["collision"] == pytest.approx(0.25)
    assert a["timeout"] == pytest.approx(0.25)
    assert a["avg_time"] == pytest.approx(9.0)
    assert a["avg_score"] == pytest.approx(0.225)
    assert (a["n_trials"], a["n_worlds"]) == (4, 2)
    b = agg[2.0]
    assert b["success"] == 1.0 and b["avg_time"] == pytest.approx(8.0) and b["avg_score"] == pytest.approx(0.40)
    nothing = aggregate_trials([rec(3, 0, "collision", 2.0, 0.0)])[0]
    assert nothing["success"] == 0.0 and nothing["avg_time"] is None


def test_trial_seeds_depend_only_on_seed_world_and_trial(tmp_path):
    assert trial_seed(0, 6, 1) == trial_seed(0, 6, 1)
    assert len({trial_seed(0, w, k) for w in range(20) for k in range(3)}) == 60
    cfg = BenchConfig(policies=("fsmt", "goal"), speeds=(1.2, 2.0), trials=2, generated_dir=str(tmp_path))
    tasks = expand_tasks(cfg, str(tmp_path), [0, 6])
    assert len(tasks) == 2 * 2 * 2 * 2
    by_key = {}
    for t in tasks:
        by_key.setdefault((t.world_idx, t.trial), set()).add(t.seed)
    assert all(len(s) == 1 for s in by_key.values())  # every policy and speed sees the same trial seed


def test_bench_is_identical_whatever_the_worker_count_and_writes_its_outputs(tmp_path):
    cfg = BenchConfig(
        split="0,6",
        policies=("fsmt",),
        speeds=(1.6,),
        trials=1,
        generated_dir=str(tmp_path / "worlds"),
    )
    serial = run_bench(cfg, executor=SerialExecutor(), progress=False)
    with LocalProcessExecutor(2) as ex:
        parallel = run_bench(cfg, executor=ex, progress=False)

    def strip(trials):
        return [{k: v for k, v in t.items() if k != "wall_s"} for t in trials]

    assert strip(serial.trials) == strip(parallel.trials)
    assert serial.aggregates == parallel.aggregates
    assert [t["world_idx"] for t in serial.trials] == [0, 6]

    paths = write_outputs(serial, str(tmp_path / "out"), command="lics bench ...")
    for name in ("results", "out", "summary", "success_png", "time_png", "score_png"):
        assert os.path.getsize(paths[name]) > 0
    doc = json.load(open(paths["results"]))
    assert doc["command"] == "lics bench ..." and len(doc["trials"]) == 2 and len(doc["aggregates"]) == 1
    assert {"policy", "planner", "max_v", "world_idx", "trial", "seed", "success", "time"} <= set(doc["trials"][0])
    lines = open(paths["out"]).read().splitlines()
    assert lines[0].startswith("# policy=fsmt planner=reference max_v=1.6")
    assert [len(x.split()) for x in lines[1:]] == [6, 6]  # world_idx success collided timeout time nav_metric
    summary = open(paths["summary"]).read()
    assert "| fsmt |" in summary and "1.6 m/s" in summary


def test_cli_fast_run_writes_results_the_report_can_read(tmp_path):
    out = tmp_path / "fast"
    rc = main(["bench", "--fast", "--policy", "goal", "--speeds", "1.0", "--out", str(out), "--no-progress"])
    assert rc == 0
    doc = json.load(open(out / "results.json"))
    assert len(doc["trials"]) == 4 and doc["config"]["trials"] == 1
    assert doc["argv"][:2] == ["lics", "bench"] and "--fast" in doc["argv"]
    assert (out / "worlds").is_dir()  # generated: no BARN folder needed
    report = pytest.importorskip("lics.report")
    records, _ = report.load_results([str(out)])
    assert len(records) == 4 and {r.policy for r in records} == {"goal"}


def test_bad_configurations_are_clear_errors(tmp_path):
    with pytest.raises(BenchError):
        BenchConfig(speeds=(), generated_dir=str(tmp_path)).check()
    with pytest.raises(BenchError):
        BenchConfig(trials=0, generated_dir=str(tmp_path)).check()
    with pytest.raises(BenchError):
        run_bench(BenchConfig(policies=("nope",), generated_dir=str(tmp_path)), progress=False)
    with pytest.raises(BenchError):
        run_bench(BenchConfig(worlds=str(tmp_path / "missing")), progress=False)
    assert main(["bench", "--policy", "nope", "--out", str(tmp_path / "x"), "--no-progress"]) == 2
    assert isinstance(make_executor(1), SerialExecutor)
