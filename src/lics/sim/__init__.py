"""Fast 2D simulator of the BARN setting: Jackal kinematics, footprint collision, LiDAR ray casting."""

from __future__ import annotations
