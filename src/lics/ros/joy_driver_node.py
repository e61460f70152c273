"""``joy_driver``: a gamepad on ``/dev/input/jsN`` (or evdev) -> ``/joy`` (``sensor_msgs/Joy``), as ``joy_node``.

The package's stand-in for the ROS ``joy`` package's ``joy_node``, which Debian does not ship: the same private
parameters (``dev``, ``deadzone``, ``autorepeat_rate``, ``coalesce_interval``), the same messages. The driver
itself is the ROS-free :class:`lics.teleop.joystick.JoystickDriver`; this node only builds ``Joy`` messages.
Started with ``--prefer-joy-node`` (``record_joystick.launch driver:=auto``), it replaces itself with the real
``joy_node`` when the ``joy`` package is installed, under the same name and parameters.
"""

from __future__ import annotations

import os
import sys
from dataclasses import dataclass
from typing import List, Optional

from lics.teleop.joystick import JoystickConfig, JoystickError

__all__ = ["JoyDriverConfig", "find_joy_node", "main"]


@dataclass(frozen=True)
class JoyDriverConfig:
    """Parameters of ``joy_driver`` (private namespace); see :class:`lics.teleop.joystick.JoystickConfig`.

    Attributes:
        dev: the device (``/dev/input/jsN``, a FIFO or a file of js events, or ``/dev/input/eventN``).
        deadzone, autorepeat_rate (Hz), coalesce_interval (s), reopen_period (s): as ``JoystickConfig``.
        axes, buttons: minimum sizes of the message (PS4: 8, 13).
        axis_map, button_map: Joy index j reads device index map[j] (empty: identity, the PS4 layout).
        frame_id: ``header.frame_id`` of the messages.
    """

    dev: str = "/dev/input/js0"
    deadzone: float = 0.05
    autorepeat_rate: float = 20.0
    coalesce_interval: float = 0.001
    reopen_period: float = 1.0
    axes: int = 8
    buttons: int = 13
    axis_map: tuple = ()
    button_map: tuple = ()
    frame_id: str = "joy"

    def joystick(self) -> JoystickConfig:
        return JoystickConfig(dev=self.dev, deadzone=self.deadzone, autorepeat_rate=self.autorepeat_rate,
                              coalesce_interval=self.coalesce_interval, reopen_period=self.reopen_period,
                              axes=self.axes, buttons=self.buttons, axis_map=tuple(self.axis_map or ()),
                              button_map=tuple(self.button_map or ()))

    def check(self) -> JoyDriverConfig:
        try:
            self.joystick().check()
        except JoystickError as exc:
            raise JoystickError("joy_driver: %s" % exc) from None
        return self


def find_joy_node() -> Optional[str]:
    """The ``joy_node`` executable of the ROS ``joy`` package, or None when it is not installed."""
    try:
        import roslib.packages

        found = roslib.packages.find_node("joy", "joy_node")
    except Exception:  # rospkg.ResourceNotFound and friends: no such package
        return None
    return found[0] if found else None


def main(argv: Optional[List[str]] = None) -> int:  # pragma: no cover - the nodes/joy_driver entry point
    argv = list(sys.argv if argv is None else argv)
    if "--prefer-joy-node" in argv:
        argv.remove("--prefer-joy-node")
        joy_node = find_joy_node()
        if joy_node:
            print("joy_driver: the ROS joy package is installed; running %s instead" % joy_node, flush=True)
            os.execv(joy_node, [joy_node] + argv[1:])
    import rospy

    from lics.ros.params import ParamError, load_config, rospy_getter
    from lics.ros.rosutil import install_ros_logging, joy_publisher
    from lics.teleop.joystick import JoystickDriver

    rospy.init_node("joy_node", argv=argv)
    install_ros_logging()
    try:
        cfg = load_config(JoyDriverConfig, rospy_getter("~"))
    except (ParamError, JoystickError) as exc:
        rospy.logfatal("joy_driver: %s", exc)
        return 1
    pub, publish = joy_publisher(cfg.frame_id)

    rospy.loginfo("joy_driver: %s -> %s (deadzone %.2f, autorepeat %.0f Hz)", cfg.dev, pub.resolved_name,
                  cfg.deadzone, cfg.autorepeat_rate)
    JoystickDriver(cfg.joystick(), publish).run(rospy.is_shutdown)
    return 0
