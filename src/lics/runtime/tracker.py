"""A tracker of moving obstacles from successive laser scans (numpy only).

Every scan:

1. **Segmentation.** The returns (in ``odom``, from the scan and the robot's pose) are cut into clusters where
   two neighbouring beams' points lie farther apart than ``gap + gap_per_m · range`` (or a beam without a return
   lies between them).
2. **Compact, free-standing clusters only.** A cluster longer than ``max_extent`` (1.3 m between its farthest
   points) is static structure (a wall, a row of posts): it is never tracked. Nor is a cluster whose neighbouring
   beam on either side sees a return nearer than ``standoff`` behind the cluster's end: the cluster then continues
   a surface that comes toward the robot (a wall seen at a grazing angle, cut by the gap rule into pieces that
   slide along it as the robot drives) or is partly hidden behind something nearer. Clusters of fewer than
   ``min_points`` returns are ignored (noise).
3. **Centre.** A cylinder seen from one side shows an arc: the centroid of the arc's points lies in front of the
   centre, toward the sensor. With the radius ``r`` and the half-angle ``α`` of the visible arc
   (``sin α = chord / 2r``, at most 90°), the centroid of a uniformly sampled arc sits ``r · sin α / α`` in front
   of the centre, so the centre is the centroid pushed back by that along the view ray. The radius is the
   ``radius`` of the configuration (0.5 m, the DynaBARN cylinders) unless the arc is wider (half its chord, at
   most ``max_radius``); a track keeps the largest radius it has seen (occlusion only ever shortens an arc).
4. **Association.** Gated nearest neighbour: every track is predicted to the scan's time, the (track, cluster)
   pairs are taken in order of distance, each at most once, within ``gate + gate_speed · dt`` of the prediction.
   A cluster left over starts a track.
5. **Filter.** A constant-velocity Kalman filter per track (state ``x, y, vx, vy``; white-acceleration process
   noise ``accel_noise``; measurement noise ``meas_noise``). A track not seen for ``max_missed`` s is dropped; a
   moving one is kept, predicted, for up to ``max_coast`` s while its predicted place is out of the laser's view
   (behind the robot, beyond ``max_range``) or hidden behind a nearer return, and dropped as soon as the beams
   pass through its predicted place.
6. **Free space, before and now.** The tracker keeps the last second of scans. Each return of a cluster is
   looked up in the scan of about ``history`` s before (the one nearest that age, at least half of it old): when
   the beam toward the return's place, and its two neighbours, reached at least ``free_margin`` beyond it, that
   place was free then, and something has moved into it (an obstacle coming toward the robot or across its
   view). The other way round, the earlier scan's returns within ``radius + 0.5`` m of the cluster's centre are
   looked up in this scan: where the beams now pass them by ``free_margin``, something has moved out of the way
   (an obstacle moving away). A track keeps the running mean (factor ``motion_decay``) of the larger of the two
   fractions. This is what keeps static structure quiet while the robot drives: the part of a wall or a blob in
   view changes with the robot's motion, and so does the centre of its cluster, but a newly seen face of a
   static blob lies where no ray has passed before (it was hidden), an old face where the rays ended before and
   still end.
7. **Moving.** A track is ``moving`` once it has been seen in ``confirm`` scans over at least ``confirm_time`` s,
   its filtered speed exceeds ``moving_speed``, it has moved ``moving_displacement`` from where it was first
   seen and its free-space fraction is at least ``motion_fraction``. Once moving, a track stays moving while its
   speed is above half the threshold and its free-space fraction above half its threshold.

:meth:`ObstacleTracker.tracks` returns ``(x, y, vx, vy, radius, moving)`` per track in ``odom``;
:meth:`ObstacleTracker.predict` their centres at another time; :meth:`ObstacleTracker.moving_mask` which returns
of the last scan belong to moving tracks (a planner treats the others as static).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from typing import Any, Deque, List, NamedTuple, Optional, Tuple

import numpy as np

from lics.types import Observation, Pose2D, Scan

__all__ = ["ObstacleTracker", "Track", "TrackerConfig", "TrackerError", "scan_pose", "segment_scan"]


class TrackerError(ValueError):
    """Inconsistent tracker configuration."""


@dataclass(frozen=True)
class TrackerConfig:
    """Parameters of :class:`ObstacleTracker` (metres, seconds).

    Attributes:
        max_range: returns farther than this are not tracked, m.
        gap: a cluster ends where neighbouring returns are farther apart than ``gap + gap_per_m · range``, m.
        gap_per_m: the gap's growth with range (the beams' spread), m per m.
        min_points: smallest cluster tracked (returns).
        max_extent: longest cluster tracked (its farthest two points), m: longer ones are static structure.
        standoff: a cluster is free-standing when the returns just beside it lie at least this much farther, m.
        radius: the radius assumed for a cylinder whose arc is narrower than its diameter, m.
        max_radius: largest radius estimated from an arc, m.
        gate: association gate around a track's prediction, m.
        gate_speed: the gate's growth per second since the track was last seen, m/s.
        accel_noise: the filter's white-acceleration standard deviation, m/s².
        meas_noise: standard deviation of a centre measurement, m.
        init_speed_sigma: standard deviation of a new track's velocity, m/s.
        max_missed: a track unseen for this long is dropped, s.
        max_coast: how long a moving track out of view or hidden is kept, s.
        confirm: scans a track needs before it can be moving.
        confirm_time: age a track needs before it can be moving, s.
        moving_speed: speed above which a confirmed track is moving, m/s.
        moving_displacement: distance from its first centre a track must have travelled to become moving, m.
        history: the age of the earlier scan the free-space test looks into, s.
        free_margin: a return's place was free when the earlier beams reached this much beyond it, m.
        motion_fraction: a track with this running fraction of returns on formerly free places has moved.
        motion_decay: the weight of the old value in that running mean.
    """

    max_range: float = 9.0
    gap: float = 0.25
    gap_per_m: float = 0.03
    min_points: int = 3
    max_extent: float = 1.3
    standoff: float = 0.3
    radius: float = 0.5
    max_radius: float = 0.65
    gate: float = 0.7
    gate_speed: float = 2.5
    accel_noise: float = 3.0
    meas_noise: float = 0.08
    init_speed_sigma: float = 1.5
    max_missed: float = 0.4
    max_coast: float = 1.5
    confirm: int = 5
    confirm_time: float = 0.2
    moving_speed: float = 0.3
    moving_displacement: float = 0.35
    history: float = 0.5
    free_margin: float = 0.2
    motion_fraction: float = 0.15
    motion_decay: float = 0.7

    def check(self) -> TrackerConfig:
        """Raises :class:`TrackerError` naming the first value out of range; returns ``self``."""
        for name in ("max_range", "gap", "max_extent", "radius", "max_radius", "gate", "accel_noise",
                     "meas_noise", "init_speed_sigma", "max_missed", "moving_speed"):
            if not getattr(self, name) > 0:
                raise TrackerError("%s=%r must be positive" % (name, getattr(self, name)))
        if not (0 < self.history <= 1.0 and self.free_margin > 0):
            raise TrackerError("history=%r must be in (0, 1] s and free_margin=%r positive"
                               % (self.history, self.free_margin))
        if not (0 <= self.motion_fraction <= 1 and 0 <= self.motion_decay < 1):
            raise TrackerError("motion_fraction must be in [0, 1], motion_decay in [0, 1)")
        if self.min_points < 1 or self.confirm < 1:
            raise TrackerError("min_points (%r) and confirm (%r) must be >= 1" % (self.min_points, self.confirm))
        if self.gap_per_m < 0 or self.gate_speed < 0 or self.confirm_time < 0 or self.moving_displacement < 0:
            raise TrackerError("gap_per_m, gate_speed, confirm_time and moving_displacement must be >= 0")
        return self


class Track(NamedTuple):
    """One tracked obstacle, ``odom`` frame."""

    x: float  # m
    y: float  # m
    vx: float  # m/s
    vy: float  # m/s
    radius: float  # m
    moving: bool


def segment_scan(ranges: np.ndarray, angles: np.ndarray, valid: np.ndarray, gap: float,
                 gap_per_m: float) -> List[Tuple[int, int]]:
    """Splits a scan into runs of neighbouring beams with returns.

    Args:
        ranges: ``(H,)`` m; angles: ``(H,)`` rad (sensor frame); valid: ``(H,)`` bool (a return).
        gap, gap_per_m: the largest distance between neighbouring returns of one cluster, ``gap + gap_per_m · r``.

    Returns:
        ``[(first, last + 1), ...]`` beam index ranges, one per cluster.
    """
    idx = np.flatnonzero(valid)
    if idx.size == 0:
        return []
    r = ranges[idx]
    x = r * np.cos(angles[idx])
    y = r * np.sin(angles[idx])
    step = np.hypot(np.diff(x), np.diff(y))
    limit = gap + gap_per_m * np.minimum(r[1:], r[:-1])
    cut = (np.diff(idx) > 1) | (step > limit)
    starts = np.concatenate([[0], np.flatnonzero(cut) + 1])
    ends = np.concatenate([starts[1:], [idx.size]])
    return [(int(idx[a]), int(idx[b - 1]) + 1) for a, b in zip(starts, ends)]


class _KalmanTrack:
    """A constant-velocity Kalman filter on one obstacle's centre."""

    def __init__(self, tid: int, z: np.ndarray, stamp: float, radius: float, cfg: TrackerConfig) -> None:
        self.id = tid
        self.x = np.array([z[0], z[1], 0.0, 0.0])
        s2 = cfg.init_speed_sigma ** 2
        m2 = cfg.meas_noise ** 2
        self.P = np.diag([m2, m2, s2, s2])
        self.stamp = stamp  # time of the state
        self.first = (float(z[0]), float(z[1]), stamp)
        self.last_seen = stamp
        self.hits = 1
        self.radius = radius
        self.moving = False
        self.points: Tuple[int, int] = (0, 0)  # beam range of the last cluster, when seen in the last scan
        self.motion = 0.0  # running mean of the fraction of its returns on formerly free places

    def predicted(self, t: float) -> np.ndarray:
        dt = t - self.stamp
        return self.x[:2] + self.x[2:] * dt

    def predict_to(self, t: float, q: float) -> None:
        dt = t - self.stamp
        if dt <= 0:
            return
        F = np.eye(4)
        F[0, 2] = F[1, 3] = dt
        g = np.array([0.5 * dt * dt, dt])
        Q1 = q * q * np.outer(g, g)
        Q = np.zeros((4, 4))
        Q[np.ix_([0, 2], [0, 2])] = Q1
        Q[np.ix_([1, 3], [1, 3])] = Q1
        self.x = F @ self.x
        self.P = F @ self.P @ F.T + Q
        self.stamp = t

    def correct(self, z: np.ndarray, r: float) -> None:
        S = self.P[:2, :2] + np.eye(2) * (r * r)
        K = self.P[:, :2] @ np.linalg.inv(S)
        self.x = self.x + K @ (z - self.x[:2])
        self.P = (np.eye(4) - K[:, :2] @ np.eye(2, 4)) @ self.P

    @property
    def speed(self) -> float:
        return float(math.hypot(self.x[2], self.x[3]))


