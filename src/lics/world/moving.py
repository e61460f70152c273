"""Moving obstacles: cylinders on key-framed paths, moved as Gazebo's ``common::PoseAnimation`` moves them.

The DynaBARN worlds (the BARN harness's indices 300-359) hold cylinders that a model plugin drives with a
``gazebo::common::PoseAnimation(name, loop_s, loop=true)``: key frames ``(t, x, y)``, the world pose set to the
animation's interpolated key frame at every world update. What this module reproduces, exactly:

- **Time.** The animation time wraps modulo ``loop_s`` (``Animation::SetTime``: ``fmod``, plus ``loop_s`` when
  negative). The surrounding key frames are found as ``Animation::GetKeyFramesAtTime`` finds them: the first key
  frame at or after the time (``lower_bound``) and the one before it; after the last key frame the first one
  (at ``loop_s + t0``) is the next. The parameter is the fraction of the time between the two, 0 when their
  times are equal (``ignition::math::equal``, 1e-6).
- **Position.** ``PoseAnimation::GetInterpolatedKeyFrame``: the first key frame's translation when the fraction
  is 0 (within 1e-6), otherwise ``ignition::math::Spline::Interpolate(index, fraction)`` through the key frames'
  translations (ignition-math4, the version Gazebo 9 links): the last point itself when asked to blend from it
  ("cannot blend to nothing"), the segment's end points themselves at a fraction of 0 or 1 (within 1e-6), and
  otherwise the cubic Hermite curve of ``IntervalCubicSpline``: the coefficient matrix ``B · C`` (the Hermite
  basis ``B`` times the rows ``P_i, P_i+1, T_i, T_i+1``) is formed first and ``(f^3, f^2, f, 1)`` applied to it,
  in ignition's order of operations (:func:`hermite_point`): the same floating-point operations as Gazebo's for
  the same animation time, not only the same curve. (Gazebo adds each update's step to the animation time and
  wraps it then, so its time itself can differ from ``fmod(t, loop_s)`` in the last bits.)
- **Tangents.** ``Spline::RecalcTangents`` with tension 0 (a Catmull-Rom curve in the key frames' index, not in
  time): ``T_i = (P_i+1 - P_i-1) / 2`` inside; the spline is *closed* when the first and last points agree within
  1e-3 per component (``Vector3::operator==``), and then ``T_0 = T_n-1 = (P_1 - P_n-2) / 2``; otherwise
  ``T_0 = (P_1 - P_0) / 2`` and ``T_n-1 = (P_n-1 - P_n-2) / 2``.

The last key frame of a DynaBARN obstacle sits at ``loop_s``, so at the wrap the obstacle jumps back to its first
key frame. Key frames are kept in time order as ``Animation::CreateKeyFrame`` keeps them (a stable sort:
``std::upper_bound`` puts a frame after those of the same time). :meth:`MovingObstacle.position` is the reference
implementation in plain Python; a kernel over the arrays of :func:`pack_moving` has to do the same arithmetic
(:func:`hermite_point` spells it out) to agree with it to the last bit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import List, NamedTuple, Sequence, Tuple

import numpy as np

from lics.world.model import WorldError

__all__ = ["MovingObstacle", "MovingPack", "hermite_point", "hermite_tangents", "pack_moving"]

EQUAL_EPS = 1e-6  # ignition::math::equal's default tolerance
CLOSED_EPS = 1e-3  # ignition::math::Vector3::operator== tolerance (closed spline test)
TENSION = 0.0  # PoseAnimation's default tension


def hermite_tangents(points: np.ndarray, tension: float = TENSION) -> np.ndarray:
    """Tangents ``(n, 2)`` of ``ignition::math::Spline::RecalcTangents`` for control points ``(n, 2)``."""
    p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    n = p.shape[0]
    tan = np.zeros_like(p)
    if n < 2:
        return tan
    closed = bool(np.all(np.abs(p[0] - p[n - 1]) <= CLOSED_EPS))
    k = 1.0 - tension
    for i in range(n):
        if i == 0:
            tan[i] = ((p[1] - p[n - 2]) * 0.5) * k if closed else ((p[1] - p[0]) * 0.5) * k
        elif i == n - 1:
            tan[i] = tan[0] if closed else ((p[i] - p[i - 1]) * 0.5) * k
        else:
            tan[i] = ((p[i + 1] - p[i - 1]) * 0.5) * k
    return tan


def hermite_point(p1: Sequence[float], p2: Sequence[float], t1: Sequence[float], t2: Sequence[float],
                  f: float) -> Tuple[float, float]:
    """The point at fraction ``f`` of the Hermite segment from ``p1`` (tangent ``t1``) to ``p2`` (tangent ``t2``).

    ignition-math4's ``IntervalCubicSpline``: ``coeffs = B · C`` with the Hermite basis
    ``B = [[2, -2, 1, 1], [-3, 3, -2, -1], [0, 0, 1, 0], [1, 0, 0, 0]]`` and ``C`` the rows ``p1, p2, t1, t2``
    (``Matrix4::operator*``: each element a left-to-right sum of four products), then
    ``(f^3, f^2, f, 1) · coeffs`` (``Vector4 * Matrix4``, the same order). No fast paths here: the callers
    return the end points themselves at ``f`` = 0 or 1.
    """
    f = float(f)
    f2 = f * f
    f3 = f2 * f
    out = []
    for j in (0, 1):
        a0, a1, b0, b1 = float(p1[j]), float(p2[j]), float(t1[j]), float(t2[j])
        c3 = 2.0 * a0 + -2.0 * a1 + 1.0 * b0 + 1.0 * b1
        c2 = -3.0 * a0 + 3.0 * a1 + -2.0 * b0 + -1.0 * b1
        c1 = 0.0 * a0 + 0.0 * a1 + 1.0 * b0 + 0.0 * b1
        c0 = 1.0 * a0 + 0.0 * a1 + 0.0 * b0 + 0.0 * b1
        out.append(f3 * c3 + f2 * c2 + f * c1 + 1.0 * c0)
    return out[0], out[1]


@dataclass(frozen=True, eq=False)
class MovingObstacle:
    """A cylinder on a looping key-framed path (world frame).

    Attributes:
        radius: m.
        keyframes: ``(k, 3)`` float64 ``[t, x, y]`` rows, s and m, ``k >= 1``; put in time order (stable, as
            ``CreateKeyFrame`` inserts them) when they are not.
        loop_s: the animation's length, s: its time wraps modulo ``loop_s``.
        name: the model's name (``easylibobs_N`` in DynaBARN).
    """

    radius: float
    keyframes: np.ndarray
    loop_s: float
    name: str = ""

    def __post_init__(self) -> None:
        kf = np.ascontiguousarray(np.asarray(self.keyframes, dtype=np.float64))
        where = self.name or "moving obstacle"
        if kf.ndim != 2 or kf.shape[1] != 3 or kf.shape[0] < 1:
            raise WorldError("%s: key frames have shape %s, expected (k >= 1, 3) rows [t, x, y]" % (where, kf.shape))
        if not np.all(np.isfinite(kf)):
            raise WorldError("%s: key frames must be finite" % where)
        if np.any(np.diff(kf[:, 0]) < 0):  # CreateKeyFrame inserts at std::upper_bound: a stable sort by time
            kf = np.ascontiguousarray(kf[np.argsort(kf[:, 0], kind="stable")])
        if not (self.radius > 0 and math.isfinite(self.radius)):
            raise WorldError("%s: radius %r must be positive" % (where, self.radius))
        if not (self.loop_s > 0 and math.isfinite(self.loop_s)):
            raise WorldError("%s: loop_s %r must be a positive duration in s" % (where, self.loop_s))
        object.__setattr__(self, "keyframes", kf)
        object.__setattr__(self, "radius", float(self.radius))
        object.__setattr__(self, "loop_s", float(self.loop_s))
        object.__setattr__(self, "_tangents", hermite_tangents(kf[:, 1:]))

    @property
    def tangents(self) -> np.ndarray:
        """The spline's tangents ``(k, 2)`` (:func:`hermite_tangents`)."""
        return self._tangents  # type: ignore[attr-defined]

    def position(self, t: float) -> Tuple[float, float]:
        """World position ``(x, y)`` at animation time ``t`` (s since the animation started), m."""
        kf = self.keyframes
        n = kf.shape[0]
        length = self.loop_s
        tau = math.fmod(float(t), length)
        if tau < 0:
            tau += length
        times = kf[:, 0]
        i = int(np.searchsorted(times, tau, side="left"))  # std::lower_bound: first key frame with time >= tau
        if i == n:
            t2 = length + times[0]
            i1 = n - 1
        else:
            t2 = times[i]
            i1 = i - 1 if (i != 0 and tau < times[i]) else i
        t1 = times[i1]
        frac = 0.0 if abs(t1 - t2) <= EQUAL_EPS else (tau - t1) / (t2 - t1)
        pts = kf[:, 1:]
        if abs(frac) <= EQUAL_EPS or i1 + 1 == n:
            return float(pts[i1, 0]), float(pts[i1, 1])
        if abs(frac - 1.0) <= EQUAL_EPS:
            return float(pts[i1 + 1, 0]), float(pts[i1 + 1, 1])
        tan = self.tangents
        return hermite_point(pts[i1], pts[i1 + 1], tan[i1], tan[i1 + 1], frac)

    def max_speed(self, samples: int = 64) -> float:
        """An upper bound of the obstacle's speed along its path, m/s (the jump at the loop's wrap excluded).

        The spline's derivative is sampled densely on every segment and the largest value is raised by 10 % and
        by the largest change between two samples, so the bound holds between samples too.
        """
        kf = self.keyframes
        pts, tan = kf[:, 1:], self.tangents
        best = 0.0
        f = np.linspace(0.0, 1.0, samples + 1)
        d0 = 6 * f * f - 6 * f  # derivatives of the Hermite basis
        d1 = -6 * f * f + 6 * f
        d2 = 3 * f * f - 4 * f + 1
        d3 = 3 * f * f - 2 * f
        for i in range(kf.shape[0] - 1):
            dt = kf[i + 1, 0] - kf[i, 0]
            if dt <= EQUAL_EPS:
                continue
            vel = (np.outer(d0, pts[i]) + np.outer(d1, pts[i + 1]) + np.outer(d2, tan[i]) + np.outer(d3, tan[i + 1]))
            speed = np.hypot(vel[:, 0], vel[:, 1]) / dt
            step = float(np.max(np.abs(np.diff(speed)))) if speed.size > 1 else 0.0
            best = max(best, float(speed.max()) * 1.1 + step)
        return best


