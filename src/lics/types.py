"""Core value types shared by the simulator, planners, policies and ROS adapters.

Every quantity is in SI units (metres, radians, seconds); poses and paths are in the ``odom`` frame unless a
docstring says otherwise. Nothing here imports ROS or torch.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Dict, Optional, Tuple

import numpy as np

try:  # Scan.points_base is one compiled pass with it, numpy without
    import numba
except ImportError:  # pragma: no cover
    numba = None

__all__ = [
    "Action",
    "Observation",
    "Path",
    "Pose2D",
    "Scan",
    "ScanSpec",
    "BARN_SCAN",
]


@dataclass(frozen=True)
class Pose2D:
    """A planar pose ``(x, y, yaw)`` of a frame, expressed in a parent frame."""

    x: float = 0.0  # m
    y: float = 0.0  # m
    yaw: float = 0.0  # rad

    def as_array(self) -> np.ndarray:
        """Returns ``(3,)`` float64 ``[x, y, yaw]``."""
        return np.array([self.x, self.y, self.yaw], dtype=np.float64)

    def compose(self, other: Pose2D) -> Pose2D:
        """Returns ``self ⊕ other``: ``other`` (given in this frame) expressed in this frame's parent."""
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        return Pose2D(
            self.x + c * other.x - s * other.y,
            self.y + s * other.x + c * other.y,
            wrap_angle(self.yaw + other.yaw),
        )

    def inverse(self) -> Pose2D:
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        return Pose2D(-c * self.x - s * self.y, s * self.x - c * self.y, wrap_angle(-self.yaw))

    def to_local(self, points: np.ndarray) -> np.ndarray:
        """Expresses parent-frame points ``(n, 2)`` in this pose's frame; returns ``(n, 2)``."""
        pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        dx = pts[:, 0] - self.x
        dy = pts[:, 1] - self.y
        return np.stack([c * dx + s * dy, -s * dx + c * dy], axis=1)

    def to_parent(self, points: np.ndarray) -> np.ndarray:
        """Expresses points ``(n, 2)`` given in this pose's frame in the parent frame; returns ``(n, 2)``."""
        pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        return np.stack([self.x + c * pts[:, 0] - s * pts[:, 1], self.y + s * pts[:, 0] + c * pts[:, 1]], axis=1)


def wrap_angle(a: float) -> float:
    """Wraps an angle to ``[-pi, pi)``."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi


@dataclass(frozen=True)
class ScanSpec:
    """Geometry of a planar LiDAR: beam count, field of view and its mounting on base_link."""

    beams: int = 720
    angle_min: float = -2.35619  # rad
    angle_max: float = 2.35619  # rad
    range_min: float = 0.1  # m
    range_max: float = 30.0  # m
    mount: Pose2D = Pose2D(0.055, 0.0, 0.0)  # laser frame in base_link (z = 0.24 m is irrelevant in 2D)

    @property
    def angle_increment(self) -> float:
        return (self.angle_max - self.angle_min) / (self.beams - 1)

    def angles(self) -> np.ndarray:
        """Beam angles ``(beams,)`` in the laser frame, rad."""
        return self.angle_min + self.angle_increment * np.arange(self.beams, dtype=np.float64)


BARN_SCAN = ScanSpec()
"""The BARN Jackal's ``/front/scan``: 720 beams over ±2.35619 rad, 0.1–30 m."""


@dataclass(frozen=True)
class Scan:
    """One LiDAR sweep.

    ``ranges`` is ``(H,)`` float; a beam with no return reads ``inf`` (as the real driver reports it; the
    simulator can also be configured to report ``range_max``). Consumers must treat ``nan``, ``inf``, values
    ``< range_min`` and values ``> range_max`` as "no return" (free) — :func:`lics.geometry.clean_ranges` does that.
    """

    ranges: np.ndarray  # (H,) m
    spec: ScanSpec = BARN_SCAN
    stamp: float = 0.0  # s

    @property
    def angle_min(self) -> float:
        return self.spec.angle_min

    @property
    def angle_increment(self) -> float:
        return self.spec.angle_increment

    @property
    def range_max(self) -> float:
        return self.spec.range_max

    def points_base(self, max_range: Optional[float] = None) -> np.ndarray:
        """Valid returns as points ``(n, 2)`` in base_link (metres)."""
        spec = self.spec
        r = np.asarray(self.ranges, dtype=np.float64)
        hi = spec.range_max if max_range is None else min(max_range, spec.range_max)
        if _points_kernel is not None and r.ndim == 1 and r.shape[0] == spec.beams:
            cos, sin = _beam_trig(spec)
            m = spec.mount
            return _points_kernel(np.ascontiguousarray(r), cos, sin, float(spec.range_min), float(hi), float(m.x),
                                  float(m.y), math.cos(m.yaw), math.sin(m.yaw))
        ok = np.isfinite(r) & (r >= spec.range_min) & (r <= hi)
        ang = spec.angles()[ok]
        pts = np.stack([r[ok] * np.cos(ang), r[ok] * np.sin(ang)], axis=1)
        return spec.mount.to_parent(pts)


