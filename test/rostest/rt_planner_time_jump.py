#!/usr/bin/env python3
"""rostest: ROS time jumps 5 s back (fault_relay's clock_back); the planner node's move_base action server keeps
publishing /move_base/status, and a goal sent after the jump is accepted and planned."""

from __future__ import annotations

import math
import time
import unittest

import actionlib
import rospy
from actionlib_msgs.msg import GoalStatus, GoalStatusArray
from move_base_msgs.msg import MoveBaseAction, MoveBaseGoal
from nav_msgs.msg import Path
from rt_common import Recorder, wait_for
from std_msgs.msg import String

import rostest
from lics.fault_injection import CLOCK_SHIFT
from lics.ros.convert import pose_stamped
from lics.types import Pose2D

PLAN_TOPIC = "/move_base/GlobalPlanner/plan"
STATUS_HZ = 5.0  # actionlib's default status rate, Hz of ROS time


def _ends_near(msg: Path, x: float, y: float, tol: float = 0.6) -> bool:
    if msg is None or len(msg.poses) < 2:
        return False
    p = msg.poses[-1].pose.position
    return math.hypot(p.x - x, p.y - y) <= tol


class PlannerTimeJumpTest(unittest.TestCase):
    def test_status_and_goals_survive_the_clock_jumping_back(self) -> None:
        rtf = float(rospy.get_param("~rtf", 4.0))
        status = Recorder("/move_base/status", GoalStatusArray, queue_size=500)
        plans = Recorder(PLAN_TOPIC, Path)
        active = Recorder("/fault_relay/active", String)
        fault = rospy.Publisher("/fault_relay/fault", String, queue_size=10, latch=True)
        client = actionlib.SimpleActionClient("move_base", MoveBaseAction)
        wait_for(lambda: client.wait_for_server(rospy.Duration(0.5)), 30.0, "the move_base action server")
        wait_for(lambda: fault.get_num_connections(), 20.0, "fault_relay to subscribe")

        # A goal just before the jump (so that it is stamped later than any goal sent after it): planned, active.
        wait_for(lambda: rospy.get_time() > CLOCK_SHIFT + 3.0, 20.0, "ROS time past %.0f s" % (CLOCK_SHIFT + 3.0))
        client.send_goal(MoveBaseGoal(target_pose=pose_stamped(Pose2D(0.0, 10.0, 1.57), "odom", rospy.get_time())))
        wait_for(lambda: _ends_near(plans.last(), 0.0, 10.0), 15.0, "a plan to the first goal (0, 10)")
        self.assertEqual(client.get_state(), GoalStatus.ACTIVE)
        self.assertGreater(len(status.snapshot()), 3, "no /move_base/status before the jump")

        t_before = rospy.get_time()
        t_jump = time.monotonic()
        fault.publish(String(data="clock_back"))
        wait_for(lambda: rospy.get_time() < t_before - 1.0, 10.0, "ROS time to move backwards")
        wait_for(lambda: (active.last() is not None and active.last().data == "clock_back"), 5.0, "the fault")
        fault.publish(String(data="none"))  # the shift stays: the clock now runs 5 s behind the simulator
        t_back = rospy.get_time()

        # A goal sent right after the jump, stamped before the first goal, is accepted and planned.
        n_plans = len(plans.snapshot())
        client.send_goal(MoveBaseGoal(target_pose=pose_stamped(Pose2D(-1.0, 5.0, 0.0), "odom", rospy.get_time())))
        wait_for(lambda: client.get_state() in (GoalStatus.ACTIVE, GoalStatus.REJECTED, GoalStatus.PREEMPTED,
                                                GoalStatus.RECALLED, GoalStatus.ABORTED), 10.0,
                 "the server's answer to the goal sent after the jump")
        self.assertEqual(client.get_state(), GoalStatus.ACTIVE,
                         "goal after the jump not accepted: %s" % client.get_goal_status_text())
        msg = wait_for(lambda: next((m for _, _, m in plans.snapshot()[n_plans:] if _ends_near(m, -1.0, 5.0)), None),
                       15.0, "a plan to the goal sent after the jump (-1, 5)")
        stamp, now = msg.header.stamp.to_sec(), rospy.get_time()
        self.assertTrue(t_back - 0.5 <= stamp <= now + 0.1,
                        "plan stamped %.2f s, not in the new time base [%.2f, %.2f]" % (stamp, t_back, now))

        # Status keeps coming, stamped in the new time base (by the clock it arrives at), for 2 s of ROS time, and
        # lists the new goal as active.
        time.sleep(max(0.0, t_jump + 2.0 / rtf + 0.3 - time.monotonic()))
        after = [(tr, m) for tw, tr, m in status.snapshot() if tw > t_jump + 0.3]
        new_base = [m for tr, m in after if abs(m.header.stamp.to_sec() - tr) < 0.5]
        self.assertGreaterEqual(len(new_base), int(1.5 * STATUS_HZ),
                                "/move_base/status went silent after ROS time moved backwards "
                                "(%d messages since, %d stamped in the new time base)" % (len(after), len(new_base)))
        goal_id = client.gh.comm_state_machine.action_goal.goal_id.id
        self.assertTrue(any(st.status == GoalStatus.ACTIVE and st.goal_id.id == goal_id
                            for st in new_base[-1].status_list), "the new goal is not active on /move_base/status")


if __name__ == "__main__":
    rospy.init_node("test_planner_time_jump")
    rostest.rosrun("lics", "planner_time_jump", PlannerTimeJumpTest)
