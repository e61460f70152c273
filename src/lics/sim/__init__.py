"""Fast 2D simulator of the BARN setting: Jackal kinematics, footprint collision, LiDAR ray casting; moving
obstacles (DynaBARN) included."""

from __future__ import annotations

from lics.sim.simulator import JACKAL_LENGTH, JACKAL_WIDTH, SimConfig, SimError, Simulator, animation_phase

__all__ = ["JACKAL_LENGTH", "JACKAL_WIDTH", "SimConfig", "SimError", "Simulator", "animation_phase"]
