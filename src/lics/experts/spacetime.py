"""A space-time sampling planner for moving obstacles (policy ``st``).

Every control step:

1. **Perception.** :class:`lics.runtime.tracker.ObstacleTracker` takes in the scan. The returns of moving tracks
   are taken out of the scan; the rest are the *static* returns (base_link, within reach of the horizon).
2. **Samples.** ``v_samples × w_samples`` constant commands ``(v, ω)``, ``v`` from ``min_v`` (backing off) to the
   trial's ``max_v``, ``ω`` over ``±max_w``, plus a stop.
3. **Rollouts through the robot's response.** Each command is rolled out for ``horizon`` s in steps of ``dt``:
   the robot keeps its measured velocity through the actuation ``latency`` (plus the scan's age), then each
   velocity follows its command with the time constants ``tau_v``, ``tau_w``, bounded by the accelerations
   ``acc_v``, ``acc_w``; the executed turn rate is ``w_gain`` times the command (the defaults are the ``gazebo``
   profile of :mod:`lics.sim.dynamics`).
4. **Space-time check.** At every rollout step the footprint (``robot_length × robot_width``) is checked against
   the static returns (hit: closer than ``static_margin``) and against every moving track's circle *at that
   step's time*, its centre predicted with constant velocity: a contact with the circle itself (or a static hit)
   ends the rollout, and a contact with the circle inflated by ``moving_margin + moving_margin_rate · t`` (the
   prediction grows less certain) costs ``inflated_weight · (0.1 + (horizon − t) / horizon)``, ``t`` the first
   such contact's time.
5. **Score.** Among the rollouts without contact over the whole horizon the cheapest wins:
   ``−progress_weight · progress + clearance terms + heading_weight · (1 − cos heading error) + turn and
   reversing costs``, with ``progress`` the reduction of the distance to the plan's point ``target`` m ahead
   (the local goal), and the clearance terms growing as the smallest static / moving clearance over the rollout
   falls below ``static_clear`` / ``moving_clear``, plus the inflated contact's cost. With no rollout free of
   contact (an obstacle bearing down on the robot from every side within the horizon), the one with the latest
   contact wins: the robot backs off, turns away or sidesteps rather than stands.

Rollouts are a numba kernel (a pure-Python fallback runs without numba). Bad input never raises: no plan or a
non-finite pose stops the robot.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, fields
from typing import Any, Dict, Optional

import numpy as np

from lics.geometry import local_goal
from lics.logutil import ThrottledLogger
from lics.runtime.jit import kernel
from lics.runtime.tracker import ObstacleTracker, TrackerConfig
from lics.types import STOP, Action, Observation

__all__ = ["SpaceTimeConfig", "SpaceTimeError", "SpaceTimePlanner", "make_spacetime"]

LOG = logging.getLogger(__name__)


class SpaceTimeError(ValueError):
    """Invalid space-time planner configuration."""


@dataclass(frozen=True)
class SpaceTimeConfig:
    """Parameters of :class:`SpaceTimePlanner` (SI units).

    Attributes:
        max_v: forward speed limit, m/s (the trial's).
        min_v: fastest backing off, m/s (negative).
        max_w: turn-rate command limit, rad/s.
        v_samples, w_samples: samples of each.
        horizon: rollout length, s.
        dt: rollout step, s.
        latency: the command's delay (actuation plus the scan's age), s.
        tau_v, tau_w: the velocities' time constants, s.
        acc_v, acc_w: acceleration limits, m/s², rad/s².
        w_gain: executed / commanded turn rate.
        robot_length, robot_width: the footprint around the axle midpoint, m.
        static_margin: a static return closer than this to the footprint is a collision, m.
        moving_margin: a moving track's circle is inflated by this, m ...
        moving_margin_rate: ... plus this per second of prediction, m/s.
        inflated_weight: the cost of a contact with an inflated circle (see the module docstring).
        reach_margin: static returns farther than ``max_v · horizon`` plus this are not checked, m.
        track_range: moving tracks farther than this are ignored, m.
        target: the local goal's distance along the plan, m.
        progress_weight: weight of the progress toward the local goal, per m.
        static_clear, static_weight: static clearance below ``static_clear`` (m) costs ``static_weight`` per m.
        moving_clear, moving_weight: the same for the moving tracks' circles.
        heading_weight: weight of ``1 − cos`` of the heading error toward the local goal at the rollout's end.
        turn_weight: weight of ``|ω|`` (rad/s).
        reverse_weight: cost of a backing-off command, per m/s.
    """

    max_v: float = 1.5
    min_v: float = -0.6
    max_w: float = 1.57
    v_samples: int = 13
    w_samples: int = 21
    horizon: float = 2.0
    dt: float = 0.1
    latency: float = 0.05
    tau_v: float = 0.03
    tau_w: float = 0.045
    acc_v: float = 4.9
    acc_w: float = 11.3
    w_gain: float = 1.5
    robot_length: float = 0.508
    robot_width: float = 0.430
    static_margin: float = 0.05
    moving_margin: float = 0.1
    moving_margin_rate: float = 0.15
    inflated_weight: float = 3.0
    reach_margin: float = 1.0
    track_range: float = 8.0
    target: float = 4.0
    progress_weight: float = 1.5
    static_clear: float = 0.3
    static_weight: float = 2.0
    moving_clear: float = 0.8
    moving_weight: float = 1.5
    heading_weight: float = 0.3
    turn_weight: float = 0.02
    reverse_weight: float = 0.5

    def check(self) -> SpaceTimeConfig:
        """Raises :class:`SpaceTimeError` naming the first value out of range; returns ``self``."""
        for name in ("max_v", "max_w", "horizon", "dt", "acc_v", "acc_w", "w_gain", "robot_length", "robot_width",
                     "track_range", "target"):
            if not getattr(self, name) > 0:
                raise SpaceTimeError("%s=%r must be positive" % (name, getattr(self, name)))
        if self.min_v > 0:
            raise SpaceTimeError("min_v=%r must be <= 0" % (self.min_v,))
        if self.v_samples < 2 or self.w_samples < 1:
            raise SpaceTimeError("need v_samples >= 2 and w_samples >= 1")
        if self.dt > self.horizon or self.horizon / self.dt > 200:
            raise SpaceTimeError("horizon / dt = %r / %r must be 1..200 steps" % (self.horizon, self.dt))
        for name in ("latency", "tau_v", "tau_w", "static_margin", "moving_margin", "moving_margin_rate",
                     "reach_margin", "inflated_weight", "static_clear", "static_weight", "moving_clear",
                     "moving_weight",
                     "heading_weight", "turn_weight", "reverse_weight", "progress_weight"):
            if getattr(self, name) < 0:
                raise SpaceTimeError("%s=%r must be >= 0" % (name, getattr(self, name)))
        return self


def _box_distance_py(dx, dy, c, s, hl, hw):
    """Distance from the point ``(dx, dy)`` (relative to the footprint's centre, world axes) to the footprint of
    half sizes ``hl``, ``hw`` with heading cosine / sine ``c``, ``s``; 0 inside."""
    lx = abs(c * dx + s * dy) - hl
    ly = abs(-s * dx + c * dy) - hw
    if lx < 0.0:
        lx = 0.0
    if ly < 0.0:
        ly = 0.0
    return math.sqrt(lx * lx + ly * ly)


_box_distance = kernel(_box_distance_py)


def _rollout_kernel(vc, wc, v0, w0, lat, steps, dt, tau_v, tau_w, acc_v, acc_w, w_gain, px, py, hl, hw,
                    s_margin, tx, ty, tvx, tvy, tr, t_age, m_margin, m_rate, out):  # pragma: no cover - compiled
    """Rolls out every command ``(vc[i], wc[i])`` from the origin of base_link (the robot now).

    Static returns ``(px, py)`` and tracks (centre ``tx, ty`` ``t_age`` s ago, velocity ``tvx, tvy``, radius
    ``tr``) in base_link. ``out[i]``: time of the first collision (inf: none), smallest static clearance,
    smallest moving clearance (circle surface to footprint), end ``x, y, yaw``, time of the first contact with a
    track's circle without its inflation (inf: none; the rollout stops there).
    """
    n = vc.shape[0]
    n_pts = px.shape[0]
    n_tr = tx.shape[0]
    kv = 1.0 if tau_v <= 0 else min(1.0, dt / tau_v)
    kw = 1.0 if tau_w <= 0 else min(1.0, dt / tau_w)
    for i in range(n):
        x = 0.0
        y = 0.0
        th = 0.0
        v = v0
        w = w0
        hit = np.inf
        hard = np.inf
        cs = np.inf
        cd = np.inf
        target_w = wc[i] * w_gain
        for k in range(1, steps + 1):
            t = k * dt
            if t > lat:
                dv = (vc[i] - v) * kv
                dv = max(-acc_v * dt, min(acc_v * dt, dv))
                v += dv
                dw = (target_w - w) * kw
                dw = max(-acc_w * dt, min(acc_w * dt, dw))
                w += dw
            # exact arc over the step
            if abs(w) < 1e-6:
                x += v * dt * math.cos(th)
                y += v * dt * math.sin(th)
            else:
                x += v / w * (math.sin(th + w * dt) - math.sin(th))
                y -= v / w * (math.cos(th + w * dt) - math.cos(th))
            th += w * dt
            c = math.cos(th)
            s = math.sin(th)
            for m in range(n_pts):
                d = _box_distance(px[m] - x, py[m] - y, c, s, hl, hw)
                if d < cs:
                    cs = d
                if d <= s_margin:
                    if hit == np.inf:
                        hit = t
                    hard = t
            for j in range(n_tr):
                ox = tx[j] + tvx[j] * (t + t_age)
                oy = ty[j] + tvy[j] * (t + t_age)
                d = _box_distance(ox - x, oy - y, c, s, hl, hw) - tr[j]
                if d < cd:
                    cd = d
                if d <= m_margin + m_rate * t and hit == np.inf:
                    hit = t
                if d <= 0.0:
                    hard = t
            if hard < np.inf:
                break
        out[i, 0] = hit
        out[i, 1] = cs
        out[i, 2] = cd
        out[i, 3] = x
        out[i, 4] = y
        out[i, 5] = th
        out[i, 6] = hard


_rollout = kernel(_rollout_kernel)


class SpaceTimePlanner:
    """The ``st`` :class:`~lics.policies.Policy`; see the module docstring.

    Args:
        config: the planner's parameters.
        tracker: the obstacle tracker to read (a chain shares one with its switch); a new one by default. The
            planner feeds it every scan it is given; a tracker ignores a scan it has already seen.

    Attributes:
        debug: the last step's decision: ``mode`` (``free``: a rollout free for the whole horizon; ``close``: free
            of contact, but not of the inflated circles; ``evade``: none, the latest contact taken; ``stop``),
            ``moving`` tracks near, the command's time to contact ``ttc``.
    """

    name = "st"

    def __init__(self, config: Optional[SpaceTimeConfig] = None, tracker: Optional[ObstacleTracker] = None) -> None:
        self.config = (config or SpaceTimeConfig()).check()
        self.tracker = tracker if tracker is not None else ObstacleTracker()
        self._own_tracker = tracker is None
        cfg = self.config
        v = np.linspace(cfg.min_v, cfg.max_v, cfg.v_samples)
        w = np.linspace(-cfg.max_w, cfg.max_w, cfg.w_samples) if cfg.w_samples > 1 else np.zeros(1)
        vv, ww = np.meshgrid(v, w, indexing="ij")
        self._vc = np.ascontiguousarray(np.append(vv.ravel(), 0.0))
        self._wc = np.ascontiguousarray(np.append(ww.ravel(), 0.0))
        self._out = np.zeros((self._vc.shape[0], 7))
        self._log = ThrottledLogger(LOG)
        self.debug: Dict[str, Any] = {}

    def reset(self) -> None:
        if self._own_tracker:
            self.tracker.reset()
        self.debug = {}

    def act(self, obs: Observation) -> Action:
        cfg = self.config
        pose = obs.pose
        if not all(math.isfinite(q) for q in (pose.x, pose.y, pose.yaw)):
            self._log.warn("pose", "pose is not finite; stopping")
            return self._stop("bad-pose")
        goal = local_goal(obs.plan, pose, cfg.target)
        if not goal.valid:
            self._log.warn("plan", "no usable plan; stopping")
            return self._stop("no-plan")
        seen_from = self.tracker.update_from(obs)
        mask = self.tracker.moving_mask()
        pts = self._static_points(obs, mask)
        if seen_from != pose and pts.shape[0]:  # the scan is older than the pose: into base_link of now
            pts = pose.to_local(seen_from.to_parent(pts))
        tracks = [t for t in self.tracker.tracks(moving_only=True)
                  if math.hypot(t.x - pose.x, t.y - pose.y) <= cfg.track_range]
        if tracks:
            arr = np.array([[t.x, t.y, t.vx, t.vy, t.radius] for t in tracks], dtype=np.float64)
            centres = pose.to_local(arr[:, :2])
            c, s = math.cos(pose.yaw), math.sin(pose.yaw)
            vel = np.stack([c * arr[:, 2] + s * arr[:, 3], -s * arr[:, 2] + c * arr[:, 3]], axis=1)
            radii = arr[:, 4]
        else:
            centres = vel = np.zeros((0, 2))
            radii = np.zeros(0)
        age = max(0.0, float(obs.stamp) - float(self.tracker.stamp)) if math.isfinite(self.tracker.stamp) else 0.0
        v0 = float(obs.velocity.v) if math.isfinite(obs.velocity.v) else 0.0
        w0 = float(obs.velocity.w) if math.isfinite(obs.velocity.w) else 0.0
        steps = int(round(cfg.horizon / cfg.dt))
        out = self._out
        _rollout(self._vc, self._wc, v0, w0, cfg.latency, steps, cfg.dt, cfg.tau_v, cfg.tau_w, cfg.acc_v, cfg.acc_w,
                 cfg.w_gain, np.ascontiguousarray(pts[:, 0]), np.ascontiguousarray(pts[:, 1]),
                 0.5 * cfg.robot_length, 0.5 * cfg.robot_width, cfg.static_margin,
                 np.ascontiguousarray(centres[:, 0]), np.ascontiguousarray(centres[:, 1]),
                 np.ascontiguousarray(vel[:, 0]), np.ascontiguousarray(vel[:, 1]), np.ascontiguousarray(radii),
                 age, cfg.moving_margin, cfg.moving_margin_rate, out)
        cost = self._cost(out, goal)
        hit = out[:, 0]
        inflated = np.where(np.isfinite(hit), (cfg.horizon - np.minimum(hit, cfg.horizon)) / cfg.horizon + 0.1, 0.0)
        cost = cost + cfg.inflated_weight * inflated
        free = ~np.isfinite(out[:, 6])
        if np.any(free):
            k = int(np.argmin(np.where(free, cost, np.inf)))
            mode = "free" if not np.isfinite(hit[k]) else "close"
        else:  # a contact ahead whatever the robot does: put it off as long as possible
            latest = float(np.max(out[:, 6]))
            near = out[:, 6] >= latest - 1e-9
            k = int(np.argmin(np.where(near, cost, np.inf)))
            mode = "evade"
        self.debug = {"mode": mode, "moving": len(tracks), "ttc": float(out[k, 6])}
        return Action(float(self._vc[k]), float(self._wc[k]))

    def _static_points(self, obs: Observation, moving: np.ndarray) -> np.ndarray:
        """Returns of ``obs.scan`` not on a moving track, in base_link, within the horizon's reach."""
        cfg = self.config
        spec = obs.scan.spec
        r = np.asarray(obs.scan.ranges, dtype=np.float64)
        reach = cfg.max_v * cfg.horizon + cfg.reach_margin + 0.5 * cfg.robot_length
        with np.errstate(invalid="ignore"):
            ok = np.isfinite(r) & (r >= spec.range_min) & (r <= min(reach, spec.range_max))
        if moving.shape[0] == r.shape[0]:
            ok &= ~moving
        ang = spec.angles()[ok] if r.shape[0] == spec.beams else np.zeros(0)
        if ang.shape[0] != int(ok.sum()):
            self._log.warn("beams", "scan has %d ranges, spec says %d; no static returns checked",
                           r.shape[0], spec.beams)
            return np.zeros((0, 2))
        pts = np.stack([r[ok] * np.cos(ang), r[ok] * np.sin(ang)], axis=1)
        return spec.mount.to_parent(pts)

    def _cost(self, out: np.ndarray, goal: Any) -> np.ndarray:
        cfg = self.config
        gx, gy = goal.x, goal.y
        ex, ey, eth = out[:, 3], out[:, 4], out[:, 5]
        progress = math.hypot(gx, gy) - np.hypot(gx - ex, gy - ey)
        heading = np.arctan2(gy - ey, gx - ex)
        near_goal = np.hypot(gx - ex, gy - ey) < 0.3
        head_err = np.where(near_goal, 0.0, 1.0 - np.cos(heading - eth))
        cs = np.minimum(out[:, 1], 10.0)
        cd = np.minimum(out[:, 2], 10.0)
        cost = (-cfg.progress_weight * progress
                + cfg.static_weight * np.maximum(0.0, cfg.static_clear - cs)
                + cfg.moving_weight * np.maximum(0.0, cfg.moving_clear - cd)
                + cfg.heading_weight * head_err
                + cfg.turn_weight * np.abs(self._wc)
                + cfg.reverse_weight * np.maximum(0.0, -self._vc))
        return cost

    def _stop(self, why: str) -> Action:
        self.debug = {"mode": "stop", "why": why}
        return STOP


