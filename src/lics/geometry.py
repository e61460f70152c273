"""Geometry shared by the runtime node, the simulator, the dataset builder and every policy.

The local goal computed here is *the* definition: the ROS node, the trainer's dataset and the benchmark all
call :func:`local_goal`, so a model sees the same input in training and on the robot.
"""

from __future__ import annotations

import math
from typing import Optional, Tuple

import numpy as np

try:  # the plain-Python walk below runs without it (slowly)
    import numba
except ImportError:  # pragma: no cover
    numba = None

from lics.types import Path, Pose2D

__all__ = [
    "GeometryError",
    "LocalGoal",
    "RangeClasses",
    "classify_ranges",
    "clean_ranges",
    "fill_invalid",
    "local_goal",
    "resample_ranges",
]


class GeometryError(ValueError):
    """Raised for inputs that cannot be interpreted geometrically (wrong shapes, empty arrays)."""


class LocalGoal(Tuple[float, float, float, float, bool]):
    """``(x, y, unit_x, unit_y, valid)``: the local goal in base_link and its unit direction.

    ``valid`` is False when there was no usable plan; then the unit vector is ``(1, 0)`` (straight ahead) and
    callers should stop rather than act on it.
    """

    __slots__ = ()

    def __new__(cls, x: float, y: float, ux: float, uy: float, valid: bool) -> LocalGoal:
        return tuple.__new__(cls, (x, y, ux, uy, valid))

    @property
    def x(self) -> float:
        return self[0]

    @property
    def y(self) -> float:
        return self[1]

    @property
    def unit(self) -> Tuple[float, float]:
        return (self[2], self[3])

    @property
    def valid(self) -> bool:
        return self[4]

    @property
    def distance(self) -> float:
        return math.hypot(self[0], self[1])


