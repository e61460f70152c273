"""Fast 2D simulator of the BARN setting: Jackal kinematics, footprint collision, LiDAR ray casting."""

from __future__ import annotations

from lics.sim.simulator import JACKAL_LENGTH, JACKAL_WIDTH, SimConfig, SimError, Simulator

__all__ = ["JACKAL_LENGTH", "JACKAL_WIDTH", "SimConfig", "SimError", "Simulator"]
