"""The ``GlobalPlanner`` protocol, the static straight-line plan and the planner registry."""

from __future__ import annotations

import importlib
from dataclasses import dataclass, field
from typing import Any, Dict, List, Optional

import numpy as np

from lics.types import Path, Pose2D, Scan

try:
    from typing import Protocol
except ImportError:  # pragma: no cover
    Protocol = object  # type: ignore[assignment,misc]

__all__ = ["GlobalPlanner", "PlannerError", "StaticPlanner", "make_planner", "planner_names", "straight_path"]


class PlannerError(ValueError):
    """Unknown planner name or invalid planner options."""


class GlobalPlanner(Protocol):
    """Produces the global plan (odom frame) from what the robot has seen so far.

    The planner never reads the world file: only scans and odometry (as move_base in the BARN stack).
    """

    name: str

    def reset(self, start: Pose2D, goal: np.ndarray) -> None:
        """Starts a new navigation task from ``start`` to ``goal`` ``(2,)`` (both odom)."""

    def update(self, scan: Scan, pose: Pose2D, stamp: float) -> Path:
        """Integrates a scan taken at ``pose`` and returns the current plan (replanning when due)."""


def straight_path(start: np.ndarray, goal: np.ndarray, spacing: float = 0.05) -> np.ndarray:
    """Points ``(n, 2)`` every ``spacing`` metres on the segment from ``start`` to ``goal`` (both included)."""
    a = np.asarray(start, dtype=np.float64)[:2]
    b = np.asarray(goal, dtype=np.float64)[:2]
    n = max(2, int(np.ceil(np.hypot(*(b - a)) / spacing)) + 1)
    t = np.linspace(0.0, 1.0, n)[:, None]
    return a[None, :] * (1.0 - t) + b[None, :] * t


@dataclass
class StaticPlanner:
    """The paper's first experiment: the straight segment from the start to the goal, never replanned."""

    spacing: float = 0.05  # m between plan points
    name: str = "static"
    _path: Optional[Path] = field(default=None, repr=False)

    def reset(self, start: Pose2D, goal: np.ndarray) -> None:
        self._path = Path(straight_path(np.array([start.x, start.y]), goal, self.spacing))

    def update(self, scan: Scan, pose: Pose2D, stamp: float) -> Path:
        if self._path is None:
            raise PlannerError("StaticPlanner.update() called before reset(start, goal)")
        return self._path


_REGISTRY: Dict[str, str] = {
    "static": "lics.planning.base:StaticPlanner",
    "astar": "lics.planning.astar:make_astar",
}


def planner_names() -> List[str]:
    return sorted(_REGISTRY)


def make_planner(name: str, **options: Any) -> GlobalPlanner:
    """Builds the planner registered as ``name`` (``static`` or ``astar``)."""
    try:
        target = _REGISTRY[name]
    except KeyError:
        raise PlannerError("unknown planner %r; known: %s" % (name, ", ".join(planner_names()))) from None
    module, _, attr = target.partition(":")
    return getattr(importlib.import_module(module), attr)(**options)