class MovingPack(NamedTuple):
    """The moving obstacles of a world as flat arrays for the simulator's numba kernels.

    Attributes:
        keyframes: ``(N, 3)`` every obstacle's key frames ``[t, x, y]``, one obstacle after the other.
        tangents: ``(N, 2)`` their spline tangents.
        offsets: ``(m + 1,)`` int64: obstacle ``j`` owns rows ``offsets[j]:offsets[j + 1]``.
        loop_s: ``(m,)`` animation lengths, s.
        radii: ``(m,)`` radii, m.
        max_speed: the largest obstacle speed bound, m/s (:meth:`MovingObstacle.max_speed`).
    """

    keyframes: np.ndarray
    tangents: np.ndarray
    offsets: np.ndarray
    loop_s: np.ndarray
    radii: np.ndarray
    max_speed: float

    @property
    def count(self) -> int:
        return int(self.loop_s.shape[0])


def pack_moving(obstacles: Sequence[MovingObstacle]) -> MovingPack:
    """Flat arrays of ``obstacles`` (:class:`MovingPack`; empty arrays when there are none)."""
    obs: List[MovingObstacle] = list(obstacles)
    if not obs:
        return MovingPack(np.zeros((0, 3)), np.zeros((0, 2)), np.zeros(1, dtype=np.int64), np.zeros(0), np.zeros(0),
                          0.0)
    offsets = np.zeros(len(obs) + 1, dtype=np.int64)
    offsets[1:] = np.cumsum([o.keyframes.shape[0] for o in obs])
    return MovingPack(
        keyframes=np.ascontiguousarray(np.vstack([o.keyframes for o in obs])),
        tangents=np.ascontiguousarray(np.vstack([o.tangents for o in obs])),
        offsets=offsets,
        loop_s=np.array([o.loop_s for o in obs], dtype=np.float64),
        radii=np.array([o.radius for o in obs], dtype=np.float64),
        max_speed=max(o.max_speed() for o in obs),
    )
