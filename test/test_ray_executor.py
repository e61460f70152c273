"""The Ray executor on a local two-CPU cluster: the same trials as the local executor, a killed worker, bags."""

from __future__ import annotations

import json
import os
import signal
import sys
import time

import pytest

from lics.bench import BenchConfig, run_bench
from lics.executor import ExecutorError, SerialExecutor, make_executor

ray = pytest.importorskip("ray", reason="Ray is a development dependency (requirements.txt: ray)")

from lics.ray_executor import RayExecutor, import_ray  # noqa: E402


@pytest.fixture(scope="module")
def cluster():
    """One local Ray cluster of 2 CPUs for the whole module (starting one costs seconds)."""
    ray.init(address="local", num_cpus=2, include_dashboard=False, log_to_driver=False, logging_level="ERROR")
    try:
        yield
    finally:
        ray.shutdown()


def _strip(trials):
    return [{k: v for k, v in t.items() if k != "wall_s"} for t in trials]


def _busy_ray_workers():
    """Pids of the Ray worker processes running a task right now (their title is ``ray::_ray_call``)."""
    pids = []
    for name in os.listdir("/proc"):
        if not name.isdigit():
            continue
        try:
            with open("/proc/%s/cmdline" % name, "rb") as f:
                cmd = f.read()
        except OSError:
            continue
        if cmd.startswith(b"ray::_ray_call"):
            pids.append(int(name))
    return pids


def _config(tmp_path, **kw):
    base = dict(split="0-3", policies=("goal", "fsmt"), speeds=(1.0, 2.0), trials=1,
                generated_dir=str(tmp_path / "worlds"))
    base.update(kw)
    return BenchConfig(**base)


def test_bench_on_ray_equals_the_local_executor_trial_for_trial(cluster, tmp_path):
    cfg = _config(tmp_path, split="0-2", speeds=(2.0,))
    local = run_bench(cfg, executor=make_executor(1), progress=False)
    ex = RayExecutor(workers=2)
    try:
        remote = run_bench(cfg, executor=ex, progress=False)
    finally:
        ex.close()
    assert ray.is_initialized()  # an executor that joined a running cluster leaves it running
    assert len(remote.trials) == 6
    assert _strip(remote.trials) == _strip(local.trials)
    assert remote.aggregates == local.aggregates


def test_a_worker_killed_mid_trial_is_retried_and_the_totals_match(cluster, tmp_path):
    cfg = _config(tmp_path, policies=("fsmt",), speeds=(1.0,), trials=2)
    undisturbed = run_bench(cfg, executor=SerialExecutor(), progress=False)
    killed = []

    def kill_one_busy_worker(rec):
        if killed:
            return
        deadline = time.time() + 5.0
        while time.time() < deadline:
            pids = _busy_ray_workers()
            if pids:
                os.kill(pids[0], signal.SIGKILL)
                killed.append(pids[0])
                return
            time.sleep(0.01)

    ex = RayExecutor(workers=2)
    journal = tmp_path / "trials.jsonl"
    disturbed = run_bench(cfg, executor=ex, progress=False, on_result=kill_one_busy_worker, journal=str(journal))
    assert killed, "no Ray worker was busy to kill"
    assert _strip(disturbed.trials) == _strip(undisturbed.trials)
    assert disturbed.aggregates == undisturbed.aggregates
    lines = journal.read_text().splitlines()
    assert len(lines) == 8 and len({json.loads(x)["task_key"] for x in lines}) == 8  # none lost, none twice


def test_a_task_error_is_an_executor_error_naming_the_task(cluster):
    ex = RayExecutor(workers=2)
    # a builtin as the task function: Ray workers import the package, not this test module
    with pytest.raises(ExecutorError, match="task 1 failed in a Ray worker: ValueError: invalid literal"):
        list(ex.run(int, ["0", "x", "2"]))


