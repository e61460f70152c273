"""The plan check every local planner does before acting on it (one place, one set of messages)."""

from __future__ import annotations

from typing import Optional, Tuple

import numpy as np

from lics.logutil import ThrottledLogger
from lics.types import Path

__all__ = ["plan_points"]


def plan_points(plan: Optional[Path], log: ThrottledLogger) -> Tuple[Optional[np.ndarray], str]:
    """Returns the plan's points ``(n, 2)`` in odom and ``""``, or ``None`` and the reason to stop.

    A missing or empty plan, a plan in a frame other than ``odom`` and points of the wrong shape or not finite
    are each logged (throttled) and give ``(None, reason)``, reason one of ``no-plan``, ``plan-frame``,
    ``bad-plan``.
    """
    if plan is None or len(plan) == 0:
        log.warn("plan", "no plan (or an empty one); stopping")
        return None, "no-plan"
    if plan.frame_id != "odom":
        log.warn("frame", "plan is in frame %r, expected 'odom'; stopping", plan.frame_id)
        return None, "plan-frame"
    pts = np.asarray(plan.points, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 2 or not np.all(np.isfinite(pts)):
        log.warn("plan-shape", "plan points have shape %s or are not finite; stopping", pts.shape)
        return None, "bad-plan"
    return pts, ""
