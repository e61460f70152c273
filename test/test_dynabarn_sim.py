"""DynaBARN in the simulator: the moving obstacles' kernels, scans and collisions against them at the right time,
who hit whom, the animation phase, the harness's trial protocol, the benchmark records, the report and the
picture. Every world here is built or generated in the test (no ../shared needed)."""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import os

import numpy as np
import pytest

from lics.barn import TrialConfig, run_trial
from lics.bench import BenchConfig, TrialTask, run_bench, task_key
from lics.cli import main
from lics.planning.base import StraightPlanner, make_planner
from lics.policies import GoalSeeker
from lics.sim import SimConfig, Simulator
from lics.sim.dynamics import resolve_dynamics
from lics.sim.kernels import integrate, integrate_moving, moving_position, moving_positions
from lics.sim.simulator import animation_phase
from lics.types import STOP, Action, Path, Pose2D
from lics.world import World, generate_dynabarn_world, generate_world, write_dynabarn_folder
from lics.world import dynabarn as D
from lics.world.moving import MovingObstacle, pack_moving

QUIET = dict(scan_noise=0.0)


def _obstacle(rows, loop_s, radius=0.5, name="easylibobs_0"):
    return MovingObstacle(radius=radius, keyframes=np.array(rows, dtype=np.float64), loop_s=loop_s, name=name)


def _open_world(*moving):
    """No static obstacle at all: only the given moving ones."""
    return World(cylinders=np.zeros((0, 2)), moving=tuple(moving), name="open")


def _dyna_world(*moving):
    """A DynaBARN world (walls, spawn, goal, protocol) with the given moving obstacles."""
    return D.DynaBarnWorld(cylinders=np.zeros((0, 2)), walls=D.standard_walls(), index=300, name="world_300",
                           moving=tuple(moving))


def _sim(world, phase=0.0, seed=0, **kw):
    cfg = SimConfig(dynabarn_phase=phase, **dict(QUIET, **kw))
    sim = Simulator(world, cfg, seed=seed)
    sim.reset(Pose2D(0.0, 0.0, 0.0))
    return sim


# ------------------------------------------------------------------------------------------------ kernels
def test_kernel_positions_equal_the_reference_bit_for_bit_including_the_wrap():
    closed = D.DynaBarnGeneratorConfig(closed_fraction=1.0)
    worlds = [generate_dynabarn_world(s, 300 + s) for s in range(4)] + [generate_dynabarn_world(9, 301, closed)]
    rng = np.random.default_rng(1)
    checked = 0
    for w in worlds:
        pack = pack_moving(w.moving)
        for j, o in enumerate(w.moving):
            kt = o.keyframes[:, 0]
            times = np.concatenate([
                rng.uniform(-2 * o.loop_s, 4 * o.loop_s, 300),
                kt, kt + o.loop_s, kt - o.loop_s,  # key frames, one loop later and earlier
                [0.0, o.loop_s, 2 * o.loop_s, -o.loop_s, np.nextafter(o.loop_s, 0), np.nextafter(o.loop_s, 99)],
                kt + 1e-7, kt - 1e-7,  # inside the 1e-6 tolerances
            ])
            lo, hi = pack.offsets[j], pack.offsets[j + 1]
            for t in times:
                ref = o.position(float(t))
                got = moving_position(float(t), pack.keyframes, pack.tangents, lo, hi, pack.loop_s[j])
                assert got[0] == ref[0] and got[1] == ref[1], (w.name, j, float(t))
                checked += 1
        t = 17.3
        out = np.zeros((pack.count, 2))
        moving_positions(t, pack.keyframes, pack.tangents, pack.offsets, pack.loop_s, out)
        assert np.array_equal(out, np.array([o.position(t) for o in w.moving]))
        assert np.array_equal(out, w.obstacle_positions(t))
    assert checked > 5000


def test_at_the_wrap_the_obstacle_jumps_back_to_its_first_key_frame():
    o = _obstacle([[0.0, 5.0, 0.0], [4.0, 1.0, 0.0], [8.0, 1.0, 4.0]], 8.0)
    pack = pack_moving([o])
    before = moving_position(np.nextafter(8.0, 0), pack.keyframes, pack.tangents, 0, 3, 8.0)
    at = moving_position(8.0, pack.keyframes, pack.tangents, 0, 3, 8.0)
    assert before == pytest.approx((1.0, 4.0), abs=1e-6)
    assert at == (5.0, 0.0)