def local_goal(plan: Optional[Path], pose: Pose2D, lookahead: float) -> LocalGoal:
    """The local goal of the paper: the first plan point at least ``lookahead`` from the robot.

    The plan is transformed into the robot frame; walking forwards from the robot's projection onto the
    nearest plan segment (so a plan that starts behind the robot is followed forwards, never backwards),
    ``P_g`` is the first point of the polyline with ``‖P_g‖ = lookahead`` (interpolated inside a segment, so
    sparse and dense plans agree), or the last plan point when the plan ends closer than that.

    Args:
        plan: global plan in the same frame as ``pose`` (odom); ``None`` or empty gives an invalid goal.
        pose: base_link in that frame.
        lookahead: L in metres (2 m in simulation, 1 m on the real Jackal).

    Returns:
        The goal in base_link and its unit vector ``P̂g = P_g / ‖P_g‖``.
    """
    if plan is None or len(plan) == 0:
        return LocalGoal(0.0, 0.0, 1.0, 0.0, False)
    pts = np.asarray(plan.points, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 2:
        raise GeometryError("plan points have shape %s, expected (n, 2)" % (pts.shape,))
    if not _all_finite(pts):
        return LocalGoal(0.0, 0.0, 1.0, 0.0, False)
    gx, gy = _lookahead_point(pts, pose, float(lookahead))
    n = math.hypot(gx, gy)
    if n < 1e-9:
        return LocalGoal(gx, gy, 1.0, 0.0, True)
    return LocalGoal(gx, gy, gx / n, gy / n, True)


def _lookahead_point(pts: np.ndarray, pose: Pose2D, lookahead: float) -> Tuple[float, float]:
    """First point at distance >= ``lookahead`` along the polyline ``pts`` (odom), in the frame of ``pose``.

    The walk starts at the robot's projection onto the nearest segment, so the part of the plan behind the robot
    is ignored, and crossings are interpolated inside segments, so a sparse plan (e.g. 0.15 m grid cells) gives
    the same goal as a dense one. Falls back to the last point when the plan ends inside the circle.

    The walk is :func:`_lookahead_kernel` (numba); the one test it leaves here, whether the walk's start is
    already beyond L, uses Python's ``math.hypot`` (whose last bit differs from the C library's ``hypot`` that
    the kernel and numpy use, and differs between Python versions), as the goal always did.
    """
    c, s = math.cos(pose.yaw), math.sin(pose.yaw)
    found, px, py, gx, gy = _lookahead_kernel(np.ascontiguousarray(pts), float(pose.x), float(pose.y), c, s,
                                              lookahead)
    if found and math.hypot(px, py) >= lookahead:  # the projection itself is already beyond L
        return float(px), float(py)
    return float(gx), float(gy)


def _lookahead_kernel(pts: np.ndarray, x: float, y: float, c: float, s: float,
                      lookahead: float) -> Tuple[bool, float, float, float, float]:
    """The walk of :func:`_lookahead_point` on ``pts`` (n >= 1, odom) seen from the pose ``(x, y)`` with
    ``(cos, sin)`` of its yaw ``(c, s)``: ``(found, px, py, gx, gy)``.

    ``found``: a point beyond L was reached; ``(px, py)`` is then the start of the segment that leaves the circle
    (the caller returns it when it lies beyond L itself) and ``(gx, gy)`` the crossing inside that segment.
    Without one, ``(gx, gy)`` is the plan's last point. Every float operation is the one numpy did element-wise
    in the vectorised form (``0.0 + a*b + c*d`` as einsum sums, numpy's clip and maximum with their NaN rules,
    argmin's first minimum), so the results are the same to the bit. The one exception is the vectorised form's
    ``u @ v`` of 2-vectors in the circle crossing: numpy hands it to the BLAS ``ddot``, whose kernel (fused
    multiply-add or not) OpenBLAS picks per CPU; the kernel rounds each product and sum separately on every CPU.
    """
    n = pts.shape[0]
    lx = np.empty(n)
    ly = np.empty(n)
    ns = -s
    for j in range(n):  # Pose2D.to_local
        dx = pts[j, 0] - x
        dy = pts[j, 1] - y
        lx[j] = c * dx + s * dy
        ly[j] = ns * dx + c * dy
    if n == 1:
        return False, lx[0], ly[0], lx[0], ly[0]
    # the robot's projection onto the nearest segment (the first nearest one)
    best = 0.0
    i = -1
    bx = 0.0
    by = 0.0
    for j in range(n - 1):
        ax, ay = lx[j], ly[j]
        dx, dy = lx[j + 1] - ax, ly[j + 1] - ay
        seg = 0.0 + dx * dx + dy * dy
        if not (seg >= 1e-18 or seg != seg):  # np.maximum(seg, 1e-18)
            seg = 1e-18
        t = -(0.0 + ax * dx + ay * dy) / seg
        if t == t:  # np.clip(t, 0, 1), NaN kept
            t = t if t > 0.0 else 0.0
            t = t if t < 1.0 else 1.0
        qx, qy = ax + t * dx, ay + t * dy
        d2 = 0.0 + qx * qx + qy * qy
        if i < 0 or d2 < best or d2 != d2:  # np.argmin: the first minimum, or the first NaN
            best, i, bx, by = d2, j, qx, qy
            if d2 != d2:
                break
    # segments from the projection onwards: [proj_i -> p_{i+1}], [p_{i+1} -> p_{i+2}], ...
    for j in range(i + 1, n):
        if np.hypot(lx[j], ly[j]) >= lookahead:
            if j == i + 1:
                px, py = bx, by
            else:
                px, py = lx[j - 1], ly[j - 1]
            # solve |p + s (q - p)| = L for the s in [0, 1] where the segment leaves the circle
            dqx, dqy = lx[j] - px, ly[j] - py
            qa = 0.0 + dqx * dqx + dqy * dqy
            qb = 2.0 * (0.0 + px * dqx + py * dqy)
            qc = (0.0 + px * px + py * py) - lookahead * lookahead
            disc = qb * qb - 4.0 * qa * qc
            disc = disc if disc > 0.0 else 0.0  # max(0.0, disc)
            f = (-qb + math.sqrt(disc)) / (2.0 * qa) if qa > 0 else 1.0
            f = f if f > 0.0 else 0.0
            f = f if f < 1.0 else 1.0
            return True, px, py, px + f * dqx, py + f * dqy
    return False, lx[n - 1], ly[n - 1], lx[n - 1], ly[n - 1]


def _all_finite(pts: np.ndarray) -> bool:
    """``np.all(np.isfinite(pts))`` of an (n, 2) array, as a kernel: a control step calls it every scan, and a
    numpy reduction costs more there than its own microseconds (it evicts the network's weights from the cache)."""
    for j in range(pts.shape[0]):
        if not (math.isfinite(pts[j, 0]) and math.isfinite(pts[j, 1])):
            return False
    return True


if numba is not None:
    _lookahead_kernel = numba.njit(cache=True, nogil=True)(_lookahead_kernel)
    _all_finite = numba.njit(cache=True, nogil=True)(_all_finite)


def clean_ranges(ranges: np.ndarray, range_min: float, range_max: float, fill: float) -> np.ndarray:
    """Replaces invalid readings (nan, ±inf, below ``range_min``, above ``range_max``) by ``fill``.

    A LiDAR that sees nothing reports ``inf`` (or ``range_max``); both mean "free up to the sensor limit",
    so they become ``fill`` (usually the clip distance). Returns a new float64 ``(H,)`` array.
    """
    r = np.array(ranges, dtype=np.float64).reshape(-1)
    bad = ~np.isfinite(r) | (r < range_min) | (r > range_max)
    r[bad] = fill
    return r


class RangeClasses(Tuple[np.ndarray, np.ndarray, np.ndarray]):
    """``(valid, no_return, invalid)``: three disjoint ``(H,)`` bool masks over a scan's beams.

    - ``valid``: a finite return in ``[range_min, range_max]`` (something is there);
    - ``no_return``: ``+inf`` or a finite reading beyond ``range_max`` (the beam saw nothing up to its limit:
      free space, as the real driver reports it);
    - ``invalid``: NaN, ``-inf``, zero, negative or below ``range_min`` (no data: a covered, dazzled or failing
      sensor; it must never be read as free).
    """

    __slots__ = ()

    def __new__(cls, valid: np.ndarray, no_return: np.ndarray, invalid: np.ndarray) -> RangeClasses:
        return tuple.__new__(cls, (valid, no_return, invalid))

    @property
    def valid(self) -> np.ndarray:
        return self[0]

    @property
    def no_return(self) -> np.ndarray:
        return self[1]

    @property
    def invalid(self) -> np.ndarray:
        return self[2]


def classify_ranges(ranges: np.ndarray, range_min: float, range_max: float) -> RangeClasses:
    """Tells "no return" (free) from "no data" (invalid) for every beam; see :class:`RangeClasses`.

    Unlike :func:`clean_ranges` (which the simulator, the experts and the dataset features use, and which maps
    both to "free"), this keeps invalid beams apart so the node and the safety check can treat them as blocked.
    """
    r = np.asarray(ranges, dtype=np.float64).reshape(-1)
    with np.errstate(invalid="ignore"):
        no_return = (r == np.inf) | (np.isfinite(r) & (r > range_max))
        valid = np.isfinite(r) & (r >= range_min) & (r <= range_max) & (r > 0.0)
    invalid = ~(valid | no_return)
    return RangeClasses(valid, no_return, invalid)


def fill_invalid(ranges: np.ndarray, invalid: np.ndarray, unknown_range: float) -> np.ndarray:
    """Replaces invalid beams by an obstacle: the nearer of the closest non-invalid beams on either side, and
    never farther than ``unknown_range`` (a beam with no data is never free).

    Args:
        ranges: ``(H,)`` ranges whose non-invalid beams are already cleaned (finite, clipped).
        invalid: ``(H,)`` bool mask of the beams to fill.
        unknown_range: the farthest an invalid beam may read, m.

    Returns:
        A new float64 ``(H,)`` array.
    """
    r = np.array(ranges, dtype=np.float64).reshape(-1)
    bad = np.asarray(invalid, dtype=bool).reshape(-1)
    if not bad.any():
        return r
    n = r.shape[0]
    good = ~bad
    fill = np.full(n, float(unknown_range))
    if good.any():
        idx = np.arange(n)
        left = np.maximum.accumulate(np.where(good, idx, -1))  # nearest good beam at or before i (-1: none)
        right = np.minimum.accumulate(np.where(good, idx, n)[::-1])[::-1]  # at or after i (n: none)
        lv = np.where(left >= 0, r[np.clip(left, 0, n - 1)], np.inf)
        rv = np.where(right < n, r[np.clip(right, 0, n - 1)], np.inf)
        fill = np.minimum(fill, np.minimum(lv, rv))
    r[bad] = fill[bad]
    return r


def resample_ranges(ranges: np.ndarray, beams: int) -> np.ndarray:
    """Resamples a scan covering the same field of view to ``beams`` beams.

    Each output beam takes the *minimum* of the input beams that fall in its angular bin (a conservative
    choice: an obstacle seen by any input beam is kept), so 1081 → 720 never hides a thin cylinder. When
    upsampling, the nearest input beam is used. Input must already be cleaned (finite).

    Args:
        ranges: ``(H_in,)`` finite ranges.
        beams: H_out.

    Returns:
        ``(H_out,)`` float64.
    """
    r = np.asarray(ranges, dtype=np.float64).reshape(-1)
    n = r.shape[0]
    if n == 0 or beams <= 0:
        raise GeometryError("cannot resample %d beams to %d" % (n, beams))
    if n == beams:
        return r.copy()
    if n < beams:
        idx = np.rint(np.linspace(0.0, n - 1, beams)).astype(np.int64)
        return r[idx]
    # Bin edges over input beam positions; every input beam lands in exactly one output bin.
    edges = np.linspace(0.0, n, beams + 1)
    starts = np.floor(edges[:-1]).astype(np.int64)
    return np.minimum.reduceat(r, starts)
