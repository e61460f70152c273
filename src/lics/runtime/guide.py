"""The guide (escape memory): a light, shared way out of the loops and dead ends a reactive planner falls into.

Following the *static* straight plan through BARN's maze-like worlds, any purely reactive planner (the published
FSMT, and the LiCS network that imitates it) can circle in front of a wall forever: the goal bearing pulls it
back into the same pocket. :class:`EscapeMemory` watches progress toward the plan's end; when the distance has
not shrunk by ``progress_min`` within ``progress_window`` (or the planner reports a stuck event, e.g. FSMT's
recovery), it guides for ``escape_time`` with an A* path on a costmap of the scans seen so far (every
``memory_every``-th scan; the ``astar`` global planner's code) instead of the given plan.

Both policies use the same module: FSMT (``escape_memory``) picks its tubes toward the guide, and the recorder
stores the guide FSMT followed (``/lics/guide_plan``), so the LiCS network learns "drive toward the local goal
of the plan I am given" with labels that do not depend on memory it cannot see; ``LicsPolicy(escape=True)``
then runs the same memory at run time to choose that plan.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Optional, Tuple

import numpy as np

from lics.types import Scan

__all__ = ["EscapeConfig", "EscapeMemory"]


@dataclass(frozen=True)
class EscapeConfig:
    """Escape-memory settings (FSMT's defaults).

    Attributes:
        escape_time: how long after the last stuck event the memory path guides, s.
        progress_window: no progress toward the plan's end by ``progress_min`` within this long counts as
            stuck (loops in the open), s.
        progress_min: the progress that resets the watchdog, m.
        memory_every: integrate every N-th scan into the memory costmap.
        memory_range: the memory costmap marks returns and clears free space up to this range, m.
        memory_inflation: lethal radius of the memory costmap, m.
        inscribed_radius: the robot's inscribed radius for the costmap, m.
        replan_period: how often the memory path is replanned while it guides, s.
    """

    escape_time: float = 10.0  # s
    progress_window: float = 6.0  # s
    progress_min: float = 0.5  # m
    memory_every: int = 4
    memory_range: float = 5.0  # m
    memory_inflation: float = 0.35  # m
    inscribed_radius: float = 0.3  # m
    replan_period: float = 0.5  # s

    def check(self) -> EscapeConfig:
        for name in ("escape_time", "progress_window", "memory_range", "memory_inflation", "inscribed_radius",
                     "replan_period"):
            v = getattr(self, name)
            if not (v > 0 and math.isfinite(v)):
                raise ValueError("escape %s=%r must be positive and finite" % (name, v))
        if not (self.progress_min >= 0 and math.isfinite(self.progress_min)) or self.memory_every < 1:
            raise ValueError("escape progress_min=%r must be >= 0 and memory_every=%r >= 1"
                             % (self.progress_min, self.memory_every))
        return self


class EscapeMemory:
    """Progress watchdog + memory costmap + A* escape path (see the module docstring).

    Args:
        config: the settings.
        background: replan the memory path in a worker thread (the numba A* kernel releases the GIL) and guide
            with the latest finished path meanwhile, so a control loop never waits for a search (a search on
            a cluttered memory map can take tens of ms); the ROS node uses this. ``False`` (simulation,
            benchmarks): replan in the caller, deterministic.
    """

    def __init__(self, config: Optional[EscapeConfig] = None, background: bool = False) -> None:
        self.config = (config or EscapeConfig()).check()
        self.background = bool(background)
        self._pool: Optional[Any] = None
        self._future: Optional[Any] = None
        self.reset()

    def reset(self) -> None:
        """Forgets the map and the watchdog (start of a trial)."""
        if self._future is not None:
            self._future.result()  # never drop a search that still reads the old map
        self._future = None
        self._last_path: Optional[np.ndarray] = None
        self._astar: Optional[Any] = None
        self.last_stuck = -math.inf
        self._replanned = -math.inf
        self._steps = 0
        self._best_dist = math.inf
        self._best_t = 0.0

    def stuck(self, now: float) -> None:
        """A stuck event reported by the planner (guides from now on, with a fresh path)."""
        self.last_stuck = now
        self._replanned = -math.inf

    def way_out(self, pose: Any, now: float) -> Optional[np.ndarray]:
        """A stuck event that wants the way out at once: the memory path from ``pose`` as ``(n, 2)`` odom points,
        or None (no map yet, no path). Searches now in the caller; in ``background`` mode it never waits and
        gives the latest finished path (a fresh search starts for the next step)."""
        self.stuck(now)
        if self._astar is None:
            return None
        if self.background:
            return self._path_background(pose, now)
        self._astar.replan(pose, now)
        self._replanned = now
        return self._found()

    def guiding(self, now: float) -> bool:
        return now - self.last_stuck <= self.config.escape_time

    def guide(self, scan: Scan, pose: Any, pts: np.ndarray, now: float) -> Tuple[np.ndarray, bool]:
        """Integrates the scan, watches progress; returns ``(plan points to follow, whether the memory guides)``.

        ``pts`` are the given plan's ``(n, 2)`` odom points; the guide is the memory path while escaping, else
        ``pts`` itself.
        """
        self._remember(scan, pose, pts)
        self._watch(pose, pts, now)
        if self.guiding(now):
            path = self._path(pose, now)
            if path is not None:
                return path, True
        return pts, False

    def _remember(self, scan: Scan, pose: Any, pts: np.ndarray) -> None:
        from lics.planning.astar import make_astar

        cfg = self.config
        goal = pts[-1]
        if self._astar is None:
            self._astar = make_astar(
                replan_period=cfg.replan_period,
                mark_range=cfg.memory_range,
                clear_range=cfg.memory_range,
                inflation_radius=cfg.memory_inflation,
                inscribed_radius=min(cfg.memory_inflation, cfg.inscribed_radius),
            )
            self._astar.reset(pose, goal)
        elif np.hypot(*(self._astar.goal - goal)) > 0.5:
            self._astar.goal = np.asarray(goal, dtype=np.float64).copy()
        self._steps += 1
        if self._steps % cfg.memory_every == 0 and self._future is None:  # not while a search reads the map
            cm = self._astar.costmap
            cm.follow(cm.wanted_center(np.array([pose.x, pose.y]), self._astar.goal))
            cm.update(scan, pose)

    def _watch(self, pose: Any, pts: np.ndarray, now: float) -> None:
        cfg = self.config
        dist = math.hypot(pose.x - pts[-1, 0], pose.y - pts[-1, 1])
        if dist < self._best_dist - cfg.progress_min or not math.isfinite(self._best_dist):
            self._best_dist, self._best_t = dist, now
        elif now - self._best_t > cfg.progress_window:
            if now - self.last_stuck > cfg.escape_time:
                self._replanned = -math.inf
            self.last_stuck = now
            self._best_dist, self._best_t = dist, now

    def _path(self, pose: Any, now: float) -> Optional[np.ndarray]:
        if self.background:
            return self._path_background(pose, now)
        if now - self._replanned >= self.config.replan_period:
            self._astar.replan(pose, now)
            self._replanned = now
        return self._found()

    def _found(self) -> Optional[np.ndarray]:
        """The memory planner's latest path as ``(n, 2)`` points, or None when it has none."""
        path = self._astar.path
        return np.asarray(path.points, dtype=np.float64) if path is not None and len(path) else None

    def _path_background(self, pose: Any, now: float) -> Optional[np.ndarray]:
        if self._future is not None and self._future.done():
            self._future.result()  # re-raises a failed search here, in the caller
            self._future = None
            self._last_path = self._found()
        if self._future is None and now - self._replanned >= self.config.replan_period:
            if self._pool is None:
                from concurrent.futures import ThreadPoolExecutor

                self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="lics-escape")
            self._future = self._pool.submit(self._astar.replan, pose, now)
            self._replanned = now
        return self._last_path


