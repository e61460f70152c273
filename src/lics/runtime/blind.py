"""The blind-side memory: what the laser saw behind the robot, for turns and reversals it cannot see now.

The Jackal's laser covers ±135°: a turn in place or a reversal sweeps the footprint through a sector it is blind
to. :class:`BlindSideMemory` keeps an odom grid of the returns within ``memory_radius`` seen during the last
``memory_time`` (each standing with two points ``hidden_depth`` / 2 and ``hidden_depth`` behind it along its ray:
a post's hidden body), recalls those in the blind sector (and the latest scan's returns at a grazing angle near
its edges), and takes a reversal that would sweep into them out of a command (:meth:`BlindSideMemory.blind_safe`).
The stall recovery (:mod:`lics.runtime.recovery`) checks its primitives against the same recalled points.
Settings: the ``memory_*``, ``blind_margin``, ``hidden_depth`` and ``edge_angle`` fields of
:class:`lics.runtime.recovery.StallConfig`.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, Optional, Tuple

import numpy as np

try:  # the kernels below run as plain Python without it (slowly)
    import numba
except ImportError:  # pragma: no cover
    numba = None

from lics.safety import SafetyConfig, time_to_collision
from lics.types import Scan, wrap_angle

__all__ = ["BlindSideMemory"]


class BlindSideMemory:
    """The odom grid of returns seen lately and the checks against it (see the module docstring).

    Args:
        config: a :class:`lics.runtime.recovery.StallConfig` (its ``memory_*``, ``blind_margin``,
            ``hidden_depth``, ``edge_angle`` fields).
        footprint: the safety check's footprint and horizon; recalled points are kept ``blind_margin`` farther.
    """

    def __init__(self, config: Any, footprint: Optional[SafetyConfig] = None) -> None:
        self.config = config
        self.footprint = (footprint or SafetyConfig()).check()
        # what the laser cannot see now is known only from the faces it saw before: a wider margin there
        self.blind_footprint = dataclasses.replace(self.footprint,
                                                   margin=self.footprint.margin + self.config.blind_margin).check()
        self.reset()

    def reset(self) -> None:
        # the odom grid cells of returns (packed keys, sorted, unique) and when each was seen last
        self._codes = np.zeros(0, dtype=np.int64)
        self._stamps = np.zeros(0)
        self._stores = 0
        self._recall: Optional[Tuple[np.ndarray, np.ndarray]] = None  # cached cell centres and stamps
        self.last_now = -math.inf  # the latest control step's time (recall keeps cells seen within memory_time)
        self._stored: Optional[Tuple[float, float, float]] = None  # pose of the last remembered scan
        self._fov: Optional[Tuple[float, float, float, float]] = None  # laser x, y, first and last beam angle
        self._near = np.zeros((0, 2))  # the latest scan's returns within memory_radius, base_link

    @property
    def seen_anything(self) -> bool:
        """Whether a scan was remembered since the last reset (nothing can be recalled before)."""
        return self._fov is not None

    def remember(self, scan: Scan, pose: Any, now: float) -> None:
        """Marks the cells of the returns within memory_radius (odom grid of memory_cell); forgets cells seen
        last more than memory_time ago (odometry drifts) or farther than twice memory_radius away."""
        cfg = self.config
        spec = scan.spec
        self._fov = (float(spec.mount.x), float(spec.mount.y), float(spec.angle_min + spec.mount.yaw),
                     float(spec.angle_max + spec.mount.yaw))
        reach = cfg.memory_radius + math.hypot(spec.mount.x, spec.mount.y)  # base_link radius -> laser range
        self._near = _within_kernel(scan.points_base(max_range=reach), float(cfg.memory_radius))
        xy = (float(pose.x), float(pose.y))
        yaw = float(pose.yaw)
        if self._stored is not None:  # a scan from (nearly) the same pose adds nothing
            sx, sy, syaw = self._stored
            turned = abs(wrap_angle(yaw - syaw))
            if math.hypot(xy[0] - sx, xy[1] - sy) < cfg.memory_step and turned < cfg.memory_turn:
                return
        self._stored = (xy[0], xy[1], yaw)
        # the cells of the returns and their hidden points (see _with_hidden), odom; all stamped now
        marked = _mark_kernel(np.ascontiguousarray(self._near), self._fov[0], self._fov[1], float(cfg.hidden_depth),
                              xy[0], xy[1], math.cos(yaw), math.sin(yaw), float(cfg.memory_cell))
        self._codes, self._stamps = _merge_kernel(marked, self._codes, self._stamps, float(now))
        self._stores += 1
        if self._stores % 20 == 0:  # prune now and then
            c = _cell_decode(self._codes)
            far = (2.0 * cfg.memory_radius / cfg.memory_cell) ** 2
            cx, cy = xy[0] / cfg.memory_cell, xy[1] / cfg.memory_cell
            keep = (now - self._stamps <= cfg.memory_time) & ((c[:, 0] - cx) ** 2 + (c[:, 1] - cy) ** 2 <= far)
            self._codes, self._stamps = self._codes[keep], self._stamps[keep]
        self._recall = None

    def _with_hidden(self, pts: np.ndarray) -> np.ndarray:
        """``pts`` (base_link) and, for each, the points hidden_depth / 2 and hidden_depth farther along its ray
        from the laser: an obstacle goes on behind the face the laser saw (a BARN post is 0.15 m across)."""
        mx, my = self._fov[0], self._fov[1]
        ray = pts - np.array([mx, my])
        ray /= np.maximum(np.hypot(ray[:, 0], ray[:, 1]), 1e-9)[:, None]
        depth = self.config.hidden_depth
        return np.concatenate([pts, pts + 0.5 * depth * ray, pts + depth * ray])

    def recalled(self, pose: Any) -> np.ndarray:
        """The returns within ``memory_radius`` that the laser does not see well from ``pose`` now, in base_link,
        ``(n, 2)``: the remembered cells (their centres) in its blind rear sector, and the latest scan's returns
        within ``edge_angle`` of the sector's edges (seen at a grazing angle, most of such a post is hidden)."""
        if self._fov is None:
            return np.zeros((0, 2))
        cfg = self.config
        mx, my, a_min, a_max = self._fov
        pts = self._with_hidden(self._near)
        bearing = np.arctan2(pts[:, 1] - my, pts[:, 0] - mx)
        pts = pts[(bearing < a_min + cfg.edge_angle) | (bearing > a_max - cfg.edge_angle)]
        if self._codes.size:
            if self._recall is None:
                self._recall = ((_cell_decode(self._codes).astype(np.float64) + 0.5) * cfg.memory_cell, self._stamps)
            centres, stamps = self._recall
            mem = pose.to_local(centres[stamps >= self.last_now - cfg.memory_time])
            bearing = np.arctan2(mem[:, 1] - my, mem[:, 0] - mx)
            keep = (np.hypot(mem[:, 0], mem[:, 1]) <= cfg.memory_radius) & ((bearing < a_min) | (bearing > a_max))
            pts = np.concatenate([pts, mem[keep]])
        return pts

    def _blocking(self, v: float, w: float, pose: Any) -> Optional[np.ndarray]:
        """The recalled returns (:meth:`_recalled`) when backing up with ``(v < 0, w)`` sweeps into one of them
        within the safety horizon; None when it does not (or is no reversal)."""
        if v >= 0.0 or pose is None or self._fov is None:
            return None
        mem = self.recalled(pose)
        return mem if time_to_collision(mem, v, w, self.blind_footprint) < self.footprint.horizon else None

    def reverse_blocked(self, v: float, w: float, pose: Any) -> bool:
        """Whether backing up with ``(v < 0, w)`` sweeps into a remembered return within the safety horizon (the
        laser does not see behind the robot, so neither does the safety layer; the memory has seen it)."""
        return self._blocking(v, w, pose) is not None

    def blind_safe(self, v: float, w: float, pose: Any) -> Tuple[float, float]:
        """``(v, w)`` with a :meth:`reverse_blocked` reversal taken out: the turn alone when turning in place
        sweeps into no remembered return either, else a stop. (Stopping the turn too, as before, trapped a robot
        whose policy turned with a slight backward creep: stopped, it stalled, the recovery turned it away, the
        policy turned it back, round and round.)"""
        mem = self._blocking(v, w, pose)
        if mem is None:
            return v, w
        if w != 0.0 and time_to_collision(mem, 0.0, w, self.blind_footprint) >= self.footprint.horizon:
            return 0.0, w
        return 0.0, 0.0


