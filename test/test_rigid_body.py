"""tools/jackal_rigid_body.py: the diff_drive_controller port (always) and a short MuJoCo run (when installed)."""

from __future__ import annotations

import importlib.util
import math
import pathlib
import sys

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]


def _load_tool():
    spec = importlib.util.spec_from_file_location("jackal_rigid_body", ROOT / "tools" / "jackal_rigid_body.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules.setdefault("jackal_rigid_body", mod)
    spec.loader.exec_module(mod)
    return mod


rb = _load_tool()


def _jackal_limiters():
    cfg = rb.ControllerConfig()
    return rb.SpeedLimiter(cfg.linear), rb.SpeedLimiter(cfg.angular)


def test_speed_limiter_acceleration_then_velocity_clamp():
    lin, ang = _jackal_limiters()
    # 50 Hz: 20 m/s^2 * 0.02 s = 0.4 m/s per update; 25 rad/s^2 * 0.02 s = 0.5 rad/s per update
    seq, v0, v1 = [], 0.0, 0.0
    for _ in range(7):
        v = lin.limit(3.0, v0, v1, 0.02)
        seq.append(v)
        v1, v0 = v0, v
    assert seq == pytest.approx([0.4, 0.8, 1.2, 1.6, 2.0, 2.0, 2.0])  # clamped at max_velocity 2.0
    assert ang.limit(5.0, 0.0, 0.0, 0.02) == pytest.approx(0.5)
    assert ang.limit(5.0, 3.8, 3.3, 0.02) == pytest.approx(4.0)  # 4.3 clamped to 4.0 rad/s
    assert lin.limit(-3.0, 1.0, 1.0, 0.02) == pytest.approx(0.6)  # min_acceleration defaults to -20
    assert lin.limit(-3.0, -1.9, -1.5, 0.02) == pytest.approx(-2.0)  # min_velocity defaults to -2.0
    assert lin.limit(0.01, 0.0, 0.0, 0.001) == pytest.approx(0.01)  # within 0.02 m/s per 1 ms: unchanged


def test_speed_limiter_flags_and_jerk():
    off = rb.SpeedLimiter(rb.AxisLimits())
    assert off.limit(7.0, 0.0, 0.0, 0.02) == 7.0  # no has_* flag: nothing limited
    jerk = rb.SpeedLimiter(rb.AxisLimits(has_jerk_limits=True, max_jerk=10.0))
    # dv = 1.0, dv0 = 0.1: da clamped to 10 * 2 * 0.1^2 = 0.2 -> v = v0 + dv0 + da = 0.2 + 0.1 + 0.2
    assert jerk.limit(1.2, 0.2, 0.1, 0.1) == pytest.approx(0.5)
    asym = rb.SpeedLimiter(rb.AxisLimits(True, True, False, 1.0, 2.0, min_velocity=-0.5, min_acceleration=-4.0))
    assert asym.limit(-1.0, 0.0, 0.0, 0.1) == pytest.approx(-0.4)
    assert asym.limit(-1.0, -0.4, 0.0, 0.1) == pytest.approx(-0.5)


def test_controller_wheel_speeds_timeout_and_garbage():
    ctrl = rb.DiffDriveController()
    ctrl.command(1.0, 1.0, 0.0)
    for k in range(5):  # 50 Hz: v reaches 1.0 after 3 updates, w after 2
        left, right = ctrl.update(0.02 * k, 0.02)
    ws = 1.5 * 0.37559
    assert ctrl.last0 == pytest.approx((1.0, 1.0))
    assert left == pytest.approx((1.0 - ws / 2) / 0.098) and left == pytest.approx(7.32967, abs=1e-4)
    assert right == pytest.approx((1.0 + ws / 2) / 0.098) and right == pytest.approx(13.07850, abs=1e-4)
    ctrl.command(math.nan, 0.0, 0.1)  # dropped, like cmdVelCallback
    ctrl.update(0.1, 0.02)
    assert ctrl.last0 == pytest.approx((1.0, 1.0))
    ctrl.update(0.26, 0.02)  # 0.26 s after the last good command (stamp 0.0) > cmd_vel_timeout 0.25: brake
    assert ctrl.last0 == pytest.approx((0.6, 0.5))


def test_package_response_matches_the_lag_and_the_rate_limit():
    np = pytest.importorskip("numpy")
    out = rb.package_response(np.ones(200), 0.001, [0.0, 0.05], [5.0, 100.0])
    assert out.shape == (2, 200)
    assert out[0, 99] == pytest.approx(0.5)  # 5 m/s^2 for 0.1 s
    assert out[1, 49] == pytest.approx(1 - math.exp(-1.0), abs=1e-3)  # one time constant


def test_mujoco_jackal_drives_and_turns():
    pytest.importorskip("mujoco")
    np = pytest.importorskip("numpy")
    sim = rb.JackalSim("box")
    n = 800  # 0.8 s at 1 kHz
    res = sim.run(np.full(n, 1.0), np.zeros(n))
    assert res["v_lim"][19] == pytest.approx(0.4)  # the limiter at 1 kHz: 0.02 m/s per step
    assert res["v"][-1] == pytest.approx(1.0, abs=0.02)
    t90 = int(np.argmax(res["v"] >= 0.9)) * sim.dt
    assert t90 > 0.9 / (0.6 * 9.81)  # the ground (mu g = 4.9 m/s^2) bounds the acceleration, not the 20 m/s^2
    res = sim.run(np.zeros(n), np.full(n, 1.0))
    assert 0.8 < float(np.mean(res["w"][-200:])) < 1.8  # turns, at a rate set by the friction law
