"""The command line's contract: bad input is one line naming the option and the value, exit 2, no traceback;
output paths are checked before work starts; unreadable bags are skipped and counted; a faulted model makes
``lics sim`` fail; every ``--help`` ends with examples; ``lics sim`` alone drives the shipped LiCS."""

from __future__ import annotations

import json
import os
import re

import pytest

from lics import policies
from lics.barn import TrialConfig, run_trial
from lics.cli import COMMANDS, build_parser, main
from lics.data.schema import BagMeta
from lics.data.writer import write_trial_bag
from lics.planning.base import StaticPlanner
from lics.policies import GoalSeeker, make_policy, register_policy
from lics.types import STOP
from lics.world import generate_world

UNWRITABLE = "/proc/lics-no-such-dir"  # not even root can create a folder in /proc


@pytest.fixture(autouse=True)
def _cache(tmp_path, monkeypatch):
    monkeypatch.setenv("LICS_CACHE", str(tmp_path / "cache"))


def _one_line_error(capsys, *needles: str) -> str:
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert "Traceback" not in err, err
    assert len(lines) == 1, err
    for n in needles:
        assert n in lines[0], (n, lines[0])
    return lines[0]


@pytest.mark.parametrize(
    "argv, needles",
    [
        (["sim", "--model", "/nonexistent.pt"], ["lics sim: --model /nonexistent.pt: no such file"]),
        (["sim", "--policy-opt", "lics:model=/x.pt"], ["lics sim: --policy-opt lics:model=/x.pt: no such file"]),
        (["sim", "--policy", "fsmt", "--policy-opt", "fsmt:nosuch=1"], ["nosuch"]),
        (["sim", "--policy", "goal", "--policy-opt", "dwa:x=1"], ["--policy-opt 'dwa:x=1'", "not run"]),
        (["sim", "--policy", "goal", "--out", UNWRITABLE + "/out.txt"], ["--out", UNWRITABLE]),
        (["sim", "--world", "-1"], ["--world -1"]),
        (["train", "--data", "DATA", "--out", "OUT/m.pt", "--model-opt", "d_model=abc"], ["--model-opt d_model=abc"]),
        (["bench", "--speeds", "abc", "--out", "OUT"], ["--speeds 'abc'", "not a number"]),
        (["bench", "--policy", "lics", "--model", "/nonexistent.pt", "--out", "OUT"], ["--model /nonexistent.pt"]),
        (["bench", "--policy", "fsmt", "--model", "models/lics.pt", "--out", "OUT"], ["does not run lics"]),
        (["bench", "--policy", "goal", "--out", UNWRITABLE], ["--out %s: cannot create" % UNWRITABLE]),
        (["perf", "--model", "/nonexistent.pt"], ["--model /nonexistent.pt"]),
        (["export", "--model", "/nonexistent.pt"], ["--model /nonexistent.pt"]),
        (["export", "--onnx", UNWRITABLE + "/m.onnx"], ["--onnx %s/m.onnx" % UNWRITABLE]),
        (["train", "--data", "DATA", "--out", UNWRITABLE + "/x.pt"], ["--out %s/x.pt" % UNWRITABLE]),
        (["dataset", "--data", "DATA", "--out", UNWRITABLE + "/d.npz"], ["--out %s/d.npz" % UNWRITABLE]),
        (["report", "--results", "OUT", "--out", "OUT/r", "--grid-worlds", "a,b"], ["--grid-worlds 'a,b'"]),
    ],
)
def test_bad_input_is_one_line_exit_2(argv, needles, tmp_path, capsys):
    argv = [str(tmp_path / "out") if a == "OUT" else str(tmp_path) if a == "DATA" else a for a in argv]
    argv = [a.replace("OUT/", str(tmp_path / "out") + "/") for a in argv]
    assert main(argv) == 2
    _one_line_error(capsys, *needles)


def test_record_checks_expert_and_out_before_the_first_world(tmp_path, capsys):
    worlds = str(tmp_path / "worlds")
    assert main(["worlds", "generate", "--out", worlds, "--count", "1"]) == 0
    capsys.readouterr()
    out = tmp_path / "bags"
    assert main(["record", "--worlds", worlds, "--split", "0", "--expert", "nosuch", "--out", str(out)]) == 2
    _one_line_error(capsys, "--expert nosuch", "unknown policy", "nothing was recorded")
    assert not out.exists()
    assert main(["record", "--worlds", worlds, "--split", "0", "--model", "/nonexistent.pt", "--out", str(out)]) == 2
    _one_line_error(capsys, "--model /nonexistent.pt")
    assert main(["record", "--worlds", worlds, "--split", "0", "--out", UNWRITABLE]) == 2
    _one_line_error(capsys, "--out %s" % UNWRITABLE)


