"""The run time's measurement of the robot's response (lics.runtime.lag_estimate): latency, lags and turn gain
fitted to the commands sent and the velocities measured, against the simulator's dynamics."""

from __future__ import annotations

import math

import numpy as np
import pytest

from lics.runtime.lag_estimate import GAINS, LATENCIES, TAUS, LagEstimator, replay_errors
from lics.runtime.motion import MotionLayer, MotionModel
from lics.sim import SimConfig, Simulator
from lics.sim.dynamics import Dynamics, resolve_dynamics
from lics.types import Action, Observation, Pose2D, Scan, ScanSpec
from lics.world import World


def _drive(dyn: Dynamics, seconds: float = 6.0, seed: int = 3):
    """Commands (piecewise constant, changing every 0.15-0.5 s) sent at 20 Hz to the simulator's robot in an empty
    world; returns ``(sent, measured)``: ``(stamp, v, w)`` rows of the commands and of the velocity measured at
    each step before its command."""
    rng = np.random.default_rng(seed)
    sim = Simulator(World(cylinders=np.zeros((0, 2))), SimConfig(dynamics=dyn), seed=0)
    sim.reset(Pose2D(0.0, 0.0, 0.0))
    sent, meas = [], []
    cmd, until = Action(0.0, 0.0), 0.0
    for _ in range(int(seconds / 0.05)):
        t = sim.time
        if t >= until:
            cmd = Action(float(rng.uniform(0.0, 1.5)), float(rng.uniform(-1.5, 1.5)))
            until = t + float(rng.uniform(0.15, 0.5))
        vel = sim.velocity
        meas.append((t, vel.v, vel.w))
        sent.append((t, cmd.v, cmd.w))
        sim.step(cmd, 0.05)
    return sent, meas


def _estimate(dyn: Dynamics, prior: Dynamics):
    est = LagEstimator(prior, acc_v=dyn.max_acc_v, acc_w=dyn.max_acc_w)
    sent, meas = _drive(dyn)
    fits = []
    for k, (t, v, w) in enumerate(meas):
        r = est.observe(t, v, w, sent[:k])  # the commands sent before this measurement
        if r is not None:
            fits.append(r)
    return est, fits


@pytest.mark.parametrize("lat,tau_v,tau_w,gain", [(0.1, 0.25, 0.25, 1.5), (0.04, 0.06, 0.1, 1.25),
                                                  (0.0, 0.0, 0.0, 1.0), (0.2, 0.4, 0.15, 2.0)])
def test_estimator_recovers_the_simulated_robot(lat, tau_v, tau_w, gain):
    assert lat in LATENCIES and tau_v in TAUS and tau_w in TAUS and gain in GAINS
    dyn = Dynamics(name="robot", latency=lat, tau_v=tau_v, tau_w=tau_w, w_gain=gain, max_acc_v=4.9, max_acc_w=11.3)
    est, fits = _estimate(dyn, resolve_dynamics("gazebo"))
    assert len(fits) >= 4
    e = est.estimate
    assert (e.latency, e.tau_v, e.tau_w, e.w_gain) == (lat, tau_v, tau_w, gain)


def test_replay_at_the_true_values_has_the_least_error():
    dyn = Dynamics(name="robot", latency=0.06, tau_v=0.1, tau_w=0.1, w_gain=1.5, max_acc_v=4.9, max_acc_w=11.3)
    sent, meas = _drive(dyn, seconds=2.0)
    s, m = np.array(sent), np.array(meas)
    lats, taus, gains = np.array(LATENCIES), np.array(TAUS), np.array(GAINS)
    out = np.zeros((len(lats), len(taus), len(gains)))
    replay_errors(s[:, 0], np.ascontiguousarray(s[:, 2]), m[:, 0], np.ascontiguousarray(m[:, 2]), lats, taus, gains,
                  11.3, 0.01, out)
    a, b, g = np.unravel_index(int(np.argmin(out)), out.shape)
    assert (lats[a], taus[b], gains[g]) == (0.06, 0.1, 1.5)
    assert out[a, b, g] < 1e-3 * out.max()
    # the compiled kernel and the same function in plain Python agree
    py = getattr(replay_errors, "py_func", replay_errors)
    ref = np.zeros_like(out)
    py(s[:, 0], np.ascontiguousarray(s[:, 2]), m[:, 0], np.ascontiguousarray(m[:, 2]), lats, taus, gains, 11.3, 0.01,
       ref)
    assert np.allclose(out, ref, rtol=1e-12, atol=1e-12)


def test_estimator_keeps_the_prior_without_excitation_and_restarts_when_time_jumps_back():
    prior = resolve_dynamics("gazebo")
    est = LagEstimator(prior, acc_v=4.9, acc_w=11.3)
    sent = [(0.05 * k, 1.0, 0.0) for k in range(100)]  # one steady command: nothing to learn from
    for k in range(60):
        assert est.observe(0.05 * k, 1.0, 0.0, sent[:k + 1]) is None
    e = est.estimate
    assert (e.latency, e.tau_v, e.tau_w, e.w_gain, e.windows) == (prior.latency, prior.tau_v, prior.tau_w,
                                                                 prior.w_gain, 0)
    assert est.observe(float("nan"), 1.0, 0.0, sent) is None  # a bad measurement is ignored
    _, fits = _estimate(Dynamics(name="robot", latency=0.1, tau_v=0.25, tau_w=0.25, w_gain=1.5, max_acc_v=4.9,
                                 max_acc_w=11.3), prior)
    assert fits[-1].windows == len(fits)
    est2, _ = _estimate(Dynamics(name="robot", latency=0.1, tau_v=0.25, max_acc_v=4.9, max_acc_w=11.3), prior)
    assert est2.estimate.windows > 0
    est2.observe(-1.0, 0.0, 0.0, [])  # time went backwards (a simulator reset): the prior again
    assert est2.estimate.windows == 0 and est2.estimate.latency == prior.latency


class _Ctx:
    pose = None
    max_v = 2.0


def test_motion_layer_takes_the_measured_lags():
    dyn = Dynamics(name="robot", latency=0.1, tau_v=0.25, tau_w=0.25, w_gain=1.5, max_acc_v=4.9, max_acc_w=11.3)
    sent, meas = _drive(dyn)
    spec = ScanSpec()
    layer = MotionLayer(MotionModel("gazebo"), govern=False, pace=0.0)
    fixed = MotionLayer(MotionModel("gazebo"), govern=False, pace=0.0, adapt=False)
    for (t, v, w), (_, cv, cw) in zip(meas, sent):
        obs = Observation(scan=Scan(ranges=np.full(spec.beams, np.inf), spec=spec, stamp=t), pose=Pose2D(),
                          velocity=Action(v, w), stamp=t, extras={"actuation_latency": 0.03})
        for lay in (layer, fixed):
            lay.plan(obs, None, _Ctx())
            lay.command(obs, Action(cv, cw), _Ctx())
    d = layer.model.dynamics
    assert (d.latency, d.tau_v, d.tau_w, d.w_gain) == (0.1, 0.25, 0.25, 1.5)
    assert fixed.model.dynamics == resolve_dynamics("gazebo")
    assert math.isclose(layer._latency(obs) or -1.0, -1.0)  # measured: the node's guess no longer replaces it
    assert fixed._latency(obs) == 0.03
    layer.reset()
    assert layer.model.dynamics == resolve_dynamics("gazebo") and layer.estimator.estimate.windows == 0
