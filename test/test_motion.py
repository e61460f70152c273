"""The run time's motion layer: the prediction through the latency and the braking governor."""

from __future__ import annotations

import math

import numpy as np
import pytest

from lics.runtime.motion import MotionLayer, MotionModel
from lics.sim.dynamics import Dynamics, resolve_dynamics
from lics.types import Action, Observation, Pose2D, Scan, ScanSpec

SPEC = ScanSpec()


def _scan(ranges: np.ndarray, stamp: float) -> Scan:
    return Scan(ranges=ranges, spec=SPEC, stamp=stamp)


def _wall_ahead(d: float) -> np.ndarray:
    """A wall across the robot's way ``d`` metres ahead of the laser."""
    ang = SPEC.angles()
    r = np.full(SPEC.beams, np.inf)
    c = np.cos(ang)
    ok = c > 0.2
    r[ok] = d / c[ok]
    return r


def test_prediction_without_latency_or_age_is_now():
    model = MotionModel(Dynamics())
    obs = Observation(scan=_scan(np.full(SPEC.beams, np.inf), 1.0), pose=Pose2D(), velocity=Action(1.0, 0.5),
                      stamp=1.0)
    from_scan, from_now, v, w = model.predict(obs)
    assert (from_scan.x, from_scan.y, from_scan.yaw) == (0.0, 0.0, 0.0)
    assert (from_now.x, v, w) == (0.0, 1.0, 0.5)


def test_prediction_follows_the_commands_sent_through_the_lag():
    dyn = Dynamics(latency=0.1, tau_v=0.1, max_acc_v=100.0)
    model = MotionModel(dyn)
    for k in range(4):  # 1 m/s sent from 0.8 s on; the robot still stands at 1.0 s
        model.record(0.8 + 0.05 * k, Action(1.0, 0.0))
    obs = Observation(scan=_scan(np.full(SPEC.beams, np.inf), 0.98), pose=Pose2D(), velocity=Action(0.0, 0.0),
                      stamp=1.0)
    from_scan, from_now, v, w = model.predict(obs)
    # the first command acts from 0.9 s on: within 0.1 s the lag brings the speed to about 1 - e^-1
    assert 0.55 < v < 0.7 and w == 0.0
    assert 0.0 < from_now.x < 0.1 * v and from_now.y == 0.0
    assert from_scan.x == pytest.approx(from_now.x)  # the robot stood during the scan's age
    # the latency of the robot (lics_node's ~actuation_latency) replaces the profile's
    _, from_now0, v0, _ = model.predict(obs, latency=0.0)
    assert from_now0.x == 0.0 and v0 == 0.0


def test_braking_rollout_sees_the_lag():
    from lics.runtime.motion import braking_hits

    wall = np.stack([np.full(41, 0.5), np.linspace(-1.0, 1.0, 41)], axis=1)  # 0.5 m ahead of base_link
    model = MotionModel(resolve_dynamics("gazebo"))
    par = model._par.copy()
    par[3] = 1.5  # driving at 1.5 m/s
    # one more period at 1.5 m/s, then 1.5^2 / (2 * 4.9) = 0.23 m at the ground's 4.9 m/s^2: more than the
    # 0.22 m between the footprint (with the safety check's margin) and the wall
    assert braking_hits(wall, par, 1.5, 0.0)
    ideal = MotionModel(Dynamics())._par.copy()
    ideal[3] = 1.5
    assert not braking_hits(wall, ideal, 1.5, 0.0)  # the ideal robot stops within 0.13 m
    par[3] = 0.3
    assert not braking_hits(wall, par, 0.3, 0.0)
    # an arc that clears the wall (a hard left turn at walking speed) is free
    par[3], par[4] = 0.3, 1.5
    assert not braking_hits(wall[wall[:, 1] < -0.5], par, 0.3, 1.5)
    assert not braking_hits(np.zeros((0, 2)), par, 2.0, 0.0)


def test_governor_slows_toward_a_wall_and_passes_a_free_way():
    layer = MotionLayer(MotionModel(resolve_dynamics("gazebo")))
    layer.reset()
    near = Observation(scan=_scan(_wall_ahead(0.5), 0.98), pose=Pose2D(), velocity=Action(1.5, 0.0), stamp=1.0)
    layer.plan(near, None, _Ctx())
    out = layer.command(near, Action(2.0, 0.4), _Ctx())
    assert 0.0 <= out.v < 1.5 and layer.model.limited == 1
    assert out.w == pytest.approx(out.v * 0.4 / 2.0)  # the same arc, slower
    far = Observation(scan=_scan(np.full(SPEC.beams, np.inf), 2.0), pose=Pose2D(), velocity=Action(1.5, 0.0),
                      stamp=2.0)
    layer.plan(far, None, _Ctx())
    assert layer.command(far, Action(2.0, 0.4), _Ctx()) == Action(2.0, 0.4)
    # turning in place and backing up are not governed
    layer.plan(near, None, _Ctx())
    assert layer.command(near, Action(0.0, 1.0), _Ctx()) == Action(0.0, 1.0)
    assert layer.command(near, Action(-0.2, 0.0), _Ctx()) == Action(-0.2, 0.0)


