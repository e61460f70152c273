"""Generating worlds by the BARN method: random fill, cellular-automaton smoothing, C-space reachability and an
A* reference path."""

from __future__ import annotations

import heapq
import logging
import math
from dataclasses import dataclass
from typing import List, Optional, Tuple

import numpy as np

from lics.world.barn_files import write_world
from lics.world.model import (
    GRID,
    RADIUS,
    PathLike,
    World,
    WorldError,
    _components,
    cell_centres,
    field_cells_with_cylinders,
    wall_cylinders,
)

log = logging.getLogger("lics.world")


# ----------------------------------------------------------------------------------------------------------
# Generation (the BARN cellular-automaton method)


@dataclass(frozen=True)
class GeneratorConfig:
    """Parameters of the BARN world generator (defaults: the BARN dataset's ranges)."""

    fill_min: float = 0.15  # initial random fill fraction of rows 1..28, lower bound
    fill_max: float = 0.30  # upper bound
    smooth_min: int = 2  # cellular-automaton iterations, lower bound
    smooth_max: int = 4  # upper bound (inclusive)
    inflation: int = 2  # C-space: cells within this Chebyshev distance of an obstacle are blocked (5x5)
    near_penalty: float = 5.0  # A* cost penalty / clearance for cells within ``near_radius`` of the C-space
    near_radius: float = 2.0  # cells (the move_base inflation radius 0.3 m)
    max_tries: int = 2000  # redraw the random fill at most this many times when no path exists

    def check(self) -> None:
        if not (0.0 <= self.fill_min <= self.fill_max < 1.0):
            raise WorldError("fill range [%g, %g] must satisfy 0 <= min <= max < 1" % (self.fill_min, self.fill_max))
        if not (0 <= self.smooth_min <= self.smooth_max):
            raise WorldError("smoothing range [%d, %d] is invalid" % (self.smooth_min, self.smooth_max))
        if self.inflation < 0 or self.max_tries < 1 or self.near_penalty < 0:
            raise WorldError("inflation >= 0, near_penalty >= 0 and max_tries >= 1 are required")


def _smooth(grid: np.ndarray) -> np.ndarray:
    """One cellular-automaton step of the BARN generator.

    A cell with at least 5 filled neighbours (of 8) fills, one with at most 1 empties, the others keep their
    state. Outside the grid, the rows beyond 0 and 29 count as filled (the corridor walls continue), the columns
    beyond 0 and 29 as empty (the field is open towards the start and the goal).
    """
    pad = np.zeros((GRID + 2, GRID + 2), dtype=np.int32)
    pad[1:-1, 1:-1] = grid
    pad[0, :] = pad[-1, :] = 1  # beyond the corridor walls (corners included): filled; beyond the ends: empty
    count = sum(
        pad[1 + dr : 1 + dr + GRID, 1 + dc : 1 + dc + GRID] for dr in (-1, 0, 1) for dc in (-1, 0, 1) if dr or dc
    )
    out = grid.copy()
    out[count >= 5] = 1
    out[count <= 1] = 0
    out[0, :] = out[-1, :] = 1
    return out


def _flood_from_first_column(free: np.ndarray) -> np.ndarray:
    """Cells ``(30, 30) bool`` of ``free`` 4-connected to a free cell of column 0."""
    m = np.zeros_like(free)
    m[:, 0] = free[:, 0]
    while True:
        n = m.copy()
        n[1:, :] |= m[:-1, :]
        n[:-1, :] |= m[1:, :]
        n[:, 1:] |= m[:, :-1]
        n[:, :-1] |= m[:, 1:]
        n &= free
        if np.array_equal(n, m):
            return m
        m = n


def _clearance(blocked: np.ndarray) -> np.ndarray:
    """Euclidean distance ``(30, 30)`` in cells from each cell to the nearest blocked cell (inf when none)."""
    pts = np.argwhere(blocked)
    if pts.shape[0] == 0:
        return np.full((GRID, GRID), np.inf)
    rr, cc = np.mgrid[0:GRID, 0:GRID]
    d = np.hypot(rr[..., None] - pts[:, 0], cc[..., None] - pts[:, 1])
    return d.min(axis=2)


def _dilate(grid: np.ndarray, k: int) -> np.ndarray:
    pad = np.pad(grid.astype(bool), k, constant_values=False)
    out = np.zeros((GRID, GRID), dtype=bool)
    for dr in range(-k, k + 1):
        for dc in range(-k, k + 1):
            out |= pad[k + dr : k + dr + GRID, k + dc : k + dc + GRID]
    return out


def _astar(
    free: np.ndarray, start: Tuple[int, int], goal_col: int, cost: np.ndarray
) -> Optional[List[Tuple[int, int]]]:
    """8-connected A* over ``free`` cells from ``start`` to any cell of column ``goal_col``."""
    h = lambda r, c: abs(goal_col - c)  # noqa: E731  (admissible: one column per step at least)
    dist = {start: 0.0}
    parent = {start: start}
    heap = [(h(*start), 0.0, start)]
    steps = [(dr, dc, math.hypot(dr, dc)) for dr in (-1, 0, 1) for dc in (-1, 0, 1) if dr or dc]
    while heap:
        _, d, cur = heapq.heappop(heap)
        if d > dist[cur]:
            continue
        if cur[1] == goal_col:
            out = [cur]
            while parent[out[-1]] != out[-1]:
                out.append(parent[out[-1]])
            return out[::-1]
        r, c = cur
        for dr, dc, step in steps:
            rr, cc = r + dr, c + dc
            if not (0 <= rr < GRID and 0 <= cc < GRID) or not free[rr, cc]:
                continue
            if dr and dc and not (free[r + dr, c] and free[r, c + dc]):
                continue  # no corner cutting through the C-space boundary
            nd = d + step + cost[rr, cc]
            if nd < dist.get((rr, cc), math.inf):
                dist[(rr, cc)] = nd
                parent[(rr, cc)] = cur
                heapq.heappush(heap, (nd + h(rr, cc), nd, (rr, cc)))
    return None


