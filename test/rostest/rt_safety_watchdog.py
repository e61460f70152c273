#!/usr/bin/env python3
"""rostest of the safety nodelet alone (standalone wrapper), with synthetic scans and commands:
a safe command passes (and a second instance with an invalid parameter only ever commands zero); a wall
ahead scales then stops the command exactly as the Python reference decides; a scan without a transform
stops; the watchdog zeroes /cmd_vel when commands stop."""

from __future__ import annotations

import time
import unittest

import numpy as np
import rospy
from geometry_msgs.msg import Twist
from rt_common import Recorder, make_scan, publish_laser_tf, wait_for
from sensor_msgs.msg import LaserScan
from std_msgs.msg import UInt8

import rostest
from lics.ros.convert import scan_from_msg
from lics.safety import SafetyCheck, SafetyConfig, Verdict
from lics.types import Pose2D

CMD_TIMEOUT = 0.15  # s, config/safety.yaml


class SafetyWatchdogTest(unittest.TestCase):
    @classmethod
    def setUpClass(cls) -> None:
        cls.tf = publish_laser_tf(0.055)
        cls.out = Recorder("/cmd_vel", Twist)
        cls.verdicts = Recorder("/safety_check/verdict", UInt8)
        cls.bad_out = Recorder("/bad/cmd_vel", Twist)
        cls.scan_pub = rospy.Publisher("/front/scan", LaserScan, queue_size=1)
        cls.cmd_pub = rospy.Publisher("/lics/cmd_vel_raw", Twist, queue_size=1)
        wait_for(lambda: cls.cmd_pub.get_num_connections() and cls.scan_pub.get_num_connections(), 10.0,
                 "safety_check to subscribe")
        wait_for(lambda: cls.out.sub.get_num_connections(), 10.0, "safety_check to publish /cmd_vel")

    def _drive(self, scan: LaserScan, v: float, w: float = 0.0, n: int = 10) -> Twist:
        """Sends ``n`` scan + command pairs at 20 Hz and returns the last vetted command."""
        cmd = Twist()
        cmd.linear.x, cmd.angular.z = v, w
        rate = rospy.Rate(20)
        for _ in range(n):
            scan.header.stamp = rospy.Time.now()
            self.scan_pub.publish(scan)
            rospy.sleep(0.005)
            self.cmd_pub.publish(cmd)
            rate.sleep()
        time.sleep(0.02)
        return self.out.last()

    def test_1_safe_command_passes_then_watchdog_stops(self) -> None:
        last = self._drive(make_scan(10.0), 0.5, 0.2, n=20)
        self.assertAlmostEqual(last.linear.x, 0.5, places=6)
        self.assertAlmostEqual(last.angular.z, 0.2, places=6)
        bad = [m.linear.x for _, _, m in self.bad_out.snapshot()]
        self.assertTrue(bad and all(v == 0.0 for v in bad), "a misconfigured safety node let a command through")
        t_stop = time.monotonic()
        time.sleep(0.5)  # commands stop; the watchdog must zero /cmd_vel within its timeout
        after = [(t, m.linear.x) for t, _, m in self.out.snapshot() if t > t_stop]
        zeros = [t for t, v in after if v == 0.0]
        self.assertTrue(zeros, "watchdog never published a zero command")
        self.assertLess(zeros[0] - t_stop, CMD_TIMEOUT + 0.1, "watchdog took %.3f s to stop" % (zeros[0] - t_stop))
        self.assertEqual(after[-1][1], 0.0)

    def test_2_wall_ahead_matches_the_python_reference(self) -> None:
        reference = SafetyCheck(SafetyConfig())
        seen = set()
        cases = [(0.8, 1.0, 0.0), (0.5, 1.0, 0.0), (0.5, 1.0, 0.8), (0.4, 1.0, 0.0), (0.3, 1.0, 0.0), (0.3, 1.0, 0.8)]
        for rng, v, w in cases:
            scan = make_scan(rng)
            # the reference first: computed between the drive and the reads below, its first call (numba loading
            # Scan.points_base's kernel) could outlast the watchdog's timeout and read the watchdog's verdict
            expect = reference.check(scan_from_msg(scan, Pose2D(0.055, 0.0, 0.0)).points_base(5.0), v, w)
            out = self._drive(scan, v, w)
            seen.add(expect.verdict)
            self.assertAlmostEqual(out.linear.x, expect.v, delta=1e-4, msg="wall at %.2f m: %s" % (rng, expect))
            self.assertAlmostEqual(out.angular.z, expect.w, delta=1e-4, msg="wall at %.2f m: %s" % (rng, expect))
            self.assertEqual(self.verdicts.last().data, int(expect.verdict))
        self.assertTrue({Verdict.PASS, Verdict.SCALED, Verdict.STOP, Verdict.BACK_UP} <= seen, seen)

    def test_3_scan_without_transform_stops(self) -> None:
        self.assertGreater(self._drive(make_scan(10.0), 0.5).linear.x, 0.4)
        last = self._drive(make_scan(10.0, frame="ghost_laser"), 0.5)
        self.assertEqual((last.linear.x, last.angular.z), (0.0, 0.0))
        self.assertGreater(self._drive(make_scan(10.0), 0.5).linear.x, 0.4)
        for bad in (float("nan"), 0.0, float("inf")):  # no data / a covered or blind sensor: never free
            blind = make_scan(10.0)
            blind.ranges = [bad] * 720
            last = self._drive(blind, 1.0)
            self.assertEqual((last.linear.x, last.angular.z), (0.0, 0.0), "all-%r scan" % bad)
            self.assertGreater(self._drive(make_scan(10.0), 0.5).linear.x, 0.4, "recovers after all-%r" % bad)
        nan_ahead = make_scan(3.0)
        nan_ahead.ranges = [3.0] * 198 + [float("nan")] * 324 + [3.0] * 198  # 45 % NaN straight ahead
        self.assertLessEqual(self._drive(nan_ahead, 1.0).linear.x, 0.0)
        self.assertTrue(np.isfinite(self.out.last().linear.x))


if __name__ == "__main__":
    rospy.init_node("test_safety_watchdog")
    rostest.rosrun("lics", "safety_watchdog", SafetyWatchdogTest)
