"""Global planning: the planner protocol, the world's reference path, the straight plan and A* on a costmap."""

from __future__ import annotations

from lics.planning.base import (
    GlobalPlanner,
    PlannerError,
    StaticPlanner,
    StraightPlanner,
    canonical_planner,
    make_planner,
    planner_names,
)
from lics.planning.reference import ReferencePlanner, reference_path_odom

__all__ = [
    "GlobalPlanner",
    "PlannerError",
    "ReferencePlanner",
    "StaticPlanner",
    "StraightPlanner",
    "canonical_planner",
    "make_planner",
    "planner_names",
    "reference_path_odom",
]
