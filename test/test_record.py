"""Demonstration recording: noise injection statistics, bags per successful trial, resumable runs, the CLI."""

from __future__ import annotations

import json
import os

import numpy as np
import pytest

from lics.barn import TrialConfig, run_trial
from lics.cli import build_parser, main
from lics.data.reader import read_bag
from lics.data.record import RecordConfig, RecordError, _expert_options, bag_name, record
from lics.planning.base import StaticPlanner
from lics.policies import make_policy
from lics.types import Action
from lics.world import World, load_world, wall_cylinders, write_world


def _open_world(index=0):
    """The pen without field obstacles: any goal-seeking policy succeeds, so the tests do not hinge on an expert."""
    grid = np.zeros((30, 30), dtype=np.uint8)
    cells = np.stack([np.full(30, 15), np.arange(30)], 1).astype(np.int64)
    return World(cylinders=wall_cylinders(), grid=grid, path_cells=cells, index=index, name="world_%d" % index)


@pytest.fixture(scope="module")
def worlds(tmp_path_factory):
    d = tmp_path_factory.mktemp("worlds")
    for i in range(2):
        write_world(_open_world(i), str(d), i)
    return str(d)


def _noisy_steps(world, seed, sigma=0.25):
    steps = []
    policy = make_policy("goal", max_v=1.0, max_w=1.0)
    result = run_trial(world, policy, StaticPlanner(), TrialConfig(max_v=2.0, max_w=3.14, exec_noise=sigma, seed=seed),
                       on_step=steps.append)
    return result, steps


def test_noise_injection_is_gaussian_with_the_requested_sigma(worlds):
    world = load_world(worlds, 0)
    d = []
    for seed in range(3):
        result, steps = _noisy_steps(world, seed)
        assert result.success
        d += [(s.executed.v - s.command.v, s.executed.w - s.command.w) for s in steps
              if abs(s.executed.v) < 2.0 and abs(s.executed.w) < 3.14]  # unclipped steps
    d = np.array(d)
    n = len(d)
    assert n > 300
    assert np.all(np.abs(d.mean(axis=0)) < 4 * 0.25 / np.sqrt(n))
    assert np.allclose(d.std(axis=0), 0.25, rtol=0.12)
    assert abs(np.corrcoef(d.T)[0, 1]) < 0.15  # v and ω noise independent


def test_noise_injection_is_seeded(worlds):
    world = load_world(worlds, 0)
    _, a = _noisy_steps(world, 5)
    _, b = _noisy_steps(world, 5)
    _, c = _noisy_steps(world, 6)
    assert [s.executed for s in a] == [s.executed for s in b]
    assert [s.executed for s in a[:20]] != [s.executed for s in c[:20]]
    _, clean = _noisy_steps(world, 5, sigma=0.0)
    assert all(s.executed == s.command for s in clean)


def test_record_writes_one_bag_per_successful_trial_and_resumes(worlds, tmp_path):
    out = str(tmp_path / "demos")
    cfg = RecordConfig(expert="goal", planner="static", trials=2, max_attempts=3, noise=0.25, max_v=1.0, max_w=1.0)
    s = record(worlds, [0, 1], out, cfg, workers=1)
    assert s["bags_written"] == 4 and s["outcomes"] == {"success": 4} and s["worlds_short"] == []
    bags = sorted(f for f in os.listdir(out) if f.endswith(".bag"))
    assert bags == [bag_name(w, a) for w in (0, 1) for a in (0, 1)]
    b = read_bag(os.path.join(out, bags[2]))
    m = b.meta
    assert (m.world, m.world_index, m.expert, m.noise_sigma, m.max_v, m.max_w) == ("world_1", 1, "goal", 0.25, 1.0, 1.0)
    assert m.success and not m.collided and m.steps == len(b) and m.planner == "static"
    assert np.all(np.abs(b.actions[:, 0]) <= 1.0)  # labels are the expert's clean actions, within its limits
    # an interrupted run: one bag missing, a stale partial file; the re-run only redoes what is missing
    os.remove(os.path.join(out, bags[3]))
    with open(os.path.join(out, bags[3] + ".part"), "wb") as f:
        f.write(b"half a bag")
    s2 = record(worlds, [0, 1], out, cfg, workers=2)
    assert s2["bags_existing"] == 3 and s2["bags_written"] == 1 and s2["trials_run"] == 1
    assert sorted(f for f in os.listdir(out) if f.endswith(".bag")) == bags
    assert not os.path.exists(os.path.join(out, bags[3] + ".part"))
    assert len(open(os.path.join(out, "record_log.jsonl")).read().splitlines()) == 4