def test_predicted_pose_goes_to_the_network_input():
    layer = MotionLayer(MotionModel(Dynamics(latency=0.1, max_acc_v=100.0)))
    layer.model.record(0.9, Action(1.0, 0.0))
    obs = Observation(scan=_scan(np.full(SPEC.beams, np.inf), 1.0), pose=Pose2D(2.0, 3.0, math.pi / 2),
                      velocity=Action(1.0, 0.0), stamp=1.0)
    ctx = _Ctx()
    layer.plan(obs, None, ctx)
    assert ctx.pose.x == pytest.approx(2.0, abs=1e-9)
    assert ctx.pose.y == pytest.approx(3.1, abs=1e-6)  # 0.1 s at 1 m/s along +y


def test_shipped_policy_runs_the_motion_layer():
    from lics.learning.policy import make_lics

    shipped = make_lics(2.0, 3.14)
    assert [layer.name for layer in shipped.layers] == ["guide", "recovery", "motion"]
    assert [layer.name for layer in make_lics(2.0, 3.14, chain="nomotion").layers] == ["guide", "recovery"]
    assert [layer.name for layer in make_lics(2.0, 3.14, motion="false").layers] == ["guide", "recovery"]
    assert shipped.layers[-1].estimator is not None  # the response is measured while driving
    assert make_lics(2.0, 3.14, adapt="false").layers[-1].estimator is None
    stress = make_lics(2.0, 3.14, dynamics="stress")
    assert stress.layers[-1].model.dynamics.name == "stress"


def test_pace_slows_by_the_clearance_ahead():
    layer = MotionLayer(MotionModel(Dynamics()), govern=False, pace=1.0, pace_standoff=0.0, pace_floor=0.3,
                        pace_cone=40.0, pace_turn="keep")
    near = Observation(scan=_scan(_wall_ahead(1.0), 1.0), pose=Pose2D(), velocity=Action(1.0, 0.0), stamp=1.0)
    pts = near.scan.points_base(4.0)
    d = layer.clearance(pts)
    ahead = pts[np.degrees(np.abs(np.arctan2(pts[:, 1], pts[:, 0]))) <= 40.0]
    assert d == pytest.approx(float(np.hypot(ahead[:, 0], ahead[:, 1]).min()))  # the nearest within the cone
    layer.plan(near, None, _Ctx())
    out = layer.command(near, Action(2.0, 0.4), _Ctx())
    assert out.v == pytest.approx(d / 1.0) and out.w == 0.4  # pace_turn=keep: the turn rate stays
    assert layer.paced == 1
    # the defaults: 0.3 s headway + 1.5 x the response (latency + tau_v), 0.3 m standoff; the ideal robot: 0.3 s
    scale = MotionLayer(MotionModel(Dynamics()), govern=False, adapt=False)
    closer = Observation(scan=_scan(_wall_ahead(0.6), 1.0), pose=Pose2D(), velocity=Action(1.0, 0.0), stamp=1.0)
    d6 = scale.clearance(closer.scan.points_base(4.0))
    scale.plan(closer, None, _Ctx())
    out = scale.command(closer, Action(2.0, 0.4), _Ctx())
    assert out.v == pytest.approx((d6 - 0.3) / 0.3)
    lagging = MotionLayer(MotionModel(Dynamics(latency=0.1, tau_v=0.25)), govern=False, adapt=False)
    lagging.plan(near, None, _Ctx())
    out = lagging.command(near, Action(2.0, 0.4), _Ctx())
    assert out.v == pytest.approx((d - 0.3) / (0.3 + 1.5 * 0.35))
    assert out.w == pytest.approx(0.4 * out.v / 2.0)  # pace_turn=scale: the arc stays
    tight = Observation(scan=_scan(_wall_ahead(0.3), 1.0), pose=Pose2D(), velocity=Action(0.5, 0.0), stamp=1.0)
    layer.plan(tight, None, _Ctx())
    assert layer.command(tight, Action(2.0, 0.0), _Ctx()).v == pytest.approx(0.3 * 2.0)  # the floor
    least = MotionLayer(MotionModel(Dynamics()), govern=False, pace_min=1.0)
    least.plan(tight, None, _Ctx())
    assert least.command(tight, Action(2.0, 0.0), _Ctx()).v == pytest.approx(1.0)  # pace_min, m/s
    free = Observation(scan=_scan(np.full(SPEC.beams, np.inf), 1.0), pose=Pose2D(), velocity=Action(1.0, 0.0),
                       stamp=1.0)
    layer.plan(free, None, _Ctx())
    assert layer.command(free, Action(2.0, 0.4), _Ctx()) == Action(2.0, 0.4)
    with pytest.raises(ValueError, match="pace_turn"):
        MotionLayer(pace_turn="sideways")


def _arc_reference(x, y, th, v, w, h):
    """The pose after ``h`` s on the arc ``(v, w)``, in plain Python."""
    if abs(w) < 1e-9:
        return x + v * h * math.cos(th), y + v * h * math.sin(th), th
    th1 = th + w * h
    return x + v / w * (math.sin(th1) - math.sin(th)), y - v / w * (math.cos(th1) - math.cos(th)), th1


