#!/usr/bin/env python3
"""rostest: the whole stack drives a BARN trial to the goal without collision (asserted on the result line)."""

from __future__ import annotations

import os
import unittest

import rospy
from rt_common import Recorder, wait_for
from std_msgs.msg import Bool, String

import rostest


class ClosedLoopTest(unittest.TestCase):
    def test_goal_reached_without_collision(self) -> None:
        result = Recorder("/barn_trial/result", String)
        collisions = Recorder("/collision", Bool)
        msg = wait_for(result.last, 50.0, "the result line on /barn_trial/result")
        fields = msg.data.split()
        self.assertEqual(len(fields), 6, msg.data)
        world_idx, success, collided, timeout = (int(f) for f in fields[:4])
        time_s, nav_metric = float(fields[4]), float(fields[5])
        self.assertEqual(world_idx, 6)
        self.assertEqual((success, collided, timeout), (1, 0, 0), "trial failed: %s" % msg.data)
        self.assertTrue(0.0 < time_s < 30.0, msg.data)
        self.assertTrue(0.0 < nav_metric <= 0.5, msg.data)
        self.assertFalse(any(m.data for _, _, m in collisions.snapshot()), "a /collision message was True")
        out_file = rospy.get_param("/out_file")
        with open(out_file, encoding="utf-8") as f:
            self.assertEqual(f.read().splitlines()[-1], msg.data, "out.txt does not end with the result line")
        os.remove(out_file)


if __name__ == "__main__":
    rospy.init_node("test_closed_loop")
    rostest.rosrun("lics", "closed_loop", ClosedLoopTest)
