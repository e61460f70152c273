"""Resuming a benchmark from OUT/trials.jsonl: only the missing trials run, none is lost or counted twice."""

from __future__ import annotations

import dataclasses
import json
import os

import pytest

from lics import bench
from lics.bench import BenchConfig, code_fingerprint, expand_tasks, prepare_worlds, read_journal, run_bench, task_key
from lics.cli import main
from lics.executor import SerialExecutor


class CountingExecutor(SerialExecutor):
    """Serial, counting the tasks it is handed."""

    def __init__(self):
        self.ran = 0

    def run(self, fn, tasks):
        self.ran += len(tasks)
        yield from super().run(fn, tasks)


class Interrupt(KeyboardInterrupt):
    pass


def _config(tmp_path):
    return BenchConfig(split="0-2", policies=("goal",), speeds=(1.0, 1.5), trials=2,
                       generated_dir=str(tmp_path / "worlds"))


def _strip(trials):
    return [{k: v for k, v in t.items() if k != "wall_s"} for t in trials]


def test_an_interrupted_bench_resumes_with_only_the_missing_trials(tmp_path):
    cfg = _config(tmp_path)
    whole = run_bench(cfg, progress=False)
    assert len(whole.trials) == 12
    journal = tmp_path / "out" / "trials.jsonl"
    seen = []

    def stop_after_five(rec):
        seen.append(rec)
        if len(seen) == 5:
            raise Interrupt()  # what Ctrl-C does in the middle of a run

    with pytest.raises(KeyboardInterrupt):
        run_bench(cfg, progress=False, on_result=stop_after_five, journal=str(journal))
    assert len(read_journal(str(journal))) == 5

    ex = CountingExecutor()
    resumed = run_bench(cfg, executor=ex, progress=False, journal=str(journal))
    assert ex.ran == 7 and resumed.resumed == 5
    assert _strip(resumed.trials) == _strip(whole.trials)
    assert resumed.aggregates == whole.aggregates
    assert len(journal.read_text().splitlines()) == 12

    ex = CountingExecutor()
    again = run_bench(cfg, executor=ex, progress=False, journal=str(journal))
    assert ex.ran == 0 and again.resumed == 12 and again.aggregates == whole.aggregates


def test_a_torn_line_reruns_its_trial_and_a_duplicate_counts_once(tmp_path):
    cfg = _config(tmp_path)
    journal = tmp_path / "trials.jsonl"
    run_bench(cfg, progress=False, journal=str(journal))
    lines = journal.read_text().splitlines()
    # a duplicated record, then a record cut short by a kill: 4 good distinct trials + a duplicate + a torn one
    journal.write_text("\n".join(lines[:4] + [lines[0], lines[4][: len(lines[4]) // 2]]))
    assert len(read_journal(str(journal))) == 4
    ex = CountingExecutor()
    res = run_bench(cfg, executor=ex, progress=False, journal=str(journal))
    assert ex.ran == 8 and res.resumed == 4
    assert [a["n_trials"] for a in res.aggregates] == [6, 6]
    assert len(read_journal(str(journal))) == 12  # the torn line did not swallow the next record


def test_a_changed_setting_reruns_only_what_it_changes(tmp_path):
    cfg = _config(tmp_path)
    journal = tmp_path / "trials.jsonl"
    run_bench(cfg, progress=False, journal=str(journal))
    more = BenchConfig(split="0-2", policies=("goal",), speeds=(1.0, 2.0), trials=2,
                       generated_dir=str(tmp_path / "worlds"))
    ex = CountingExecutor()
    res = run_bench(more, executor=ex, progress=False, journal=str(journal))
    assert ex.ran == 6 and res.resumed == 6  # the 1.0 m/s half is reused, the 2.0 m/s half runs
    folder, indices = prepare_worlds(more)
    keys = {task_key(t, code_fingerprint()) for t in expand_tasks(more, folder, indices)}
    assert keys <= set(read_journal(str(journal)))


def test_changed_code_or_a_rewritten_model_file_reruns_the_trials(tmp_path, monkeypatch):
    cfg = _config(tmp_path)
    journal = tmp_path / "trials.jsonl"
    run_bench(cfg, progress=False, journal=str(journal))
    monkeypatch.setattr(bench, "code_fingerprint", lambda: "other code")
    ex = CountingExecutor()
    assert run_bench(cfg, executor=ex, progress=False, journal=str(journal)).resumed == 0 and ex.ran == 12

    model = tmp_path / "m.pt"
    model.write_bytes(b"weights 1")
    folder, indices = prepare_worlds(cfg)
    task = dataclasses.replace(expand_tasks(cfg, folder, indices)[0], options={"model": str(model)})
    before = task_key(task, "c")
    model.write_bytes(b"weights 2, retrained")
    os.utime(str(model), ns=(1, 1))
    assert task_key(task, "c") != before
    assert task_key(task, "c") == task_key(task, "c") != task_key(task, "d")


def test_cli_resumes_from_trials_jsonl_and_fresh_starts_over(tmp_path, capsys):
    out = tmp_path / "b"
    args = ["bench", "--fast", "--policy", "goal", "--speeds", "1.0", "--out", str(out), "--no-progress"]
    assert main(args) == 0
    assert json.load(open(out / "results.json"))["resumed_trials"] == 0
    assert main(args) == 0
    assert json.load(open(out / "results.json"))["resumed_trials"] == 4
    assert main(args + ["--fresh"]) == 0
    doc = json.load(open(out / "results.json"))
    assert doc["resumed_trials"] == 0 and len(doc["trials"]) == 4
    assert len((out / "trials.jsonl").read_text().splitlines()) == 4
    capsys.readouterr()