def test_failed_trials_are_not_kept(worlds, tmp_path):
    cfg = RecordConfig(expert="goal", planner="static", trials=1, max_attempts=2, timeout=0.5)  # all time out
    s = record(worlds, [0], str(tmp_path / "d"), cfg)
    assert s["bags_written"] == 0 and s["outcomes"] == {"timeout": 2} and s["worlds_short"] == [0]
    with pytest.raises(RecordError, match="compression"):
        RecordConfig(compression="lz4").check()
    with pytest.raises(RecordError, match="trials"):
        RecordConfig(trials=3, max_attempts=2).check()


def test_record_cli_defaults_and_run(worlds, tmp_path, capsys):
    args = build_parser().parse_args(["record", "--worlds", worlds, "--out", "x"])
    assert (args.expert, args.noise, args.trials, args.max_v, args.max_w, args.lookahead, args.planner, args.split) \
        == ("fsmt", 0.25, 2, 2.0, 3.14, 2.0, "astar", "train")
    out = str(tmp_path / "cli")
    rc = main(["record", "--worlds", worlds, "--split", "0-1", "--out", out, "--expert", "goal", "--planner",
               "static", "--trials", "1", "--workers", "1", "--max-v", "1.0", "--no-progress"])
    assert rc == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["bags_written"] == 2 and summary["trials_per_min"] > 0


class _Creep:
    """A driver that only creeps forward: what it executes must differ from the expert's labels."""

    name = "creep"

    def reset(self):
        self.calls = 0

    def act(self, obs):
        self.calls += 1
        return Action(0.2, 0.0)


def test_a_driver_drives_while_the_expert_labels(worlds):
    world = load_world(worlds, 0)
    expert = make_policy("goal", max_v=1.0, max_w=1.0)
    driver = _Creep()
    steps = []
    result = run_trial(world, expert, StaticPlanner(), TrialConfig(max_v=2.0, max_w=3.14, timeout=3.0, seed=1),
                       on_step=steps.append, driver=driver)
    assert driver.calls == len(steps) > 10
    assert all(s.executed.v == 0.2 and s.executed.w == 0.0 for s in steps)
    assert max(s.command.v for s in steps) > 0.5  # the labels are the expert's own actions
    assert result.outcome == "timeout"  # the creeping driver's trial, not the expert's


def test_fsmt_labelling_another_driver_takes_its_limits_from_the_measured_velocity(worlds):
    """FSMT's acceleration limits start from its previous command. Labelling a driver that creeps at 0.2 m/s,
    that command is not what the robot does: with ``follow_odometry`` (the recorder's default with a driver)
    the labels start from the robot's 0.2 m/s, one acceleration step (10 m/s² x 0.05 s) at most above it."""
    world = load_world(worlds, 0)
    labels = {}
    for follow in (False, True):
        steps = []
        run_trial(world, make_policy("fsmt", max_v=2.0, max_w=3.14, follow_odometry=follow), StaticPlanner(),
                  TrialConfig(max_v=2.0, max_w=3.14, timeout=2.0, seed=1), on_step=steps.append, driver=_Creep())
        labels[follow] = np.array([s.command.v for s in steps[2:]])
    assert labels[False].max() > 1.0  # its own imagined acceleration
    assert labels[True].max() <= 0.2 + 10.0 * 0.05 + 1e-9
    assert _expert_options(RecordConfig(driver="lics")) == {"follow_odometry": True}
    assert _expert_options(RecordConfig()) == {}
    assert _expert_options(RecordConfig(driver="lics", expert_options={"follow_odometry": False})) == {
        "follow_odometry": False}


def test_keep_failed_keeps_the_bags_of_failed_trials_with_their_outcome(worlds, tmp_path):
    cfg = RecordConfig(expert="goal", planner="static", trials=1, max_attempts=2, timeout=0.5, keep_failed=True)
    out = str(tmp_path / "d")
    s = record(worlds, [0], out, cfg)
    assert s["bags_written"] == 1 and s["outcomes"] == {"timeout": 1} and s["worlds_short"] == []
    m = read_bag(os.path.join(out, bag_name(0, 0))).meta
    assert m.success is False and m.timeout is True and m.collided is False
