"""An exact, repeatable Euclidean distance transform of an occupancy grid (DWA's costmap, the A* costmap).

OpenCV's precise distance transform (``cv2.DIST_L2``, ``cv2.DIST_MASK_PRECISE``) is exact up to the last bit of
its float32 square root, and that bit changes from call to call with the alignment of the buffers it allocates:
the same grid gives, on alternate calls, values one ulp apart in about 1 % of the cells (OpenCV 4 and 5 on
x86-64). One ulp is enough to flip a tie between two DWA trajectories or a cell sitting exactly on an inflation
radius, so the same trial gave different results in different runs. Squared distances between cell centres
are integers: rounding the square and taking the root again gives the correctly rounded value on every call.
"""

from __future__ import annotations

import cv2
import numpy as np

__all__ = ["distance_cells"]


def distance_cells(occupied: np.ndarray) -> np.ndarray:
    """Distance from every cell centre to the nearest occupied cell centre, in cells.

    Args:
        occupied: ``(ny, nx)`` array, non-zero = occupied; at least one cell must be occupied (with none, every
            value is OpenCV's "far" value, not a distance).

    Returns:
        ``(ny, nx)`` float32, the correctly rounded ``sqrt(dx² + dy²)`` (0 at occupied cells), the same on every
        call.
    """
    free = (np.asarray(occupied) == 0).astype(np.uint8)
    d = cv2.distanceTransform(free, cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
    # float32 → float64 square is exact enough: d² ≤ 2·(4096)² has an error far below 0.5.
    squared = np.rint(np.square(d.astype(np.float64)))
    return np.sqrt(squared).astype(np.float32)
