#!/usr/bin/env python3
"""rostest: /cmd_vel reaches the simulator 100 ms late (a relay in this node, ROS time); the stack still drives
the BARN trial to the goal without a collision, and lics_node reports its own scan-to-command delay."""

from __future__ import annotations

import statistics
import unittest

import rospy
from rt_common import Recorder, wait_for
from std_msgs.msg import Bool, Float64, String

import rostest
from lics.ros.cmd_delay import CmdDelayRelay

SCAN_AGE = 0.02  # s, the gazebo profile's scan_latency: every scan is at least this old when a command leaves


class CmdDelayTest(unittest.TestCase):
    def test_goal_reached_with_delayed_commands(self) -> None:
        delay = float(rospy.get_param("~delay", 0.1))
        relay = CmdDelayRelay("/cmd_vel", "/sim/cmd_vel", delay)
        result = Recorder("/barn_trial/result", String)
        collisions = Recorder("/collision", Bool)
        measured = Recorder("/lics_node/delay", Float64)
        dynamics = Recorder("/barn_sim/dynamics", String)
        msg = wait_for(result.last, 55.0, "the result line on /barn_trial/result")
        fields = msg.data.split()
        self.assertEqual(len(fields), 6, msg.data)
        self.assertEqual(int(fields[0]), 6)
        self.assertEqual(tuple(int(f) for f in fields[1:4]), (1, 0, 0), "trial failed: %s" % msg.data)
        self.assertFalse(any(m.data for _, _, m in collisions.snapshot()), "a /collision message was True")
        self.assertIn('"name": "gazebo"', dynamics.last().data)

        achieved = list(relay.delays)
        self.assertGreater(len(achieved), 100, "the relay forwarded %d commands" % len(achieved))
        med = statistics.median(achieved)
        self.assertTrue(delay - 0.005 <= med <= delay + 0.02,
                        "relay delay median %.3f s (wanted %.3f s)" % (med, delay))

        values = [m.data for _, _, m in measured.snapshot()]
        self.assertTrue(values, "nothing on /lics_node/delay")
        # The first commands may be late (the first policy steps); once driving, the median settles at the scan's
        # age plus the node's own latency.
        self.assertTrue(all(SCAN_AGE - 1e-3 <= v < 1.0 for v in values), "lics_node's delays: %s" % values)
        self.assertTrue(SCAN_AGE - 1e-3 <= values[-1] < 0.1,
                        "lics_node's scan-to-command delay %.3f s at the end, not in [%.3f, 0.1) s: %s"
                        % (values[-1], SCAN_AGE, values))
        print("relay: %d commands, delay median %.3f s; lics_node delay %s s" % (
            len(achieved), med, ", ".join("%.3f" % v for v in values)))


if __name__ == "__main__":
    rospy.init_node("test_cmd_delay")
    rostest.rosrun("lics", "cmd_delay", CmdDelayTest)