_CELL_BIAS = 1 << 20  # cell indices (|i| < 2**20: ±31 km at 3 cm) packed into one non-negative int64 key
_CELL_SPAN = 1 << 21


def _cell_codes(cells: np.ndarray) -> np.ndarray:
    """``(n, 2)`` int64 cell indices -> ``(n,)`` int64 keys."""
    return (cells[:, 0] + _CELL_BIAS) * _CELL_SPAN + (cells[:, 1] + _CELL_BIAS)


def _cell_decode(codes: np.ndarray) -> np.ndarray:
    """Keys of :func:`_cell_codes` -> ``(n, 2)`` int64 cell indices."""
    return np.stack([codes // _CELL_SPAN - _CELL_BIAS, codes % _CELL_SPAN - _CELL_BIAS], 1)


def _within(pts: np.ndarray, radius: float) -> np.ndarray:
    """The rows of ``pts`` (n, 2) with ``np.hypot(x, y) <= radius``, in order.

    ``x * x + y * y`` is within a few units in the last place of the square of the C library's ``hypot`` (which
    is within one of the exact distance), so outside a relative band of 1e-9 around ``radius ** 2`` the square
    decides the same way and ``hypot`` (about 20 ns a point) is called only inside the band (or for extreme
    values, where the square may overflow or underflow)."""
    n = pts.shape[0]
    out = np.empty((n, 2))
    r2 = radius * radius
    sane = 1e-100 < radius < 1e100
    lo, hi = r2 * (1.0 - 1e-9), r2 * (1.0 + 1e-9)
    k = 0
    for j in range(n):
        x, y = pts[j, 0], pts[j, 1]
        d2 = x * x + y * y
        if sane and d2 < lo:
            inside = True
        elif sane and hi < d2 < np.inf:
            inside = False
        else:
            inside = np.hypot(x, y) <= radius
        if inside:
            out[k, 0] = x
            out[k, 1] = y
            k += 1
    return out[:k]


def _mark(near: np.ndarray, mx: float, my: float, depth: float, x: float, y: float, c: float, s: float,
          cell: float) -> np.ndarray:
    """The keys (:func:`_cell_codes`) of the odom cells of ``near`` (base_link) and of their hidden points
    (:meth:`BlindSideMemory._with_hidden`: ``depth`` / 2 and ``depth`` on along the ray from the laser at
    ``(mx, my)``), seen from the pose ``(x, y)`` with ``(cos, sin)`` of its yaw ``(c, s)``: unsorted, and a key
    repeats (neighbouring beams share a cell: a run of one key is written once).

    The float operations are numpy's in ``_with_hidden``, ``Pose2D.to_parent`` and the floor division by
    ``cell``, element by element and in their order, so the cells are the same to the bit."""
    n = near.shape[0]
    out = np.empty(3 * n, dtype=np.int64)  # the three kinds of point in thirds, each written from its start
    count = np.zeros(3, dtype=np.int64)
    last = np.full(3, -1, dtype=np.int64)
    half = 0.5 * depth
    for j in range(n):
        px, py = near[j, 0], near[j, 1]
        rx, ry = px - mx, py - my
        norm = np.hypot(rx, ry)
        if not norm >= 1e-9:  # np.maximum(norm, 1e-9)
            norm = 1e-9
        ux, uy = rx / norm, ry / norm
        for k in range(3):  # the return, then its points depth / 2 and depth behind it
            if k == 0:
                qx, qy = px, py
            elif k == 1:
                qx, qy = px + half * ux, py + half * uy
            else:
                qx, qy = px + depth * ux, py + depth * uy
            ix = np.int64(np.floor((x + c * qx - s * qy) / cell))
            iy = np.int64(np.floor((y + s * qx + c * qy) / cell))
            key = (ix + _CELL_BIAS) * _CELL_SPAN + (iy + _CELL_BIAS)
            if key != last[k]:
                out[k * n + count[k]] = key
                count[k] += 1
                last[k] = key
    return np.concatenate((out[:count[0]], out[n:n + count[1]], out[2 * n:2 * n + count[2]]))


def _merge(marked: np.ndarray, codes: np.ndarray, stamps: np.ndarray, now: float) -> Tuple[np.ndarray, np.ndarray]:
    """The sorted unique keys ``codes`` with their ``stamps``, and the keys ``marked`` (any order, repeats) stamped
    ``now``: the merged sorted unique keys and stamps (a key in both takes ``now``)."""
    new = np.sort(marked)
    n_old, n_new = codes.shape[0], new.shape[0]
    out_c = np.empty(n_old + n_new, dtype=np.int64)
    out_s = np.empty(n_old + n_new)
    i = j = k = 0
    while i < n_old or j < n_new:
        if j < n_new and (i >= n_old or new[j] <= codes[i]):
            key = new[j]
            while j < n_new and new[j] == key:
                j += 1
            if i < n_old and codes[i] == key:
                i += 1
            out_c[k] = key
            out_s[k] = now
        else:
            out_c[k] = codes[i]
            out_s[k] = stamps[i]
            i += 1
        k += 1
    return out_c[:k], out_s[:k]


if numba is not None:
    _within_kernel = numba.njit(cache=True, nogil=True)(_within)
    _mark_kernel = numba.njit(cache=True, nogil=True)(_mark)
    _merge_kernel = numba.njit(cache=True, nogil=True)(_merge)
else:  # pragma: no cover
    _within_kernel, _mark_kernel, _merge_kernel = _within, _mark, _merge
