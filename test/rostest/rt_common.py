"""Helpers shared by the rostest scripts (rt_*.py): waiting, recording topics, synthetic scans, static tf."""

from __future__ import annotations

import threading
import time
from typing import Any, Callable, List, Optional, Tuple

import rospy
import tf2_ros
from sensor_msgs.msg import LaserScan

from lics.ros.convert import transform_stamped
from lics.types import Pose2D

__all__ = ["Recorder", "make_scan", "publish_laser_tf", "wait_for"]


def wait_for(cond: Callable[[], Any], timeout: float, what: str, period: float = 0.01) -> Any:
    """Polls ``cond()`` until it is truthy (returns it) or ``timeout`` wall seconds pass (AssertionError)."""
    deadline = time.monotonic() + timeout
    while True:
        value = cond()
        if value:
            return value
        if time.monotonic() > deadline or rospy.is_shutdown():
            raise AssertionError("timed out after %.1f s waiting for %s" % (timeout, what))
        time.sleep(period)


class Recorder:
    """Subscribes a topic and keeps ``(wall time, ROS time, message)`` for every message."""

    def __init__(self, topic: str, msg_type: Any, queue_size: int = 100) -> None:
        self.items: List[Tuple[float, float, Any]] = []
        self.lock = threading.Lock()
        self.sub = rospy.Subscriber(topic, msg_type, self._cb, queue_size=queue_size, tcp_nodelay=True)

    def _cb(self, msg: Any) -> None:
        with self.lock:
            self.items.append((time.monotonic(), rospy.get_time(), msg))

    def snapshot(self) -> List[Tuple[float, float, Any]]:
        with self.lock:
            return list(self.items)

    def last(self) -> Optional[Any]:
        with self.lock:
            return self.items[-1][2] if self.items else None

    def clear(self) -> None:
        with self.lock:
            self.items.clear()


def make_scan(range_m: float, frame: str = "front_laser", beams: int = 720) -> LaserScan:
    """A BARN-like scan with every beam reading ``range_m``."""
    msg = LaserScan()
    msg.header.frame_id = frame
    msg.header.stamp = rospy.Time.now()
    msg.angle_min, msg.angle_max = -2.35619, 2.35619
    msg.angle_increment = (msg.angle_max - msg.angle_min) / (beams - 1)
    msg.range_min, msg.range_max = 0.1, 30.0
    msg.ranges = [range_m] * beams
    return msg


def publish_laser_tf(x: float = 0.055) -> tf2_ros.StaticTransformBroadcaster:
    """Publishes the static ``base_link → front_laser`` (keep the returned broadcaster alive)."""
    b = tf2_ros.StaticTransformBroadcaster()
    b.sendTransform(transform_stamped("base_link", "front_laser", Pose2D(x, 0.0, 0.0), rospy.get_time(), z=0.24))
    return b
