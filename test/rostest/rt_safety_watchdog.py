#!/usr/bin/env python3
"""rostest: the safety node passes a safe command, and its watchdog stops the robot when commands stop."""

from __future__ import annotations

import math
import time
import unittest

import rospy
from geometry_msgs.msg import Twist
from sensor_msgs.msg import LaserScan

import rostest


def _scan(range_m: float) -> LaserScan:
    msg = LaserScan()
    msg.header.frame_id = "front_laser"
    msg.header.stamp = rospy.Time.now()
    msg.angle_min, msg.angle_max = -2.35619, 2.35619
    msg.angle_increment = (msg.angle_max - msg.angle_min) / 719
    msg.range_min, msg.range_max = 0.1, 30.0
    msg.ranges = [range_m] * 720
    return msg


class SafetyWatchdogTest(unittest.TestCase):
    def setUp(self) -> None:
        self.received = []  # (wall time, v)
        rospy.Subscriber("/cmd_vel", Twist, lambda m: self.received.append((time.monotonic(), m.linear.x)))
        self.scan_pub = rospy.Publisher("/front/scan", LaserScan, queue_size=1)
        self.cmd_pub = rospy.Publisher("/lics/cmd_vel_raw", Twist, queue_size=1)
        deadline = time.monotonic() + 10.0
        while self.cmd_pub.get_num_connections() == 0 or self.scan_pub.get_num_connections() == 0:
            self.assertLess(time.monotonic(), deadline, "safety_check_node never subscribed")
            time.sleep(0.05)

    def test_pass_then_watchdog_stop(self) -> None:
        cmd = Twist()
        cmd.linear.x = 0.5
        rate = rospy.Rate(20)
        for _ in range(20):  # 1 s of free space ahead and a steady command
            self.scan_pub.publish(_scan(10.0))
            self.cmd_pub.publish(cmd)
            rate.sleep()
        passed = [v for _, v in self.received if math.isclose(v, 0.5)]
        self.assertGreater(len(passed), 5, "a safe command was not relayed: %r" % self.received[-5:])
        t_stop = time.monotonic()
        time.sleep(0.6)  # commands stop; the watchdog must zero /cmd_vel within its 0.2 s timeout
        after = [(t, v) for t, v in self.received if t > t_stop]
        zeros = [t for t, v in after if v == 0.0]
        self.assertTrue(zeros, "watchdog never published a zero command")
        self.assertLess(zeros[0] - t_stop, 0.35, "watchdog took %.3f s to stop" % (zeros[0] - t_stop))
        self.assertEqual(after[-1][1], 0.0)


if __name__ == "__main__":
    rospy.init_node("test_safety_watchdog")
    rostest.rosrun("lics", "safety_watchdog", SafetyWatchdogTest)