def _braking_reference(points, par, cv, cw):
    """The braking rollout step by step in plain Python: every point against every pose, in time order."""
    x, y, th, v, w = par[:5]
    hold, tau_v, tau_w, acc_v, acc_w, hl, hw, dt, t_max = par[5:]
    c, s = math.cos(th), math.sin(th)
    live = [not (abs(c * (px - x) + s * (py - y)) <= hl and abs(-s * (px - x) + c * (py - y)) <= hw)
            for px, py in points]
    kv = 1.0 if tau_v <= 0 else -math.expm1(-dt / tau_v)
    kw = 1.0 if tau_w <= 0 else -math.expm1(-dt / tau_w)
    fv, fw, t = v, w, 0.0
    while t < t_max:
        tv, tw = (cv, cw) if t < hold else (0.0, 0.0)
        if t >= hold and abs(v) < 1e-3 and abs(w) < 1e-3 and abs(fv) < 1e-3 and abs(fw) < 1e-3:
            return False
        fv += (tv - fv) * kv
        fw += (tw - fw) * kw
        v += min(max(fv - v, -acc_v * dt), acc_v * dt)
        w += min(max(fw - w, -acc_w * dt), acc_w * dt)
        x, y, th = _arc_reference(x, y, th, v, w, dt)
        t += dt
        c, s = math.cos(th), math.sin(th)
        for (px, py), ok in zip(points, live):
            if ok and abs(c * (px - x) + s * (py - y)) <= hl and abs(-s * (px - x) + c * (py - y)) <= hw:
                return True
    return False


def test_braking_kernel_agrees_with_the_step_by_step_rollout():
    from lics.runtime.motion import braking_hits

    rng = np.random.default_rng(3)
    par0 = MotionModel(resolve_dynamics("stress"))._par.copy()
    hits = 0
    for _ in range(300):
        pts = rng.uniform(-1.5, 2.5, size=(int(rng.integers(0, 40)), 2))
        par = par0.copy()
        par[2], par[3], par[4] = rng.uniform(-0.5, 0.5), rng.uniform(0.0, 2.0), rng.uniform(-2.0, 2.0)
        cv, cw = rng.uniform(0.0, 2.0), rng.uniform(-3.0, 3.0)
        got = bool(braking_hits(pts, par, cv, cw))
        assert got == _braking_reference(pts, list(par), cv, cw)
        hits += got
    assert 30 < hits < 270  # both outcomes are exercised


class _Ctx:
    pose = None
    max_v = 2.0


def _predict_reference(sent, v, w, lat, now, dyn, acc_v, acc_w):
    """The prediction through the latency step by step in plain Python, over every command sent."""
    n = max(1, int(math.ceil(lat / 0.01)))
    h = lat / n
    fv, fw = v, w
    kv = 1.0 if dyn.tau_v <= 0 else -math.expm1(-h / dyn.tau_v)
    kw = 1.0 if dyn.tau_w <= 0 else -math.expm1(-h / dyn.tau_w)
    x = y = th = 0.0
    t = now
    for _ in range(n):
        acting = [c for c in sent if c[0] + lat <= t + 1e-9]
        if acting:
            fv += (acting[-1][1] - fv) * kv
            fw += (acting[-1][2] * dyn.w_gain - fw) * kw
        v += min(max(fv - v, -acc_v * h), acc_v * h)
        w += min(max(fw - w, -acc_w * h), acc_w * h)
        x, y, th = _arc_reference(x, y, th, v, w, h)
        t += h
    return x, y, th, v, w


def test_prediction_kernel_agrees_with_the_step_by_step_rollout():
    rng = np.random.default_rng(5)
    for dyn in (resolve_dynamics("gazebo"), resolve_dynamics("stress"),
                Dynamics(latency=0.2, tau_v=0.25, tau_w=0.25, w_gain=1.25)):
        model = MotionModel(dyn)
        sent = []
        for k in range(40):  # more than the kernel's 16 newest: the old ones never act
            c = (0.05 * k, float(rng.uniform(0, 2)), float(rng.uniform(-2, 2)))
            model.record(c[0], Action(c[1], c[2]))
            sent.append(c)
            obs = Observation(scan=_scan(np.full(SPEC.beams, np.inf), c[0]), pose=Pose2D(),
                              velocity=Action(float(rng.uniform(0, 2)), float(rng.uniform(-1, 1))), stamp=c[0] + 0.01)
            _, from_now, v, w = model.predict(obs)
            ref = _predict_reference(sent, obs.velocity.v, obs.velocity.w, dyn.latency, obs.stamp, dyn, model.acc_v,
                                     model.acc_w)
            assert (from_now.x, from_now.y, from_now.yaw, v, w) == pytest.approx(ref, abs=1e-12)
    model.record(0.0, Action(1.0, 0.0))  # time went backwards: the old commands are forgotten
    assert len(model.sent) == 1 and model._n_recent == 1
