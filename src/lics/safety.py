"""Reference safety check of LiCS (paper §II-C): vets a velocity command against the latest scan.

The robot is the rectangle ``l × h`` centred on base_link (x forward, y left), inflated by ``margin`` on every
side. A command ``(v, ω)`` held constant moves the robot along a straight line (ω = 0) or a circle about the
instantaneous centre of rotation ``(0, R)``, ``R = v / ω``:

- linear motion: only points with ``x·v > 0`` and ``|y| ≤ h/2`` (the corridor ahead, or behind when backing up)
  can be hit;
- radial motion: only points in the annulus ``R_i ≤ ‖p − (0, R)‖ ≤ R_o`` can be hit, with
  ``R_o = √((|R| + h/2)² + (l/2)²)`` (the outer corner) and ``R_i = |R| − h/2`` (the inner side, 0 when the
  centre of rotation lies inside the robot).

These regions of interest (ROI) are the paper's; inside them the exact time at which the rectangle first touches
each point (its *time to collision*) is computed in closed form: in the robot frame a point moves on a circle
about ``(0, R)`` (or on a line), and the first intersection of that circle with an edge of the rectangle is
where it enters the footprint. The region swept during the horizon ``Δt`` is exactly the set of points whose
time to collision is ≤ Δt, so "unsafe" means ``ttc < Δt``.

Decision, in order (:meth:`SafetyCheck.check`):

1. ``ttc ≥ Δt``: **pass** the command unchanged.
2. **steer**: the nearest turn rate ``ω' = ω ± k·steer_step`` (``k = 1 … steer_range / steer_step``, ``+``
   before ``−``) whose arc at the same ``v`` is free for Δt replaces ``ω`` (a learned policy aims at a gap a
   little off; slowing down on the blocked arc would creep toward the obstacle and stall in front of it).
3. ``stop_ttc ≤ ttc < Δt``: **scale down** ``(v, ω)`` by ``ttc / Δt`` (same arc, slower: the scaled command
   has a time to collision of exactly Δt, so the robot decelerates smoothly as it approaches).
4. the arc is blocked (``ttc < stop_ttc``):
   a. **rotate in place** with the commanded ω when ``|ω| ≥ rotate_min_w`` and that rotation is free for Δt;
   b. **back up** at ``backup_speed`` when the command drives forward, the nearest point ahead is closer than
      ``backup_clearance`` and backing up is free for Δt (the scan's blind rear sector is not checked);
   c. otherwise **stop**.

Scans (:func:`scan_returns`, :meth:`SafetyCheck.check_returns`): a beam tells one of three things
(:func:`lics.geometry.classify_ranges`): a return (an obstacle point), no return (``inf`` or beyond
``range_max``: free), or no data (NaN, zero, negative, below ``range_min``). A beam without data is never free:
its ray, sampled every ``INVALID_RAY_STEP`` from ``range_min`` out to the distance the command can reach within
the horizon, counts as obstacle points (the conservative stance of nav2's collision monitor), so only invalid beams
inside the region the command sweeps block it. A sensor that suddenly sees (almost) nothing — fewer valid returns
than ``min_valid_fraction`` of its beams, right after a scan with many: every beam ``inf`` (blind), zero (covered)
or NaN — is implausible for a robot among obstacles (:class:`BlindScanMonitor`): the command is stopped until the
returns come back.

The C++ header ``include/lics/safety_check.hpp`` implements the same functions; both are tested against the
shared vectors in ``test/safety_vectors.json`` (point cases and scan cases).
"""

from __future__ import annotations

import enum
import functools
import math
from dataclasses import dataclass
from typing import Optional, Tuple

import numpy as np

from lics.geometry import classify_ranges
from lics.types import Action, Pose2D, Scan, ScanSpec

__all__ = [
    "BlindScanMonitor",
    "INVALID_RAY_STEP",
    "SafetyCheck",
    "SafetyConfig",
    "SafetyDecision",
    "SafetyError",
    "ScanReturns",
    "Verdict",
    "collision_times",
    "invalid_ray_points",
    "roi_mask",
    "scan_returns",
    "time_to_collision",
]

# |ω| below this is linear motion (the centre of rotation is farther than v / 1e-6 m away).
LINEAR_W_EPS = 1e-6  # rad/s
# Spacing of the obstacle points put along the ray of a beam without data, m (kInvalidRayStep in C++).
INVALID_RAY_STEP = 0.05
_TWO_PI = 2.0 * math.pi


