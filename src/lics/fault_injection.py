"""Faults a robot meets, as transformations of its inputs (no ROS): the logic of the ``fault_relay`` node.

The relay sits between the simulator and the stack and passes scans, odometry and the clock through unchanged
until told a fault name; then it applies :func:`scan_fault` / :func:`odometry_fault` / :data:`CLOCK_FAULTS` to
what it forwards. The rostest fault suite injects each fault in turn and checks that the stack stops, says so and
recovers.
"""

from __future__ import annotations

import math
from typing import Dict, List, Tuple

import numpy as np

from lics.types import Pose2D

__all__ = [
    "CLOCK_FAULTS",
    "FAULTS",
    "FaultError",
    "ODOM_FAULTS",
    "SCAN_FAULTS",
    "check_fault",
    "odometry_fault",
    "scan_fault",
    "stamp_offset",
]

# name -> what it does (the fault table's first column)
SCAN_FAULTS: Dict[str, str] = {
    "scan_inf": "every beam inf (nothing seen)",
    "scan_zero": "every beam 0.0 (covered sensor)",
    "scan_negative": "every range negative",
    "scan_nan": "every beam NaN",
    "scan_nan_front": "45 % of the beams NaN, in the front sector",
    "scan_stale": "scans stamped 5 s in the past",
    "scan_future": "scans stamped 5 s in the future",
    "scan_10_beams": "10-beam scans",
    "scan_reversed": "negative angle_increment (the same scan described right to left)",
}
ODOM_FAULTS: Dict[str, str] = {
    "odom_jump_forward": "odometry jumps 5 m forward",
    "odom_jump_side": "odometry jumps 5 m sideways",
    "odom_nan": "odometry NaN",
}
CLOCK_FAULTS: Dict[str, str] = {
    "clock_back": "simulated clock jumps back 5 s",
}
FAULTS: Dict[str, str] = dict(SCAN_FAULTS, **ODOM_FAULTS, **CLOCK_FAULTS)

JUMP = 5.0  # m, odometry jumps
STAMP_SHIFT = 5.0  # s, stale / future stamps
CLOCK_SHIFT = 5.0  # s, the clock jump back
NAN_FRONT_FRACTION = 0.45


class FaultError(ValueError):
    """An unknown fault name."""


def check_fault(name: str) -> str:
    """``name`` if it is a known fault or ``""`` / ``none`` (no fault, returned as ``""``); else FaultError."""
    if name in ("", "none"):
        return ""
    if name not in FAULTS:
        raise FaultError("unknown fault %r; known: %s" % (name, ", ".join(sorted(FAULTS))))
    return name


def scan_fault(name: str, ranges: np.ndarray, angle_min: float, angle_increment: float
               ) -> Tuple[np.ndarray, float, float]:
    """The faulty ``(ranges, angle_min, angle_increment)`` of a scan (unchanged for other faults)."""
    r = np.array(ranges, dtype=np.float64).reshape(-1)
    n = r.shape[0]
    if name == "scan_inf":
        return np.full(n, np.inf), angle_min, angle_increment
    if name == "scan_zero":
        return np.zeros(n), angle_min, angle_increment
    if name == "scan_negative":
        return np.full(n, -1.0), angle_min, angle_increment
    if name == "scan_nan":
        return np.full(n, np.nan), angle_min, angle_increment
    if name == "scan_nan_front":
        k = int(round(NAN_FRONT_FRACTION * n))
        centre = int(round(-angle_min / angle_increment)) if angle_increment else n // 2
        lo = max(0, min(n - k, centre - k // 2))
        r[lo:lo + k] = np.nan
        return r, angle_min, angle_increment
    if name == "scan_10_beams":
        edges = np.linspace(0, n, 11).astype(int)
        pooled = np.array([np.min(r[a:b]) for a, b in zip(edges[:-1], edges[1:])])
        return pooled, angle_min + 0.5 * (edges[1] - 1) * angle_increment, angle_increment * n / 10.0
    if name == "scan_reversed":
        return r[::-1].copy(), angle_min + angle_increment * (n - 1), -angle_increment
    return r, angle_min, angle_increment


def stamp_offset(name: str) -> float:
    """Seconds added to the stamps of forwarded scans."""
    return {"scan_stale": -STAMP_SHIFT, "scan_future": STAMP_SHIFT}.get(name, 0.0)


def odometry_fault(name: str, pose: Pose2D, start: Pose2D) -> Pose2D:
    """The faulty pose; ``start`` is the true pose when the fault began (a jump is a fixed offset from then on,
    along / across the heading the robot had)."""
    if name == "odom_nan":
        return Pose2D(math.nan, math.nan, pose.yaw)
    if name in ("odom_jump_forward", "odom_jump_side"):
        ang = start.yaw + (0.0 if name == "odom_jump_forward" else math.pi / 2)
        return Pose2D(pose.x + JUMP * math.cos(ang), pose.y + JUMP * math.sin(ang), pose.yaw)
    return pose


def describe(names: List[str]) -> List[Tuple[str, str]]:
    """``(name, description)`` for each name."""
    return [(n, FAULTS[check_fault(n)]) for n in names]
