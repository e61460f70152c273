"""Human input devices for demonstrations, without the ROS ``joy`` package: a gamepad driver (Linux joystick
interface ``/dev/input/jsN``, or evdev) and a terminal keyboard teleop. Both produce the PS4 ``sensor_msgs/Joy``
layout that :mod:`lics.experts.teleop` maps to velocity commands. ROS-free; the nodes live in :mod:`lics.ros`.
"""

from __future__ import annotations
