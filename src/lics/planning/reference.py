"""The world's reference path as the global plan: the paper's "static" experiment.

The paper's first experiment runs LiCS with a "static global planner (static local goal from starting location
to the global goal, given by the dataset)": the plan is the reference path BARN ships with every world
(``path_N.npy``), handed to the policy once and never replanned. :class:`ReferencePlanner` does exactly that, in
``odom``: through the true cell centres as :meth:`lics.world.World.path_points` draws them, start and goal
included, densified to ``spacing`` along the same polyline (every original vertex is kept).

The ``odom`` frame keeps the world's axes with its origin at the spawn point (``../shared/DESIGN.md`` §3), so a
world point ``p`` is ``p - spawn`` in ``odom``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Optional

import numpy as np

from lics.planning.base import PlannerError
from lics.types import Path, Pose2D, Scan
from lics.world import BARN_START_WORLD

__all__ = ["ReferencePlanner", "densify", "reference_path_odom"]


def densify(points: np.ndarray, spacing: float) -> np.ndarray:
    """The polyline ``points (n, 2)`` with extra points so that no two neighbours are farther than ``spacing``.

    Every input vertex is kept (in order); repeated vertices are dropped.
    """
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    if len(pts) < 2:
        return pts.copy()
    keep = np.ones(len(pts), dtype=bool)
    keep[1:] = np.any(np.abs(np.diff(pts, axis=0)) > 1e-12, axis=1)
    pts = pts[keep]
    out = [pts[:1]]
    for a, b in zip(pts[:-1], pts[1:]):
        n = max(1, int(np.ceil(np.hypot(*(b - a)) / spacing)))
        t = np.arange(1, n + 1, dtype=np.float64)[:, None] / n
        out.append(a[None, :] * (1.0 - t) + b[None, :] * t)
    return np.vstack(out)


def reference_path_odom(world: Any, spacing: float = 0.05) -> np.ndarray:
    """The reference path of ``world`` in ``odom``, ``(m, 2)`` m, from the spawn point to the goal.

    Raises:
        PlannerError: the world has no reference path (``path_N.npy``).
    """
    pts = world.path_points() if world is not None else np.zeros((0, 2))
    if len(pts) < 2:
        raise PlannerError(
            "planner 'reference' follows the world's reference path, but %s has none (path_N.npy missing); "
            "use --planner astar or straight for this world" % (getattr(world, "name", "no world"),)
        )
    spawn = getattr(world, "start", BARN_START_WORLD)  # a DynaBARN world spawns elsewhere (its straight line)
    return densify(pts - np.asarray(spawn[:2], dtype=np.float64), spacing)


@dataclass
class ReferencePlanner:
    """The world's reference path (``path_N.npy``) in ``odom``, from the spawn point to the goal, never replanned.

    Args:
        world: the trial's :class:`lics.world.World` (given by :func:`lics.planning.base.make_planner`); may be
            ``None`` to check options, then :meth:`reset` says that it is missing.
        spacing: largest distance between plan points, m.
        worlds_dir, world_idx: where to load the world from when ``world`` is not given (the ROS planner node:
            ``planner_options: {worlds_dir: /path/to/BARN, world_idx: 0}``).
    """

    world: Optional[Any] = field(default=None, repr=False)
    spacing: float = 0.05  # m between plan points
    worlds_dir: str = ""
    world_idx: int = -1
    name: str = "reference"
    _path: Optional[Path] = field(default=None, repr=False)

    def __post_init__(self) -> None:
        if not (self.spacing > 0 and np.isfinite(self.spacing)):
            raise PlannerError("reference planner spacing=%r must be a positive distance in m" % (self.spacing,))
        if self.world is None and self.worlds_dir:
            from lics.world import load_world

            if int(self.world_idx) < 0:
                raise PlannerError("reference planner worlds_dir=%r needs world_idx >= 0" % (self.worlds_dir,))
            self.world = load_world(self.worlds_dir, int(self.world_idx))

    def reset(self, start: Pose2D, goal: np.ndarray) -> None:
        if self.world is None:
            raise PlannerError("planner 'reference' needs the world: build it with make_planner('reference', world=W)")
        self._path = Path(reference_path_odom(self.world, self.spacing))

    def update(self, scan: Scan, pose: Pose2D, stamp: float) -> Path:
        if self._path is None:
            raise PlannerError("ReferencePlanner.update() called before reset(start, goal)")
        return self._path
