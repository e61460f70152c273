"""The driver's view in a terminal: a top-down text picture of the LiDAR scan around the robot, for a person
teleoperating in the simulator without RViz (the keyboard teleop draws it in its terminal).

Robot frame, forward up: a column is ``cell`` metres wide, a row ``2 · cell`` metres tall (a terminal cell is
about twice as tall as it is wide). ``#`` a laser return, ``o`` the Jackal's footprint with ``^`` at its front,
``*`` the local goal of the global plan (on the border, in its direction, when it lies outside the picture).
"""

from __future__ import annotations

import math
from typing import List, Optional, Sequence, Tuple

import numpy as np

__all__ = ["render_view"]


def render_view(ranges: Sequence[float], angle_min: float, angle_increment: float, mount_x: float = 0.055,
                goal: Optional[Tuple[float, float]] = None, width: int = 61, height: int = 23, cell: float = 0.1,
                behind: int = 5, footprint: Tuple[float, float] = (0.508, 0.430)) -> List[str]:
    """The picture, ``height`` lines of ``width`` characters.

    Args:
        ranges: (H,) metres; nan / inf / non-positive beams are no return.
        angle_min, angle_increment: the scan's geometry, rad (laser frame, ``mount_x`` m ahead of base_link).
        goal: the local goal in base_link, m (None: not drawn).
        width, height: characters.
        cell: metres per column (a row is twice that).
        behind: rows of the picture behind the robot's centre.
        footprint: length, width of the robot, m.
    """
    grid = [[" "] * width for _ in range(height)]
    row_m, col_m = 2.0 * cell, cell
    r0 = height - 1 - behind  # the row of base_link
    c0 = width // 2

    def to_cell(x: np.ndarray, y: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
        return (r0 - np.round(x / row_m)).astype(int), (c0 - np.round(y / col_m)).astype(int)

    r = np.asarray(ranges, dtype=np.float64).reshape(-1)
    a = angle_min + angle_increment * np.arange(r.size)
    ok = np.isfinite(r) & (r > 0)
    rows, cols = to_cell(mount_x + r[ok] * np.cos(a[ok]), r[ok] * np.sin(a[ok]))
    inside = (rows >= 0) & (rows < height) & (cols >= 0) & (cols < width)
    for i, j in zip(rows[inside], cols[inside]):
        grid[i][j] = "#"
    half_l, half_w = footprint[0] / 2.0, footprint[1] / 2.0
    for i in range(height):
        for j in range(width):
            x, y = (r0 - i) * row_m, (c0 - j) * col_m
            if abs(x) <= half_l and abs(y) <= half_w:
                grid[i][j] = "o"
    front = int(r0 - round(half_l / row_m))
    if 0 <= front < height:
        grid[front][c0] = "^"
    if goal is not None and all(math.isfinite(v) for v in goal):
        gi, gj = to_cell(np.array([goal[0]]), np.array([goal[1]]))
        i, j = int(gi[0]), int(gj[0])
        if not (0 <= i < height and 0 <= j < width):  # outside: on the border, in its direction
            di, dj = i - r0, j - c0
            s = min((r0 if di < 0 else height - 1 - r0) / abs(di) if di else math.inf,
                    (c0 if dj < 0 else width - 1 - c0) / abs(dj) if dj else math.inf)
            i, j = int(round(r0 + di * s)), int(round(c0 + dj * s))
        grid[min(max(i, 0), height - 1)][min(max(j, 0), width - 1)] = "*"
    return ["".join(line) for line in grid]
