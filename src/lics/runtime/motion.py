"""The run time's model of the robot's motion: where the robot will be when a command acts, and how fast it may
go to stop in what it sees.

A command computed from a scan acts on the robot ``scan age + latency`` later (:mod:`lics.sim.dynamics`), and
the robot then follows it through a lag under its acceleration limit. Two things follow for the run time:

- **prediction** (:meth:`MotionModel.predict`): the robot's pose and velocity when this step's command takes
  effect, from the measured velocity over the scan's age and the commands already sent (kept with their
  stamps) through the actuation latency, with the same lag and acceleration limits as the simulator's
  dynamics. The local goal is taken from the predicted pose, and the scan is seen from there.
- **a braking governor** (:meth:`MotionModel.governed`): a command is kept only when the robot, driving it
  for one control period and then told to stop, comes to rest without touching anything it sees -- the
  whole braking trajectory is rolled out through the latency, the lags (on v *and* w: a lagging robot keeps
  turning while it brakes) and the acceleration limits, and the footprint is checked against the scan at
  every 20 ms of it (:func:`braking_hits`, one numba kernel). A command that fails is slowed along its own arc
  (v and w scaled together, as the safety check scales) to the largest of a few candidate speeds whose brake
  is free; when none is, the robot is told to stop. This keeps the robot out of the states from which its
  lag makes a collision inevitable, which an ideal-unicycle check (the safety check's time to collision along
  the commanded arc) cannot see.

:class:`MotionLayer` runs both in a chain (:mod:`lics.runtime.layers`): its ``plan`` hook predicts and hands the
predicted pose to the network's input, its ``command`` hook governs the command (after the recovery, before any
safety check of the chain; the safety nodelet still runs downstream). Its model is a
:class:`lics.sim.dynamics.Dynamics` profile (``gazebo`` by default: the robot the package is tuned for); on the
robot, ``Observation.extras["actuation_latency"]`` (lics_node's ``~actuation_latency``) replaces the profile's
latency, and the scan's age is measured from its stamp. Once the robot has driven a second, the latency, the lags
and the turn gain are the ones measured (:class:`lics.runtime.lag_estimate.LagEstimator`: the commands sent
replayed against the velocities measured), so a robot that responds later than the profile says is governed as
it is (``adapt=False`` keeps the profile).
"""

from __future__ import annotations

import math
from collections import deque
from typing import Any, Deque, Optional, Tuple

import numpy as np

from lics.runtime.jit import kernel
from lics.types import Action, Observation, Pose2D

__all__ = ["SCALES", "MotionLayer", "MotionModel", "braking_hits", "cone_clearance", "predict_through"]


