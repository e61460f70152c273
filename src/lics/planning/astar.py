"""A* global planner on the rolling scan costmap (the BARN stack's move_base global planner, in miniature).

The planner sees only scans and odometry (never the world file). Every ``update`` integrates the scan into a
:class:`~lics.planning.costmap.Costmap`; it replans at ``replan_period`` or at once when the current plan runs
through a lethal cell within ``check_distance`` ahead of the robot. The search is 8-connected A* with the
Euclidean heuristic (admissible: every step costs at least its length), step costs scaled by the costmap's
inflation penalty. The kernel is compiled with numba when it is installed (a pure-Python fallback runs the
same code otherwise).

Failure is a result, not an exception: when no path exists (the robot boxed in by inflated cells, the goal
walled off), :meth:`AStarPlanner.update` keeps the last plan (or the straight segment to the goal before the
first one) and logs a throttled warning; :func:`plan_on_grid` returns ``PlanResult(found=False)``.
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass, field, fields, replace
from typing import Any, Dict, Optional

import numpy as np

from lics.planning.base import straight_path
from lics.planning.costmap import Costmap, CostmapConfig
from lics.types import Path, Pose2D, Scan

try:
    import numba
except ImportError:  # pragma: no cover - numba is in requirements.txt; the fallback is slow but correct
    numba = None

__all__ = ["AStarConfig", "AStarError", "AStarPlanner", "PlanResult", "make_astar", "plan_on_grid", "smooth_path"]

LOG = logging.getLogger(__name__)


class AStarError(ValueError):
    """Invalid A* configuration or grid."""


@dataclass(frozen=True)
class AStarConfig:
    """Parameters of the A* planner (SI units).

    Attributes:
        replan_period: replan at least this often, s (move_base's planner_frequency = 1 / period).
        min_replan_period: never replan more often than this, even when the plan is blocked, s.
        check_distance: a plan blocked within this distance ahead of the robot triggers a replan, m.
        check_skip: plan points closer than this to the robot are not checked (the robot may sit in the
            inflation band itself), m.
        goal_tolerance: a lethal goal cell is replaced by the nearest free cell within this radius, m.
        smoothing: moving-average window over the raw cell path, cells (≤ 1: off).
        spacing: spacing of the returned plan points, m.
        costmap: the costmap parameters.
    """

    replan_period: float = 0.5  # s
    min_replan_period: float = 0.1  # s
    check_distance: float = 3.0  # m
    check_skip: float = 0.35  # m
    goal_tolerance: float = 1.0  # m
    smoothing: int = 9  # cells
    spacing: float = 0.05  # m
    costmap: CostmapConfig = field(default_factory=CostmapConfig)

    def check(self) -> AStarConfig:
        """Raises :class:`AStarError` on inconsistent values; returns ``self``."""
        if not (self.replan_period > 0 and self.min_replan_period >= 0):
            raise AStarError("replan_period must be > 0 and min_replan_period ≥ 0")
        if self.min_replan_period > self.replan_period:
            raise AStarError(
                "min_replan_period (%r s) exceeds replan_period (%r s)" % (self.min_replan_period, self.replan_period)
            )
        if self.check_distance < 0 or self.check_skip < 0 or self.goal_tolerance < 0:
            raise AStarError("check_distance, check_skip and goal_tolerance must be ≥ 0")
        if self.smoothing < 0:
            raise AStarError("smoothing=%r cells must be ≥ 0" % (self.smoothing,))
        if not (0 < self.spacing <= 1.0):
            raise AStarError("spacing=%r m must be in (0, 1]" % (self.spacing,))
        try:
            self.costmap.check()
        except ValueError as exc:
            raise AStarError("costmap: %s" % exc) from exc
        return self


@dataclass(frozen=True)
class PlanResult:
    """Outcome of one search.

    Attributes:
        found: whether a path was found.
        cells: ``(n, 2)`` int64 ``(ix, iy)`` from start to goal (empty when not found).
        cost: path cost in cell units (inf when not found).
        expanded: nodes expanded.
        message: why the search failed (empty on success).
    """

    found: bool
    cells: np.ndarray
    cost: float
    expanded: int
    message: str = ""


# ---------------------------------------------------------------------------------------------- kernel
def _astar_kernel(blocked, dist, cost, nx, ny, start, goal, heap_cap):  # pragma: no cover - compiled
    """A* over a flat grid. blocked/dist/cost: (ny*nx,). Returns (parent (N,) int64, g_goal, expanded).

    A blocked cell may be entered only from a cell at most as far from obstacles (``dist[n] ≥ dist[cur]``), so
    a start inside the inflation band can climb out but a free cell never steps into it.
    """
    n_cells = nx * ny
    inf = np.inf
    g = np.full(n_cells, inf)
    closed = np.zeros(n_cells, dtype=np.uint8)
    parent = np.full(n_cells, -1, dtype=np.int64)
    hk = np.empty(heap_cap, dtype=np.float64)
    hv = np.empty(heap_cap, dtype=np.int64)
    size = 0
    gx = goal % nx
    gy = goal // nx
    g[start] = 0.0
    hk[0] = math.hypot(start % nx - gx, start // nx - gy)
    hv[0] = start
    size = 1
    dxs = (1, -1, 0, 0, 1, 1, -1, -1)
    dys = (0, 0, 1, -1, 1, -1, 1, -1)
    lens = (1.0, 1.0, 1.0, 1.0, math.sqrt(2.0), math.sqrt(2.0), math.sqrt(2.0), math.sqrt(2.0))
    expanded = 0
    while size > 0:
        # pop min
        cur = hv[0]
        size -= 1
        if size > 0:
            k = hk[size]
            v = hv[size]
            i = 0
            while True:
                c = 2 * i + 1
                if c >= size:
                    break
                if c + 1 < size and hk[c + 1] < hk[c]:
                    c += 1
                if hk[c] < k:
                    hk[i] = hk[c]
                    hv[i] = hv[c]
                    i = c
                else:
                    break
            hk[i] = k
            hv[i] = v
        if closed[cur]:
            continue
        closed[cur] = 1
        expanded += 1
        if cur == goal:
            return parent, g[goal], expanded
        cx = cur % nx
        cy = cur // nx
        for j in range(8):
            x = cx + dxs[j]
            y = cy + dys[j]
            if x < 0 or y < 0 or x >= nx or y >= ny:
                continue
            nb = y * nx + x
            if closed[nb]:
                continue
            if blocked[nb] and dist[nb] < dist[cur]:
                continue
            ng = g[cur] + lens[j] * 0.5 * (cost[cur] + cost[nb])
            if ng < g[nb]:
                g[nb] = ng
                parent[nb] = cur
                if size >= hk.shape[0]:
                    hk = np.concatenate((hk, np.empty(hk.shape[0], dtype=np.float64)))
                    hv = np.concatenate((hv, np.empty(hv.shape[0], dtype=np.int64)))
                key = ng + math.hypot(x - gx, y - gy)
                i = size
                size += 1
                while i > 0:
                    p = (i - 1) // 2
                    if hk[p] > key:
                        hk[i] = hk[p]
                        hv[i] = hv[p]
                        i = p
                    else:
                        break
                hk[i] = key
                hv[i] = nb
    return parent, inf, expanded


if numba is not None:
    _astar_compiled = numba.njit(cache=True, nogil=True)(_astar_kernel)
else:  # pragma: no cover
    _astar_compiled = _astar_kernel


def plan_on_grid(
    blocked: np.ndarray,
    start: tuple,
    goal: tuple,
    cost: Optional[np.ndarray] = None,
    distance: Optional[np.ndarray] = None,
) -> PlanResult:
    """8-connected A* on a grid.

    Args:
        blocked: ``(ny, nx)`` bool, cells that may not be entered.
        start: ``(ix, iy)`` start cell.
        goal: ``(ix, iy)`` goal cell.
        cost: ``(ny, nx)`` step-cost multipliers ≥ 1 (default all 1: plain shortest path).
        distance: ``(ny, nx)`` obstacle distance used by the escape rule (default: blocked cells 0, others 1,
            so a blocked start may move only through blocked cells toward free ones).

    Returns:
        A :class:`PlanResult`; never raises for an unreachable goal.
    """
    blocked = np.ascontiguousarray(blocked, dtype=np.bool_)
    if blocked.ndim != 2:
        raise AStarError("blocked must be a 2-D grid, got shape %s" % (blocked.shape,))
    ny, nx = blocked.shape
    empty = np.zeros((0, 2), dtype=np.int64)
    sx, sy = int(start[0]), int(start[1])
    tx, ty = int(goal[0]), int(goal[1])
    for name, (x, y) in (("start", (sx, sy)), ("goal", (tx, ty))):
        if not (0 <= x < nx and 0 <= y < ny):
            msg = "%s cell %s is outside the %dx%d grid" % (name, (x, y), nx, ny)
            return PlanResult(False, empty, math.inf, 0, msg)
    if blocked[ty, tx]:
        return PlanResult(False, empty, math.inf, 0, "goal cell %s is blocked" % ((tx, ty),))
    if cost is None:
        cost = np.ones((ny, nx), dtype=np.float32)
    if distance is None:
        distance = np.where(blocked, 0.0, 1.0).astype(np.float32)
    flat_cost = np.ascontiguousarray(cost, dtype=np.float64).reshape(-1)
    flat_dist = np.ascontiguousarray(distance, dtype=np.float64).reshape(-1)
    s = sy * nx + sx
    t = ty * nx + tx
    parent, g_goal, expanded = _astar_compiled(
        blocked.reshape(-1), flat_dist, flat_cost, nx, ny, s, t, max(1024, 2 * nx * ny)
    )
    if not math.isfinite(g_goal):
        return PlanResult(False, empty, math.inf, int(expanded), "no path: goal unreachable from start")
    order = [t]
    while order[-1] != s:
        order.append(int(parent[order[-1]]))
    idx = np.array(order[::-1], dtype=np.int64)
    cells = np.stack([idx % nx, idx // nx], axis=1)
    return PlanResult(True, cells, float(g_goal), int(expanded))


def smooth_path(points: np.ndarray, window: int, spacing: float) -> np.ndarray:
    """Moving-average smoothing (end points kept) and resampling to ``spacing``.

    Args:
        points: ``(n, 2)`` path.
        window: averaging window in points (≤ 1: no averaging).
        spacing: output spacing, m.

    Returns:
        ``(m, 2)`` points from the first to the last input point.
    """
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    if pts.shape[0] < 3:
        return pts.copy()
    if window > 1:
        half = window // 2
        pad = np.vstack([np.repeat(pts[:1], half, axis=0), pts, np.repeat(pts[-1:], half, axis=0)])
        kernel = np.ones(2 * half + 1) / (2 * half + 1)
        sm = np.stack([np.convolve(pad[:, 0], kernel, "valid"), np.convolve(pad[:, 1], kernel, "valid")], axis=1)
        sm[0], sm[-1] = pts[0], pts[-1]
        pts = sm
    seg = np.hypot(*np.diff(pts, axis=0).T)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    if s[-1] <= 0:
        return pts[:1].copy()
    n = max(2, int(math.ceil(s[-1] / spacing)) + 1)
    q = np.linspace(0.0, s[-1], n)
    return np.stack([np.interp(q, s, pts[:, 0]), np.interp(q, s, pts[:, 1])], axis=1)


class AStarPlanner:
    """The ``astar`` :class:`~lics.planning.base.GlobalPlanner`: A* on a rolling costmap built from scans.

    Attributes:
        last_result: the latest :class:`PlanResult` (None before the first replan).
        replan_ms: wall time of every replan so far (costmap inflation + search), ms.
    """

    name = "astar"

    def __init__(self, config: Optional[AStarConfig] = None) -> None:
        self.config = (config or AStarConfig()).check()
        self.costmap = Costmap(self.config.costmap)
        self.goal: Optional[np.ndarray] = None
        self.path: Optional[Path] = None
        self.last_result: Optional[PlanResult] = None
        self.replan_ms: list = []
        self.failures = 0
        self._last_plan_t = -math.inf
        self._last_warn_t = -math.inf

    def reset(self, start: Pose2D, goal: np.ndarray) -> None:
        self.goal = np.asarray(goal, dtype=np.float64).reshape(-1)[:2].copy()
        robot = np.array([start.x, start.y])
        self.costmap.reset(self.costmap.wanted_center(robot, self.goal))
        self.path = Path(straight_path(robot, self.goal, self.config.spacing))
        self.last_result = None
        self.replan_ms = []
        self.failures = 0
        self._last_plan_t = -math.inf
        self._last_warn_t = -math.inf

    def update(self, scan: Scan, pose: Pose2D, stamp: float) -> Path:
        """Integrates ``scan`` (taken at ``pose``, odom) and returns the current plan (replanned when due)."""
        if self.goal is None:
            raise AStarError("AStarPlanner.update() called before reset(start, goal)")
        robot = np.array([pose.x, pose.y])
        self.costmap.follow(self.costmap.wanted_center(robot, self.goal))
        r = np.asarray(scan.ranges).reshape(-1)
        if r.shape[0] != scan.spec.beams:
            msg = "scan has %d ranges but its spec says %d beams; scan skipped" % (r.shape[0], scan.spec.beams)
            self._warn(stamp, msg)
        else:
            self.costmap.update(scan, pose)
        since = stamp - self._last_plan_t
        due = since >= self.config.replan_period or self.last_result is None
        if not due and since >= self.config.min_replan_period and self._blocked_ahead(robot):
            due = True
        if due:
            self.replan(pose, stamp)
        return self.path

    def _blocked_ahead(self, robot: np.ndarray) -> bool:
        pts = np.asarray(self.path.points) if self.path is not None else np.zeros((0, 2))
        if pts.shape[0] == 0:
            return True
        d = np.hypot(pts[:, 0] - robot[0], pts[:, 1] - robot[1])
        i0 = int(np.argmin(d))
        ahead = pts[i0:]
        along = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(ahead, axis=0).T))])
        sel = (along <= self.config.check_distance) & (d[i0:] >= self.config.check_skip)
        if not np.any(sel):
            return False
        return bool(np.any(self.costmap.distance_at(ahead[sel]) < self.config.costmap.inscribed_radius))

    def replan(self, pose: Pose2D, stamp: float) -> PlanResult:
        """Searches a new plan from ``pose`` now; on failure keeps the previous plan."""
        t0 = time.perf_counter()
        cm = self.costmap
        cfg = self.config
        robot = np.array([pose.x, pose.y])
        target = cm.clamp_inside(self.goal, margin=cm.resolution)
        outside = bool(np.hypot(*(target - self.goal)) > 1e-9)
        blocked = cm.lethal
        start_cell = cm.world_to_cell(robot)[0]
        goal_cell = cm.world_to_cell(target)[0]
        if not cm.inside(start_cell[None])[0]:
            result = PlanResult(False, np.zeros((0, 2), np.int64), math.inf, 0, "robot is outside the costmap window")
        else:
            goal_cell = self._free_goal_cell(goal_cell, blocked)
            result = plan_on_grid(blocked, tuple(start_cell), tuple(goal_cell), cm.cost, cm.distance)
        if result.found:
            pts = cm.cell_to_world(result.cells)
            pts[0] = robot
            if not outside and np.hypot(*(pts[-1] - self.goal)) <= cfg.goal_tolerance + cm.resolution:
                pts = np.vstack([pts, self.goal[None]])
            pts = smooth_path(pts, cfg.smoothing, cfg.spacing)
            if outside:
                pts = np.vstack([pts, straight_path(pts[-1], self.goal, cfg.spacing)[1:]])
            self.path = Path(pts, "odom", stamp)
        else:
            self.failures += 1
            self._warn(stamp, "A* found no path (%s); keeping the previous plan" % result.message)
        self.last_result = result
        self._last_plan_t = stamp
        self.replan_ms.append(1000.0 * (time.perf_counter() - t0))
        return result

    def _free_goal_cell(self, cell: np.ndarray, blocked: np.ndarray) -> np.ndarray:
        ix, iy = int(cell[0]), int(cell[1])
        if not blocked[iy, ix]:
            return cell
        rad = int(math.ceil(self.config.goal_tolerance / self.costmap.resolution))
        y0, y1 = max(iy - rad, 0), min(iy + rad + 1, self.costmap.ny)
        x0, x1 = max(ix - rad, 0), min(ix + rad + 1, self.costmap.nx)
        patch = blocked[y0:y1, x0:x1]
        yy, xx = np.mgrid[y0:y1, x0:x1]
        d2 = (yy - iy) ** 2 + (xx - ix) ** 2
        d2 = np.where(patch | (d2 > rad * rad), np.iinfo(np.int64).max, d2)
        k = int(np.argmin(d2))
        if d2.flat[k] == np.iinfo(np.int64).max:
            return cell
        return np.array([xx.flat[k], yy.flat[k]], dtype=np.int64)

    def _warn(self, stamp: float, message: str) -> None:
        if stamp - self._last_warn_t >= 2.0:
            LOG.warning("astar: %s", message)
            self._last_warn_t = stamp


def make_astar(**options: Any) -> AStarPlanner:
    """Builds an :class:`AStarPlanner`; options are :class:`AStarConfig` or :class:`CostmapConfig` fields.

    Example: ``make_astar(replan_period=1.0, inflation_radius=0.35)``.
    """
    a_names = {f.name for f in fields(AStarConfig)}
    c_names = {f.name for f in fields(CostmapConfig)}
    a_opts: Dict[str, Any] = {}
    c_opts: Dict[str, Any] = {}
    for key, val in options.items():
        if key in a_names:
            a_opts[key] = val
        elif key in c_names:
            c_opts[key] = val
        else:
            raise AStarError(
                "unknown A* option %r; known: %s" % (key, ", ".join(sorted((a_names | c_names) - {"costmap"})))
            )
    cm = a_opts.pop("costmap", None) or CostmapConfig()
    if c_opts:
        cm = replace(cm, **c_opts)
    return AStarPlanner(AStarConfig(costmap=cm, **a_opts))
