"""The robot's dynamics in the simulator: profiles and options, latency resolved inside a step, first-order lags,
turn gain, scan age, the ground's acceleration bound, and the ideal profile reproducing the lag-free robot's
result lines bit for bit."""

from __future__ import annotations

import contextlib
import io
import json
import math
import os

import numpy as np
import pytest

from lics.sim import SimConfig, SimError, Simulator
from lics.sim.dynamics import (
    DYNAMICS_KEYS,
    PROFILES,
    Dynamics,
    DynamicsError,
    parse_dynamics_opts,
    resolve_dynamics,
)
from lics.types import Action, Pose2D, ScanSpec
from lics.world import World

HERE = os.path.dirname(os.path.abspath(__file__))
EMPTY = World(cylinders=np.zeros((0, 2)), name="empty")


def _sim(dyn: Dynamics, world: World = EMPTY, **kw) -> Simulator:
    sim = Simulator(world, SimConfig(dynamics=dyn, scan_noise=0.0, **kw), seed=0)
    sim.reset(Pose2D(0.0, 0.0, 0.0))
    return sim


# ------------------------------------------------------------------------------------------------ profiles
def test_profiles_and_overrides():
    assert set(PROFILES) == {"ideal", "gazebo", "stress"}
    ideal = resolve_dynamics("ideal")
    assert ideal.is_ideal and ideal == Dynamics()
    gz, st = resolve_dynamics("gazebo"), resolve_dynamics("stress")
    assert resolve_dynamics(None) == gz  # the default
    for key in ("latency", "tau_v", "tau_w", "scan_latency"):
        assert getattr(st, key) == pytest.approx(2 * getattr(gz, key))
    assert st.w_gain == gz.w_gain and st.max_acc_v == gz.max_acc_v
    d = resolve_dynamics("gazebo", ["latency=0.1", "tau_v=0.25"])
    assert (d.latency, d.tau_v, d.tau_w) == (0.1, 0.25, gz.tau_w)
    assert d.name == "gazebo+latency=0.1,tau_v=0.25"
    assert resolve_dynamics("gazebo", {"latency": gz.latency}).name == "gazebo"  # no change, no new name
    assert resolve_dynamics(d.to_dict()) == d  # as results.json stores it
    assert set(d.params()) == set(DYNAMICS_KEYS)


@pytest.mark.parametrize("spec,opts,match", [
    ("gazebo2", None, "unknown dynamics profile 'gazebo2'; known: gazebo, ideal, stress"),
    ("gazebo", ["lag=0.1"], "unknown dynamics key 'lag'"),
    ("gazebo", ["latency"], "must be KEY=VALUE"),
    ("gazebo", ["latency=fast"], "latency='fast' is not a number"),
    ("gazebo", ["latency=-0.1"], r"latency=-0.1 must be a number in \[0, 1\]"),
    ("gazebo", ["w_gain=nan"], "w_gain=nan must be a number"),
])
def test_bad_dynamics_name_the_value(spec, opts, match):
    with pytest.raises(DynamicsError, match=match):
        resolve_dynamics(spec, opts)


def test_parse_dynamics_opts():
    assert parse_dynamics_opts(["latency=0.1", " tau_w = 0.2"]) == {"latency": 0.1, "tau_w": 0.2}
    assert parse_dynamics_opts(None) == {}


def test_simconfig_refuses_bad_dynamics():
    with pytest.raises(SimError, match="dynamics"):
        Simulator(EMPTY, SimConfig(dynamics="gazebo"))  # a name, not a Dynamics
    with pytest.raises(SimError, match="tau_v"):
        Simulator(EMPTY, SimConfig(dynamics=Dynamics(tau_v=-1.0)))


# ------------------------------------------------------------------------------------------------ physics
def test_latency_switches_inside_a_step():
    sim = _sim(Dynamics(latency=0.05))
    sim.step(Action(1.0, 0.0), 0.04)  # not yet in effect
    assert sim.velocity.v == 0.0 and sim.pose_world.x == 0.0
    sim.step(Action(1.0, 0.0), 0.02)  # takes effect at 0.05 s: 10 ms of 20 m/s^2
    assert sim.velocity.v == pytest.approx(0.2, abs=1e-9)
    # one 10 ms physics sub-step, semi-implicit as every sub-step of the simulator: the new speed, then the arc
    assert sim.pose_world.x == pytest.approx(0.2 * 0.01, abs=1e-12)


def test_latency_keeps_earlier_commands_acting():
    sim = _sim(Dynamics(latency=0.1))
    for _ in range(4):  # 1 m/s for 0.2 s of commands
        sim.step(Action(1.0, 0.0), 0.05)
    for _ in range(2):  # stop, issued at 0.2 s: the earlier commands act until 0.3 s
        sim.step(Action(0.0, 0.0), 0.05)
    assert sim.velocity.v == pytest.approx(1.0)  # at 0.3 s the stop has not acted yet
    sim.step(Action(0.0, 0.0), 0.05)
    assert sim.velocity.v == pytest.approx(0.0, abs=1e-9)  # 1 m/s stops in 50 ms at 20 m/s^2


