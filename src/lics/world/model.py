"""The BARN world value: the 30×30 grid of 0.15 m cells, its cylinders, the pen walls, the reference path
and its optimal time. Everything in the BARN *world* frame (the Gazebo frame of the ``.world`` file)."""

from __future__ import annotations

import logging
import math
import os
from dataclasses import dataclass, field
from typing import List, Optional, Tuple, Union

import numpy as np

log = logging.getLogger("lics.world")


BARN_START_WORLD = (-2.25, 3.0, 1.57)
"""Spawn pose ``(x, y, yaw)`` of the BARN harness (``run.py``), world frame."""
BARN_GOAL_WORLD = (-2.25, 13.0)
"""Goal ``(x, y)`` of the BARN harness: 10 m straight ahead of the spawn, world frame."""
GRID = 30  # cells per side
CELL = 0.15  # m, cell size
RADIUS = 0.075  # m, cylinder radius
FIELD_X0 = -4.425  # m, x of cell row 0 centre
FIELD_Y0 = 5.175  # m, y of cell column 0 centre
SUCCESS_SPEED = 2.0  # m/s, the harness's "optimal" speed for T*

PathLike = Union[str, "os.PathLike[str]"]


class WorldError(ValueError):
    """A world or path file is missing or malformed, an index is unknown, or a split cannot be parsed."""


# ----------------------------------------------------------------------------------------------------------
# The world value


@dataclass(frozen=True, eq=False)
class World:
    """A static BARN world in the world frame.

    Attributes:
        cylinders: ``(n, 2)`` float64 cylinder centres, m (walls of the pen included).
        radius: cylinder radius, m (0.075 in BARN).
        walls: ``(m, 4)`` float64 wall segments ``x0, y0, x1, y1``, m (BARN worlds have none).
        grid: ``(30, 30)`` uint8 occupancy of the obstacle field (1 = filled), or ``None`` when unknown.
        path_cells: ``(k, 2)`` int64 reference path ``(row, col)`` cells (``path_N.npy``), or ``None``.
        index: the BARN world index ``N``, or ``None`` for an unnumbered world.
        name: a human-readable name (``world_N`` or ``generated_seedS``).
        moving: obstacles that move (:class:`lics.world.moving.MovingObstacle`, DynaBARN); empty in BARN.
    """

    cylinders: np.ndarray
    radius: float = RADIUS
    walls: np.ndarray = field(default_factory=lambda: np.zeros((0, 4)))
    grid: Optional[np.ndarray] = None
    path_cells: Optional[np.ndarray] = None
    index: Optional[int] = None
    name: str = "world"
    moving: tuple = ()

    def __post_init__(self) -> None:
        cyl = np.ascontiguousarray(np.asarray(self.cylinders, dtype=np.float64).reshape(-1, 2))
        walls = np.ascontiguousarray(np.asarray(self.walls, dtype=np.float64).reshape(-1, 4))
        if not np.all(np.isfinite(cyl)) or not np.all(np.isfinite(walls)):
            raise WorldError("%s: cylinder centres and walls must be finite" % self.name)
        if not (self.radius > 0 and math.isfinite(self.radius)):
            raise WorldError("%s: cylinder radius %r must be positive" % (self.name, self.radius))
        object.__setattr__(self, "cylinders", cyl)
        object.__setattr__(self, "walls", walls)
        if not isinstance(self.moving, tuple):
            object.__setattr__(self, "moving", tuple(self.moving))
        if self.grid is not None:
            g = np.asarray(self.grid, dtype=np.uint8)
            if g.shape != (GRID, GRID):
                raise WorldError("%s: grid has shape %s, expected (30, 30)" % (self.name, g.shape))
            object.__setattr__(self, "grid", g)
        if self.path_cells is not None:
            object.__setattr__(self, "path_cells", _check_path_cells(self.path_cells, self.name))

    def optimal_path_length(self) -> float:
        """Reference path length in metres, exactly as the BARN harness (``run.py``) computes it."""
        if self.path_cells is None:
            raise WorldError("%s has no reference path (path_N.npy) to measure" % self.name)
        return optimal_path_length(self.path_cells)

    def optimal_time(self) -> float:
        """T* = reference path length / 2 m/s, s (the harness's ``optimal_time``)."""
        return self.optimal_path_length() / SUCCESS_SPEED

    def path_points(self) -> np.ndarray:
        """Reference path ``(k + 2, 2)`` through the true cell centres with start and goal, world frame, m.

        (The harness's length formula uses centres offset by (-0.15, -0.10) m; this is the path as drawn.)
        """
        if self.path_cells is None:
            return np.zeros((0, 2))
        pts = cell_centres(self.path_cells)
        return np.vstack([np.array(BARN_START_WORLD[:2]), pts, np.array(BARN_GOAL_WORLD)])

    @property
    def field_cylinders(self) -> np.ndarray:
        """Cylinders ``(n, 2)`` that are not part of the 96-cylinder pen."""
        return self.cylinders[self.cylinders[:, 1] > FIELD_Y0 - CELL / 2]


def cell_centres(cells: np.ndarray) -> np.ndarray:
    """World-frame centres ``(n, 2)`` of grid cells ``(n, 2)`` given as ``(row, col)``."""
    c = np.asarray(cells, dtype=np.float64).reshape(-1, 2)
    return np.stack([FIELD_X0 + CELL * c[:, 0], FIELD_Y0 + CELL * c[:, 1]], axis=1)