def test_record_and_dataset_on_ray_equal_the_local_run(cluster, tmp_path, capsys):
    from lics.data.reader import ReaderConfig, find_bags, read_bags
    from lics.data.record import RecordConfig, record
    from lics.world import generate_world, write_world

    worlds = tmp_path / "worlds"
    for i in (0, 1):
        write_world(generate_world(i, index=i), str(worlds), i)
    cfg = RecordConfig(trials=1, max_attempts=2, planner="static", timeout=30.0).check()
    a = record(str(worlds), [0, 1], str(tmp_path / "local"), cfg)
    ex = RayExecutor(workers=2)
    b = record(str(worlds), [0, 1], str(tmp_path / "ray"), cfg, executor=ex)
    assert a["bags_written"] == b["bags_written"] >= 1 and a["outcomes"] == b["outcomes"]
    assert b["workers"] == 2
    names_a = sorted(os.path.basename(p) for p in find_bags(str(tmp_path / "local")))
    names_b = sorted(os.path.basename(p) for p in find_bags(str(tmp_path / "ray")))
    assert names_a == names_b
    again = record(str(worlds), [0, 1], str(tmp_path / "ray"), cfg, executor=ex)  # resume: nothing left to do
    assert again["bags_written"] == 0 and again["bags_existing"] == b["bags_written"]

    paths = find_bags(str(tmp_path / "ray"))
    serial = read_bags(paths, ReaderConfig(), root=str(tmp_path / "ray"))
    remote = read_bags(paths, ReaderConfig(), root=str(tmp_path / "ray"), executor=ex)
    assert (serial.scans == remote.scans).all() and (serial.actions == remote.actions).all()
    assert serial.bags == remote.bags

    from lics.cli import main

    npz = tmp_path / "ray.npz"
    assert main(["dataset", "--data", str(tmp_path / "ray"), "--out", str(npz), "--executor", "ray",
                 "--no-progress"]) == 0
    assert json.loads(capsys.readouterr().out)["samples"] == len(serial)


def test_cli_bench_on_ray_writes_the_same_results_and_resumes(cluster, tmp_path, capsys):
    from lics.cli import main

    args = ["bench", "--fast", "--policy", "goal", "--speeds", "1.0", "--no-progress"]
    assert main(args + ["--out", str(tmp_path / "local")]) == 0
    assert main(args + ["--out", str(tmp_path / "ray"), "--executor", "ray", "--workers", "2"]) == 0
    a = json.load(open(tmp_path / "local" / "results.json"))
    b = json.load(open(tmp_path / "ray" / "results.json"))
    assert _strip(a["trials"]) == _strip(b["trials"])
    assert main(args + ["--out", str(tmp_path / "ray"), "--executor", "ray"]) == 0
    assert json.load(open(tmp_path / "ray" / "results.json"))["resumed_trials"] == 4
    assert "4 of them from trials.jsonl" in capsys.readouterr().out


def test_missing_ray_is_one_clear_error(monkeypatch):
    monkeypatch.setitem(sys.modules, "ray", None)  # import ray -> ImportError
    with pytest.raises(ExecutorError, match=r"pip install 'ray=="):
        import_ray()
    with pytest.raises(ExecutorError, match="--executor ray needs Ray"):
        make_executor(2, "ray")


def test_ray_address_without_the_ray_executor_is_an_error():
    with pytest.raises(ExecutorError, match="add --executor ray"):
        make_executor(2, "local", "auto")


def test_only_a_given_workers_option_caps_a_ray_cluster():
    import argparse

    from lics.executor import executor_from_args

    def ex(argv, workers):
        return executor_from_args(argparse.Namespace(_argv=argv, workers=workers, executor="ray", ray_address="auto"))

    assert ex(["record", "--executor", "ray"], 8)._workers is None  # record's default (local cores) is not a cap
    assert ex(["record", "--executor", "ray", "--workers", "3"], 3)._workers == 3
    assert ex(["record", "--workers=4"], 4)._workers == 4