class MotionModel:
    """The robot's dynamics as the run time assumes them, the commands sent, and what follows from both.

    Args:
        dynamics: a :class:`lics.sim.dynamics.Dynamics` or a profile name (default ``gazebo``).
        control_period: s between two commands (20 Hz).
        margin: added to every side of the footprint in the braking rollout, on top of the safety check's, m.
        max_range: scan points farther than this are ignored by the governor, m.
    """

    def __init__(self, dynamics: Any = None, control_period: float = 0.05, margin: float = 0.0,
                 max_range: float = 4.0) -> None:
        from lics.safety import SafetyConfig
        from lics.sim.dynamics import resolve_dynamics

        self.dynamics = resolve_dynamics(dynamics)
        self.prior = self.dynamics
        self.control_period = float(control_period)
        self.margin = float(margin)
        self.max_range = float(max_range)
        self.footprint = SafetyConfig().check()
        self.acc_v = min(20.0, self.dynamics.max_acc_v)
        self.acc_w = min(25.0, self.dynamics.max_acc_w)
        self.sent: Deque[Tuple[float, float, float]] = deque(maxlen=64)
        # the newest 16 of them (0.8 s at 20 Hz; the latency is at most 0.5 s) as rows stamp, v, w
        self._recent = np.zeros((3, 16))
        self._n_recent = 0
        self._out = np.zeros(5)
        self.limited = 0
        fp = self.footprint
        d = self.dynamics
        self._par = np.array([0.0, 0.0, 0.0, 0.0, 0.0, self.control_period, d.tau_v, d.tau_w, self.acc_v,
                              self.acc_w, fp.half_length + self.margin, fp.half_width + self.margin, 0.02, 3.0])

    def reset(self) -> None:
        self.sent.clear()
        self._n_recent = 0
        self.limited = 0
        self.set_lags(self.prior.latency, self.prior.tau_v, self.prior.tau_w, self.prior.w_gain)

    def set_lags(self, latency: float, tau_v: float, tau_w: float, w_gain: float) -> None:
        """Replaces the model's latency, lags and turn gain (what :class:`lics.runtime.lag_estimate.LagEstimator`
        measured); the acceleration limits stay the profile's."""
        from dataclasses import replace

        self.dynamics = replace(self.dynamics, latency=float(latency), tau_v=float(tau_v), tau_w=float(tau_w),
                                w_gain=float(w_gain))
        self._par[6], self._par[7] = self.dynamics.tau_v, self.dynamics.tau_w

    def record(self, stamp: float, cmd: Action) -> None:
        """Remembers the command sent at ``stamp``."""
        if self.sent and stamp < self.sent[-1][0]:  # time went backwards (a reset): forget the old ones
            self.sent.clear()
            self._n_recent = 0
        self.sent.append((float(stamp), float(cmd.v), float(cmd.w)))
        buf = self._recent  # the newest commands as arrays, for the prediction's kernel
        if self._n_recent < buf.shape[1]:
            k = self._n_recent
            self._n_recent += 1
        else:
            buf[:, :-1] = buf[:, 1:]
            k = buf.shape[1] - 1
        buf[0, k], buf[1, k], buf[2, k] = float(stamp), float(cmd.v), float(cmd.w)

    def predict(self, obs: Observation, latency: Optional[float] = None) -> Tuple[Pose2D, Pose2D, float, float]:
        """Where the robot will be, and how fast, when this step's command takes effect.

        Args:
            obs: the step's observation (``stamp``: now; ``scan.stamp``: the scan's time; ``velocity``: measured).
            latency: actuation latency, s (default: the model's).

        Returns:
            ``(from_scan, from_now, v, w)``: the predicted pose in the frame of the robot when the scan was taken
            (the measured velocity over the scan's age, then the motion through the latency) and in the frame of
            the robot now (the latency part alone), and the predicted velocities.
        """
        dyn = self.dynamics
        lat = dyn.latency if latency is None else max(0.0, float(latency))
        now = float(obs.stamp)
        age = now - float(obs.scan.stamp)
        age = age if (math.isfinite(age) and 0.0 <= age <= 0.5) else 0.0
        v = float(obs.velocity.v) if obs.velocity is not None else 0.0
        w = float(obs.velocity.w) if obs.velocity is not None else 0.0
        ax, ay, ath = _arc(0.0, 0.0, 0.0, v, w, age) if age > 0.0 else (0.0, 0.0, 0.0)
        x = y = th = 0.0
        if lat > 0.0:
            out = self._out
            predict_through(v, w, lat, now, self._recent, self._n_recent, dyn.tau_v, dyn.tau_w, dyn.w_gain,
                            self.acc_v, self.acc_w, out)
            x, y, th, v, w = float(out[0]), float(out[1]), float(out[2]), float(out[3]), float(out[4])
        from_now = Pose2D(x, y, th)
        from_scan = Pose2D(ax, ay, ath).compose(from_now)
        return from_scan, from_now, v, w

    def governed(self, points: np.ndarray, cmd: Action, start: Pose2D, v: float, w: float) -> Tuple[float, int]:
        """The largest scale ``k`` of :data:`SCALES` for which ``k * cmd`` leaves a free brake, and the number of
        rollouts it took (``k = 0``: stop; also when no candidate is free).

        Args:
            points: ``(n, 2)`` obstacle points in the frame of ``start``'s parent (the scan's), m.
            cmd: the command, ``v > 0``.
            start: the predicted pose when the command takes effect, in that frame.
            v, w: the predicted velocities then.
        """
        d = self.dynamics
        par = self._par
        par[0], par[1] = float(start.x), float(start.y)
        par[2], par[3], par[4] = float(start.yaw), float(v), float(w)
        n = 0
        for k in SCALES:
            n += 1
            if k == 0.0:
                return 0.0, n
            if not braking_hits(points, par, k * float(cmd.v), k * float(cmd.w) * d.w_gain):
                return k, n
        return 0.0, n


# candidate scales of a command whose brake is not free, largest first
SCALES = (1.0, 0.85, 0.7, 0.55, 0.4, 0.25, 0.1, 0.0)


