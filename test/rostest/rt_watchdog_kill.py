#!/usr/bin/env python3
"""rostest: killing lics_node mid-run makes the safety watchdog zero /cmd_vel within 0.2 s (measured)."""

from __future__ import annotations

import os
import signal
import time
import unittest
import xmlrpc.client

import rosgraph
import rospy
from geometry_msgs.msg import Twist
from nav_msgs.msg import Odometry
from rt_common import Recorder, wait_for

import rostest

MAX_STOP_DELAY = 0.2  # s


def _pid_of(node: str) -> int:
    uri = rosgraph.Master("/test_watchdog_kill").lookupNode(node)
    code, msg, pid = xmlrpc.client.ServerProxy(uri).getPid("/test_watchdog_kill")
    if code != 1:
        raise AssertionError("getPid(%s) failed: %s" % (node, msg))
    return int(pid)


class WatchdogKillTest(unittest.TestCase):
    def test_killing_lics_node_stops_the_robot(self) -> None:
        cmd = Recorder("/cmd_vel", Twist)
        truth = Recorder("/barn_sim/ground_truth", Odometry)
        wait_for(lambda: truth.last() is not None and truth.last().twist.twist.linear.x > 0.5, 20.0,
                 "the robot to drive")
        pid = _pid_of("/lics_node")
        t_kill_ros, t_kill_wall = rospy.get_time(), time.monotonic()
        os.kill(pid, signal.SIGKILL)  # no goodbye message: the watchdog must notice the silence
        time.sleep(1.0)
        after = [(tw, tr, m) for tw, tr, m in cmd.snapshot() if tw > t_kill_wall]
        zeros = [(tw, tr) for tw, tr, m in after if m.linear.x == 0.0 and m.angular.z == 0.0]
        self.assertTrue(zeros, "no zero command after lics_node was killed")
        delay_ros = zeros[0][1] - t_kill_ros
        delay_wall = zeros[0][0] - t_kill_wall
        moving = [(tr, m.twist.twist.linear.x) for _, tr, m in truth.snapshot() if tr >= t_kill_ros]
        stopped = next((tr for tr, v in moving if abs(v) < 1e-3), None)
        self.assertIsNotNone(stopped, "the robot never came to rest")
        print("lics_node killed: zero /cmd_vel after %.3f s (ROS time), %.3f s (wall); robot at rest after %.3f s"
              % (delay_ros, delay_wall, stopped - t_kill_ros))
        self.assertLessEqual(delay_ros, MAX_STOP_DELAY, "watchdog took %.3f s" % delay_ros)
        self.assertLessEqual(delay_wall, MAX_STOP_DELAY + 0.05, "watchdog took %.3f s of wall time" % delay_wall)
        self.assertTrue(all(m.linear.x == 0.0 for tw, _, m in after if tw > zeros[0][0]), "moved again after stop")


if __name__ == "__main__":
    rospy.init_node("test_watchdog_kill")
    rostest.rosrun("lics", "watchdog_kill", WatchdogKillTest)
