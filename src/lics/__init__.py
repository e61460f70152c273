"""LiCS: Learned-imitation on Cluttered Space, a learned local planner for the BARN Challenge."""

from __future__ import annotations

__version__ = "0.3.0"