@kernel
def _arc_step(x, y, th, v, w, h):  # pragma: no cover - compiled
    """The pose after ``h`` s on the arc ``(v, w)`` from ``(x, y, th)`` (a straight line when ``w`` is ~0)."""
    if abs(w) < 1e-9:
        return x + v * h * np.cos(th), y + v * h * np.sin(th), th
    th1 = th + w * h
    r = v / w
    return x + r * (np.sin(th1) - np.sin(th)), y - r * (np.cos(th1) - np.cos(th)), th1


@kernel
def braking_hits(points, par, cv, cw):  # pragma: no cover - compiled
    """Whether the footprint touches a point while the robot drives ``(cv, cw)`` for ``par[5]`` s, then brakes.

    ``par``: ``x, y, yaw, v, w`` (the start, in the points' frame), ``hold`` (s), ``tau_v``, ``tau_w``,
    ``acc_v``, ``acc_w``, ``half_length``, ``half_width``, ``dt``, ``t_max``. Points inside the footprint at the
    start are ignored (a robot that already touches may back off). The lagged command starts at ``v, w``.

    The braking trajectory is rolled out first (at most ``t_max / dt`` poses); only the points inside its
    bounding box, grown by the footprint's reach, are then checked against its poses.
    """
    x, y, th, v, w = par[0], par[1], par[2], par[3], par[4]
    hold, tau_v, tau_w, acc_v, acc_w = par[5], par[6], par[7], par[8], par[9]
    hl, hw, dt, t_max = par[10], par[11], par[12], par[13]
    c0 = np.cos(th)
    s0 = np.sin(th)
    x0 = x
    y0 = y
    m = int(t_max / dt) + 2
    px = np.empty(m)
    py = np.empty(m)
    pc = np.empty(m)
    ps = np.empty(m)
    kv = 1.0 if tau_v <= 0.0 else -np.expm1(-dt / tau_v)
    kw = 1.0 if tau_w <= 0.0 else -np.expm1(-dt / tau_w)
    fv = v
    fw = w
    t = 0.0
    k = 0
    reach = np.sqrt(hl * hl + hw * hw)
    lox = x
    hix = x
    loy = y
    hiy = y
    while t < t_max and k < m:
        if t < hold:
            tv = cv
            tw = cw
        else:
            tv = 0.0
            tw = 0.0
            if abs(v) < 1e-3 and abs(w) < 1e-3 and abs(fv) < 1e-3 and abs(fw) < 1e-3:
                break
        fv += (tv - fv) * kv
        fw += (tw - fw) * kw
        v += min(max(fv - v, -acc_v * dt), acc_v * dt)
        w += min(max(fw - w, -acc_w * dt), acc_w * dt)
        x, y, th = _arc_step(x, y, th, v, w, dt)
        t += dt
        px[k] = x
        py[k] = y
        pc[k] = np.cos(th)
        ps[k] = np.sin(th)
        lox = min(lox, x)
        hix = max(hix, x)
        loy = min(loy, y)
        hiy = max(hiy, y)
        k += 1
    lox -= reach
    hix += reach
    loy -= reach
    hiy += reach
    for i in range(points.shape[0]):
        qx = points[i, 0]
        qy = points[i, 1]
        if qx < lox or qx > hix or qy < loy or qy > hiy:
            continue
        dx = qx - x0
        dy = qy - y0
        if abs(c0 * dx + s0 * dy) <= hl and abs(-s0 * dx + c0 * dy) <= hw:
            continue  # inside the footprint at the start
        for j in range(k):
            dx = qx - px[j]
            dy = qy - py[j]
            if abs(dx) > reach or abs(dy) > reach:
                continue
            if abs(pc[j] * dx + ps[j] * dy) <= hl and abs(-ps[j] * dx + pc[j] * dy) <= hw:
                return True
    return False


