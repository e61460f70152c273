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
from typing import Any, Dict, Optional, Tuple

import numpy as np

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
        self._cells: Dict[int, float] = {}  # odom grid cell of a return (packed key) -> when last seen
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
        pts = scan.points_base(max_range=reach)
        self._near = pts[np.hypot(pts[:, 0], pts[:, 1]) <= cfg.memory_radius]
        xy = (float(pose.x), float(pose.y))
        yaw = float(pose.yaw)
        if self._stored is not None:  # a scan from (nearly) the same pose adds nothing
            sx, sy, syaw = self._stored
            turned = abs(wrap_angle(yaw - syaw))
            if math.hypot(xy[0] - sx, xy[1] - sy) < cfg.memory_step and turned < cfg.memory_turn:
                return
        self._stored = (xy[0], xy[1], yaw)
        cells = np.floor(pose.to_parent(self._with_hidden(self._near)) / cfg.memory_cell).astype(np.int64)
        self._cells.update(dict.fromkeys(np.unique(_cell_codes(cells)).tolist(), now))  # the latest stamp
        self._stores += 1
        if self._stores % 20 == 0:  # prune now and then
            codes, stamps = self._cell_arrays()
            c = _cell_decode(codes)
            far = (2.0 * cfg.memory_radius / cfg.memory_cell) ** 2
            cx, cy = xy[0] / cfg.memory_cell, xy[1] / cfg.memory_cell
            keep = (now - stamps <= cfg.memory_time) & ((c[:, 0] - cx) ** 2 + (c[:, 1] - cy) ** 2 <= far)
            self._cells = dict(zip(codes[keep].tolist(), stamps[keep].tolist()))
        self._recall = None

    def _with_hidden(self, pts: np.ndarray) -> np.ndarray:
        """``pts`` (base_link) and, for each, the points hidden_depth / 2 and hidden_depth farther along its ray
        from the laser: an obstacle goes on behind the face the laser saw (a BARN post is 0.15 m across)."""
        mx, my = self._fov[0], self._fov[1]
        ray = pts - np.array([mx, my])
        ray /= np.maximum(np.hypot(ray[:, 0], ray[:, 1]), 1e-9)[:, None]
        depth = self.config.hidden_depth
        return np.concatenate([pts, pts + 0.5 * depth * ray, pts + depth * ray])

    def _cell_arrays(self) -> Tuple[np.ndarray, np.ndarray]:
        codes = np.fromiter(self._cells.keys(), dtype=np.int64, count=len(self._cells))
        stamps = np.fromiter(self._cells.values(), dtype=np.float64, count=len(self._cells))
        return codes, stamps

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
        if self._cells:
            if self._recall is None:
                codes, stamps = self._cell_arrays()
                self._recall = ((_cell_decode(codes).astype(np.float64) + 0.5) * cfg.memory_cell, stamps)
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


