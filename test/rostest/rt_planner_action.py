#!/usr/bin/env python3
"""rostest: the planner node accepts a MoveBaseAction goal and publishes a plan to it; /move_base_simple/goal
supersedes the action goal; a goal in an unknown frame is aborted with a reason."""

from __future__ import annotations

import math
import unittest

import actionlib
import rospy
from actionlib_msgs.msg import GoalStatus
from geometry_msgs.msg import PoseStamped
from move_base_msgs.msg import MoveBaseAction, MoveBaseGoal
from nav_msgs.msg import Path
from rt_common import Recorder, wait_for

import rostest
from lics.ros.convert import pose_stamped
from lics.types import Pose2D

PLAN_TOPIC = "/move_base/GlobalPlanner/plan"


def _ends_near(msg: Path, x: float, y: float, tol: float) -> bool:
    if msg is None or len(msg.poses) < 2:
        return False
    p = msg.poses[-1].pose.position
    return math.hypot(p.x - x, p.y - y) <= tol


class PlannerActionTest(unittest.TestCase):
    @classmethod
    def setUpClass(cls) -> None:
        cls.client = actionlib.SimpleActionClient("move_base", MoveBaseAction)
        assert cls.client.wait_for_server(rospy.Duration(20.0)), "no move_base action server"
        cls.plans = Recorder(PLAN_TOPIC, Path)
        cls.simple = rospy.Publisher("/move_base_simple/goal", PoseStamped, queue_size=1, latch=True)

    def test_1_action_goal_gives_a_plan(self) -> None:
        self.client.send_goal(MoveBaseGoal(target_pose=pose_stamped(Pose2D(0.0, 10.0, 1.57), "odom", rospy.get_time())))
        msg = wait_for(lambda: _ends_near(self.plans.last(), 0.0, 10.0, 0.6) and self.plans.last(), 15.0,
                       "a plan ending at the action goal (0, 10)")
        self.assertEqual(msg.header.frame_id, "odom")
        first = msg.poses[0].pose.position
        self.assertLess(math.hypot(first.x, first.y), 0.3, "the plan must start at the robot (0, 0)")
        self.assertGreater(len(msg.poses), 50)
        self.assertEqual(self.client.get_state(), GoalStatus.ACTIVE)

    def test_2_simple_goal_supersedes_the_action(self) -> None:
        self.simple.publish(pose_stamped(Pose2D(-1.0, 5.0, 0.0), "odom", rospy.get_time()))
        wait_for(lambda: _ends_near(self.plans.last(), -1.0, 5.0, 0.6), 15.0, "a plan to the simple goal (-1, 5)")
        wait_for(lambda: self.client.get_state() == GoalStatus.ABORTED, 5.0, "the action goal to be aborted")

    def test_3_unknown_frame_is_aborted(self) -> None:
        self.client.send_goal(MoveBaseGoal(target_pose=pose_stamped(Pose2D(1.0, 1.0, 0.0), "mars", rospy.get_time())))
        self.assertTrue(self.client.wait_for_result(rospy.Duration(10.0)))
        self.assertEqual(self.client.get_state(), GoalStatus.ABORTED)
        self.assertIn("mars", self.client.get_goal_status_text())


if __name__ == "__main__":
    rospy.init_node("test_planner_action")
    rostest.rosrun("lics", "planner_action", PlannerActionTest)