@pytest.mark.parametrize("far", [False, True])
def test_integrate_moving_without_moving_obstacles_near_is_integrate_bit_for_bit(far):
    world = generate_world(3)
    cyl = np.ascontiguousarray(world.cylinders)
    walls = np.zeros((0, 4))
    # none at all, or fast ones that never come near the field (their loops do not wrap in these 40 s)
    obs = [_obstacle([[0.0, 50.0, 50.0 + j], [2.0, 60.0, 50.0 + j], [3.0, 50.0, 52.0 + j]], 100.0)
           for j in range(5)] if far else []
    pack = pack_moving(obs)
    speeds = np.array([o.max_speed() for o in obs], dtype=np.float64)
    assert not far or speeds.max() > 5.0
    rng = np.random.default_rng(4)
    for lim in (np.array([20.0, 25.0, 0.01, 0.015, 0.0, 0.0]), np.array([4.9, 11.3, 0.01, 0.015, 0.03, 0.045])):
        a = np.array([-2.25, 3.0, 1.57, 0.0, 0.0, 0.0, 0.0])
        b = a.copy()
        ca, cb = np.zeros(5), np.zeros(5)
        hits = 0
        for k in range(400):
            v, w = float(rng.uniform(-0.5, 2.0)), float(rng.uniform(-3, 3))
            dt = float(rng.choice([0.05, 0.0137, 0.1]))
            ha = integrate(a, v, w, dt, lim, 0.254, 0.215, cyl, world.radius, walls, ca)
            hb = integrate_moving(b, v, w, dt, lim, 0.254, 0.215, cyl, world.radius, walls, cb, 0.1 * k,
                                  pack.keyframes, pack.tangents, pack.offsets, pack.loop_s, pack.radii, speeds,
                                  np.zeros((pack.count, 2)), np.zeros(pack.count, dtype=np.int64))
            assert ha == hb and np.array_equal(a, b), k
            if ha >= 0:
                assert np.array_equal(ca[:2], cb[:2])
                hits += 1
                a[:] = b[:] = (-2.25, 3.0, 1.57, 0.0, 0.0, 0.0, 0.0)
        assert hits > 0  # collisions (and their bisection) were compared too


def test_a_world_without_moving_obstacles_runs_the_static_kernels(monkeypatch):
    import lics.sim.simulator as S

    def refuse(*a, **k):
        raise AssertionError("a static world must not call the moving-obstacle kernels")

    for name in ("integrate_moving", "footprint_hit_moving", "cast_moving", "moving_positions"):
        monkeypatch.setattr(S, name, refuse)
    sim = Simulator(generate_world(1), seed=2)
    sim.scan()
    sim.step(Action(1.0, 0.5), 0.05)
    assert sim.moving_positions().shape == (0, 2) and sim.moving_radii.shape == (0,)
    assert sim.phase == 0.0 and sim.animation_time == sim.time


# ------------------------------------------------------------------------------------------------ scans
def _centre_beam(sim):
    spec = sim.config.scan
    angles = spec.angles()
    k = int(np.argmin(np.abs(angles)))
    return k, float(angles[k])


def _expected_range(sim, centre, radius, angle):
    """Range along the beam at ``angle`` (laser frame) to a circle, the robot at the origin with yaw 0."""
    m = sim.config.scan.mount
    dx, dy = centre[0] - m.x, centre[1] - m.y
    b = dx * math.cos(angle) + dy * math.sin(angle)
    perp2 = dx * dx + dy * dy - b * b
    return b - math.sqrt(radius * radius - perp2)


def test_a_beam_sees_the_moving_obstacle_where_it_is_at_that_time():
    o = _obstacle([[0.0, 6.0, 0.0], [10.0, 2.0, 0.0]], 20.0)
    sim = _sim(_open_world(o), phase=1.5)
    k, ang = _centre_beam(sim)
    for _ in range(3):
        centre = o.position(sim.animation_time)
        assert sim.moving_positions()[0].tolist() == list(centre)
        got = sim.scan().ranges[k]
        assert got == pytest.approx(_expected_range(sim, centre, 0.5, ang), abs=1e-9)
        for _ in range(20):
            sim.step(STOP, 0.05)
    assert sim.animation_time == pytest.approx(1.5 + 3.0)
    # the obstacle came closer: the beam's range followed it
    assert sim.scan().ranges[k] < _expected_range(sim, o.position(1.5), 0.5, ang) - 0.5