@kernel
def predict_through(v, w, lat, now, recent, n, tau_v, tau_w, w_gain, acc_v, acc_w, out):  # pragma: no cover
    """The motion through the latency ``lat`` from now (:meth:`MotionModel.predict`): the commands ``recent``
    (rows stamp, v, w; the first ``n`` columns, stamps ascending) act ``lat`` after their stamps through the lags
    and the acceleration limits, in steps of at most 10 ms. Writes ``x, y, yaw, v, w`` (the pose in the frame of
    the robot now, the velocities then) into ``out``."""
    m = max(1, int(np.ceil(lat / 0.01)))
    h = lat / m
    fv = v  # the lag's state: what the robot does now
    fw = w
    kv = 1.0 if tau_v <= 0 else -np.expm1(-h / tau_v)
    kw = 1.0 if tau_w <= 0 else -np.expm1(-h / tau_w)
    dv = acc_v * h
    dw = acc_w * h
    x = 0.0
    y = 0.0
    th = 0.0
    t = now
    for _ in range(m):
        j = n - 1  # the command acting at t: the newest sent at or before t - lat
        while j >= 0 and recent[0, j] + lat > t + 1e-9:
            j -= 1
        if j >= 0:
            fv += (recent[1, j] - fv) * kv
            fw += (recent[2, j] * w_gain - fw) * kw
        v += min(max(fv - v, -dv), dv)
        w += min(max(fw - w, -dw), dw)
        x, y, th = _arc_step(x, y, th, v, w, h)
        t += h
    out[0] = x
    out[1] = y
    out[2] = th
    out[3] = v
    out[4] = w


@kernel
def cone_clearance(points, cos_cone):  # pragma: no cover - compiled
    """The distance of the nearest point ``(n, 2)`` within the cone ``x >= cos_cone * |p|`` (inf: none)."""
    best = np.inf
    for i in range(points.shape[0]):
        qx = points[i, 0]
        qy = points[i, 1]
        d = np.sqrt(qx * qx + qy * qy)
        if qx >= cos_cone * d and d < best:
            best = d
    return best


def _arc(x: float, y: float, th: float, v: float, w: float, h: float) -> Tuple[float, float, float]:
    if abs(w) < 1e-9:
        return x + v * h * math.cos(th), y + v * h * math.sin(th), th
    th1 = th + w * h
    r = v / w
    return x + r * (math.sin(th1) - math.sin(th)), y - r * (math.cos(th1) - math.cos(th)), th1