def optimal_path_length(path_cells: np.ndarray) -> float:
    """Length of the harness's polyline start → ``path_cells`` → goal, m.

    The harness maps cell ``(r, c)`` to ``x = 0.15 r - 0.075 - 4.5``, ``y = 0.15 c + 0.075 + 5`` and prepends
    ``(-2.25, 3)``, appends ``(-2.25, 13)``.
    """
    cells = np.asarray(path_cells, dtype=np.float64).reshape(-1, 2)
    xs = cells[:, 0] * 0.15 - 0.075 - 4.5
    ys = cells[:, 1] * 0.15 + 0.075 + 5
    pts = np.vstack([np.array(BARN_START_WORLD[:2]), np.stack([xs, ys], axis=1), np.array(BARN_GOAL_WORLD)])
    return float(np.sum(np.hypot(*np.diff(pts, axis=0).T)))


def _check_path_cells(cells: np.ndarray, where: str) -> np.ndarray:
    p = np.asarray(cells)
    if p.ndim != 2 or p.shape[1] != 2 or p.shape[0] == 0:
        raise WorldError("%s: reference path has shape %s, expected (n, 2) of (row, col)" % (where, p.shape))
    if not np.issubdtype(p.dtype, np.integer):
        if not np.issubdtype(p.dtype, np.floating) or not np.all(np.isfinite(p)) or np.any(p != np.round(p)):
            raise WorldError("%s: reference path must hold integer (row, col) cells, got dtype %s" % (where, p.dtype))
    p = p.astype(np.int64)
    bad = np.nonzero(np.any((p < 0) | (p >= GRID), axis=1))[0]
    if bad.size:
        raise WorldError(
            "%s: reference path cell %d = %s lies outside the 30x30 grid" % (where, int(bad[0]), p[bad[0]].tolist())
        )
    return p


def wall_cylinders() -> np.ndarray:
    """The 96 pen cylinders ``(96, 2)`` in the original file order (back wall, then both side walls by y)."""
    pts: List[Tuple[float, float]] = [(-0.075 - CELL * i, 0.075) for i in range(30)]
    for j in range(33):
        y = 0.225 + CELL * j
        pts.append((-0.075, y))
        pts.append((-4.425, y))
    return np.array(pts, dtype=np.float64)


# ----------------------------------------------------------------------------------------------------------
# Grid <-> cylinders


def _interior(grid: np.ndarray) -> np.ndarray:
    """Cells ``(30, 30) bool`` that are filled and whose 8 neighbours (inside the grid) are all filled."""
    g = np.asarray(grid, dtype=bool)
    out = g.copy()
    out[0, :] = out[-1, :] = out[:, 0] = out[:, -1] = False  # border cells have neighbours outside: kept
    pad = np.pad(g, 1, constant_values=False)
    for dr in (-1, 0, 1):
        for dc in (-1, 0, 1):
            out &= pad[1 + dr : 1 + dr + GRID, 1 + dc : 1 + dc + GRID]
    return out


def field_cells_with_cylinders(grid: np.ndarray) -> np.ndarray:
    """Cells ``(n, 2)`` (row-major order) that get a cylinder: filled and not interior."""
    g = np.asarray(grid, dtype=bool) & ~_interior(grid)
    return np.argwhere(g).astype(np.int64)


def grid_from_cylinders(cylinders: np.ndarray, radius: float = RADIUS) -> np.ndarray:
    """Rebuilds the ``(30, 30)`` occupancy grid from field cylinder centres.

    Each field cylinder marks its cell. The writer drops filled cells whose 8 neighbours are all filled, so
    every 8-connected cylinder-free pocket that touches no border is filled too, unless filling it would make a
    cylinder interior (which the writer would have dropped): then the pocket is really empty.
    """
    cyl = np.asarray(cylinders, dtype=np.float64).reshape(-1, 2)
    r = np.rint((cyl[:, 0] - FIELD_X0) / CELL).astype(np.int64)
    c = np.rint((cyl[:, 1] - FIELD_Y0) / CELL).astype(np.int64)
    ok = (r >= 0) & (r < GRID) & (c >= 0) & (c < GRID)
    ok &= np.hypot(cyl[:, 0] - (FIELD_X0 + CELL * r), cyl[:, 1] - (FIELD_Y0 + CELL * c)) < 1e-3
    grid = np.zeros((GRID, GRID), dtype=np.uint8)
    grid[r[ok], c[ok]] = 1
    has_cyl = grid.astype(bool)
    for pocket in _components(~has_cyl, eight=True):
        rows, cols = pocket[:, 0], pocket[:, 1]
        if rows.min() == 0 or cols.min() == 0 or rows.max() == GRID - 1 or cols.max() == GRID - 1:
            continue
        trial = grid.copy()
        trial[rows, cols] = 1
        if np.any(_interior(trial) & has_cyl):
            continue
        grid = trial
    return grid


def _components(mask: np.ndarray, eight: bool) -> List[np.ndarray]:
    """Connected components of a boolean ``(H, W)`` mask, each an ``(n, 2)`` array of cells."""
    h, w = mask.shape
    seen = np.zeros_like(mask, dtype=bool)
    steps = [(-1, 0), (1, 0), (0, -1), (0, 1)]
    if eight:
        steps += [(-1, -1), (-1, 1), (1, -1), (1, 1)]
    comps = []
    for r0, c0 in np.argwhere(mask):
        if seen[r0, c0]:
            continue
        stack = [(int(r0), int(c0))]
        seen[r0, c0] = True
        cells = []
        while stack:
            r, c = stack.pop()
            cells.append((r, c))
            for dr, dc in steps:
                rr, cc = r + dr, c + dc
                if 0 <= rr < h and 0 <= cc < w and mask[rr, cc] and not seen[rr, cc]:
                    seen[rr, cc] = True
                    stack.append((rr, cc))
        comps.append(np.array(cells, dtype=np.int64))
    return comps
