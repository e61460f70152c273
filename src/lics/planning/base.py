"""The ``GlobalPlanner`` protocol, the straight start-goal plan and the planner registry.

Planners by name: ``reference`` (the world's reference path, the paper's "static" plan;
:mod:`lics.planning.reference`), ``straight`` (the straight start-goal segment, harder than the paper's setting)
and ``astar`` (A* on a rolling costmap of the scans). ``static`` is the old name of ``straight``: it still builds
the straight segment (old command lines and result folders keep their meaning) and logs a deprecation warning,
because the paper's "static" plan is the reference path.
"""

from __future__ import annotations

import importlib
import logging
from dataclasses import dataclass, field
from typing import Any, Dict, List, Optional

import numpy as np

from lics.types import Path, Pose2D, Scan

try:
    from typing import Protocol
except ImportError:  # pragma: no cover
    Protocol = object  # type: ignore[assignment,misc]

__all__ = [
    "DEPRECATED_PLANNERS",
    "GlobalPlanner",
    "PlannerError",
    "StaticPlanner",
    "StraightPlanner",
    "canonical_planner",
    "make_planner",
    "planner_names",
    "straight_path",
]

log = logging.getLogger(__name__)

# old name -> current name; still accepted (with a warning) and read in old result folders
DEPRECATED_PLANNERS: Dict[str, str] = {"static": "straight"}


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
class StraightPlanner:
    """The straight segment from the start to the goal, never replanned.

    Harder than the paper's first experiment (whose "static" plan is the world's reference path, see
    :class:`lics.planning.reference.ReferencePlanner`): the segment runs through walls a reactive planner cannot
    see around.
    """

    spacing: float = 0.05  # m between plan points
    name: str = "straight"
    _path: Optional[Path] = field(default=None, repr=False)

    def reset(self, start: Pose2D, goal: np.ndarray) -> None:
        self._path = Path(straight_path(np.array([start.x, start.y]), goal, self.spacing))

    def update(self, scan: Scan, pose: Pose2D, stamp: float) -> Path:
        if self._path is None:
            raise PlannerError("StraightPlanner.update() called before reset(start, goal)")
        return self._path


StaticPlanner = StraightPlanner  # the old class name, kept for imports

_REGISTRY: Dict[str, str] = {
    "reference": "lics.planning.reference:ReferencePlanner",
    "straight": "lics.planning.base:StraightPlanner",
    "astar": "lics.planning.astar:make_astar",
}
# planners that follow the world's own data: the factory gets ``world=`` (the others never see the world)
_NEEDS_WORLD = frozenset(["reference"])


def planner_names() -> List[str]:
    """The current planner names (deprecated aliases left out)."""
    return sorted(_REGISTRY)


def canonical_planner(name: str) -> str:
    """The current name of planner ``name`` (``static`` → ``straight``; other names unchanged)."""
    return DEPRECATED_PLANNERS.get(name, name)


def make_planner(name: str, world: Optional[Any] = None, **options: Any) -> GlobalPlanner:
    """Builds the planner registered as ``name`` (``reference``, ``straight`` or ``astar``).

    Args:
        name: a planner name; ``static`` (deprecated) builds ``straight``.
        world: the trial's :class:`lics.world.World`; only ``reference`` reads it (its reference path). It may be
            left out to check a name and options: ``reset()`` then says that the world is missing.
        **options: planner options (e.g. ``spacing=`` for ``reference`` and ``straight``).
    """
    if name in DEPRECATED_PLANNERS:
        log.warning(
            "planner %r is the old name of %r (the straight start-goal segment); the paper's static plan is "
            "'reference' (the world's reference path). Building %r.",
            name, DEPRECATED_PLANNERS[name], DEPRECATED_PLANNERS[name],
        )
        name = DEPRECATED_PLANNERS[name]
    try:
        target = _REGISTRY[name]
    except KeyError:
        raise PlannerError("unknown planner %r; known: %s" % (name, ", ".join(planner_names()))) from None
    module, _, attr = target.partition(":")
    factory = getattr(importlib.import_module(module), attr)
    if name in _NEEDS_WORLD:
        return factory(world=world, **options)
    return factory(**options)
