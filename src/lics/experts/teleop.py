"""Joystick teleoperation: ``sensor_msgs/Joy`` (PS4 pad) -> velocity command, in the ROS-free core.

The mapping follows ``teleop_twist_joy`` as the Jackal ships it for a PS4 controller (``hid-sony`` / ``joy``
driver order): the left stick's vertical axis drives forward speed, the right stick's horizontal axis turns,
nothing moves unless the deadman button (L1) is held, and holding the turbo button (R1) switches to the turbo
scales. Human demonstrations recorded this way go through the same bag reader as the expert's, with the
executed ``/cmd_vel`` as the label and only the samples where the deadman was held.

PS4 ``Joy`` layout: axes 0 left-x, 1 left-y (up = +1), 2 L2, 3 right-x (left = +1), 4 right-y, 5 R2, 6/7 d-pad;
buttons 0 ×, 1 ○, 2 △, 3 □, 4 L1, 5 R1, 6 L2, 7 R2, 8 share, 9 options, 10 PS, 11 L3, 12 R3.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional, Sequence

from lics.types import STOP, Action, Observation

__all__ = ["TeleopConfig", "TeleopError", "TeleopPolicy", "deadman_held", "joy_to_action"]


class TeleopError(ValueError):
    """An inconsistent teleop configuration."""


@dataclass(frozen=True)
class TeleopConfig:
    """Joystick layout and scales (``teleop_twist_joy`` parameter names in brackets).

    Attributes:
        axis_linear: axis for v [axis_linear.x]; left stick vertical.
        axis_angular: axis for ω [axis_angular.yaw]; right stick horizontal (left = +1 = turn left).
        deadman_button: must be held to move [enable_button]; L1.
        turbo_button: held with the deadman for the turbo scales [enable_turbo_button]; R1 (-1 disables).
        scale_linear: m/s at full stick [scale_linear.x].
        scale_angular: rad/s at full stick [scale_angular.yaw].
        scale_linear_turbo: m/s at full stick in turbo.
        scale_angular_turbo: rad/s at full stick in turbo.
        deadzone: stick readings with ``|x| <`` this are zero; the rest is rescaled to start at 0.
        max_v: the command is clipped to ``±max_v`` m/s.
        max_w: ... and ``±max_w`` rad/s.
    """

    axis_linear: int = 1
    axis_angular: int = 3
    deadman_button: int = 4
    turbo_button: int = 5
    scale_linear: float = 0.5  # m/s
    scale_angular: float = 1.4  # rad/s
    scale_linear_turbo: float = 2.0  # m/s
    scale_angular_turbo: float = 3.14  # rad/s
    deadzone: float = 0.05
    max_v: float = 2.0  # m/s
    max_w: float = 3.14  # rad/s

    def check(self) -> TeleopConfig:
        for name in ("axis_linear", "axis_angular", "deadman_button"):
            if getattr(self, name) < 0:
                raise TeleopError("TeleopConfig.%s=%d must be a valid index >= 0" % (name, getattr(self, name)))
        if self.axis_linear == self.axis_angular:
            raise TeleopError("axis_linear and axis_angular are both %d" % self.axis_linear)
        if self.turbo_button == self.deadman_button:
            raise TeleopError("turbo_button and deadman_button are both %d" % self.turbo_button)
        for name in ("scale_linear", "scale_angular", "scale_linear_turbo", "scale_angular_turbo", "max_v", "max_w"):
            v = getattr(self, name)
            if not (v > 0 and math.isfinite(v)):
                raise TeleopError("TeleopConfig.%s=%r must be positive and finite" % (name, v))
        if not 0.0 <= self.deadzone < 1.0:
            raise TeleopError("TeleopConfig.deadzone=%r must be in [0, 1)" % (self.deadzone,))
        return self


def _button(buttons: Sequence[int], index: int) -> bool:
    return 0 <= index < len(buttons) and bool(buttons[index])


def deadman_held(buttons: Sequence[int], config: TeleopConfig = TeleopConfig()) -> bool:
    """True when the deadman button is pressed (a missing button counts as released)."""
    return _button(buttons, config.deadman_button)


def _axis(axes: Sequence[float], index: int, deadzone: float) -> float:
    if not 0 <= index < len(axes):
        return 0.0
    a = float(axes[index])
    if not math.isfinite(a):
        return 0.0
    a = max(-1.0, min(1.0, a))
    if abs(a) < deadzone:
        return 0.0
    return math.copysign((abs(a) - deadzone) / (1.0 - deadzone), a)


def joy_to_action(axes: Sequence[float], buttons: Sequence[int],
                  config: TeleopConfig = TeleopConfig()) -> Optional[Action]:
    """The command for one Joy message, or ``None`` when the deadman is released (the robot should stop).

    Args:
        axes: ``Joy.axes`` (each in [-1, 1]; NaN or missing axes read 0).
        buttons: ``Joy.buttons`` (0/1).
        config: layout and scales.

    Returns:
        ``Action(v, w)`` in m/s, rad/s, clipped to the configured limits; ``None`` without the deadman.
    """
    if not deadman_held(buttons, config):
        return None
    turbo = _button(buttons, config.turbo_button)
    sv = config.scale_linear_turbo if turbo else config.scale_linear
    sw = config.scale_angular_turbo if turbo else config.scale_angular
    v = sv * _axis(axes, config.axis_linear, config.deadzone)
    w = sw * _axis(axes, config.axis_angular, config.deadzone)
    return Action(max(-config.max_v, min(config.max_v, v)), max(-config.max_w, min(config.max_w, w)))


class TeleopPolicy:
    """A :class:`~lics.policies.Policy` driven by the latest joystick message (``set_joy``).

    Stops when the deadman is released or when no Joy arrived within ``timeout`` s of the observation.
    """

    name = "teleop"

    def __init__(self, max_v: float = 2.0, max_w: float = 3.14, config: Optional[TeleopConfig] = None,
                 timeout: float = 0.5) -> None:
        base = config or TeleopConfig()
        self.config = TeleopConfig(**{**base.__dict__, "max_v": float(max_v), "max_w": float(max_w)}).check()
        self.timeout = float(timeout)
        self._joy = None
        self._stamp = -math.inf

    def reset(self) -> None:
        self._joy = None
        self._stamp = -math.inf

    def set_joy(self, axes: Sequence[float], buttons: Sequence[int], stamp: float) -> None:
        """Stores the latest ``sensor_msgs/Joy`` (axes, buttons) received at ``stamp`` s."""
        self._joy = (list(axes), list(buttons))
        self._stamp = float(stamp)

    def act(self, obs: Observation) -> Action:
        if self._joy is None or obs.stamp - self._stamp > self.timeout:
            return STOP
        cmd = joy_to_action(self._joy[0], self._joy[1], self.config)
        return STOP if cmd is None else cmd