def _generate_once(
    rng: np.random.Generator, cfg: GeneratorConfig, fill: float, smooth: int
) -> Optional[Tuple[np.ndarray, np.ndarray]]:
    grid = np.zeros((GRID, GRID), dtype=np.uint8)
    grid[1:-1, :] = (rng.random((GRID - 2, GRID)) < fill).astype(np.uint8)
    grid[0, :] = grid[-1, :] = 1
    for _ in range(smooth):
        grid = _smooth(grid)
    free = ~_dilate(grid, cfg.inflation)
    if not np.all(free.any(axis=0)):  # a column fully blocked in C-space: no way through (cheap test)
        return None
    if not _flood_from_first_column(free)[:, -1].any():
        return None
    # As BARN: start and end lie in the largest C-space region touching column 0 / column 29 (4-connected);
    # the two must be the same region.
    comps = _components(free, eight=False)
    left = max((c for c in comps if np.any(c[:, 1] == 0)), key=len)
    right = max((c for c in comps if np.any(c[:, 1] == GRID - 1)), key=len)
    if left is not right:
        return None
    start = (int(rng.choice(left[left[:, 1] == 0][:, 0])), 0)
    end = (int(rng.choice(left[left[:, 1] == GRID - 1][:, 0])), GRID - 1)
    clear = _clearance(~free)
    with np.errstate(divide="ignore"):
        cost = np.where(clear <= cfg.near_radius, cfg.near_penalty / np.maximum(clear, 1e-9), 0.0)
    free_goal = free.copy()
    free_goal[:, -1] = False
    free_goal[end[0], -1] = True
    path = _astar(free_goal, start, GRID - 1, cost)
    if path is None:
        return None
    cells = np.array([path[0]] + path, dtype=np.int64)  # BARN paths repeat their first cell
    return grid, cells


PARAM_DRAWS = 4  # parameter draws of generate_world before it gives up


def generate_world(seed: int, config: Optional[GeneratorConfig] = None, index: Optional[int] = None) -> World:
    """Generates a BARN-style world, deterministically from ``seed``.

    The BARN method: rows 0 and 29 filled, rows 1..28 filled at random with a fill fraction drawn from
    [0.15, 0.30], 2–4 cellular-automaton smoothing steps (drawn once per world), the C-space (obstacles
    dilated by a 5×5 kernel) must connect column 0 to column 29, and the reference path is A* on that C-space
    from a random reachable cell of column 0 to one of column 29 (the fill is redrawn otherwise).

    Args:
        seed: any non-negative integer; the same seed gives the same world.
        config: generator parameters.
        index: stored as ``World.index`` (the name becomes ``world_N``).
    """
    cfg = config or GeneratorConfig()
    cfg.check()
    try:
        rng = np.random.default_rng(int(seed))
    except (TypeError, ValueError) as exc:
        raise WorldError("world seed %r must be a non-negative integer (%s)" % (seed, exc)) from None
    # As BARN: the parameters are drawn first and kept; only the random fill is redrawn until a path exists
    # (BARN generated an equal number of *accepted* worlds per parameter set). A draw in the densest corner
    # (fill near 0.30 with 2 smoothing steps; about 1 seed in 100) may give none in max_tries fills: then the
    # parameters are drawn again, up to PARAM_DRAWS times (a seed that succeeds within its first max_tries
    # gives the same world as before this fallback existed).
    for tries in range(cfg.max_tries * PARAM_DRAWS):
        if tries % cfg.max_tries == 0:
            fill = float(rng.uniform(cfg.fill_min, cfg.fill_max))
            smooth = int(rng.integers(cfg.smooth_min, cfg.smooth_max + 1))
        out = _generate_once(rng, cfg, fill, smooth)
        if out is None:
            continue
        grid, cells = out
        cells_with_cyl = field_cells_with_cylinders(grid)
        cylinders = np.vstack([wall_cylinders(), cell_centres(cells_with_cyl)])
        return World(
            cylinders=cylinders,
            radius=RADIUS,
            grid=grid,
            path_cells=cells,
            index=index,
            name="world_%d" % index if index is not None else "generated_seed%d" % int(seed),
        )
    raise WorldError("seed %d: no traversable world in %d tries of each of %d parameter draws (config %s)"
                     % (seed, cfg.max_tries, PARAM_DRAWS, cfg))


def generate_worlds(folder: PathLike, count: int, seed: int = 0, start_index: int = 0, gz: bool = False) -> List[str]:
    """Generates ``count`` worlds into ``folder`` (``world_files/`` + ``path_files/`` layout).

    World ``start_index + i`` is :func:`generate_world` ``(seed + i)``. Every file is written atomically.

    Returns:
        The paths of the written ``.world`` files.
    """
    if count < 0:
        raise WorldError("count %d must be >= 0" % count)
    written = []
    for i in range(int(count)):
        w = generate_world(int(seed) + i, index=start_index + i)
        written.append(write_world(w, folder, start_index + i, gz=gz)[0])
        log.debug("wrote %s", written[-1])
    return written
