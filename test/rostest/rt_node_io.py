#!/usr/bin/env python3
"""rostest of lics_node's input handling: it publishes within one control period of the first scan; NaN scans,
a plan in an unknown frame and a stale scan all give zero velocity and it recovers when the input is valid again;
a missing model file is a fatal error naming the path (non-zero exit)."""

from __future__ import annotations

import subprocess
import threading
import time
import unittest

import numpy as np
import roslib.packages
import rospy
from geometry_msgs.msg import Twist
from nav_msgs.msg import Odometry
from nav_msgs.msg import Path as PathMsg
from rt_common import Recorder, make_scan, publish_laser_tf, wait_for
from sensor_msgs.msg import LaserScan

import rostest
from lics.ros.convert import odometry_msg, path_to_msg
from lics.types import Action, Path, Pose2D

PERIOD = 0.05  # s, 20 Hz


class LicsNodeIoTest(unittest.TestCase):
    @classmethod
    def setUpClass(cls) -> None:
        cls.tf = publish_laser_tf()
        cls.cmd = Recorder("/cmd_vel", Twist)
        cls.scan_pub = rospy.Publisher("/front/scan", LaserScan, queue_size=1, tcp_nodelay=True)
        cls.odom_pub = rospy.Publisher("/odometry/filtered", Odometry, queue_size=1)
        cls.plan_pub = rospy.Publisher("/plan", PathMsg, queue_size=1, latch=True)
        wait_for(lambda: cls.scan_pub.get_num_connections() and cls.odom_pub.get_num_connections()
                 and cls.plan_pub.get_num_connections() and cls.cmd.sub.get_num_connections(), 20.0,
                 "lics_node to connect")
        cls.stop = threading.Event()
        cls.odom_thread = threading.Thread(target=cls._odom_loop, daemon=True)
        cls.odom_thread.start()
        cls.plan_odom()
        time.sleep(0.5)  # odometry, plan and the laser's tf reach the node before the first scan

    @classmethod
    def tearDownClass(cls) -> None:
        cls.stop.set()

    @classmethod
    def _odom_loop(cls) -> None:
        while not cls.stop.is_set() and not rospy.is_shutdown():
            cls.odom_pub.publish(odometry_msg(Pose2D(0.0, 0.0, 1.57), Action(), rospy.get_time()))
            time.sleep(0.02)

    @classmethod
    def plan_odom(cls, frame: str = "odom") -> None:
        pts = np.stack([np.zeros(50), np.linspace(0.0, 10.0, 50)], axis=1)
        cls.plan_pub.publish(path_to_msg(Path(pts, frame), rospy.get_time()))

    def _scans(self, ranges=10.0, n: int = 10, frame: str = "front_laser") -> Twist:
        for _ in range(n):
            msg = make_scan(10.0, frame)
            msg.ranges = list(ranges) if isinstance(ranges, (list, np.ndarray)) else [ranges] * 720
            self.scan_pub.publish(msg)
            time.sleep(PERIOD)
        time.sleep(0.02)
        return self.cmd.last()

    def test_1_publishes_within_one_period_of_the_first_scan(self) -> None:
        t0 = time.monotonic()
        self.scan_pub.publish(make_scan(10.0))
        first = wait_for(lambda: next(((t, m) for t, _, m in self.cmd.snapshot() if t > t0 and m.linear.x > 0), None),
                         2.0, "a driving command after the first scan")
        latency = first[0] - t0
        print("first command %.1f ms after the first scan" % (1000 * latency))
        self.assertLess(latency, PERIOD, "took %.1f ms, more than one period" % (1000 * latency))
        self.assertAlmostEqual(first[1].linear.x, 0.8, delta=0.01)

    def test_2_nan_scan_stops_then_recovers(self) -> None:
        self.assertGreater(self._scans().linear.x, 0.5)
        self.assertEqual(self._scans([float("nan")] * 720).linear.x, 0.0)
        self.assertGreater(self._scans().linear.x, 0.5)
        wrong_size = self._scans([10.0] * 1081)  # resampled, not rejected
        self.assertGreater(wrong_size.linear.x, 0.5)

    def test_3_plan_in_unknown_frame_stops_then_recovers(self) -> None:
        self.plan_odom("map")
        self.assertEqual(self._scans().linear.x, 0.0)
        self.plan_odom("odom")
        self.assertGreater(self._scans().linear.x, 0.5)

    def test_4_scan_without_tf_and_stale_scan_stop(self) -> None:
        self.assertEqual(self._scans(frame="ghost_laser").linear.x, 0.0)
        self.assertGreater(self._scans().linear.x, 0.5)
        t0 = time.monotonic()
        time.sleep(1.0)  # no more scans: scan_timeout 0.5 s
        late = [(t, m.linear.x) for t, _, m in self.cmd.snapshot() if t > t0]
        zero = next(t for t, v in late if v == 0.0)
        self.assertLess(zero - t0, 0.5 + 2 * PERIOD)
        self.assertEqual(late[-1][1], 0.0)

    def test_5_missing_model_is_fatal_and_names_the_path(self) -> None:
        exe = roslib.packages.find_node("lics", "lics_node")[0]
        missing = "/nonexistent/lics_models/lics.pt"
        proc = subprocess.run([exe, "__name:=bad_lics", "_policy:=lics", "_model:=" + missing],
                              capture_output=True, text=True, timeout=30)
        self.assertNotEqual(proc.returncode, 0)
        self.assertIn(missing, proc.stdout + proc.stderr)


if __name__ == "__main__":
    rospy.init_node("test_node_io")
    rostest.rosrun("lics", "node_io", LicsNodeIoTest)
