"""``keyboard_teleop``: drive from a terminal (no X, no pad) -> ``/joy`` in the PS4 layout.

The keys, the deadman and the speed steps are :mod:`lics.teleop.keyboard`; the messages are those of a pad
(L1 held while a drive key is held), so ``joy_teleop``, the recording launch and the bag reader treat keyboard
and pad demonstrations alike. The node reads its standard input (``roslaunch`` in the foreground passes the
terminal on) or the terminal named by ``~tty``, and restores the terminal's settings when it exits.
"""

from __future__ import annotations

from typing import List, Optional

from lics.teleop.keyboard import KeyboardConfig, KeyboardError

__all__ = ["main"]


def main(argv: Optional[List[str]] = None) -> int:  # pragma: no cover - the nodes/keyboard_teleop entry point
    import rospy
    from sensor_msgs.msg import Joy

    from lics.ros.params import ParamError, load_config, rospy_getter
    from lics.ros.rosutil import install_ros_logging
    from lics.teleop.keyboard import KeyboardDriver

    rospy.init_node("keyboard_teleop", argv=argv)
    install_ros_logging()
    try:
        cfg = load_config(KeyboardConfig, rospy_getter("~"))
    except (ParamError, KeyboardError) as exc:
        rospy.logfatal("keyboard_teleop: %s", exc)
        return 1
    pub = rospy.Publisher("joy", Joy, queue_size=10)

    def publish(value) -> None:
        msg = Joy(axes=list(value.axes), buttons=list(value.buttons))
        msg.header.stamp = rospy.Time.now()
        msg.header.frame_id = "keyboard"
        pub.publish(msg)

    driver = KeyboardDriver(cfg, publish)
    driver.run(rospy.is_shutdown)
    if driver.quit:
        rospy.loginfo("keyboard_teleop: quit key pressed; the robot is stopped")
    return 0