def make_spacetime(max_v: float = 1.5, max_w: float = 1.57, tracker: Optional[ObstacleTracker] = None,
                   **options: Any) -> SpaceTimePlanner:
    """Builds the space-time planner for a trial's limits.

    Args:
        max_v, max_w: the trial's speed limits (m/s, rad/s).
        tracker: a shared :class:`~lics.runtime.tracker.ObstacleTracker` (default: its own).
        **options: :class:`SpaceTimeConfig` fields, or ``tracker_KEY`` for a :class:`TrackerConfig` field.
    """
    names = {f.name for f in fields(SpaceTimeConfig)}
    tnames = {f.name for f in fields(TrackerConfig)}
    mine = {k: v for k, v in options.items() if k in names}
    tr_opts = {k[len("tracker_"):]: v for k, v in options.items() if k.startswith("tracker_")}
    unknown = set(options) - set(mine) - {"tracker_" + k for k in tr_opts}
    unknown |= {"tracker_" + k for k in set(tr_opts) - tnames}
    if unknown:
        raise SpaceTimeError("unknown option(s) %s; known: %s and tracker_<%s>"
                             % (", ".join(sorted(unknown)), ", ".join(sorted(names)), "|".join(sorted(tnames))))
    mine = {k: type(getattr(SpaceTimeConfig, k))(v) for k, v in mine.items()}
    mine.update({"max_v": float(max_v), "max_w": float(max_w)})
    if tracker is None and tr_opts:
        tracker = ObstacleTracker(TrackerConfig(**{k: type(getattr(TrackerConfig, k))(v) for k, v in tr_opts.items()}))
    return SpaceTimePlanner(SpaceTimeConfig(**mine), tracker)
