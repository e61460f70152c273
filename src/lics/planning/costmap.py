"""A rolling occupancy costmap built only from LiDAR scans and odometry, as move_base's global costmap.

The grid is axis-aligned in ``odom`` with square cells of ``resolution`` metres. Each scan clears the polygon
it observed (laser origin + every beam's end point, clipped to ``clear_range``) and marks the cells of its
valid returns; unknown cells count as free. The window rolls with the robot (and leans toward the goal, so
the whole BARN course fits in one window): when its wanted centre moves more than ``recenter_distance`` the
contents are shifted by whole cells and the uncovered band is reset to free.

Inflation uses OpenCV's distance transform: ``distance`` is the Euclidean distance (m) from every cell to the
nearest occupied cell. Cells closer than ``inscribed_radius`` are lethal (never entered); the band up to
``inflation_radius`` is passable at a high cost (``1 + cost_weight + band_penalty`` per step), so a plan squeezes
through a narrow gap only when there is no other way; beyond it the penalty falls quadratically to zero at
``cost_radius`` (A* keeps away from obstacles where it can).

Grid layout: arrays are ``(ny, nx)``, row = y, column = x; cell ``(iy, ix)`` covers
``[x0 + ix·res, x0 + (ix+1)·res) × [y0 + iy·res, ...)``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional, Tuple

import cv2
import numpy as np

from lics.distance_transform import distance_cells
from lics.types import Pose2D, Scan, ScanSpec

__all__ = ["Costmap", "CostmapConfig", "CostmapError"]


class CostmapError(ValueError):
    """Invalid costmap configuration."""


@dataclass(frozen=True)
class CostmapConfig:
    """Parameters of the rolling costmap (SI units).

    Attributes:
        resolution: cell size, m.
        size_x: window width along odom x, m.
        size_y: window height along odom y, m.
        inscribed_radius: cells closer than this to an obstacle are lethal, m (about the robot's half width).
        inflation_radius: cells closer than this are passable only at ``band_penalty`` extra cost, m.
        cost_radius: the avoidance penalty reaches zero at this distance, m.
        cost_weight: penalty per metre of travel at the inflation boundary (1 = doubles the step cost).
        band_penalty: extra step cost inside the inflation band (on top of ``cost_weight``).
        mark_range: returns farther than this are not marked, m.
        clear_range: free space is cleared up to this range (no-return beams clear up to it), m.
        recenter_distance: the window shifts when its wanted centre moves this far, m.
        goal_lean: the window centre sits this fraction of the way from the robot to the goal (clamped so the
            robot stays ``robot_margin`` inside the window).
        robot_margin: minimum distance of the robot from the window border, m.
    """

    resolution: float = 0.05  # m
    size_x: float = 12.0  # m
    size_y: float = 16.0  # m
    inscribed_radius: float = 0.25  # m
    inflation_radius: float = 0.30  # m
    cost_radius: float = 0.75  # m
    cost_weight: float = 3.0  # dimensionless
    band_penalty: float = 10.0  # dimensionless
    mark_range: float = 8.0  # m
    clear_range: float = 8.0  # m
    recenter_distance: float = 1.0  # m
    goal_lean: float = 0.5  # fraction
    robot_margin: float = 3.0  # m

    def check(self) -> CostmapConfig:
        """Raises :class:`CostmapError` on inconsistent values; returns ``self``."""
        if not (0.005 <= self.resolution <= 1.0):
            raise CostmapError("resolution=%r m must be in [0.005, 1]" % (self.resolution,))
        for name in ("size_x", "size_y"):
            val = getattr(self, name)
            if not (val >= 10 * self.resolution and val <= 200.0):
                raise CostmapError("%s=%r m must be in [10·resolution, 200]" % (name, val))
        if not (0.0 < self.inscribed_radius <= self.inflation_radius < self.cost_radius):
            raise CostmapError(
                "need 0 < inscribed_radius (%r) <= inflation_radius (%r) < cost_radius (%r)"
                % (self.inscribed_radius, self.inflation_radius, self.cost_radius)
            )
        if self.band_penalty < 0:
            raise CostmapError("band_penalty=%r must be ≥ 0" % (self.band_penalty,))
        if self.cost_weight < 0:
            raise CostmapError("cost_weight=%r must be ≥ 0" % (self.cost_weight,))
        if not (self.mark_range > 0 and self.clear_range > 0):
            raise CostmapError("mark_range and clear_range must be positive")
        if not (0.0 <= self.goal_lean <= 1.0):
            raise CostmapError("goal_lean=%r must be in [0, 1]" % (self.goal_lean,))
        half = 0.5 * min(self.size_x, self.size_y)
        if not (0.0 <= self.robot_margin < half):
            raise CostmapError("robot_margin=%r m must be in [0, %.2f)" % (self.robot_margin, half))
        if self.recenter_distance <= 0:
            raise CostmapError("recenter_distance=%r must be positive" % (self.recenter_distance,))
        return self


class Costmap:
    """Occupancy grid + inflation in odom, filled from scans.

    Attributes:
        occupied: ``(ny, nx)`` uint8, 1 where a return was marked.
        origin: ``(x0, y0)`` of the grid corner in odom, m.
    """

    def __init__(self, config: Optional[CostmapConfig] = None) -> None:
        self.config = (config or CostmapConfig()).check()
        res = self.config.resolution
        self.nx = int(round(self.config.size_x / res))
        self.ny = int(round(self.config.size_y / res))
        self.occupied = np.zeros((self.ny, self.nx), dtype=np.uint8)
        self.origin = np.zeros(2, dtype=np.float64)
        self._distance: Optional[np.ndarray] = None
        self._cost: Optional[np.ndarray] = None
        self._beam_spec: Optional[ScanSpec] = None
        self._beam_cs: Tuple[np.ndarray, np.ndarray] = (np.zeros(0), np.zeros(0))

    # ------------------------------------------------------------------ window
    @property
    def resolution(self) -> float:
        return self.config.resolution

    def reset(self, center: np.ndarray) -> None:
        """Empties the map and centres the window on ``center`` ``(2,)`` (odom, m)."""
        self.occupied[:] = 0
        self.origin = self._snap(np.asarray(center, dtype=np.float64)[:2]) - 0.5 * np.array(
            [self.nx, self.ny], dtype=np.float64
        ) * self.resolution
        self._invalidate()

    def wanted_center(self, robot: np.ndarray, goal: Optional[np.ndarray]) -> np.ndarray:
        """Where the window should be centred for a robot at ``robot`` heading to ``goal`` (odom, m)."""
        robot = np.asarray(robot, dtype=np.float64)[:2]
        if goal is None:
            return robot.copy()
        c = robot + self.config.goal_lean * (np.asarray(goal, dtype=np.float64)[:2] - robot)
        half = 0.5 * np.array([self.config.size_x, self.config.size_y]) - self.config.robot_margin
        return robot + np.clip(c - robot, -half, half)

    def follow(self, center: np.ndarray) -> bool:
        """Shifts the window (by whole cells) when ``center`` is ``recenter_distance`` off; True if it moved."""
        center = np.asarray(center, dtype=np.float64)[:2]
        current = self.origin + 0.5 * np.array([self.nx, self.ny]) * self.resolution
        if float(np.max(np.abs(center - current))) < self.config.recenter_distance:
            return False
        shift = np.rint((center - current) / self.resolution).astype(np.int64)  # cells, (dx, dy)
        self._shift(int(shift[0]), int(shift[1]))
        self.origin = self.origin + shift * self.resolution
        self._invalidate()
        return True

    def _snap(self, p: np.ndarray) -> np.ndarray:
        return np.round(p / self.resolution) * self.resolution

    def _shift(self, dx: int, dy: int) -> None:
        """Moves the window by (dx, dy) cells: old cell (iy, ix) becomes (iy - dy, ix - dx)."""
        old = self.occupied
        new = np.zeros_like(old)
        ny, nx = old.shape
        if abs(dx) < nx and abs(dy) < ny:
            src_x = slice(max(dx, 0), nx + min(dx, 0))
            dst_x = slice(max(-dx, 0), nx + min(-dx, 0))
            src_y = slice(max(dy, 0), ny + min(dy, 0))
            dst_y = slice(max(-dy, 0), ny + min(-dy, 0))
            new[dst_y, dst_x] = old[src_y, src_x]
        self.occupied = new

    # ------------------------------------------------------------------ coordinates
    def world_to_cell(self, points: np.ndarray) -> np.ndarray:
        """Odom points ``(n, 2)`` → integer cells ``(n, 2)`` as ``(ix, iy)`` (may be outside the grid)."""
        pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        return np.floor((pts - self.origin) / self.resolution).astype(np.int64)

    def cell_to_world(self, cells: np.ndarray) -> np.ndarray:
        """Cells ``(n, 2)`` as ``(ix, iy)`` → odom coordinates of their centres ``(n, 2)``."""
        c = np.asarray(cells, dtype=np.float64).reshape(-1, 2)
        return self.origin + (c + 0.5) * self.resolution

    def inside(self, cells: np.ndarray) -> np.ndarray:
        """``(n,)`` bool: which ``(ix, iy)`` cells lie in the grid."""
        c = np.asarray(cells).reshape(-1, 2)
        return (c[:, 0] >= 0) & (c[:, 0] < self.nx) & (c[:, 1] >= 0) & (c[:, 1] < self.ny)

    # ------------------------------------------------------------------ updates
    def update(self, scan: Scan, pose: Pose2D) -> None:
        """Clears what ``scan`` (taken at base_link ``pose`` in odom) saw as free and marks its returns."""
        cfg = self.config
        spec = scan.spec
        r = np.asarray(scan.ranges, dtype=np.float64).reshape(-1)
        if r.shape[0] != spec.beams:
            return  # the caller logs; a malformed scan is skipped rather than guessed at
        laser = pose.compose(spec.mount)
        ux, uy = self._unit_vectors(spec, laser.yaw)
        with np.errstate(invalid="ignore"):
            valid = (r >= spec.range_min) & (r <= spec.range_max)  # False for nan and inf
            no_return = r > spec.range_max  # +inf too
        # Polygon of observed free space: a return clears up to itself, a no-return beam (inf or beyond
        # range_max) up to clear_range; nan and too-short readings clear nothing.
        reach = np.where(valid, np.minimum(r, cfg.clear_range), np.where(no_return, cfg.clear_range, 0.0))
        inv = 16.0 / self.resolution  # 4 fractional bits for fillPoly
        pix = np.empty((spec.beams + 1, 2), dtype=np.int32)
        ox, oy = (laser.x - self.origin[0]) * inv, (laser.y - self.origin[1]) * inv
        pix[0] = (int(round(ox)), int(round(oy)))
        pix[1:, 0] = np.rint(ox + reach * ux * inv)
        pix[1:, 1] = np.rint(oy + reach * uy * inv)
        cv2.fillPoly(self.occupied, [pix.reshape(-1, 1, 2)], 0, lineType=cv2.LINE_8, shift=4)
        hit = valid & (r <= cfg.mark_range)
        if np.any(hit):
            rh = r[hit]
            ix = np.floor((laser.x - self.origin[0] + rh * ux[hit]) / self.resolution).astype(np.int64)
            iy = np.floor((laser.y - self.origin[1] + rh * uy[hit]) / self.resolution).astype(np.int64)
            ok = (ix >= 0) & (ix < self.nx) & (iy >= 0) & (iy < self.ny)
            self.occupied[iy[ok], ix[ok]] = 1
        self._invalidate()

    def _unit_vectors(self, spec: ScanSpec, yaw: float) -> Tuple[np.ndarray, np.ndarray]:
        """Odom-frame unit vectors ``(H,), (H,)`` of the beams of ``spec`` for a laser heading ``yaw``."""
        if self._beam_spec != spec:
            ang = spec.angles()
            self._beam_cs = (np.cos(ang), np.sin(ang))
            self._beam_spec = spec
        c, s = self._beam_cs
        cy, sy = np.cos(yaw), np.sin(yaw)
        return c * cy - s * sy, c * sy + s * cy

    def mark_points(self, points: np.ndarray) -> None:
        """Marks odom points ``(n, 2)`` as occupied (tests, priors)."""
        cells = self.world_to_cell(points)
        ok = self.inside(cells)
        self.occupied[cells[ok, 1], cells[ok, 0]] = 1
        self._invalidate()

    def _invalidate(self) -> None:
        self._distance = None
        self._cost = None

    # ------------------------------------------------------------------ inflation
    @property
    def distance(self) -> np.ndarray:
        """``(ny, nx)`` float32: distance (m) from each cell centre to the nearest occupied cell centre."""
        if self._distance is None:
            free = (self.occupied == 0).astype(np.uint8)
            if free.all():
                self._distance = np.full(free.shape, np.float32(1e6))
            else:
                d = distance_cells(self.occupied)  # not cv2.distanceTransform: its last bit varies between calls
                self._distance = (d * np.float32(self.resolution)).astype(np.float32)
        return self._distance

    @property
    def lethal(self) -> np.ndarray:
        """``(ny, nx)`` bool: cells within ``inscribed_radius`` of an obstacle (never entered)."""
        return self.distance < self.config.inscribed_radius

    @property
    def inflated(self) -> np.ndarray:
        """``(ny, nx)`` bool: cells within ``inflation_radius`` of an obstacle (lethal ones included)."""
        return self.distance < self.config.inflation_radius

    @property
    def cost(self) -> np.ndarray:
        """``(ny, nx)`` float32 step-cost multiplier ≥ 1 for free cells (lethal cells are not excluded here)."""
        if self._cost is None:
            cfg = self.config
            d = self.distance
            t = np.clip((cfg.cost_radius - d) / (cfg.cost_radius - cfg.inflation_radius), 0.0, 1.0)
            cost = 1.0 + cfg.cost_weight * t * t
            cost[d < cfg.inflation_radius] += cfg.band_penalty
            self._cost = cost.astype(np.float32)
        return self._cost

    def distance_at(self, points: np.ndarray) -> np.ndarray:
        """Obstacle distance (m) at odom points ``(n, 2)``; ``inf`` outside the window."""
        cells = self.world_to_cell(points)
        ok = self.inside(cells)
        out = np.full(cells.shape[0], np.inf)
        out[ok] = self.distance[cells[ok, 1], cells[ok, 0]]
        return out

    def extent(self) -> Tuple[float, float, float, float]:
        """``(x_min, x_max, y_min, y_max)`` of the window in odom, m."""
        x0, y0 = float(self.origin[0]), float(self.origin[1])
        return (x0, x0 + self.nx * self.resolution, y0, y0 + self.ny * self.resolution)

    def clamp_inside(self, point: np.ndarray, margin: float = 0.0) -> np.ndarray:
        """The point ``(2,)`` moved into the window (``margin`` metres inside its border)."""
        x0, x1, y0, y1 = self.extent()
        m = max(margin, 0.5 * self.resolution)
        p = np.asarray(point, dtype=np.float64)[:2]
        return np.array([min(max(p[0], x0 + m), x1 - m), min(max(p[1], y0 + m), y1 - m)])
