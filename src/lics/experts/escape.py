"""Escape memory: a light, shared way out of the loops and dead ends a reactive local planner falls into.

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
from collections import deque
from dataclasses import dataclass
from typing import Any, Deque, Optional, Tuple

import numpy as np

from lics.safety import SafetyConfig, time_to_collision
from lics.types import Scan

__all__ = ["EscapeConfig", "EscapeMemory", "StallConfig", "StallRecovery"]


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


@dataclass(frozen=True)
class StallConfig:
    """When a learned policy stalls in front of an obstacle, and how it gets out.

    Attributes:
        stall_time: the measured speed below ``stall_speed`` and the measured turn rate below ``stall_turn``
            this long counts as a stall (whether the policy commands nothing or its command is held back), s.
        stall_speed: m/s.  stall_turn: rad/s.
        recover_time: how long one recovery lasts, s.
        rotate_speed: in-place rotation rate of a recovery, rad/s.
        backup_speed: backing-up speed when the footprint can turn neither way, m/s.
        memory_time, memory_radius: returns within ``memory_radius`` of the robot seen during the last
            ``memory_time`` (kept in odom, every fifth scan) are checked too, so a turn or a reversal does not
            sweep into what the laser's blind rear sector hides now (needs the pose), s / m.
    """

    stall_time: float = 1.0  # s
    stall_speed: float = 0.05  # m/s
    stall_turn: float = 0.3  # rad/s
    recover_time: float = 1.2  # s
    rotate_speed: float = 1.2  # rad/s
    backup_speed: float = 0.2  # m/s
    memory_time: float = 3.0  # s
    memory_radius: float = 1.0  # m


class StallRecovery:
    """FSMT's recovery for a policy that has none: a network whose labels average "turn left" and "turn right"
    in front of an obstacle can command (0, 0) for ever. After ``stall_time`` of standing still it rotates in
    place toward the more open side for ``recover_time`` (the other way when the footprint cannot turn that way,
    checked with the safety layer's exact swept rectangle ``footprint``; backs up when it can turn neither way),
    then hands back to the policy.

    A stall is judged on what the robot does, not only on what the policy says: a command that is not executed
    (a safety layer downstream holds the robot in front of a gap the network keeps driving at) leaves the
    measured speed and turn rate at zero for ``stall_time`` too, and gets the same recovery."""

    def __init__(self, config: Optional[StallConfig] = None, footprint: Optional[SafetyConfig] = None) -> None:
        self.config = config or StallConfig()
        self.footprint = (footprint or SafetyConfig()).check()
        self.reset()

    def reset(self) -> None:
        self._still_since: Optional[float] = None
        self._until = -math.inf
        self._cmd = (0.0, 0.0)
        self.recoveries = 0
        self._memory: Deque[Tuple[float, np.ndarray]] = deque()  # (stamp, (n, 2) odom points)
        self._calls = 0

    def _remember(self, scan: Scan, pose: Any, now: float) -> None:
        """Keeps the returns near the robot in odom (every fifth scan), forgets those older than memory_time."""
        cfg = self.config
        while self._memory and now - self._memory[0][0] > cfg.memory_time:
            self._memory.popleft()
        self._calls += 1
        if self._calls % 5 != 1:
            return
        pts = scan.points_base()
        near = pts[np.hypot(pts[:, 0], pts[:, 1]) <= cfg.memory_radius]
        self._memory.append((now, pose.to_parent(near)))

    def _recalled(self, pose: Any) -> np.ndarray:
        """The remembered returns in base_link at ``pose``, ``(n, 2)``."""
        if not self._memory:
            return np.zeros((0, 2))
        return pose.to_local(np.concatenate([p for _, p in self._memory]))

    def reverse_blocked(self, v: float, w: float, pose: Any) -> bool:
        """Whether backing up with ``(v < 0, w)`` sweeps into a remembered return within the safety horizon (the
        laser does not see behind the robot, so neither does the safety layer; the memory has seen it)."""
        if v >= 0.0 or pose is None or not self._memory:
            return False
        return time_to_collision(self._recalled(pose), v, w, self.footprint) < self.footprint.horizon

    def filter(self, v: float, w: float, scan: Scan, measured_v: float, now: float,
               measured_w: float = 0.0, pose: Any = None) -> Tuple[float, float, bool]:
        """``(v, w)`` the policy wants, the measured ``measured_v`` / ``measured_w`` (odometry) and the robot's
        ``pose`` in odom (optional: without it nothing is remembered) -> ``(v, w, recovering)`` to execute."""
        cfg = self.config
        if pose is not None:
            self._remember(scan, pose, now)
        if now < self._until:
            return self._cmd[0], self._cmd[1], True
        # standing still: the robot does not move (whatever was commanded) and does not turn
        still = abs(measured_v) < cfg.stall_speed and abs(measured_w) < cfg.stall_turn
        if not still:
            self._still_since = None
            return v, w, False
        if self._still_since is None:
            self._still_since = now
        if now - self._still_since < cfg.stall_time:
            return v, w, False
        # turn toward the side whose nearest returns (closest tenth) are farther away (no return = open), if the
        # footprint can turn that way for the safety horizon (the exact swept rectangle of lics.safety, which
        # would stop a blocked turn anyway); else the other way; else back up, if that is free
        pts = scan.points_base(max_range=3.0)  # (n, 2) returns in base_link
        d = np.hypot(pts[:, 0], pts[:, 1])
        left, right = _clearance(d[pts[:, 1] > 0]), _clearance(d[pts[:, 1] < 0])
        if pose is not None:
            pts = np.concatenate([pts, self._recalled(pose)])  # what the laser saw around here lately, too
        first = cfg.rotate_speed if left >= right else -cfg.rotate_speed
        horizon = self.footprint.horizon
        self._cmd = (0.0, 0.0)  # boxed in: wait (the policy, or the escape guide, may find a way)
        for turn in (first, -first):
            if time_to_collision(pts, 0.0, turn, self.footprint) >= horizon:
                self._cmd = (0.0, turn)
                break
        else:
            if time_to_collision(pts, -cfg.backup_speed, 0.0, self.footprint) >= horizon:
                self._cmd = (-cfg.backup_speed, 0.0)
        self._until = now + cfg.recover_time
        self._still_since = None
        self.recoveries += 1
        return self._cmd[0], self._cmd[1], True


def _clearance(d: np.ndarray) -> float:
    """Mean of the closest tenth of the distances ``d`` (m); 9 m when there are none."""
    return float(np.sort(d)[: max(1, len(d) // 10)].mean()) if len(d) else 9.0
