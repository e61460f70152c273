"""Expert and baseline local planners: FSMT motion tubes, DWA, joystick teleop."""

from __future__ import annotations
