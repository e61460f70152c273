"""``keyboard_teleop``: drive from a terminal (no X, no pad) -> ``/joy`` in the PS4 layout.

The keys, the deadman and the speed steps are :mod:`lics.teleop.keyboard`; the messages are those of a pad
(L1 held while a drive key is held), so ``joy_teleop``, the recording launch and the bag reader treat keyboard
and pad demonstrations alike. The node reads its standard input (``roslaunch`` in the foreground passes the
terminal on) or the terminal named by ``~tty``, and restores the terminal's settings when it exits. With
``~view`` (default) it draws the driver's view there (:mod:`lics.teleop.view`: the scan around the robot, the
local goal of the plan, the executed command and the trial's result line), so no RViz is needed.
"""

from __future__ import annotations

import threading
from typing import Any, Dict, List, Optional

from lics.teleop.keyboard import KeyboardConfig, KeyboardError

__all__ = ["DriverView", "main"]


class DriverView:  # pragma: no cover - needs rospy; the picture itself is tested in test_keyboard.py
    """The latest scan, odometry, plan, executed command and trial result -> the view's lines."""

    def __init__(self, config: KeyboardConfig) -> None:
        import rospy
        from geometry_msgs.msg import Twist
        from nav_msgs.msg import Odometry
        from nav_msgs.msg import Path as PathMsg
        from sensor_msgs.msg import LaserScan
        from std_msgs.msg import String

        self.config = config
        self.lock = threading.Lock()
        self.latest: Dict[str, Any] = {}
        for topic, kind, key in (("/front/scan", LaserScan, "scan"), ("/odometry/filtered", Odometry, "odom"),
                                 (config.plan_topic, PathMsg, "plan"), ("/cmd_vel", Twist, "cmd"),
                                 ("/barn_trial/result", String, "result")):
            rospy.Subscriber(topic, kind, self._store, callback_args=key, queue_size=1, buff_size=1 << 20)

    def _store(self, msg: Any, key: str) -> None:
        with self.lock:
            self.latest[key] = msg

    def lines(self) -> List[str]:
        from lics.geometry import local_goal
        from lics.ros.convert import odometry_to_pose, path_from_msg
        from lics.teleop.view import render_view

        with self.lock:
            scan, odom, plan, cmd, result = (self.latest.get(k) for k in ("scan", "odom", "plan", "cmd", "result"))
        if scan is None:
            return ["waiting for /front/scan ..."]
        goal = None
        speed = ""
        if odom is not None:
            pose, vel = odometry_to_pose(odom)
            speed = "driving %.2f m/s, %.2f rad/s" % (vel.v, vel.w)
            if plan is not None and plan.poses:
                lg = local_goal(path_from_msg(plan), pose, self.config.lookahead)
                goal = (lg.x, lg.y) if lg.valid else None
        out = render_view(scan.ranges, scan.angle_min, scan.angle_increment, goal=goal)
        line = speed
        if cmd is not None:
            line += "   command %.2f m/s, %.2f rad/s" % (cmd.linear.x, cmd.angular.z)
        out.append(line)
        out.append(("trial over: %s   (world success collided timeout time score)" % result.data) if result is not None
                   else "# laser return   o robot, ^ its front   * local goal of the plan")
        return out


def main(argv: Optional[List[str]] = None) -> int:  # pragma: no cover - the nodes/keyboard_teleop entry point
    import rospy

    from lics.ros.params import ParamError, load_config, rospy_getter
    from lics.ros.rosutil import install_ros_logging, joy_publisher
    from lics.teleop.keyboard import KeyboardDriver

    rospy.init_node("keyboard_teleop", argv=argv)
    install_ros_logging()
    try:
        cfg = load_config(KeyboardConfig, rospy_getter("~"))
    except (ParamError, KeyboardError) as exc:
        rospy.logfatal("keyboard_teleop: %s", exc)
        return 1
    _, publish = joy_publisher("keyboard")

    view = DriverView(cfg) if cfg.view else None
    driver = KeyboardDriver(cfg, publish, view=view.lines if view else None)
    driver.run(rospy.is_shutdown)
    if driver.quit:
        rospy.loginfo("keyboard_teleop: quit key pressed; the robot is stopped")
    return 0