def test_first_order_lag_is_exact():
    tau = 0.2
    sim = _sim(Dynamics(tau_v=tau, tau_w=tau))
    t = 0.0
    for _ in range(8):
        sim.step(Action(0.5, 1.0), 0.05)
        t += 0.05
        assert sim.velocity.v == pytest.approx(0.5 * (1 - math.exp(-t / tau)), rel=1e-9)
        assert sim.velocity.w == pytest.approx(1.0 * (1 - math.exp(-t / tau)), rel=1e-9)


def test_turn_gain_and_ground_acceleration():
    sim = _sim(Dynamics(w_gain=0.8))
    sim.step(Action(0.0, 2.0), 0.5)
    assert sim.velocity.w == pytest.approx(1.6)
    sim = _sim(Dynamics(max_acc_v=4.9))
    sim.step(Action(2.0, 0.0), 0.1)
    assert sim.velocity.v == pytest.approx(0.49)


def test_scan_latency_casts_from_the_pose_of_then():
    wall = World(cylinders=np.zeros((0, 2)), walls=np.array([[5.0, -3.0, 5.0, 3.0]]), name="wall")
    spec = ScanSpec(beams=3, angle_min=-0.01, angle_max=0.01)
    lagged = _sim(Dynamics(scan_latency=0.05), wall, scan=spec, max_acc_v=1e6)
    exact = _sim(Dynamics(), wall, scan=spec, max_acc_v=1e6)
    ranges = []
    for _ in range(4):
        ranges.append(float(exact.scan().ranges[1]))
        lagged.step(Action(1.0, 0.0), 0.05)
        exact.step(Action(1.0, 0.0), 0.05)
    s = lagged.scan()
    assert s.stamp == pytest.approx(lagged.time - 0.05)
    assert float(s.ranges[1]) == pytest.approx(ranges[-1], abs=1e-9)  # the sweep of one step ago
    assert float(exact.scan().ranges[1]) == pytest.approx(ranges[-1] - 0.05, abs=1e-9)


def test_collision_under_dynamics_still_stops_the_robot():
    world = World(cylinders=np.array([[1.0, 0.0]]), name="one")
    sim = _sim(resolve_dynamics("stress"), world)
    for _ in range(40):
        if sim.step(Action(1.5, 0.0), 0.05):
            break
    assert sim.collided and sim.velocity.v == 0.0
    assert sim.pose_world.x < 1.0 - 0.075


# ------------------------------------------------------------------------------------------------ ideal
# The network's outputs differ in their last bits between processors (onnxruntime picks its kernels by the
# instruction set) and between onnxruntime versions (the Python 3.8 job runs the floor versions), which a closed
# loop carries into the trajectory: for these policies the outcome is compared exactly and the time within 5 %,
# not the trajectory's hash; every other policy's line and hash are compared exactly.
NETWORK_POLICIES = ("lics", "lics_paper")


def _same_outcome(got: str, want: str) -> bool:
    g, w = got.split(), want.split()
    return g[:4] == w[:4] and abs(float(g[4]) - float(w[4])) <= 0.05 * float(w[4])


def test_ideal_reproduces_the_lag_free_result_lines(tmp_path, monkeypatch):
    """Result lines and trajectory hashes recorded with the simulator before it had dynamics."""
    from lics.cli import main

    monkeypatch.setenv("LICS_CACHE", str(tmp_path / "cache"))
    with open(os.path.join(HERE, "data", "ideal_result_lines.json")) as f:
        cases = json.load(f)
    assert len(cases) >= 10
    for case in cases:
        argv = case["argv"] + ["--dynamics", "ideal"]
        if argv[argv.index("--policy") + 1] == "lics":  # recorded with the chain that had no motion layer
            argv += ["--policy-opt", "chain=nomotion"]
        buf = io.StringIO()
        with contextlib.redirect_stdout(buf):
            assert main(argv) == 0
        got = json.loads(buf.getvalue().strip().splitlines()[-1])
        if argv[argv.index("--policy") + 1] in NETWORK_POLICIES:
            assert _same_outcome(got["line"], case["line"]), (case["argv"], got["line"], case["line"])
        else:
            assert got["line"] == case["line"], case["argv"]
            assert got["trajectory_sha1"] == case["trajectory_sha1"], case["argv"]
        assert got["dynamics"]["name"] == "ideal"


def test_bench_records_and_keys_name_the_dynamics(tmp_path):
    from lics.bench import BenchConfig, expand_tasks, run_bench, task_key

    base = dict(split="0", policies=("fsmt",), speeds=(1.4,), trials=1, trial_timeout=5.0,
                generated_dir=str(tmp_path / "w"))
    ideal = BenchConfig(dynamics="ideal", **base)
    lagged = BenchConfig(dynamics=resolve_dynamics("gazebo", {"latency": 0.1}), **base)
    assert BenchConfig(**base).dynamics.name == "gazebo"  # the default
    k1 = task_key(expand_tasks(ideal, "w", [0])[0])
    k2 = task_key(expand_tasks(lagged, "w", [0])[0])
    assert k1 != k2  # the resume key includes the dynamics
    res = run_bench(lagged, progress=False)
    assert res.trials[0]["dynamics"]["name"] == "gazebo+latency=0.1"
    assert res.trials[0]["dynamics"]["latency"] == 0.1
    assert res.aggregates[0]["dynamics"] == "gazebo+latency=0.1"