def test_under_a_scan_latency_the_scan_sees_the_obstacles_where_they_were_then():
    o = _obstacle([[0.0, 6.0, 0.0], [10.0, 2.0, 0.0]], 20.0)
    dyn = resolve_dynamics("ideal", {"scan_latency": 0.1})
    sim = _sim(_open_world(o), phase=0.0, dynamics=dyn)
    k, ang = _centre_beam(sim)
    for _ in range(20):
        sim.step(STOP, 0.05)
    scan = sim.scan()
    assert scan.stamp == pytest.approx(0.9)
    then = o.position(0.9)
    assert scan.ranges[k] == pytest.approx(_expected_range(sim, then, 0.5, ang), abs=1e-9)
    assert abs(scan.ranges[k] - _expected_range(sim, o.position(1.0), 0.5, ang)) > 1e-3


def test_static_scan_leaves_the_moving_obstacles_out():
    o = _obstacle([[0.0, 3.0, 0.0], [10.0, 3.0, 0.0]], 20.0)
    sim = _sim(_open_world(o))
    k, _ = _centre_beam(sim)
    assert math.isfinite(sim.scan().ranges[k])
    assert sim.static_scan().ranges[k] == math.inf


def test_the_phase_draw_leaves_the_scan_noise_untouched():
    static = generate_world(2)
    far = _obstacle([[0.0, 500.0, 500.0], [5.0, 501.0, 500.0]], 9.0)
    moving = dataclasses.replace(static, moving=(far,))
    a = Simulator(static, seed=11)
    b = Simulator(moving, seed=11)
    assert b.phase > 0.0
    for _ in range(3):
        assert np.array_equal(a.scan().ranges, b.scan().ranges)
        a.step(STOP, 0.05)
        b.step(STOP, 0.05)


# ------------------------------------------------------------------------------------------------ collisions
def test_an_obstacle_driven_into_a_standing_robot_is_the_obstacles_collision():
    o = _obstacle([[0.0, 3.0, 0.0], [6.0, -3.0, 0.0]], 12.0)
    sim = _sim(_open_world(o))
    for _ in range(100):
        if sim.step(STOP, 0.05):
            break
    assert sim.collided and sim.collision_kind == "obstacle"
    info = sim.collision_info
    assert info["moving"] and info["obstacle"] == 0 and info["robot_v"] == 0.0
    assert info["obstacle_toward"] > 0.3
    assert sim.collision_point[0] == pytest.approx(0.254, abs=1e-3)  # the front bumper
    centre = o.position(info["animation_time"])
    assert centre[0] - 0.5 == pytest.approx(0.254, abs=2e-3)  # caught when it touched, not after
    assert sim.pose_world.x == 0.0 and sim.pose_world.y == 0.0


def test_backing_away_from_an_obstacle_that_catches_up_is_the_obstacles_collision():
    o = _obstacle([[0.0, 4.0, 0.0], [4.0, -4.0, 0.0]], 12.0)  # about 2 m/s toward the robot
    sim = _sim(_open_world(o))
    for _ in range(100):
        if sim.step(Action(-0.4, 0.0), 0.05):
            break
    assert sim.collided and sim.collision_kind == "obstacle"
    assert sim.collision_info["robot_toward"] < 0


def test_driving_into_an_obstacle_is_the_robots_collision():
    parked = _obstacle([[0.0, 3.0, 0.0], [10.0, 3.0, 0.0]], 20.0)
    sim = _sim(_open_world(parked))
    for _ in range(100):
        if sim.step(Action(1.0, 0.0), 0.05):
            break
    assert sim.collided and sim.collision_kind == "robot"
    assert sim.collision_info["robot_toward"] == pytest.approx(1.0, abs=0.01)
    assert sim.pose_world.x + 0.254 == pytest.approx(2.5, abs=1e-3)


def test_a_fast_crossing_obstacle_is_not_jumped_over():
    # up to 18 m/s across the footprint: 1.8 m in one 0.1 s step, more than the 0.63 m of y in which the two
    # overlap; the sub-steps bound the relative motion, so the contact is caught
    o = _obstacle([[0.0, 0.2, -6.0], [1.0, 0.2, 6.0]], 10.0, radius=0.1)
    sim = _sim(_open_world(o))
    for _ in range(40):
        if sim.step(STOP, 0.1):
            break
    assert sim.collided and sim.collision_kind == "obstacle"