_TRIG: Dict[Tuple[int, float, float], Tuple[np.ndarray, np.ndarray]] = {}


def _beam_trig(spec: ScanSpec) -> Tuple[np.ndarray, np.ndarray]:
    """``cos``, ``sin`` of ``spec.angles()`` (laser frame), computed once per beam layout (numpy's cos of a
    beam is the same whether it is taken over all beams or over the valid ones)."""
    key = (spec.beams, spec.angle_min, spec.angle_max)
    trig = _TRIG.get(key)
    if trig is None:
        ang = spec.angles()
        trig = (np.cos(ang), np.sin(ang))
        for a in trig:
            a.flags.writeable = False
        if len(_TRIG) >= 16:  # a handful of lasers at most; never grows without bound
            _TRIG.clear()
        _TRIG[key] = trig
    return trig


def _points(r: np.ndarray, cos: np.ndarray, sin: np.ndarray, range_min: float, hi: float, mx: float, my: float,
            mc: float, ms: float) -> np.ndarray:
    """:meth:`Scan.points_base` in one pass: the returns in ``[range_min, hi]`` at their beams' ``cos``, ``sin``
    (laser frame), then the mount ``(mx, my)`` with ``(cos, sin)`` of its yaw ``(mc, ms)`` (Pose2D.to_parent's
    operations, in its order)."""
    n = r.shape[0]
    out = np.empty((n, 2))
    k = 0
    for j in range(n):
        v = r[j]
        if np.isfinite(v) and v >= range_min and v <= hi:
            px = v * cos[j]
            py = v * sin[j]
            out[k, 0] = mx + mc * px - ms * py
            out[k, 1] = my + ms * px + mc * py
            k += 1
    return out[:k]


_points_kernel = numba.njit(cache=True, nogil=True)(_points) if numba is not None else None


@dataclass(frozen=True)
class Path:
    """A global plan: points ``(n, 2)`` in ``frame_id`` (``odom`` unless stated)."""

    points: np.ndarray  # (n, 2) m
    frame_id: str = "odom"
    stamp: float = 0.0  # s

    def __len__(self) -> int:
        return int(np.asarray(self.points).shape[0])

    def length(self) -> float:
        p = np.asarray(self.points, dtype=np.float64)
        if p.shape[0] < 2:
            return 0.0
        return float(np.sum(np.hypot(*np.diff(p, axis=0).T)))


@dataclass(frozen=True)
class Action:
    """A velocity command for a differential-drive base."""

    v: float = 0.0  # m/s, forward
    w: float = 0.0  # rad/s, counter-clockwise

    def as_tuple(self) -> Tuple[float, float]:
        return (self.v, self.w)


STOP = Action(0.0, 0.0)


@dataclass(frozen=True)
class Observation:
    """Everything a local planner may look at in one control step (all in ``odom``).

    Attributes:
        scan: the latest LiDAR sweep.
        pose: base_link in odom (from odometry).
        velocity: current measured ``(v, w)`` from odometry.
        plan: the latest global plan in odom, or ``None`` before the first one arrives.
        goal: the final navigation goal in odom.
        stamp: time of the observation, s.
    """

    scan: Scan
    pose: Pose2D
    velocity: Action = STOP
    plan: Optional[Path] = None
    goal: Optional[np.ndarray] = None  # (2,) m
    stamp: float = 0.0
    extras: dict = field(default_factory=dict)
