"""The BARN trial protocol: score, result lines, aggregation, and closed-loop trials on the simulator."""

from __future__ import annotations

import math
import re
from typing import List

import numpy as np
import pytest

from lics.barn import BarnError, StepRecord, TrialConfig, TrialResult, aggregate, goal_odom, run_trial, score
from lics.planning.base import StaticPlanner
from lics.policies import GoalSeeker
from lics.types import STOP, Action
from lics.world import World

PATH = np.array([[15, 0], [15, 0], [15, 29]], dtype=np.int64)


def _open_world(index: int = 3) -> World:
    return World(cylinders=np.zeros((0, 2)), path_cells=PATH, index=index, name="open_%d" % index)


def _result(idx: int, success: bool, time: float = 10.0, t_star: float = 5.0, collided: bool = False) -> TrialResult:
    return TrialResult(
        world_idx=idx,
        success=success,
        collided=collided,
        timeout=not success and not collided,
        time=time,
        nav_metric=score(success, time, t_star),
        optimal_time=t_star,
        trajectory=np.zeros((0, 3)),
        collision_point=None,
        steps=0,
    )


class _Stop:
    name = "stop"

    def reset(self) -> None:
        pass

    def act(self, obs):
        return STOP


class _Raising(_Stop):
    name = "raising"

    def act(self, obs):
        raise RuntimeError("broken policy")


def test_score_edge_cases():
    assert score(True, 5.0, 6.0) == pytest.approx(0.5)  # T < 2T*: clipped to 2T*
    assert score(True, 12.0, 6.0) == pytest.approx(0.5)
    assert score(True, 24.0, 6.0) == pytest.approx(0.25)
    assert score(True, 100.0, 6.0) == pytest.approx(0.125)  # T > 8T*: clipped to 8T*
    assert score(False, 12.0, 6.0) == 0.0
    assert math.isnan(score(True, 12.0, float("nan")))


def test_out_line_format():
    r = _result(6, True, time=12.34567, t_star=6.0)
    assert r.out_line() == "6 1 0 0 12.3457 0.4860"
    assert _result(7, False, collided=True).out_line() == "7 0 1 0 10.0000 0.0000"
    assert _result(8, False).out_line() == "8 0 0 1 10.0000 0.0000"


def test_aggregate_averages_per_world_first():
    rs = [_result(0, True, 10.0), _result(0, False), _result(0, False), _result(1, True, 20.0)]
    agg = aggregate(rs)
    assert agg["success"] == pytest.approx((1 / 3 + 1) / 2)
    assert agg["timeout"] == pytest.approx((2 / 3 + 0) / 2)
    assert agg["avg_time"] == pytest.approx(15.0)
    assert agg["avg_score"] == pytest.approx((0.5 / 3 + 0.25) / 2)
    assert agg["n_trials"] == 4 and agg["n_worlds"] == 2
    with pytest.raises(BarnError):
        aggregate([])


def test_goal_seeker_reaches_the_goal_in_an_open_world():
    records: List[StepRecord] = []
    cfg = TrialConfig(max_v=1.5, seed=1)
    r = run_trial(_open_world(), GoalSeeker(max_v=1.5, max_w=3.14), StaticPlanner(), cfg, on_step=records.append)
    assert r.success and not r.collided and not r.timeout
    end = r.trajectory[-1]
    assert math.hypot(end[0] + 2.25, end[1] - 13.0) < 1.0
    # 9 m to the goal circle at 1.5 m/s; the clock starts after the first 0.1 m
    assert 5.8 < r.time < 6.6 and r.time < r.steps / 20.0
    assert r.nav_metric == pytest.approx(score(True, r.time, r.optimal_time))
    assert len(records) == r.steps and r.trajectory.shape == (r.steps + 1, 3)
    first = records[0]
    assert (first.pose.x, first.pose.y) == (0.0, 0.0) and first.scan.ranges.shape == (720,)
    np.testing.assert_allclose(first.plan.points[-1], goal_odom())  # the plan is in odom: goal (0, 10)
    assert all(rec.command == rec.executed for rec in records)


def test_collision_ends_the_trial():
    world = World(cylinders=np.array([[-2.25, 6.0]]), path_cells=PATH, index=2)
    r = run_trial(world, GoalSeeker(max_v=2.0, max_w=3.14), StaticPlanner(), TrialConfig(max_v=2.0))
    assert r.collided and not r.success and not r.timeout and r.nav_metric == 0.0
    np.testing.assert_allclose(r.collision_point, [-2.25, 6.0 - 0.075], atol=0.01)
    assert r.trajectory[-1, 1] == pytest.approx(6.0 - 0.075 - 0.254, abs=1e-3)
    assert r.out_line().startswith("2 0 1 0 ")


def test_timeout_and_a_raising_policy_never_kill_the_loop(caplog):
    cfg = TrialConfig(max_v=1.0, timeout=2.0)
    r = run_trial(_open_world(), _Stop(), StaticPlanner(), cfg)
    assert r.timeout and not r.success and r.time == pytest.approx(2.0) and r.steps == 40
    with caplog.at_level("ERROR"):
        r = run_trial(_open_world(), _Raising(), StaticPlanner(), cfg)
    assert r.timeout and "broken policy" in caplog.text
    assert re.fullmatch(r"3 0 0 1 2\.0000 0\.0000", r.out_line())


def test_safety_filter_and_execution_noise():
    class Halve:
        calls = 0

        def filter(self, scan, cmd):
            Halve.calls += 1
            return Action(cmd.v * 0.5, cmd.w)

    recs: List[StepRecord] = []
    cfg = TrialConfig(max_v=1.0, timeout=1.0)
    run_trial(_open_world(), GoalSeeker(max_v=1.0), StaticPlanner(), cfg, safety=Halve(), on_step=recs.append)
    assert Halve.calls == len(recs) > 0
    assert all(rec.executed.v == pytest.approx(0.5 * rec.command.v) for rec in recs)

    def noisy_run(seed):
        out: List[StepRecord] = []
        cfg = TrialConfig(max_v=1.0, timeout=1.0, exec_noise=0.3, seed=seed)
        res = run_trial(_open_world(), GoalSeeker(max_v=1.0), StaticPlanner(), cfg, on_step=out.append)
        return res, out

    a, recs_a = noisy_run(5)
    b, _ = noisy_run(5)
    c, _ = noisy_run(6)
    np.testing.assert_array_equal(a.trajectory, b.trajectory)  # seeded: reproducible
    assert not np.array_equal(a.trajectory, c.trajectory)
    diffs = [rec.executed.v - rec.command.v for rec in recs_a]
    assert np.std(diffs) > 0.05
    assert all(abs(rec.executed.v) <= 1.0 and abs(rec.executed.w) <= 3.14 for rec in recs_a)


def test_trial_config_checks():
    with pytest.raises(BarnError, match="max_v"):
        TrialConfig(max_v=0.0).check()
    with pytest.raises(BarnError, match="exceed"):
        TrialConfig(max_v=3.0).check()
    with pytest.raises(BarnError, match="exec_noise"):
        TrialConfig(exec_noise=-1.0).check()
