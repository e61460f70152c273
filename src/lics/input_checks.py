"""Plausibility checks on a robot's inputs over time (no ROS): message stamps, odometry jumps, the clock.

``lics_node`` and the global planner node run these on every message; each check returns an empty string when
the input is plausible, else one sentence that names the fault (the caller stops the robot and logs it).
"""

from __future__ import annotations

import math
from typing import Optional

from lics.types import Pose2D, wrap_angle

__all__ = ["OdometryJumpDetector", "stamp_problem"]


def stamp_problem(what: str, stamp: float, now: float, max_age: float, future_tolerance: float) -> str:
    """Judges a message's ``header.stamp`` against the clock.

    Args:
        what: the input's name for the message (``scan``, ``odometry``).
        stamp: the message's stamp, s (0: unstamped, accepted).
        now: the node's clock, s.
        max_age: a stamp older than this is stale, s.
        future_tolerance: a stamp more than this ahead of the clock is from the future, s.

    Returns:
        ``""`` when plausible, else the reason the message is dropped.
    """
    if stamp <= 0.0 or not math.isfinite(stamp):
        return ""
    age = now - stamp
    if age > max_age:
        return "%s stamped %.2f s in the past (older than %.2f s): dropped" % (what, age, max_age)
    if age < -future_tolerance:
        return "%s stamped %.2f s in the future (more than %.2f s ahead of the clock): dropped" % (
            what, -age, future_tolerance)
    return ""


class OdometryJumpDetector:
    """Flags a pose step larger than the robot can have moved since the previous pose.

    Args:
        max_speed: the fastest the robot can move, m/s (from its speed limit, with a margin).
        max_turn_rate: the fastest it can turn, rad/s.
        slack: distance (m) and angle (rad) allowed on top, for jitter and message timing.
    """

    def __init__(self, max_speed: float, max_turn_rate: float, slack: float = 0.05) -> None:
        self.max_speed = float(max_speed)
        self.max_turn_rate = float(max_turn_rate)
        self.slack = float(slack)
        self.pose: Optional[Pose2D] = None
        self.time = -math.inf

    def reset(self) -> None:
        self.pose = None
        self.time = -math.inf

    def update(self, pose: Pose2D, t: float) -> str:
        """Takes the next pose at time ``t`` (s); returns ``""`` or the jump it saw. The pose becomes the reference
        either way, so odometry that is consistent after a jump is accepted again."""
        prev, prev_t = self.pose, self.time
        self.pose, self.time = pose, t
        if prev is None or not math.isfinite(prev_t):
            return ""
        dt = max(0.0, t - prev_t)
        step = math.hypot(pose.x - prev.x, pose.y - prev.y)
        turn = abs(wrap_angle(pose.yaw - prev.yaw))
        if step > self.max_speed * dt + self.slack:
            return "odometry jumped %.2f m in %.3f s (at most %.2f m possible at %.2f m/s)" % (
                step, dt, self.max_speed * dt + self.slack, self.max_speed)
        if turn > self.max_turn_rate * dt + 2.0 * self.slack:
            return "odometry yaw jumped %.2f rad in %.3f s (at most %.2f rad possible at %.2f rad/s)" % (
                turn, dt, self.max_turn_rate * dt + 2.0 * self.slack, self.max_turn_rate)
        return ""
