"""Shared test helper: exact ray casting of circular obstacles for the planner and expert tests."""

from __future__ import annotations

import numpy as np

from lics.types import BARN_SCAN, Pose2D, Scan, ScanSpec

ORIGIN = Pose2D()


def scan_of_circles(circles, radius: float, pose: Pose2D = ORIGIN, spec: ScanSpec = BARN_SCAN) -> Scan:
    """Ray-casts circles (odom centres ``(n, 2)``) from the laser of a robot at ``pose``; no return = inf."""
    laser = pose.compose(spec.mount)
    ang = spec.angles() + laser.yaw
    d = np.stack([np.cos(ang), np.sin(ang)], axis=1)
    c = np.asarray(circles, dtype=np.float64).reshape(-1, 2) - [laser.x, laser.y]
    b = d @ c.T
    disc = b * b - (np.sum(c * c, axis=1) - radius**2)
    t = b - np.sqrt(np.maximum(disc, 0.0))
    t = np.where((disc >= 0) & (t > 0), t, np.inf)
    return Scan(t.min(axis=1) if c.shape[0] else np.full(spec.beams, np.inf), spec)