# ------------------------------------------------------------------------------------------------ phase
def test_the_phase_comes_from_the_seed_unless_fixed():
    w = generate_dynabarn_world(5)
    longest = max(o.loop_s for o in w.moving)
    free = SimConfig(**QUIET)
    assert Simulator(w, free, seed=3).phase == Simulator(w, free, seed=3).phase == animation_phase(3, longest)
    phases = {Simulator(w, free, seed=s).phase for s in range(20)}
    assert len(phases) == 20 and all(0.0 <= p < longest for p in phases)
    assert Simulator(w, SimConfig(dynabarn_phase=7.25), seed=3).phase == 7.25
    sim = Simulator(w, free, seed=3)
    sim.reset(Pose2D(*D.START_WORLD), phase=4.0)
    assert sim.phase == 4.0 and sim.animation_time == 4.0
    sim.step(STOP, 0.5)
    assert sim.animation_time == 4.5
    assert np.array_equal(sim.moving_positions(), w.obstacle_positions(4.5))
    with pytest.raises(ValueError):
        SimConfig(dynabarn_phase=float("nan")).check()


def test_trials_draw_their_phase_from_their_seed():
    w = generate_dynabarn_world(5)
    longest = max(o.loop_s for o in w.moving)

    def phase(seed, fixed=None):
        cfg = TrialConfig(max_v=1.0, seed=seed, timeout=0.2, sim=SimConfig(dynabarn_phase=fixed))
        return run_trial(w, StopPolicy(), StraightPlanner(), cfg).phase

    assert phase(7) == phase(7) == animation_phase(7, longest)
    assert phase(7) != phase(8)
    assert phase(7, fixed=12.5) == 12.5


# ------------------------------------------------------------------------------------------------ protocol
class StopPolicy:
    name = "stop"

    def reset(self):
        pass

    def act(self, obs):
        return STOP


class WaitThenCreep:
    """Stands for ``wait`` s, then creeps at ``v``."""

    name = "creep"

    def __init__(self, wait, v):
        self.wait, self.v = wait, v

    def reset(self):
        pass

    def act(self, obs):
        return STOP if obs.stamp < self.wait - 1e-9 else Action(self.v, 0.0)


def test_a_full_trial_reaches_the_goal_with_the_harness_protocol_and_both_scores():
    aside = _obstacle([[0.0, 0.0, 8.0], [5.0, 5.0, 8.0]], 10.0)
    w = _dyna_world(aside)
    cfg = TrialConfig(max_v=2.0, max_w=3.14, seed=1, sim=SimConfig(dynamics=resolve_dynamics("gazebo")))
    for planner in ("reference", "straight", "astar"):
        r = run_trial(w, GoalSeeker(max_v=2.0, max_w=3.14), make_planner(planner, world=w), cfg)
        assert r.success and r.dynabarn, planner
        end = r.trajectory[-1]
        assert math.hypot(end[0] + 9.0, end[1]) < 1.0  # the goal (-9, 0) within 1 m
        assert math.hypot(r.trajectory[-2][0] + 9.0, r.trajectory[-2][1]) >= 1.0
        assert r.trajectory[0].tolist() == pytest.approx([11.0, 0.0, 3.14], abs=1e-12)
        assert r.optimal_time == 10.0
        assert r.nav_metric == pytest.approx(10.0 / min(max(r.time, 20.0), 80.0))
        assert r.harness_nav_metric == 0.125
        assert r.out_line().endswith(" 0.1250") and r.out_line().startswith("300 1 0 0 ")
        assert 9.0 < r.time < r.steps * 0.05  # counted from 0.1 m moved, not from t = 0