def _bags(folder: str) -> str:
    """Two readable demonstration bags and a truncated one in ``folder``; returns the truncated one's path."""
    os.makedirs(folder, exist_ok=True)
    for i in range(2):
        world = generate_world(10 + i, index=i)
        steps = []
        cfg = TrialConfig(max_v=1.0, max_w=2.0, seed=i, timeout=3.0)
        run_trial(world, make_policy("goal", max_v=1.0, max_w=2.0), StaticPlanner(), cfg, on_step=steps.append)
        write_trial_bag(os.path.join(folder, "world_%04d_a00.bag" % i), steps,
                        BagMeta(expert="goal", world=world.name, world_index=i, max_v=1.0, max_w=2.0, steps=len(steps)))
    good = os.path.join(folder, "world_0000_a00.bag")
    bad = os.path.join(folder, "world_0002_a00.bag")
    with open(good, "rb") as f:
        data = f.read()
    with open(bad, "wb") as f:
        f.write(data[: len(data) // 2])
    return bad


def test_dataset_and_train_skip_an_unreadable_bag_and_count_it(tmp_path, capsys):
    data = str(tmp_path / "demos")
    bad = _bags(data)
    npz = str(tmp_path / "d.npz")
    assert main(["dataset", "--data", data, "--out", npz, "--workers", "1", "--no-progress"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["bags"] == 2 and summary["bags_found"] == 3 and summary["bags_skipped"] == 1
    assert summary["skipped_bags"][0]["bag"] == bad and "world_0002_a00.bag" in summary["skipped_bags"][0]["error"]
    assert main(["dataset", "--data", data, "--out", npz, "--workers", "1", "--no-progress", "--strict"]) == 2
    _one_line_error(capsys, "world_0002_a00.bag")
    # train straight from the bag folder: the bag is skipped and counted; two worlds give a validation split
    out = str(tmp_path / "m.pt")
    argv = ["train", "--data", data, "--epochs", "1", "--batch", "64", "--out", out, "--threads", "1",
            "--no-progress", "--model-opt", "d_model=16", "--model-opt", "ffn=32"]
    assert main(argv) == 0
    captured = capsys.readouterr()
    assert json.loads(captured.out)["bags_skipped"] == 1 and "no validation split" not in captured.err
    assert main(argv + ["--strict"]) == 2
    _one_line_error(capsys, "world_0002_a00.bag")


def test_train_on_one_world_warns_that_there_is_no_validation_split(tmp_path, capsys):
    data = str(tmp_path / "demos")
    _bags(data)
    os.remove(os.path.join(data, "world_0001_a00.bag"))
    out = str(tmp_path / "m.pt")
    assert main(["train", "--data", data, "--epochs", "1", "--batch", "64", "--out", out, "--threads", "1",
                 "--no-progress", "--model-opt", "d_model=16", "--model-opt", "ffn=32"]) == 0
    err = capsys.readouterr().err
    assert re.search(r"lics train: warning: the data holds 1 world \(--split-by world\), so there is no validation",
                     err), err
    assert os.path.isfile(out)


class FaultyPolicy(GoalSeeker):
    """A policy whose "network" goes non-finite after a few steps: it stops and says so in ``fault``."""

    name = "faulty"

    def reset(self) -> None:
        super().reset()
        self.fault = None
        self._steps = 0

    def act(self, obs):
        self._steps += 1
        if self._steps > 5:
            self.fault = "network output is not finite (nan, nan)"
            return STOP
        return super().act(obs)


def test_sim_exits_non_zero_when_the_model_faulted(capsys, monkeypatch):
    monkeypatch.setattr(policies, "_REGISTRY", dict(policies._REGISTRY))  # registered for this test only
    register_policy("faulty", "%s:FaultyPolicy" % __name__)
    assert main(["sim", "--policy", "faulty", "--timeout", "2", "--no-png"]) == 1
    captured = capsys.readouterr()
    assert re.match(r"^0 [01] [01] [01] ", captured.out)
    assert "lics sim: the model faulted (network output is not finite" in captured.err
    assert "Traceback" not in captured.err


def test_every_subcommand_help_ends_with_examples():
    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == "command")
    for name in COMMANDS:
        text = sub.choices[name].format_help()
        tail = text.split("examples:\n", 1)
        assert len(tail) == 2, name
        examples = [ln for ln in tail[1].splitlines() if ln.startswith("  lics ")]
        assert 2 <= len(examples) <= 3, (name, examples)
        assert all(ln.split()[1] in (name, "worlds") for ln in examples), (name, examples)


def test_sim_without_arguments_drives_the_shipped_lics(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)  # models/lics.pt is found in the package, not the working directory
    assert main(["sim"]) == 0
    captured = capsys.readouterr()
    assert re.match(r"^0 1 0 0 \d+\.\d{4} 0\.\d{4}$", captured.out.strip()), captured.out
    png = re.search(r"^picture: (.+)$", captured.err, re.M).group(1)
    assert png.startswith(str(tmp_path / "cache")) and open(png, "rb").read(8) == b"\x89PNG\r\n\x1a\n"
    assert "lics_static_1.4" in png
    # the world was written to the cache: the same trial from that folder gives the same line
    worlds = str(tmp_path / "cache" / "worlds" / "seed_0")
    assert main(["sim", "--worlds", worlds, "--json", "--no-png"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert res["line"] == captured.out.strip() and res["policy"] == "lics" and res["safety"] and res["max_v"] == 1.4