def scan_pose(obs: Observation) -> Pose2D:
    """Where base_link was when ``obs.scan`` was taken: ``obs.pose`` moved back along the measured velocity over
    the scan's age ``obs.stamp - obs.scan.stamp`` (0 to 0.5 s; the pose itself otherwise)."""
    pose = obs.pose
    age = float(obs.stamp) - float(obs.scan.stamp)
    v, w = float(obs.velocity.v), float(obs.velocity.w)
    if not (0.0 < age <= 0.5 and math.isfinite(v) and math.isfinite(w)):
        return pose
    yaw = pose.yaw - w * age
    mid = pose.yaw - 0.5 * w * age
    return Pose2D(pose.x - v * age * math.cos(mid), pose.y - v * age * math.sin(mid), yaw)


class ObstacleTracker:
    """Tracks compact obstacles from scans; see the module docstring.

    Attributes:
        stamp: time of the last scan taken in, s (``-inf`` before the first).
    """

    def __init__(self, config: Optional[TrackerConfig] = None) -> None:
        self.config = (config or TrackerConfig()).check()
        self._tracks: List[_KalmanTrack] = []
        self._next_id = 0
        self.stamp = -math.inf
        self._beams = 0
        self._moving_mask = np.zeros(0, dtype=bool)
        # (stamp, sensor pose, beam reach (H,), returns in odom (n, 2))
        self._history: Deque[Tuple[float, Pose2D, np.ndarray, np.ndarray]] = deque()

    def reset(self) -> None:
        self._tracks = []
        self._next_id = 0
        self.stamp = -math.inf
        self._moving_mask = np.zeros(0, dtype=bool)
        self._history.clear()

    def _earlier(self, t: float) -> Optional[Tuple[float, Pose2D, np.ndarray, np.ndarray]]:
        """The kept scan nearest ``history`` s before ``t`` and at least half of that old."""
        want = t - self.config.history
        best = None
        for item in self._history:
            if t - item[0] < 0.5 * self.config.history:
                continue
            if best is None or abs(item[0] - want) < abs(best[0] - want):
                best = item
        return best

    def _passed(self, pts: np.ndarray, sensor: Pose2D, ranges: np.ndarray, spec: Any) -> np.ndarray:
        """``(n,)`` bool: the odom points ``(n, 2)`` whose place the beams of a scan taken from ``sensor`` with
        reach ``ranges`` (the nearest beam and its two neighbours) passed by ``free_margin`` or more."""
        local = sensor.to_local(pts)
        dist = np.hypot(local[:, 0], local[:, 1])
        k = np.rint((np.arctan2(local[:, 1], local[:, 0]) - spec.angle_min) / spec.angle_increment).astype(np.int64)
        n = ranges.shape[0]
        inside = (k >= 1) & (k < n - 1)
        k = np.clip(k, 1, n - 2)
        reach = np.minimum(np.minimum(ranges[k - 1], ranges[k]), ranges[k + 1])
        return inside & (reach >= dist + self.config.free_margin)

    # ------------------------------------------------------------------------------------------------ input
    def _clusters(self, scan: Scan, pose: Pose2D, t: float) -> Tuple[List[np.ndarray], List[float],
                                                                       List[Tuple[int, int]], List[float]]:
        """Compact clusters of ``scan``: their centres (odom), radii, beam ranges and persistent fractions; marks
        fractions of returns on places the earlier scan saw free."""
        cfg = self.config
        spec = scan.spec
        r = np.asarray(scan.ranges, dtype=np.float64)
        angles = spec.angles()
        if r.shape[0] != angles.shape[0]:
            return [], [], [], []
        with np.errstate(invalid="ignore"):
            valid = np.isfinite(r) & (r >= spec.range_min) & (r <= min(spec.range_max, cfg.max_range))
        sensor = pose.compose(spec.mount)
        rv = np.where(valid, r, 0.0)
        world = sensor.to_parent(np.stack([rv * np.cos(angles), rv * np.sin(angles)], axis=1))  # (H, 2) odom
        earlier = self._earlier(t)
        old_pts = earlier[3] if earlier is not None else np.zeros((0, 2))
        # no return = far: an earlier beam without a return passed by everything
        reach = np.where(np.isfinite(r) & (r >= spec.range_min), np.minimum(r, spec.range_max), spec.range_max)
        reach = np.where(np.isnan(r), 0.0, reach)
        centres, radii, spans, free = [], [], [], []
        for a, b in segment_scan(r, angles, valid, cfg.gap, cfg.gap_per_m):
            sel = valid[a:b]
            if int(sel.sum()) < cfg.min_points:
                continue
            if not (self._behind(r, valid, a - 1, -1, r[a]) and self._behind(r, valid, b, 1, r[b - 1])):
                continue
            rr = r[a:b][sel]
            aa = angles[a:b][sel]
            px = rr * np.cos(aa)
            py = rr * np.sin(aa)
            ends = math.hypot(px[-1] - px[0], py[-1] - py[0])
            if ends > cfg.max_extent:
                continue
            # the farthest pair is at most the bounding box's diagonal: check that only when it could matter
            if math.hypot(np.ptp(px), np.ptp(py)) > cfg.max_extent:
                d = np.hypot(px[:, None] - px[None, :], py[:, None] - py[None, :])
                if float(d.max()) > cfg.max_extent:
                    continue
            chord = max(ends, 1e-6)
            radius = min(max(cfg.radius, 0.5 * chord), cfg.max_radius)
            alpha = math.asin(min(1.0, chord / (2.0 * radius)))
            back = radius * math.sin(alpha) / alpha if alpha > 1e-6 else radius
            cx, cy = float(px.mean()), float(py.mean())
            dist = math.hypot(cx, cy)
            if dist < 1e-6:
                continue
            cx += back * cx / dist
            cy += back * cy / dist
            centres.append(sensor.to_parent(np.array([[cx, cy]]))[0])
            radii.append(radius)
            spans.append((a, b))
            if earlier is None:
                free.append(0.0)
            else:
                into = float(np.mean(self._passed(world[a:b][sel], earlier[1], earlier[2], spec)))
                centre = centres[-1]
                near = old_pts[np.hypot(old_pts[:, 0] - centre[0], old_pts[:, 1] - centre[1]) <= radius + 0.5]
                out_of = float(np.mean(self._passed(near, sensor, reach, spec))) if near.shape[0] else 0.0
                free.append(max(into, out_of))
        self._history.append((t, sensor, reach, world[valid]))
        while self._history and t - self._history[0][0] > 2.0 * self.config.history + 1e-9:
            self._history.popleft()
        return centres, radii, spans, free

    def update_from(self, obs: Observation) -> Pose2D:
        """Takes in ``obs.scan`` seen from where the robot was at the scan's stamp (``obs.pose`` moved back along
        the measured velocity over the scan's age); returns that pose."""
        pose = scan_pose(obs)
        self.update(obs.scan, pose, float(obs.scan.stamp))
        return pose

    def _behind(self, r: np.ndarray, valid: np.ndarray, k: int, step: int, end: float) -> bool:
        """Whether the first return beside a cluster's end (from beam ``k`` outward, within 3 beams) lies at
        least ``standoff`` beyond the end's range ``end`` (no return there counts as far)."""
        for _ in range(3):
            if k < 0 or k >= r.shape[0]:
                return True
            if valid[k]:
                return bool(r[k] >= end + self.config.standoff)
            k += step
        return True

    def update(self, scan: Scan, pose: Pose2D, stamp: Optional[float] = None) -> None:
        """Takes in one scan seen from ``pose`` (odom) at ``stamp`` (default ``scan.stamp``); a scan not newer
        than the last one is ignored (several users may feed the same scan)."""
        t = float(scan.stamp if stamp is None else stamp)
        if not math.isfinite(t) or t <= self.stamp:
            return
        if not all(math.isfinite(v) for v in (pose.x, pose.y, pose.yaw)):
            return
        cfg = self.config
        self.stamp = t
        self._beams = int(np.asarray(scan.ranges).shape[0])
        centres, radii, spans, free = self._clusters(scan, pose, t)
        for tr in self._tracks:
            tr.points = (0, 0)
        pairs = []
        for i, tr in enumerate(self._tracks):
            pred = tr.predicted(t)
            gate = cfg.gate + cfg.gate_speed * max(0.0, t - tr.last_seen)
            for j, c in enumerate(centres):
                d = math.hypot(c[0] - pred[0], c[1] - pred[1])
                if d <= gate:
                    pairs.append((d, i, j))
        pairs.sort()
        used_t, used_c = set(), set()
        for _d, i, j in pairs:
            if i in used_t or j in used_c:
                continue
            used_t.add(i)
            used_c.add(j)
            tr = self._tracks[i]
            tr.predict_to(t, cfg.accel_noise)
            tr.correct(np.asarray(centres[j]), cfg.meas_noise)
            tr.last_seen = t
            tr.hits += 1
            tr.radius = max(tr.radius, radii[j])
            tr.points = spans[j]
            tr.motion = cfg.motion_decay * tr.motion + (1.0 - cfg.motion_decay) * free[j]
        for j, c in enumerate(centres):
            if j not in used_c:
                tr = _KalmanTrack(self._next_id, np.asarray(c), t, radii[j], cfg)
                tr.points = spans[j]
                tr.motion = free[j]
                self._next_id += 1
                self._tracks.append(tr)
        self._tracks = [tr for tr in self._tracks if t - tr.last_seen <= cfg.max_missed
                        or (tr.moving and t - tr.last_seen <= cfg.max_coast
                            and not self._seen_free(tr, t, scan, pose))]
        mask = np.zeros(self._beams, dtype=bool)
        for tr in self._tracks:
            self._classify(tr, t)
            if tr.moving and tr.points[1] > tr.points[0]:
                mask[tr.points[0]:tr.points[1]] = True
        self._moving_mask = mask

    def _seen_free(self, tr: _KalmanTrack, t: float, scan: Scan, pose: Pose2D) -> bool:
        """Whether this scan's beams pass through the track's predicted circle (it is not there)."""
        spec = scan.spec
        sensor = pose.compose(spec.mount)
        centre = sensor.to_local(tr.predicted(t)[None, :])[0]
        dist = math.hypot(centre[0], centre[1])
        if dist <= tr.radius or dist - tr.radius > self.config.max_range:
            return False
        k = int(round((math.atan2(centre[1], centre[0]) - spec.angle_min) / spec.angle_increment))
        r = np.asarray(scan.ranges)
        if k < 0 or k >= r.shape[0]:
            return False  # behind the robot: out of view
        if np.isnan(r[k]):
            return False  # no data: not seen
        reach = min(float(r[k]), spec.range_max)
        return bool(reach > dist + self.config.free_margin)

    def _classify(self, tr: _KalmanTrack, t: float) -> None:
        cfg = self.config
        speed = tr.speed
        if tr.moving:
            tr.moving = speed > 0.5 * cfg.moving_speed and tr.motion >= 0.5 * cfg.motion_fraction
            return
        if tr.motion < cfg.motion_fraction:
            return
        if tr.hits < cfg.confirm or t - tr.first[2] < cfg.confirm_time or speed <= cfg.moving_speed:
            return
        moved = math.hypot(tr.x[0] - tr.first[0], tr.x[1] - tr.first[1])
        tr.moving = moved >= cfg.moving_displacement

    # ------------------------------------------------------------------------------------------------ output
    def tracks(self, moving_only: bool = False) -> List[Track]:
        """The tracks at the last scan's time: ``(x, y, vx, vy, radius, moving)`` in odom."""
        out = []
        for tr in self._tracks:
            if moving_only and not tr.moving:
                continue
            x, y = tr.predicted(self.stamp)
            out.append(Track(float(x), float(y), float(tr.x[2]), float(tr.x[3]), float(tr.radius), bool(tr.moving)))
        return out

    def predict(self, t: float, moving_only: bool = True) -> np.ndarray:
        """Centres ``(k, 2)`` of the (moving) tracks at time ``t``, odom, constant velocity."""
        sel = [tr for tr in self._tracks if tr.moving or not moving_only]
        if not sel:
            return np.zeros((0, 2))
        return np.array([tr.predicted(t) for tr in sel], dtype=np.float64)

    def moving_mask(self) -> np.ndarray:
        """``(H,)`` bool: the beams of the last scan that hit a moving track."""
        return self._moving_mask.copy()