def test_the_timeout_counts_from_the_moment_the_robot_has_moved_a_tenth_of_a_metre():
    aside = _obstacle([[0.0, 0.0, 8.0], [5.0, 5.0, 8.0]], 10.0)
    w = _dyna_world(aside)
    cfg = TrialConfig(max_v=1.0, seed=1, timeout=3.0, sim=SimConfig(dynabarn_phase=0.0))
    r = run_trial(w, WaitThenCreep(0.5, 0.05), StraightPlanner(), cfg)
    assert r.timeout and not r.success and not r.collided
    assert r.time == pytest.approx(3.0, abs=0.051)
    # 0.5 s standing + 2 s creeping the first 0.1 m + the 3 s
    assert r.steps * 0.05 == pytest.approx(5.5, abs=0.11)
    assert r.nav_metric == 0.0 and r.harness_nav_metric == 0.0
    assert r.out_line().split()[:4] == ["300", "0", "0", "1"]


def test_a_collision_ends_the_trial_and_says_who_hit_whom():
    parked = _obstacle([[0.0, 6.0, 0.0], [5.0, 6.0, 0.0]], 10.0)
    w = _dyna_world(parked)
    cfg = TrialConfig(max_v=1.0, seed=2)
    r = run_trial(w, GoalSeeker(max_v=1.0), make_planner("reference", world=w), cfg)
    assert r.collided and not r.success and r.collision_kind == "robot"
    assert r.collision_info["moving"] and r.collision_point[0] == pytest.approx(6.5, abs=1e-3)
    assert r.out_line().split()[:4] == ["300", "0", "1", "0"]


def test_the_global_planner_sees_the_static_world_only():
    parked = _obstacle([[0.0, 8.0, 0.0], [5.0, 8.0, 0.0]], 10.0)
    w = _dyna_world(parked)

    class Spy:
        name = "spy"

        def __init__(self):
            self.scans = []

        def reset(self, start, goal):
            self.goal = goal

        def update(self, scan, pose, stamp):
            self.scans.append(np.asarray(scan.ranges).copy())
            return Path(np.array([[0.0, 0.0], self.goal]))

    seen = []
    spy = Spy()
    run_trial(w, StopPolicy(), spy, TrialConfig(max_v=1.0, timeout=0.3, seed=0),
              on_step=lambda s: seen.append(np.asarray(s.scan.ranges).copy()))
    k = 360
    assert seen[0][k] < 3.5  # the policy sees the obstacle 3 m ahead
    assert spy.scans[0][k] > 15.0  # the planner sees the back wall 20 m away
    spy2 = Spy()
    run_trial(w, StopPolicy(), spy2, TrialConfig(max_v=1.0, timeout=0.3, seed=0, planner_sees_moving=True))
    assert np.array_equal(spy2.scans[0], seen[0])


def test_static_worlds_keep_the_barn_protocol():
    w = generate_world(4, index=4)
    r = run_trial(w, GoalSeeker(max_v=1.0), StraightPlanner(), TrialConfig(max_v=1.0, timeout=2.0))
    assert not r.dynabarn and r.phase == 0.0
    assert r.trajectory[0].tolist() == pytest.approx([-2.25, 3.0, 1.57], abs=1e-12)
    assert r.harness_nav_metric == r.nav_metric


# ------------------------------------------------------------------------------------------------ bench, report
def test_bench_runs_dynabarn_worlds_and_records_the_fields(tmp_path):
    folder = str(tmp_path / "dynabarn")
    write_dynabarn_folder(folder, [generate_dynabarn_world(0, 300), generate_dynabarn_world(0, 301)])
    cfg = BenchConfig(worlds=folder, split="dynabarn", policies=("goal",), speeds=(1.5,), trials=2,
                      dynamics="ideal")
    res = run_bench(cfg, progress=False)
    assert len(res.trials) == 4 and res.indices == [300, 301]
    for t in res.trials:
        assert t["protocol"] == "dynabarn" and t["optimal_time"] == 10.0
        assert t["harness_nav_metric"] == (0.125 if t["success"] else 0.0)
        assert t["out_line"].split()[-1] == ("0.1250" if t["success"] else "0.0000")
        assert (t["collision_kind"] in ("robot", "obstacle")) == t["collided"]
    phases = {(t["world_idx"], t["trial"]): t["phase"] for t in res.trials}
    assert phases[(300, 0)] != phases[(300, 1)]
    agg = res.aggregates[0]
    assert agg["protocol"] == "dynabarn" and agg["collisions_robot"] + agg["collisions_obstacle"] == sum(
        t["collided"] for t in res.trials)
    fixed = run_bench(dataclasses.replace(cfg, phase=3.0, trials=1), progress=False)
    assert {t["phase"] for t in fixed.trials} == {3.0}

    from lics.report import build_report, render_markdown
    from lics.report.records import record_from_dict

    recs = [record_from_dict(dict(t, label=t["policy"])) for t in res.trials]
    rep = build_report(recs)
    assert rep["table1"] is None and rep["dynabarn"]["rows"][0]["n_trials"] == 4
    md = render_markdown(rep)
    assert "DynaBARN" in md and "score (intended, T* = 10 s)" in md and "harness score" in md