class MotionLayer:
    """Prediction, speed by clearance and braking governor as a run-time layer (see the module docstring).

    Args:
        model: the :class:`MotionModel`.
        predict_goal: take the local goal from the predicted pose (``False``: from the measured one).
        govern: slow commands to the braking governor's limit.
        pace: the speed by clearance, a time headway in s: ``v <= clip(d / headway, pace_floor * max_v, max_v)``
            with ``d`` the nearest return within ``pace_cone`` degrees of straight ahead and ``headway = pace +
            pace_lag * (latency + tau_v)`` (``pace`` 0: off). A robot that
            responds late needs room in proportion to its speed; the BARN score is full at 1 m/s on average, so
            slowing where it is tight costs little, and a low ``max_v`` is not slowed where ``d`` allows it.
        pace_lag: s of headway added per s of the robot's response (the model's latency + ``tau_v``, measured
            when ``adapt``): the headway is ``pace + pace_lag * (latency + tau_v)``.
        pace_standoff: m of the clearance the pace keeps out of the headway: ``d`` above is ``d - pace_standoff``.
        pace_floor: the least fraction of ``max_v`` the pace leaves.
        pace_min: the least speed the pace leaves, m/s (at most ``max_v``): the BARN score is full at 1 m/s on
            average, so a pace below it costs score at every step it acts.
        pace_cone: half-angle of the cone the clearance is taken in, degrees.
        pace_turn: ``scale``: the turn rate is scaled with ``v`` (the arc is kept); ``keep``: it is kept when the
            pace slows ``v`` (the arc tightens, as the released submission does).
        adapt: measure the robot's latency, lags and turn gain while it drives
            (:class:`lics.runtime.lag_estimate.LagEstimator`) and let the prediction and the governor use them
            in place of the profile's (which stand until the first fit).

    The pace's defaults (0.3 s + 1.5 x the response, 0.3 m, floor 0.3, 40°, scale) were chosen on the validation
    worlds (every fifth world of the train split, one trial) under ``ideal``, ``stress``, ``gazebo`` and the
    envelope latency 0.1 s with tau 0.25 s: keeping the arc beat keeping the turn rate (100 / 100 % against
    92 / 94 % in the envelope at 1.6 / 1.8 m/s with a clearance-proportional cap); a headway with a standoff kept
    the score at 1.2 m/s; with the response measured, a headway that grows with it (0.35 s under ``gazebo``,
    0.83 s in the envelope) kept every validation cell at 98-100 % and raised the score at 1.2 m/s under
    ``gazebo`` from 0.475 (a fixed 0.85 s) to 0.495 (``models/results/dynamics/motion_ab_adapt_2026-12-25.json``).
    """

    name = "motion"
    recovering = False

    def __init__(self, model: Optional[MotionModel] = None, predict_goal: bool = True, govern: bool = True,
                 pace: float = 0.3, pace_standoff: float = 0.3, pace_floor: float = 0.3, pace_min: float = 0.0,
                 pace_cone: float = 40.0,
                 pace_turn: str = "scale", adapt: bool = True, pace_lag: float = 1.5) -> None:
        self.model = model or MotionModel()
        self.adapt = bool(adapt)
        self.estimator = None
        if self.adapt:
            from lics.runtime.lag_estimate import LagEstimator

            m = self.model
            self.estimator = LagEstimator(m.prior, m.acc_v, m.acc_w, window=max(4, int(round(1.0 / m.control_period))))
        self.predict_goal = bool(predict_goal)
        self.govern = bool(govern)
        self.pace = max(0.0, float(pace))
        self.pace_lag = max(0.0, float(pace_lag))
        self.pace_standoff = max(0.0, float(pace_standoff))
        self.pace_floor = min(1.0, max(0.0, float(pace_floor)))
        self.pace_min = max(0.0, float(pace_min))
        self.pace_cos = math.cos(math.radians(min(180.0, max(0.0, float(pace_cone)))))
        if pace_turn not in ("keep", "scale"):
            raise ValueError("pace_turn=%r: use keep or scale" % (pace_turn,))
        self.pace_turn = pace_turn
        self.paced = 0
        self._pred: Optional[Tuple[Pose2D, float, float]] = None

    def reset(self) -> None:
        self.model.reset()
        if self.estimator is not None:
            self.estimator.reset()
        self.paced = 0
        self._pred = None

    def _latency(self, obs: Observation) -> Optional[float]:
        if self.estimator is not None and self.estimator.estimate.windows > 0:
            return None  # measured: the model's latency is the estimate
        lat = obs.extras.get("actuation_latency") if obs.extras else None
        return float(lat) if isinstance(lat, (int, float)) and math.isfinite(lat) and lat >= 0 else None

    def plan(self, obs: Observation, plan: Any, ctx: Any) -> Any:
        if not math.isfinite(float(obs.stamp)):
            self._pred = None
            return plan
        if self.estimator is not None and obs.velocity is not None:
            est = self.estimator.observe(float(obs.stamp), float(obs.velocity.v), float(obs.velocity.w),
                                         self.model.sent)
            if est is not None:
                self.model.set_lags(est.latency, est.tau_v, est.tau_w, est.w_gain)
        self._pred = self.model.predict(obs, self._latency(obs))
        if self.predict_goal:
            ctx.pose = obs.pose.compose(self._pred[1])
        return plan

    def clearance(self, pts: np.ndarray) -> float:
        """The nearest point within the pace cone, m (inf: none)."""
        if pts.shape[0] == 0:
            return math.inf
        return float(cone_clearance(pts, self.pace_cos))

    def command(self, obs: Observation, action: Action, ctx: Any) -> Action:
        if self._pred is None:
            return action
        out = action
        if action.v > 0.0 and (self.govern or self.pace > 0.0):
            pts = obs.scan.points_base(self.model.max_range)
            if self.pace > 0.0 and ctx.max_v > 0.0:
                d = self.clearance(pts) - self.pace_standoff
                dyn = self.model.dynamics
                headway = self.pace + self.pace_lag * (dyn.latency + dyn.tau_v)
                cap = min(ctx.max_v, max(self.pace_floor * ctx.max_v, self.pace_min, d / headway))
                if out.v > cap:
                    k = cap / out.v
                    out = Action(cap, out.w * k if self.pace_turn == "scale" else out.w)
                    self.paced += 1
            if self.govern:
                start, _, pv, pw = self._pred
                k, _ = self.model.governed(pts, out, start, pv, pw)
                if k < 1.0:
                    out = Action(out.v * k, out.w * k)
                    self.model.limited += 1
        self.model.record(float(obs.stamp), out)
        return out