class SafetyError(ValueError):
    """Invalid safety configuration or inputs of the wrong shape."""


class Verdict(enum.IntEnum):
    """What the safety check did with a command (the same codes as ``lics::Verdict`` in C++)."""

    PASS = 0
    SCALED = 1
    ROTATE = 2
    BACK_UP = 3
    STOP = 4
    STEER = 5

    @property
    def label(self) -> str:
        """Lower-case name as written in the test vectors: ``pass``, ``scaled``, ``rotate``, ``back_up``, ``stop``,
        ``steer``."""
        return self.name.lower()


@dataclass(frozen=True)
class SafetyConfig:
    """Every parameter of the safety check (the nodelet reads the same names from its private namespace)."""

    length: float = 0.508  # l: footprint along x, centred on base_link, m
    width: float = 0.430  # h: footprint along y, m
    margin: float = 0.03  # added to every side of the footprint, m
    horizon: float = 0.5  # Δt: a command must be collision-free for this long, s
    stop_ttc: float = 0.15  # below this time to collision the commanded arc is blocked (no scaling), s
    rotate_min_w: float = 0.1  # recovery rotates in place only if the command turns at least this fast, rad/s
    backup_speed: float = 0.2  # recovery backing-up speed, m/s (0 disables backing up)
    backup_clearance: float = 0.05  # back up only when the nearest point ahead is closer than this, m
    steer_range: float = 1.0  # a blocked arc may be replaced by a free one this far in ω at the same v (0: off), rad/s
    steer_step: float = 0.1  # ω spacing of the candidate arcs, rad/s
    max_range: float = 5.0  # returns farther than this are ignored (unreachable within the horizon), m
    min_valid_fraction: float = 0.02  # a scan with fewer valid returns than this fraction of its beams stops (0: off)

    def check(self) -> SafetyConfig:
        """Raises :class:`SafetyError` naming the first inconsistent value; returns ``self``."""
        for name in ("length", "width", "horizon", "max_range"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise SafetyError("safety %s=%r must be a positive finite number" % (name, value))
        for name in ("margin", "stop_ttc", "rotate_min_w", "backup_speed", "backup_clearance", "steer_range",
                     "steer_step"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0.0):
                raise SafetyError("safety %s=%r must be a finite number >= 0" % (name, value))
        if not (math.isfinite(self.min_valid_fraction) and 0.0 <= self.min_valid_fraction <= 1.0):
            raise SafetyError("safety min_valid_fraction=%r must be in [0, 1] (0 disables the blind-scan stop)"
                              % (self.min_valid_fraction,))
        if self.steer_range > 0.0 and self.steer_step <= 0.0:
            raise SafetyError("safety steer_step=%r must be > 0 when steer_range > 0" % (self.steer_step,))
        if self.stop_ttc > self.horizon:
            raise SafetyError(
                "safety stop_ttc=%r s must not exceed horizon=%r s (a command would be blocked before it is "
                "scaled)" % (self.stop_ttc, self.horizon)
            )
        reach = math.hypot(0.5 * self.length + self.margin, 0.5 * self.width + self.margin)
        if self.max_range <= reach:
            raise SafetyError(
                "safety max_range=%r m must exceed the footprint's half-diagonal %.3f m" % (self.max_range, reach)
            )
        return self

    @property
    def half_length(self) -> float:
        """Half the inflated length ``l/2 + margin``, m."""
        return 0.5 * self.length + self.margin

    @property
    def half_width(self) -> float:
        """Half the inflated width ``h/2 + margin``, m."""
        return 0.5 * self.width + self.margin


@dataclass(frozen=True)
class SafetyDecision:
    """The vetted command and why.

    Attributes:
        v: safe forward speed, m/s.
        w: safe turn rate, rad/s.
        verdict: what was done to the command.
        ttc: time to collision of the *requested* command, s (``inf`` when nothing is ever hit).
        reason: one human-readable sentence (for logs).
    """

    v: float
    w: float
    verdict: Verdict
    ttc: float
    reason: str = ""

    @property
    def action(self) -> Action:
        return Action(self.v, self.w)


def _as_points(points: np.ndarray) -> np.ndarray:
    pts = np.asarray(points, dtype=np.float64)
    if pts.size == 0:
        return np.zeros((0, 2), dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 2:
        raise SafetyError("points have shape %s, expected (n, 2) in base_link" % (pts.shape,))
    return pts


def roi_mask(points: np.ndarray, v: float, w: float, config: SafetyConfig) -> np.ndarray:
    """The paper's region of interest: the points the command could ever hit.

    Linear motion: ``x·v > 0`` and ``|y| ≤ h/2``; radial motion: the annulus ``R_i ≤ ‖p − (0, R)‖ ≤ R_o``
    (both with the margin). A stationary command has an empty ROI.

    Args:
        points: ``(n, 2)`` in base_link, m.
        v: forward speed, m/s.
        w: turn rate, rad/s.
        config: the footprint.

    Returns:
        ``(n,)`` bool.
    """
    pts = _as_points(points)
    x, y = pts[:, 0], pts[:, 1]
    a, b = config.half_length, config.half_width
    if abs(w) < LINEAR_W_EPS:
        if v == 0.0:
            return np.zeros(pts.shape[0], dtype=bool)
        return (x * v > 0.0) & (np.abs(y) <= b)
    rc = v / w
    rho = np.hypot(x, y - rc)
    r_i = max(0.0, abs(rc) - b)
    r_o = math.hypot(abs(rc) + b, a)
    return (rho >= r_i) & (rho <= r_o)


def collision_times(points: np.ndarray, v: float, w: float, config: SafetyConfig) -> np.ndarray:
    """Time until the inflated footprint, moving with constant ``(v, w)``, first touches each point.

    A point already inside the footprint counts as hit now (0 s) when the motion pushes the nearest edge of the
    footprint toward it, and is ignored (``inf``) when the motion moves away from it, so a robot that got too
    close can always back off.

    Args:
        points: ``(n, 2)`` in base_link, m.
        v: forward speed, m/s.
        w: turn rate, rad/s.
        config: the footprint.

    Returns:
        ``(n,)`` seconds, ``inf`` for points never hit.
    """
    pts = _as_points(points)
    n = pts.shape[0]
    out = np.full(n, np.inf)
    if n == 0 or (v == 0.0 and w == 0.0):
        return out
    x, y = pts[:, 0], pts[:, 1]
    a, b = config.half_length, config.half_width
    inside = (np.abs(x) <= a) & (np.abs(y) <= b)
    if inside.any():
        xi, yi = x[inside], y[inside]
        # Velocity of the robot's body at the point, projected on the outward normal of the nearest edge.
        front_back = (a - np.abs(xi)) <= (b - np.abs(yi))
        approach = np.where(front_back, (v - w * yi) * np.sign(xi), (w * xi) * np.sign(yi)) > 0.0
        out[np.nonzero(inside)[0][approach]] = 0.0
    outside = ~inside
    if abs(w) < LINEAR_W_EPS:
        along = np.sign(v) * x
        hit = outside & (np.abs(y) <= b) & (along > a)
        out[hit] = (along[hit] - a) / abs(v)
        return out
    rc = v / w
    idx = np.nonzero(outside & roi_mask(pts, v, w, config))[0]
    if idx.size == 0:
        return out
    px, py = x[idx], y[idx] - rc  # relative to the centre of rotation
    rho2 = px * px + py * py
    theta0 = np.arctan2(py, px)
    best = np.full(idx.size, np.inf)
    # The point circles the centre; its entry into the rectangle is the first crossing of an edge.
    for edge_x in (a, -a):  # front and back edges: x = ±a, |y| ≤ b
        disc = rho2 - edge_x * edge_x
        ok = disc >= 0.0
        root = np.sqrt(np.where(ok, disc, 0.0))
        for sign in (1.0, -1.0):
            ey = sign * root  # relative to the centre
            valid = ok & (np.abs(ey + rc) <= b)
            best = np.where(valid, np.minimum(best, _travel(theta0, np.arctan2(ey, edge_x), w)), best)
    for edge_y in (b, -b):  # left and right sides: y = ±b, |x| ≤ a
        dy = edge_y - rc
        disc = rho2 - dy * dy
        ok = disc >= 0.0
        root = np.sqrt(np.where(ok, disc, 0.0))
        for sign in (1.0, -1.0):
            ex = sign * root
            valid = ok & (np.abs(ex) <= a)
            best = np.where(valid, np.minimum(best, _travel(theta0, np.arctan2(dy, ex), w)), best)
    out[idx] = best / abs(w)
    return out


def _travel(theta0: np.ndarray, theta: np.ndarray, w: float) -> np.ndarray:
    """Angle (0, 2π] a point at ``theta0`` turns about the centre, in the sense ``-w``, to reach ``theta``."""
    delta = np.mod(theta0 - theta, _TWO_PI) if w > 0.0 else np.mod(theta - theta0, _TWO_PI)
    return np.where(delta <= 0.0, _TWO_PI, delta)


def time_to_collision(points: np.ndarray, v: float, w: float, config: SafetyConfig) -> float:
    """The smallest :func:`collision_times` over all points, s (``inf`` when nothing is ever hit)."""
    t = collision_times(points, v, w, config)
    return float(t.min()) if t.size else math.inf


@dataclass(frozen=True)
class ScanReturns:
    """What one scan tells the safety check, in base_link.

    Attributes:
        points: ``(n, 2)`` valid returns within ``max_range``, m.
        origin: the laser's position ``(2,)``, m.
        invalid_dirs: ``(k, 2)`` unit directions of the beams without data.
        invalid_start: where their rays start (the scan's ``range_min``), m.
        beams: the scan's beam count.
        valid: how many beams returned (at any distance up to ``range_max``).
    """

    points: np.ndarray
    origin: np.ndarray
    invalid_dirs: np.ndarray
    invalid_start: float
    beams: int
    valid: int

    @property
    def invalid(self) -> int:
        return int(self.invalid_dirs.shape[0])


def scan_returns(
    ranges: np.ndarray,
    angle_min: float,
    angle_increment: float,
    range_min: float,
    range_max: float,
    mount: Pose2D,
    max_range: float,
) -> ScanReturns:
    """Splits a scan (laser frame, mounted at ``mount`` in base_link) into returns and beams without data.

    Args:
        ranges: ``(H,)`` m, beam ``i`` at ``angle_min + i · angle_increment`` (any sign of the increment).
        angle_min, angle_increment: rad.
        range_min, range_max: the driver's limits, m.
        mount: the laser frame in base_link.
        max_range: returns farther than this from the laser are dropped, m.
    """
    r = np.asarray(ranges, dtype=np.float64).reshape(-1)
    n = r.shape[0]
    cls = classify_ranges(r, range_min, range_max)
    ang = angle_min + angle_increment * np.arange(n, dtype=np.float64) + mount.yaw
    c, s = np.cos(ang), np.sin(ang)
    near = cls.valid & (r <= max_range)
    rv = r[near]
    pts = np.stack([mount.x + rv * c[near], mount.y + rv * s[near]], axis=1)
    dirs = np.stack([c[cls.invalid], s[cls.invalid]], axis=1)
    return ScanReturns(pts, np.array([mount.x, mount.y]), dirs, max(0.0, float(range_min)), n,
                       int(np.count_nonzero(cls.valid)))


def invalid_ray_points(returns: ScanReturns, reach: float, config: SafetyConfig) -> np.ndarray:
    """Obstacle points ``(m, 2)`` along the rays of the beams without data, out to ``reach`` from base_link.

    Samples lie every :data:`INVALID_RAY_STEP` from ``invalid_start``; those inside the inflated footprint are
    left out (an obstacle there would already be a collision), so a ray only blocks the motions whose swept
    region it crosses.
    """
    if returns.invalid == 0:
        return np.zeros((0, 2))
    ox, oy = float(returns.origin[0]), float(returns.origin[1])
    far = min(reach, config.max_range) + math.hypot(ox, oy)
    k = max(1, int(math.floor((far - returns.invalid_start) / INVALID_RAY_STEP + 1e-9)) + 1)
    d = returns.invalid_start + INVALID_RAY_STEP * np.arange(k, dtype=np.float64)
    px = (ox + d[:, None] * returns.invalid_dirs[None, :, 0]).reshape(-1)
    py = (oy + d[:, None] * returns.invalid_dirs[None, :, 1]).reshape(-1)
    keep = (np.hypot(px, py) <= min(reach, config.max_range)) & (
        (np.abs(px) > config.half_length) | (np.abs(py) > config.half_width))
    return np.stack([px[keep], py[keep]], axis=1)


class BlindScanMonitor:
    """Tells a blind sensor from open space by how the number of valid returns changes from scan to scan.

    A scan with fewer valid returns than ``min_valid_fraction`` of its beams is *few*. Few returns are normal
    when the robot leaves the obstacles behind (in BARN the last metre before the goal sees nothing at all, the
    count falling over a second or so), but not when they appear at once: a sensor that suddenly reports every
    beam ``inf``, zero or NaN. So a few-returns scan is judged blind when it is the first scan seen, or when its
    count fell below ``SUDDEN_DROP_RATIO`` × the previous scan's minus ``SUDDEN_DROP_SLACK``; blind stays set
    (whatever the counts do) until a scan has enough returns again. ``lics::BlindScanMonitor`` is the C++ twin.
    """

    SUDDEN_DROP_RATIO = 0.25
    SUDDEN_DROP_SLACK = 5  # beams

    def __init__(self, min_valid_fraction: float, previous: int = -1, blind: bool = False) -> None:
        self.min_valid_fraction = float(min_valid_fraction)
        self.previous = int(previous)  # valid returns of the previous scan (-1: none seen yet)
        self.blind = bool(blind)

    def update(self, valid: int, beams: int) -> bool:
        """Takes one scan's counts; returns whether the sensor is judged blind now."""
        few = beams > 0 and valid < self.min_valid_fraction * beams
        if not few:
            self.blind = False
        elif self.previous < 0 or valid < self.SUDDEN_DROP_RATIO * self.previous - self.SUDDEN_DROP_SLACK:
            self.blind = True
        self.previous = int(valid)
        return self.blind


class SafetyCheck:
    """The safety layer as the simulator and the benchmark use it (the nodelet runs the C++ twin).

    Args:
        config: parameters; validated here.
    """

    def __init__(self, config: SafetyConfig = SafetyConfig()) -> None:
        self.config = config.check()
        self.monitor = BlindScanMonitor(self.config.min_valid_fraction)

    def reset(self) -> None:
        """Forgets the scan history (a new trial)."""
        self.monitor = BlindScanMonitor(self.config.min_valid_fraction)

    def check(self, points_base: np.ndarray, v: float, w: float) -> SafetyDecision:
        """Vets the command ``(v, w)`` against scan points ``(n, 2)`` in base_link (see the module docstring)."""
        cfg = self.config
        if not (math.isfinite(v) and math.isfinite(w)):
            return SafetyDecision(0.0, 0.0, Verdict.STOP, 0.0, "non-finite command (v=%r, w=%r)" % (v, w))
        pts = _as_points(points_base)
        if pts.shape[0]:
            pts = pts[np.isfinite(pts).all(axis=1) & (np.hypot(pts[:, 0], pts[:, 1]) <= cfg.max_range)]
        if v == 0.0 and w == 0.0:
            return SafetyDecision(0.0, 0.0, Verdict.PASS, math.inf, "zero command")
        ttc = time_to_collision(pts, v, w, cfg)
        if ttc >= cfg.horizon:
            reason = "free for %.2f s" % ttc if math.isfinite(ttc) else "nothing in reach"
            return SafetyDecision(v, w, Verdict.PASS, ttc, reason)
        steer = self._steer(pts, v, w)
        if steer is not None:
            return SafetyDecision(v, steer, Verdict.STEER, ttc,
                                  "time to collision %.3f s: steered from w=%.2f to %.2f rad/s" % (ttc, w, steer))
        if ttc >= cfg.stop_ttc:
            k = ttc / cfg.horizon
            reason = "time to collision %.3f s: scaled by %.2f" % (ttc, k)
            return SafetyDecision(k * v, k * w, Verdict.SCALED, ttc, reason)
        if v != 0.0 and abs(w) >= cfg.rotate_min_w and time_to_collision(pts, 0.0, w, cfg) >= cfg.horizon:
            return SafetyDecision(0.0, w, Verdict.ROTATE, ttc, "arc blocked in %.3f s: rotating in place" % ttc)
        if v > 0.0 and cfg.backup_speed > 0.0:
            ahead = time_to_collision(pts, 1.0, 0.0, cfg)  # metres at 1 m/s
            if ahead < cfg.backup_clearance and time_to_collision(pts, -cfg.backup_speed, 0.0, cfg) >= cfg.horizon:
                return SafetyDecision(
                    -cfg.backup_speed, 0.0, Verdict.BACK_UP, ttc, "obstacle %.3f m ahead: backing up" % ahead
                )
        return SafetyDecision(0.0, 0.0, Verdict.STOP, ttc, "blocked: time to collision %.3f s" % ttc)

    def _steer(self, pts: np.ndarray, v: float, w: float) -> Optional[float]:
        """The turn rate nearest ``w`` (at most ``steer_range`` away, on the ``steer_step`` grid) whose arc at
        speed ``v`` is free for the horizon, or ``None`` (also when ``v`` is 0: turning in place is not steered)."""
        cfg = self.config
        if v == 0.0 or cfg.steer_range <= 0.0 or cfg.steer_step <= 0.0:
            return None
        n = int(math.floor(cfg.steer_range / cfg.steer_step + 1e-9))
        for k in range(1, n + 1):
            for cand in (w + k * cfg.steer_step, w - k * cfg.steer_step):
                if time_to_collision(pts, v, cand, cfg) >= cfg.horizon:
                    return cand
        return None

    def reach(self, v: float) -> float:
        """How far from base_link anything can matter to a command at speed ``v`` (its steered and recovery
        variants included) within the horizon, m."""
        cfg = self.config
        return max(abs(v), cfg.backup_speed) * cfg.horizon + math.hypot(cfg.half_length, cfg.half_width)

    def check_returns(self, returns: ScanReturns, v: float, w: float, blind: bool = False) -> SafetyDecision:
        """Vets ``(v, w)`` against a scan split by :func:`scan_returns`: beams without data count as obstacles
        along their rays; ``blind`` (from a :class:`BlindScanMonitor`) stops (see the module docstring)."""
        cfg = self.config
        if blind:
            return SafetyDecision(
                0.0, 0.0, Verdict.STOP, 0.0,
                "implausible scan: %d of %d beams return (fewer than min_valid_fraction %.3f, %d without data): "
                "sensor blind or covered" % (returns.valid, returns.beams, cfg.min_valid_fraction, returns.invalid))
        if not (math.isfinite(v) and math.isfinite(w)):
            return self.check(returns.points, v, w)
        extra = invalid_ray_points(returns, self.reach(v), cfg)
        if extra.shape[0] == 0:
            return self.check(returns.points, v, w)
        d = self.check(np.concatenate([returns.points, extra], axis=0), v, w)
        if d.verdict != Verdict.PASS:
            d = SafetyDecision(d.v, d.w, d.verdict, d.ttc,
                               d.reason + " (%d beams without data count as obstacles)" % returns.invalid)
        return d

    def filter(self, scan: Scan, cmd: Action) -> Action:
        """The vetted command for ``cmd`` given ``scan`` (beams without data block, a blind scan stops)."""
        return self.decide(scan, cmd)[0]

    def decide(self, scan: Scan, cmd: Action) -> Tuple[Action, SafetyDecision]:
        """Like :meth:`filter`, also returning the full decision."""
        returns = _scan_returns(scan, self.config.max_range)
        blind = self.monitor.update(returns.valid, returns.beams)
        d = self.check_returns(returns, cmd.v, cmd.w, blind)
        return d.action, d


@functools.lru_cache(maxsize=16)
def _beam_table(spec: ScanSpec) -> np.ndarray:
    """``(2, H)`` cos and sin of the beam directions in base_link, cached per scan geometry."""
    ang = spec.angles() + spec.mount.yaw
    return np.stack([np.cos(ang), np.sin(ang)])


def _scan_returns(scan: Scan, max_range: float) -> ScanReturns:
    """:func:`scan_returns` of a :class:`Scan` (beam directions cached per geometry: the simulator's hot path)."""
    spec = scan.spec
    r = np.asarray(scan.ranges, dtype=np.float64).reshape(-1)
    table = _beam_table(spec)
    if r.shape[0] != table.shape[1]:
        return scan_returns(r, spec.angle_min, spec.angle_increment, spec.range_min, spec.range_max, spec.mount,
                            max_range)
    cls = classify_ranges(r, spec.range_min, spec.range_max)
    ok = cls.valid & (r <= max_range)
    ro = r[ok]
    pts = np.stack([spec.mount.x + ro * table[0, ok], spec.mount.y + ro * table[1, ok]], axis=1)
    dirs = table[:, cls.invalid].T
    return ScanReturns(pts, np.array([spec.mount.x, spec.mount.y]), dirs, max(0.0, spec.range_min), r.shape[0],
                       int(np.count_nonzero(cls.valid)))

