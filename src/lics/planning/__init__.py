"""Global planning: the planner protocol, the static straight plan and A* on a rolling costmap."""

from __future__ import annotations

from lics.planning.base import GlobalPlanner, PlannerError, StaticPlanner, make_planner, planner_names

__all__ = ["GlobalPlanner", "PlannerError", "StaticPlanner", "make_planner", "planner_names"]
