"""``joy_teleop``: a PS4 pad on ``/joy`` → a velocity command, for joystick demonstrations.

The mapping is the core's :func:`lics.experts.teleop.joy_to_action` (teleop_twist_joy's Jackal layout: left
stick drives, right stick turns, L1 is the deadman, R1 turbo). A changed command goes out at once (so the
executed command, a human demonstration's label, follows the pad within milliseconds) and is republished at
``rate`` Hz; it
is zero while the deadman is released and when no ``/joy`` arrived for ``joy_timeout`` s (a dropped pad must
stop the robot).
"""

from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass
from typing import Optional

from lics.types import STOP, Action

__all__ = ["JoyTeleopConfig", "JoyTeleopError", "JoyTeleopNode", "main"]


class JoyTeleopError(ValueError):
    """Invalid joystick-teleop parameters."""


@dataclass(frozen=True)
class JoyTeleopConfig:
    """Parameters of ``joy_teleop`` (private namespace).

    Attributes:
        max_v, max_w: limits of the command, m/s and rad/s.
        scale_linear, scale_angular: full-stick speeds, m/s and rad/s (turbo: the limits).
        rate: republishing rate, Hz.
        joy_timeout: no ``/joy`` for this long (wall clock) → zero, s.
        output_topic: where the command goes (the noise injector's input when recording).
    """

    max_v: float = 2.0
    max_w: float = 3.14
    scale_linear: float = 0.5
    scale_angular: float = 1.4
    rate: float = 20.0
    joy_timeout: float = 0.5
    output_topic: str = "/lics/teleop_cmd"

    def check(self) -> JoyTeleopConfig:
        for name in ("max_v", "max_w", "scale_linear", "scale_angular", "rate", "joy_timeout"):
            val = getattr(self, name)
            if not (math.isfinite(val) and val > 0):
                raise JoyTeleopError("joy_teleop ~%s=%r must be a positive finite number" % (name, val))
        if not self.output_topic:
            raise JoyTeleopError("joy_teleop ~output_topic must not be empty")
        return self


class JoyTeleopNode:  # pragma: no cover - needs a joystick
    def __init__(self, config: JoyTeleopConfig) -> None:
        import rospy
        from geometry_msgs.msg import Twist
        from sensor_msgs.msg import Joy

        from lics.experts.teleop import TeleopConfig

        self.rospy = rospy
        self.cfg = config
        self.teleop = TeleopConfig(scale_linear=config.scale_linear, scale_angular=config.scale_angular,
                                   scale_linear_turbo=config.max_v, scale_angular_turbo=config.max_w,
                                   max_v=config.max_v, max_w=config.max_w).check()
        self.lock = threading.Lock()
        self.cmd = STOP
        self.joy_time = -math.inf
        self.pub = rospy.Publisher(config.output_topic, Twist, queue_size=1, tcp_nodelay=True)
        rospy.Subscriber("/joy", Joy, self._on_joy, queue_size=1)
        rospy.Timer(rospy.Duration(1.0 / config.rate), self._on_timer)

    def _on_joy(self, msg) -> None:
        from lics.experts.teleop import joy_to_action
        from lics.ros.convert import action_to_twist

        action = joy_to_action(msg.axes, msg.buttons, self.teleop)
        cmd = action if action is not None else STOP
        with self.lock:
            changed = cmd != self.cmd
            self.cmd = cmd
            self.joy_time = time.monotonic()
        if changed:  # at once, not at the next tick: the label of a demonstration follows the pad without lag
            self.pub.publish(action_to_twist(cmd))

    def _on_timer(self, _event) -> None:
        from lics.ros.convert import action_to_twist

        with self.lock:
            cmd: Action = self.cmd if time.monotonic() - self.joy_time <= self.cfg.joy_timeout else STOP
        self.pub.publish(action_to_twist(cmd))


def main(argv: Optional[list] = None) -> int:  # pragma: no cover - the nodes/joy_teleop entry point
    import rospy

    from lics.ros.params import ParamError, load_config, rospy_getter

    rospy.init_node("joy_teleop", argv=argv)
    try:
        cfg = load_config(JoyTeleopConfig, rospy_getter("~"))
    except ParamError as exc:
        rospy.logfatal("joy_teleop: %s", exc)
        return 1
    JoyTeleopNode(cfg)
    rospy.spin()
    return 0
