#!/usr/bin/env python3
"""rostest: the safety nodelet stops a robot whose policy drives into a wall, before it touches the wall."""

from __future__ import annotations

import unittest

import rospy
from geometry_msgs.msg import Twist
from nav_msgs.msg import Odometry
from rt_common import Recorder, wait_for
from std_msgs.msg import Bool, UInt8

import rostest
from lics.safety import SafetyConfig, Verdict
from lics.world import BARN_START_WORLD

WALL_Y = BARN_START_WORLD[1] + 2.5  # world y of the wall's cylinder centres (lics.ros.worlds.scene_world)
RADIUS = 0.075


class SafetyWallTest(unittest.TestCase):
    def test_robot_stops_in_front_of_the_wall(self) -> None:
        truth = Recorder("/barn_sim/ground_truth", Odometry)
        collisions = Recorder("/collision", Bool)
        verdicts = Recorder("/safety_check/verdict", UInt8)
        raw = Recorder("/lics/cmd_vel_raw", Twist)
        wait_for(lambda: truth.last() is not None and truth.last().twist.twist.linear.x > 0.5, 20.0,
                 "the robot to drive toward the wall")

        def settled() -> bool:  # stationary for 1 s of simulated time after having moved
            items = truth.snapshot()
            t_end = items[-1][1]
            recent = [m for _, t, m in items if t >= t_end - 1.0]
            return t_end - items[0][1] > 2.0 and all(abs(m.twist.twist.linear.x) < 1e-3 for m in recent)

        wait_for(settled, 20.0, "the robot to stop")
        y = truth.last().pose.pose.position.y
        front = y + SafetyConfig().length / 2
        self.assertLess(front, WALL_Y - RADIUS, "the bumper is at y=%.3f, past the wall surface" % front)
        self.assertGreater(front, WALL_Y - RADIUS - 0.5, "stopped %.2f m short: too cautious" % (WALL_Y - front))
        self.assertFalse(any(m.data for _, _, m in collisions.snapshot()), "the robot collided")
        seen = {Verdict(m.data) for _, _, m in verdicts.snapshot()}
        self.assertIn(Verdict.SCALED, seen)
        self.assertIn(Verdict.STOP, seen)
        self.assertGreater(raw.last().linear.x, 0.1, "the policy should still be pushing forward")
        print("stopped with the bumper %.3f m from the wall surface; verdicts %s"
              % (WALL_Y - RADIUS - front, sorted(v.name for v in seen)))


if __name__ == "__main__":
    rospy.init_node("test_safety_wall")
    rostest.rosrun("lics", "safety_wall", SafetyWallTest)