def test_the_resume_key_of_a_static_trial_does_not_change():
    task = TrialTask(world_dir="w", world_idx=3, policy="fsmt", options={}, planner="reference",
                     planner_options={}, max_v=1.4, max_w=3.14, trial=0, seed=5, exec_noise=0.0, trial_timeout=100.0,
                     safety=False)
    d = dataclasses.asdict(task)
    d.pop("phase")
    d["world_dir"] = os.path.abspath("w")
    d["_files"] = {}
    d["_code"] = "c"
    expected = hashlib.sha1(json.dumps(d, sort_keys=True, default=str).encode("utf-8")).hexdigest()[:20]
    assert task_key(task, "c") == expected
    assert task_key(dataclasses.replace(task, phase=2.0), "c") != expected


def test_the_report_counts_collision_kinds_and_the_trials_any_policy_survived():
    from lics.report import build_report
    from lics.report.records import record_from_dict

    def rec(policy, world, seed, outcome, kind=None, v=1.5):
        return record_from_dict({
            "policy": policy, "planner": "reference", "max_v": v, "world_idx": world, "trial": seed, "seed": seed,
            "success": outcome == "success", "collided": outcome == "collision", "timeout": outcome == "timeout",
            "time": 15.0 if outcome == "success" else 4.0, "nav_metric": 0.5 if outcome == "success" else 0.0,
            "protocol": "dynabarn", "harness_nav_metric": 0.125 if outcome == "success" else 0.0, "phase": 1.0,
            "collision_kind": kind, "collision": {"moving": True} if kind else None,
        })

    recs = [rec("lics", 300, 1, "success"), rec("fsmt", 300, 1, "collision", "robot"),
            rec("lics", 300, 2, "collision", "obstacle"), rec("fsmt", 300, 2, "collision", "robot"),
            rec("lics", 301, 1, "timeout"), rec("fsmt", 301, 1, "success"),
            rec("lics", 300, 1, "collision", "obstacle", v=2.0), rec("fsmt", 300, 1, "collision", "robot", v=2.0)]
    db = build_report(recs)["dynabarn"]
    rows = {(r["label"], r["max_v"]): r for r in db["rows"]}
    assert rows[("fsmt", 1.5)]["collisions_robot"] == 2 and rows[("lics", 1.5)]["collisions_obstacle"] == 1
    assert rows[("lics", 1.5)]["avg_score"] == pytest.approx((0.25 + 0.0) / 2)  # per world first
    assert rows[("lics", 1.5)]["harness_avg_score"] == pytest.approx((0.0625 + 0.0) / 2, abs=1e-4)
    assert db["survived"]["1.5"] == {"cases": 3, "survived": 2, "survived_pct": 66.67, "labels": ["lics", "fsmt"]}
    assert db["survived"]["2.0"]["survived"] == 0


def test_the_picture_of_a_dynabarn_trial(tmp_path):
    # drawing is of the training set (matplotlib), not of the run time the Python 3.8 job installs
    pytest.importorskip("matplotlib", reason="matplotlib is not in the run-time set")
    from lics.sim.render import render_trial_png

    w = generate_dynabarn_world(2)
    r = run_trial(w, GoalSeeker(max_v=1.5), StraightPlanner(), TrialConfig(max_v=1.5, seed=4, timeout=5.0))
    out = render_trial_png(w, r, str(tmp_path / "t.png"), title="world_300")
    with open(out, "rb") as f:
        assert f.read(8) == b"\x89PNG\r\n\x1a\n"


def test_lics_sim_runs_a_generated_dynabarn_world(tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("LICS_CACHE", str(tmp_path / "cache"))
    assert main(["sim", "--world", "301", "--policy", "goal", "--max-v", "1.5", "--phase", "5", "--json",
                 "--no-png"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["protocol"] == "dynabarn" and out["phase"] == 5.0 and out["optimal_time"] == 10.0
    assert out["line"].startswith("301 ")
