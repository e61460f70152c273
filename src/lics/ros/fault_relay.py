"""``fault_relay``: a relay between the simulator and the stack that injects faults on command (tests only).

The simulator publishes on ``/sim/front/scan``, ``/sim/odometry/filtered`` and ``/sim/clock`` (remapped); this node
forwards them to ``/front/scan``, ``/odometry/filtered`` and ``/clock``, unchanged until a fault name arrives on
``~fault`` (std_msgs/String, see :data:`lics.fault_injection.FAULTS`; ``none`` ends it). ``~active`` (latched)
echoes the fault in force. The clock jump is permanent: from ``clock_back`` on, the clock and every forwarded
stamp run 5 s behind the simulator (a simulated-time reset).
"""

from __future__ import annotations

import threading
from dataclasses import dataclass
from typing import Optional

from lics.fault_injection import CLOCK_FAULTS, CLOCK_SHIFT, FAULTS, FaultError, check_fault
from lics.types import Pose2D

__all__ = ["FaultRelayConfig", "FaultRelayNode", "main"]


@dataclass(frozen=True)
class FaultRelayConfig:
    """Parameters of ``fault_relay`` (private namespace): the topics it reads and writes."""

    scan_in: str = "/sim/front/scan"
    scan_out: str = "/front/scan"
    odom_in: str = "/sim/odometry/filtered"
    odom_out: str = "/odometry/filtered"
    clock_in: str = "/sim/clock"
    clock_out: str = "/clock"

    def check(self) -> FaultRelayConfig:
        for name in ("scan_in", "scan_out", "odom_in", "odom_out", "clock_in", "clock_out"):
            if not getattr(self, name):
                raise FaultError("fault_relay ~%s must not be empty" % name)
        if self.scan_in == self.scan_out or self.odom_in == self.odom_out or self.clock_in == self.clock_out:
            raise FaultError("fault_relay: an input topic equals its output topic (remap the simulator's outputs)")
        return self


class FaultRelayNode:  # pragma: no cover - exercised by the fault rostest
    """The relay: forwards, and applies the active fault."""

    def __init__(self, config: FaultRelayConfig) -> None:
        import rospy
        from nav_msgs.msg import Odometry
        from rosgraph_msgs.msg import Clock
        from sensor_msgs.msg import LaserScan
        from std_msgs.msg import String

        self.rospy = rospy
        self.lock = threading.Lock()
        self.fault = ""
        self.odom_start: Optional[Pose2D] = None
        self.clock_offset = 0.0
        self.last_pose: Optional[Pose2D] = None
        self.scan_pub = rospy.Publisher(config.scan_out, LaserScan, queue_size=1, tcp_nodelay=True)
        self.odom_pub = rospy.Publisher(config.odom_out, Odometry, queue_size=1, tcp_nodelay=True)
        self.clock_pub = rospy.Publisher(config.clock_out, Clock, queue_size=10, tcp_nodelay=True)
        self.active_pub = rospy.Publisher("~active", String, queue_size=1, latch=True)
        self.active_pub.publish(String(data="none"))
        rospy.Subscriber(config.clock_in, Clock, self._on_clock, queue_size=10, tcp_nodelay=True)
        rospy.Subscriber(config.scan_in, LaserScan, self._on_scan, queue_size=1, tcp_nodelay=True, buff_size=1 << 20)
        rospy.Subscriber(config.odom_in, Odometry, self._on_odom, queue_size=1, tcp_nodelay=True)
        rospy.Subscriber("~fault", String, self._on_fault, queue_size=10)

    def _shift(self, stamp, seconds: float):
        from lics.ros.convert import time_from_sec

        return time_from_sec(stamp.to_sec() + seconds) if seconds else stamp

    def _on_fault(self, msg) -> None:
        from std_msgs.msg import String

        try:
            name = check_fault(msg.data.strip())
        except FaultError as exc:
            self.rospy.logerr("fault_relay: %s", exc)
            return
        with self.lock:
            self.fault = name
            self.odom_start = self.last_pose
            if name in CLOCK_FAULTS:
                self.clock_offset -= CLOCK_SHIFT
        self.rospy.loginfo("fault_relay: %s", "injecting %s (%s)" % (name, FAULTS[name]) if name else "no fault")
        self.active_pub.publish(String(data=name or "none"))

    def _on_clock(self, msg) -> None:
        with self.lock:
            offset = self.clock_offset
        if offset:
            msg.clock = self._shift(msg.clock, offset)
        self.clock_pub.publish(msg)

    def _on_scan(self, msg) -> None:
        from lics.fault_injection import scan_fault, stamp_offset

        with self.lock:
            fault, offset = self.fault, self.clock_offset
        msg.header.stamp = self._shift(msg.header.stamp, offset + stamp_offset(fault))
        if fault.startswith("scan_") and fault not in ("scan_stale", "scan_future"):
            ranges, angle_min, inc = scan_fault(fault, msg.ranges, msg.angle_min, msg.angle_increment)
            msg.ranges = [float(r) for r in ranges]
            msg.angle_min, msg.angle_increment = float(angle_min), float(inc)
            msg.angle_max = float(angle_min + inc * (len(ranges) - 1))
        self.scan_pub.publish(msg)

    def _on_odom(self, msg) -> None:
        from geometry_msgs.msg import Point

        from lics.fault_injection import odometry_fault
        from lics.ros.convert import pose2d_from_pose, quaternion_from_yaw

        pose = pose2d_from_pose(msg.pose.pose)
        with self.lock:
            self.last_pose = pose
            fault, offset, start = self.fault, self.clock_offset, self.odom_start
        msg.header.stamp = self._shift(msg.header.stamp, offset)
        if fault.startswith("odom_"):
            bad = odometry_fault(fault, pose, start or pose)
            msg.pose.pose.position = Point(bad.x, bad.y, 0.0)
            msg.pose.pose.orientation = quaternion_from_yaw(bad.yaw)
        self.odom_pub.publish(msg)


def main(argv: Optional[list] = None) -> int:  # pragma: no cover - the nodes/fault_relay entry point
    import rospy

    from lics.ros.params import ParamError, load_config, rospy_getter

    rospy.init_node("fault_relay", argv=argv)
    try:
        cfg = load_config(FaultRelayConfig, rospy_getter("~"))
    except ParamError as exc:
        rospy.logfatal("fault_relay: %s", exc)
        return 2
    FaultRelayNode(cfg)
    rospy.spin()
    return 0
