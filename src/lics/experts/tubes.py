"""Free-space motion tubes: constant-curvature swept footprints and their sensor-space lookup table.

A motion tube is the area the robot's footprint sweeps while driving an arc of constant curvature ``κ`` for an
arc length ``ℓ`` (forward, or backward for recovery). For a left turn (``κ > 0``, ICR at ``(0, R)``,
``R = 1/κ``) its boundary is, in base_link (footprint ``2d × 2h`` centred on base_link):

- the inner arc of radius ``r_i = R − h`` traced by the inner side's midpoint ``(0, h)``,
- the front edge of the end footprint,
- the outer arc of radius ``r_o = √(d² + (R + h)²)`` traced by the outer-front corner (and, before it, the
  outer-rear corner), from the end footprint's front-outer corner back to the start footprint's rear-outer
  corner,
- the start footprint's rear edge and the rear half of its inner side.

A straight tube (``κ = 0``) is the rectangle ``[-d, d + ℓ] × [-h, h]``; right turns mirror ``y``, backward
tubes mirror ``x``.

Sensor-space lookup table (LUT): every LiDAR beam of the exact sensor geometry (:class:`~lics.types.ScanSpec`,
mount offset included) is intersected with the tube boundary; the LUT keeps ``(beam index, far range)`` of the
beams whose far crossing lies outside the robot's current footprint, pooled over ``beam_bin`` adjacent beams
(the bin reads the minimum of its beams, the tube stores the maximum range: conservative). A tube is free iff
every LUT bin reads at least its stored range (invalid readings are passed in as ``+inf`` = free). Whiskers are
point samples on the tube boundary pushed ``whisker_margins`` outward, spaced ``edge_step`` along the side arcs and
front edge;
a tube's whisker level is the number of consecutive margins whose samples are all free (−1 = tube blocked),
which ranks free tubes by clearance. A forward tube's extension level is the number of consecutive straight
continuations (robot-wide rectangles ``extension_lengths`` long, from the end footprint's front edge along the
end heading) that are free as well: a tube into a dead-end pocket has level 0, one that leads on has more.
A continuation hidden behind an obstacle outside the tube counts as blocked (its beams read short).

Beams that leave the field of view (the BARN LiDAR sees ±135°) cannot check anything: those parts of a tube
count as free, which matters for backward tubes only.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import List, Tuple

import numpy as np

from lics.types import BARN_SCAN, Pose2D, ScanSpec

try:
    import numba
except ImportError:  # pragma: no cover
    numba = None

__all__ = [
    "JACKAL_LENGTH",
    "JACKAL_WIDTH",
    "TubeError",
    "TubeSet",
    "TubeSetConfig",
    "build_tubes",
    "tube_polygon",
]

JACKAL_LENGTH = 0.508  # m, bumper to bumper
JACKAL_WIDTH = 0.430  # m, wheels included


class TubeError(ValueError):
    """Invalid tube-set configuration."""


@dataclass(frozen=True)
class TubeSetConfig:
    """Geometry of the precomputed tube set (SI units, angles in rad).

    Attributes:
        robot_length: footprint length, centred on base_link, m.
        robot_width: footprint width, m.
        forward_length: arc length of the forward tubes, m.
        max_heading: largest final heading change of a forward tube (each side), rad.
        heading_step: spacing of forward final headings, rad (0.5° → 181 tubes per side incl. straight).
        backward_length: arc length of the backward (recovery) tubes, m.
        backward_max_heading: largest final heading change of a backward tube, rad.
        backward_heading_step: spacing of backward final headings, rad.
        arc_step: chord length used to polygonise arcs for the LUT, m.
        edge_step: spacing of whisker samples along the tube edges, m.
        margin: safety margin: the tube is the region swept by the footprint grown by this much; beams whose
            far crossing lies inside the grown *current* footprint are not checked (an obstacle that close blocks
            only the tubes whose motion sweeps into it), m.
        whisker_margins: outward offsets of the whisker levels from the footprint, m (increasing, > margin).
        rotation_margin: margin added to the in-place rotation circle, m.
        extension_lengths: lengths of the straight continuations of the forward tubes, m (increasing).
        beam_bin: adjacent beams pooled into one LUT bin (the bin reads the minimum of its beams and each tube
            stores the maximum of its beams' ranges: conservative, ~1° bins keep the check within budget).
    """

    robot_length: float = JACKAL_LENGTH
    robot_width: float = JACKAL_WIDTH
    forward_length: float = 0.75
    max_heading: float = math.pi / 2
    heading_step: float = math.radians(0.5)
    backward_length: float = 0.35
    backward_max_heading: float = math.radians(40.0)
    backward_heading_step: float = math.radians(5.0)
    arc_step: float = 0.02
    edge_step: float = 0.1
    margin: float = 0.03
    whisker_margins: Tuple[float, ...] = (0.06, 0.12, 0.20)
    rotation_margin: float = 0.03
    extension_lengths: Tuple[float, ...] = (0.5, 1.0, 2.0)
    beam_bin: int = 3

    def check(self) -> TubeSetConfig:
        """Raises :class:`TubeError` on inconsistent values; returns ``self``."""
        if not (self.robot_length > 0 and self.robot_width > 0):
            raise TubeError("robot_length and robot_width must be positive")
        for name in ("forward_length", "backward_length", "heading_step", "backward_heading_step"):
            if not getattr(self, name) > 0:
                raise TubeError("%s=%r must be positive" % (name, getattr(self, name)))
        if not (0 <= self.max_heading <= math.pi and 0 <= self.backward_max_heading <= math.pi):
            raise TubeError("max headings must be in [0, pi]")
        if not (0 < self.arc_step <= 0.1 and 0 < self.edge_step <= 1.0):
            raise TubeError("arc_step must be in (0, 0.1] m and edge_step in (0, 1] m")
        if not (1 <= int(self.beam_bin) <= 16):
            raise TubeError("beam_bin=%r must be an integer in [1, 16]" % (self.beam_bin,))
        if not (0.0 <= self.margin <= 0.2):
            raise TubeError("margin=%r m must be in [0, 0.2]" % (self.margin,))
        m = tuple(self.whisker_margins)
        if any(x <= self.margin for x in m) or any(b <= a for a, b in zip(m, m[1:])):
            raise TubeError("whisker_margins=%r must exceed margin=%r and increase" % (m, self.margin))
        e = tuple(self.extension_lengths)
        if any(x <= 0 for x in e) or any(b <= a for a, b in zip(e, e[1:])):
            raise TubeError("extension_lengths=%r must be positive and increasing" % (e,))
        h_max = 0.5 * self.robot_width + (m[-1] if m else 0.0)
        for name, length, heading in (
            ("forward", self.forward_length, self.max_heading),
            ("backward", self.backward_length, self.backward_max_heading),
        ):
            if heading > 0 and length / heading <= h_max + 1e-3:
                raise TubeError(
                    "%s tubes: the sharpest radius %.3f m (length %.3f / heading %.3f) must exceed the half "
                    "width plus the largest whisker margin (%.3f m)" % (name, length / heading, length, heading, h_max)
                )
        return self


# ----------------------------------------------------------------------------------------------- geometry
def _arc_pose(kappa: float, s: np.ndarray) -> np.ndarray:
    """Poses ``(n, 3)`` after driving arc length ``s`` ``(n,)`` (signed) at curvature ``kappa`` from the origin."""
    th = kappa * s
    if abs(kappa) < 1e-12:
        return np.stack([s, np.zeros_like(s), np.zeros_like(s)], axis=1)
    return np.stack([np.sin(th) / kappa, (1.0 - np.cos(th)) / kappa, th], axis=1)


def _arc_points(center: np.ndarray, radius: float, a0: float, a1: float, step: float) -> np.ndarray:
    n = max(2, int(math.ceil(abs(a1 - a0) * radius / step)) + 1)
    a = np.linspace(a0, a1, n)
    return np.stack([center[0] + radius * np.cos(a), center[1] + radius * np.sin(a)], axis=1)


def tube_polygon(
    kappa: float,
    arc_length: float,
    direction: int = 1,
    half_length: float = 0.5 * JACKAL_LENGTH,
    half_width: float = 0.5 * JACKAL_WIDTH,
    arc_step: float = 0.02,
) -> np.ndarray:
    """Closed boundary ``(n, 2)`` (base_link, counter-clockwise, last ≠ first) of the swept footprint.

    Args:
        kappa: curvature of the driven arc, 1/m (+ = left, in the direction of travel).
        arc_length: arc length driven, m (> 0).
        direction: +1 forward, −1 backward.
        half_length: d, footprint half length (plus any margin), m.
        half_width: h, footprint half width (plus any margin), m; ``1/|kappa|`` must exceed it.
        arc_step: chord length of the arc polygonisation, m.
    """
    d, h, ell = half_length, half_width, arc_length
    if abs(kappa) < 1e-9:
        poly = np.array([[-d, -h], [d + ell, -h], [d + ell, h], [-d, h]])
    else:
        R = 1.0 / abs(kappa)
        if R <= h:
            raise TubeError("turn radius %.3f m must exceed the half width %.3f m" % (R, h))
        phi = ell / R
        c = np.array([0.0, R])
        end = Pose2D(*_arc_pose(1.0 / R, np.array([ell]))[0])
        rear = np.array([[-d, -h], [-d, h], [0.0, h]])  # rear-outer, rear-inner, inner midpoint
        inner = _arc_points(c, R - h, -math.pi / 2, -math.pi / 2 + phi, arc_step)[1:]
        front = end.to_parent(np.array([[d, h], [d, -h]]))
        r_o = math.hypot(d, R + h)
        a_f = math.atan2(-(R + h), d) + phi
        a_r = math.atan2(-(R + h), -d)
        outer = _arc_points(c, r_o, a_f, a_r, arc_step)[1:-1]
        # Counter-clockwise order: rear-outer → outer arc (reversed) → front → inner arc (reversed) → rear-inner.
        poly = np.vstack([rear[:1], outer[::-1], front[::-1], inner[::-1], rear[2:0:-1]])
        if kappa < 0:
            poly = poly * np.array([1.0, -1.0])
            poly = poly[::-1]
    if direction < 0:
        poly = (poly * np.array([-1.0, 1.0]))[::-1]
    return poly


def _edge_samples(
    kappa: float, arc_length: float, direction: int, d: float, h: float, step: float
) -> np.ndarray:
    """Whisker sample points ``(n, 2)``: along the outer and inner arcs and the front edge, ``step`` apart."""
    n = max(2, int(math.ceil(arc_length / step)) + 1)
    s = np.linspace(0.0, arc_length, n)
    poses = _arc_pose(kappa, s)
    c, sn = np.cos(poses[:, 2]), np.sin(poses[:, 2])
    pts: List[np.ndarray] = []
    for lx, ly in ((d, h), (d, -h)):  # front corners traced along the arc: outer/inner edges of the tube
        pts.append(np.stack([poses[:, 0] + c * lx - sn * ly, poses[:, 1] + sn * lx + c * ly], axis=1))
    for ly in (h, -h):  # the sides at the midpoint (the inner arc r_i is traced by (0, ±h))
        pts.append(np.stack([poses[:, 0] - sn * ly, poses[:, 1] + c * ly], axis=1))
    m = max(2, int(math.ceil(2 * h / step)) + 1)
    fy = np.linspace(-h, h, m)
    e = poses[-1]
    ce, se = math.cos(e[2]), math.sin(e[2])
    pts.append(np.stack([e[0] + ce * d - se * fy, e[1] + se * d + ce * fy], axis=1))
    out = np.vstack(pts)
    if direction < 0:
        out = out * np.array([-1.0, 1.0])
    return out


def _far_crossings(poly: np.ndarray, origin: np.ndarray, angles: np.ndarray) -> np.ndarray:
    """Far-most distance ``(H,)`` along each ray from ``origin`` at which it crosses the polygon (0 if none)."""
    p = poly
    q = np.roll(poly, -1, axis=0)
    e = q - p  # (S, 2)
    w = p - origin  # (S, 2)
    ux, uy = np.cos(angles)[:, None], np.sin(angles)[:, None]  # (H, 1)
    den = ux * e[None, :, 1] - uy * e[None, :, 0]  # cross(u, e)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (w[None, :, 0] * e[None, :, 1] - w[None, :, 1] * e[None, :, 0]) / den  # cross(w, e) / cross(u, e)
        s = (w[None, :, 0] * uy - w[None, :, 1] * ux) / den  # cross(w, u) / cross(u, e)
    ok = (np.abs(den) > 1e-12) & (t > 0) & (s >= 0) & (s <= 1)
    return np.where(ok, t, 0.0).max(axis=1)


def _beams_of_points(points: np.ndarray, spec: ScanSpec) -> Tuple[np.ndarray, np.ndarray]:
    """``(beam index, range)`` of base_link points in the LiDAR; points outside the field of view dropped."""
    local = spec.mount.to_local(points)
    ang = np.arctan2(local[:, 1], local[:, 0])
    rng = np.hypot(local[:, 0], local[:, 1])
    idx = np.rint((ang - spec.angle_min) / spec.angle_increment).astype(np.int64)
    ok = (idx >= 0) & (idx < spec.beams) & (rng > 0)
    return idx[ok], rng[ok]


# ----------------------------------------------------------------------------------------------- tube set
@dataclass(frozen=True)
class TubeSet:
    """Precomputed tubes and their LUT for one :class:`ScanSpec`. Arrays are read-only.

    Attributes:
        config: the geometry.
        spec: the LiDAR the LUT was built for.
        kappa: ``(T,)`` curvature, 1/m (+ = turning left in the direction of travel).
        direction: ``(T,)`` int8, +1 forward, −1 backward.
        arc_length: ``(T,)`` m.
        end: ``(T, 3)`` end pose ``(x, y, yaw)`` in base_link.
        bin_start: ``(B,)`` first beam of every bin (``np.minimum.reduceat`` offsets).
        lut_bin, lut_range, lut_start: CSR LUT — tube ``i`` uses entries ``lut_start[i]:lut_start[i+1]``.
        whisker_bin, whisker_range, whisker_start: CSR whisker samples, block ``i·M + k`` for margin ``k``.
        extension_bin, extension_range, extension_start: CSR continuation LUTs, block ``i·E + k`` for length ``k``
            (empty blocks for backward tubes).
        rotation_bin, rotation_range: the in-place rotation circle's LUT.
        inv_start, inv_range, inv_flag: the same LUT inverted by bin, for the fast check: bin ``b`` holds entries
            ``inv_start[b]:inv_start[b+1]`` sorted by decreasing range, each naming the check ``f·T + i``
            (family ``f``: 0 = tube, 1..M = whisker levels, M+1..M+E = extensions; tube ``i``) it belongs to.
    """

    config: TubeSetConfig
    spec: ScanSpec
    kappa: np.ndarray
    direction: np.ndarray
    arc_length: np.ndarray
    end: np.ndarray
    bin_start: np.ndarray
    lut_bin: np.ndarray
    lut_range: np.ndarray
    lut_start: np.ndarray
    whisker_bin: np.ndarray
    whisker_range: np.ndarray
    whisker_start: np.ndarray
    extension_bin: np.ndarray
    extension_range: np.ndarray
    extension_start: np.ndarray
    rotation_bin: np.ndarray
    rotation_range: np.ndarray
    inv_start: np.ndarray
    inv_range: np.ndarray
    inv_flag: np.ndarray

    def __len__(self) -> int:
        return int(self.kappa.shape[0])

    @property
    def forward(self) -> np.ndarray:
        """``(T,)`` bool mask of forward tubes."""
        return self.direction > 0

    @property
    def levels(self) -> int:
        """Number of whisker levels M."""
        return len(self.config.whisker_margins)

    @property
    def extensions(self) -> int:
        """Number of extension levels E."""
        return len(self.config.extension_lengths)

    def lut(self, i: int) -> Tuple[np.ndarray, np.ndarray]:
        """``(bins, ranges)`` of tube ``i``."""
        a, b = int(self.lut_start[i]), int(self.lut_start[i + 1])
        return self.lut_bin[a:b], self.lut_range[a:b]

    def bin_ranges(self, ranges: np.ndarray) -> np.ndarray:
        """Pools cleaned ranges ``(spec.beams,)`` (invalid = ``+inf``) into the LUT bins ``(B,)`` float32 (minimum)."""
        r = np.asarray(ranges, dtype=np.float32)
        if self.config.beam_bin == 1:
            return np.ascontiguousarray(r)
        return np.minimum.reduceat(r, self.bin_start)

    def polygon(self, i: int, margin: float = 0.0) -> np.ndarray:
        """Boundary ``(n, 2)`` of tube ``i`` (footprint grown by ``margin``) in base_link."""
        cfg = self.config
        return tube_polygon(
            float(self.kappa[i]),
            float(self.arc_length[i]),
            int(self.direction[i]),
            0.5 * cfg.robot_length + margin,
            0.5 * cfg.robot_width + margin,
            cfg.arc_step,
        )

    def evaluate(self, ranges: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
        """Whisker and extension levels of every tube.

        Args:
            ranges: ``(B,)`` binned ranges from :meth:`bin_ranges`.

        Returns:
            ``(whisker (T,), extension (T,))`` int64: whisker −1 = tube blocked, else 0..M free clearance levels;
            extension 0..E free continuations (0 for blocked and backward tubes).

        Uses the inverted LUT: per bin, only the entries whose range exceeds the reading are touched (one
        comparison more per bin), so the cost grows with the number of violations, not with the table size.
        """
        return _evaluate_inverted_compiled(
            np.ascontiguousarray(ranges, dtype=np.float32),
            self.inv_start,
            self.inv_range,
            self.inv_flag,
            len(self),
            self.levels,
            self.extensions,
        )

    def evaluate_direct(self, ranges: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
        """:meth:`evaluate` computed tube by tube over the per-tube LUT (the reference implementation)."""
        return _evaluate_compiled(
            ranges,
            self.lut_bin,
            self.lut_range,
            self.lut_start,
            self.whisker_bin,
            self.whisker_range,
            self.whisker_start,
            self.levels,
            self.extension_bin,
            self.extension_range,
            self.extension_start,
            self.extensions,
        )

    def rotation_free(self, ranges: np.ndarray) -> bool:
        """Whether the in-place rotation circle (plus margin) is free in binned ``ranges`` ``(B,)``."""
        if self.rotation_bin.shape[0] == 0:
            return True
        return bool(np.all(ranges[self.rotation_bin] >= self.rotation_range))


def _levels(r, b, rng, start, i, n_levels):  # pragma: no cover - compiled
    """Number of consecutive free blocks ``i·n + 0, 1, ...`` (a block is free iff all its bins read ≥ range)."""
    lvl = 0
    for m in range(n_levels):
        blk = i * n_levels + m
        for k in range(start[blk], start[blk + 1]):
            if r[b[k]] < rng[k]:
                return lvl
        lvl += 1
    return lvl


def _evaluate_kernel(r, lut_bin, lut_range, lut_start, wb, wr, ws, n_w, eb, er, es, n_e):  # pragma: no cover
    n = lut_start.shape[0] - 1
    whisk = np.empty(n, dtype=np.int64)
    ext = np.zeros(n, dtype=np.int64)
    for i in range(n):
        free = True
        for k in range(lut_start[i], lut_start[i + 1]):
            if r[lut_bin[k]] < lut_range[k]:
                free = False
                break
        if not free:
            whisk[i] = -1
            continue
        whisk[i] = _levels(r, wb, wr, ws, i, n_w)
        ext[i] = _levels(r, eb, er, es, i, n_e)
    return whisk, ext


def _evaluate_inverted_kernel(r, inv_start, inv_range, inv_flag, n, n_w, n_e):  # pragma: no cover - compiled
    n_f = 1 + n_w + n_e
    blocked = np.zeros(n_f * n, dtype=np.uint8)
    for b in range(inv_start.shape[0] - 1):
        rb = r[b]
        for k in range(inv_start[b], inv_start[b + 1]):
            if inv_range[k] > rb:
                blocked[inv_flag[k]] = 1
            else:
                break
    whisk = np.empty(n, dtype=np.int64)
    ext = np.zeros(n, dtype=np.int64)
    for i in range(n):
        if blocked[i]:
            whisk[i] = -1
            continue
        lvl = 0
        for m in range(n_w):
            if blocked[(1 + m) * n + i]:
                break
            lvl += 1
        whisk[i] = lvl
        lvl = 0
        for m in range(n_e):
            if blocked[(1 + n_w + m) * n + i]:
                break
            lvl += 1
        ext[i] = lvl
    return whisk, ext


if numba is not None:
    _levels = numba.njit(cache=True, nogil=True, inline="always")(_levels)
    _evaluate_compiled = numba.njit(cache=True, nogil=True)(_evaluate_kernel)
    _evaluate_inverted_compiled = numba.njit(cache=True, nogil=True)(_evaluate_inverted_kernel)
else:  # pragma: no cover
    _evaluate_compiled = _evaluate_kernel
    _evaluate_inverted_compiled = _evaluate_inverted_kernel


def _headings(max_heading: float, step: float) -> np.ndarray:
    n = int(math.floor(max_heading / step + 1e-9))
    pos = step * np.arange(1, n + 1)
    return np.concatenate([-pos[::-1], [0.0], pos])


@functools.lru_cache(maxsize=16)
def build_tubes(config: TubeSetConfig = TubeSetConfig(), spec: ScanSpec = BARN_SCAN) -> TubeSet:
    """Builds (and caches per ``(config, spec)``) the tube set and its LUT; ~0.5 s for the defaults."""
    cfg = config.check()
    d0, h0 = 0.5 * cfg.robot_length, 0.5 * cfg.robot_width
    origin = np.array([spec.mount.x, spec.mount.y])
    angles = spec.angles() + spec.mount.yaw
    kap: List[float] = []
    dirs: List[int] = []
    lens: List[float] = []
    for direction, length, max_h, step in (
        (1, cfg.forward_length, cfg.max_heading, cfg.heading_step),
        (-1, cfg.backward_length, cfg.backward_max_heading, cfg.backward_heading_step),
    ):
        for th in _headings(max_h, step):
            kap.append(th / length)
            dirs.append(direction)
            lens.append(length)
    kappa = np.array(kap)
    direction = np.array(dirs, dtype=np.int8)
    arc_length = np.array(lens)
    # Signed travel s = direction·ℓ: a backward tube is the forward one mirrored in x, its yaw change is
    # κ·s (so the command of any tube is ω = κ·v with v signed).
    end = np.array([_arc_pose(k, np.array([s * dr]))[0] for k, s, dr in zip(kappa, arc_length, direction)])

    k_bin = int(cfg.beam_bin)
    bin_start = np.arange(0, spec.beams, k_bin, dtype=np.int64)

    def pooled(beams: np.ndarray, ranges: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
        """Per bin: the largest stored range of its beams; ``(bins, ranges)`` sorted by bin."""
        if beams.shape[0] == 0:
            return np.zeros(0, np.int64), np.zeros(0)
        bins = beams // k_bin
        order = np.argsort(bins, kind="stable")
        bins, ranges = bins[order], ranges[order]
        uniq, first = np.unique(bins, return_index=True)
        return uniq.astype(np.int64), np.maximum.reduceat(ranges, first)

    lut_b: List[np.ndarray] = []
    lut_r: List[np.ndarray] = []
    wb: List[np.ndarray] = []
    wr: List[np.ndarray] = []
    eb: List[np.ndarray] = []
    er: List[np.ndarray] = []
    for k, ell, dr in zip(kappa, arc_length, direction):
        dm, hm = d0 + cfg.margin, h0 + cfg.margin
        poly = tube_polygon(float(k), float(ell), int(dr), dm, hm, cfg.arc_step)
        far = _far_crossings(poly, origin, angles)
        px = origin[0] + far * np.cos(angles)
        py = origin[1] + far * np.sin(angles)
        outside = (far > 0) & ((np.abs(px) > dm + 1e-3) | (np.abs(py) > hm + 1e-3))
        idx = np.nonzero(outside)[0]
        b, r = pooled(idx, far[idx])
        lut_b.append(b)
        lut_r.append(r)
        for m in cfg.whisker_margins:
            pts = _edge_samples(float(k), float(ell), int(dr), d0 + m, h0 + m, cfg.edge_step)
            keep = (np.abs(pts[:, 0]) > d0 + 1e-3) | (np.abs(pts[:, 1]) > h0 + 1e-3)
            b, r = pooled(*_beams_of_points(pts[keep], spec))
            wb.append(b)
            wr.append(r)
        end_pose = Pose2D(*_arc_pose(float(k), np.array([float(ell) * int(dr)]))[0])
        for length in cfg.extension_lengths:
            if dr < 0:
                eb.append(np.zeros(0, np.int64))
                er.append(np.zeros(0))
                continue
            rect = end_pose.to_parent(np.array([[d0, -h0], [d0 + length, -h0], [d0 + length, h0], [d0, h0]]))
            far = _far_crossings(rect, origin, angles)
            idx = np.nonzero(far > 0)[0]
            b, r = pooled(idx, far[idx])
            eb.append(b)
            er.append(r)
    # Rotation circle: radius of the footprint's corners plus a margin, seen from the laser.
    rc = math.hypot(d0, h0) + cfg.rotation_margin
    circle = _arc_points(np.zeros(2), rc, -math.pi, math.pi, cfg.arc_step)[:-1]
    far = _far_crossings(circle, origin, angles)
    px, py = origin[0] + far * np.cos(angles), origin[1] + far * np.sin(angles)
    rot_idx = np.nonzero((far > 0) & ((np.abs(px) > d0 + 1e-3) | (np.abs(py) > h0 + 1e-3)))[0]
    rot_b, rot_r = pooled(rot_idx, far[rot_idx])

    # Compact LUT (2-byte bins, 4-byte ranges): the whole table stays in cache, which is what makes the check fast.
    bin_dtype = np.int16 if bin_start.shape[0] < 32768 else np.int32

    def csr(parts: List[np.ndarray]) -> np.ndarray:
        return np.concatenate([[0], np.cumsum([p.shape[0] for p in parts])]).astype(np.int64)

    def frozen(a: np.ndarray) -> np.ndarray:
        a = np.ascontiguousarray(a)
        a.setflags(write=False)
        return a

    # Inverted index over every check: family f (tube, whisker levels, extensions) of tube i is flag f·T + i.
    n_t = kappa.shape[0]
    n_w, n_e = len(cfg.whisker_margins), len(cfg.extension_lengths)
    inv_bins: List[np.ndarray] = []
    inv_ranges: List[np.ndarray] = []
    inv_flags: List[np.ndarray] = []
    for i in range(n_t):
        inv_bins.append(lut_b[i])
        inv_ranges.append(lut_r[i])
        inv_flags.append(np.full(lut_b[i].shape[0], i, dtype=np.int64))
        for m in range(n_w):
            inv_bins.append(wb[i * n_w + m])
            inv_ranges.append(wr[i * n_w + m])
            inv_flags.append(np.full(wb[i * n_w + m].shape[0], (1 + m) * n_t + i, dtype=np.int64))
        for m in range(n_e):
            inv_bins.append(eb[i * n_e + m])
            inv_ranges.append(er[i * n_e + m])
            inv_flags.append(np.full(eb[i * n_e + m].shape[0], (1 + n_w + m) * n_t + i, dtype=np.int64))
    all_b = np.concatenate(inv_bins).astype(np.int64)
    all_r = np.concatenate(inv_ranges).astype(np.float32)
    all_f = np.concatenate(inv_flags)
    order = np.lexsort((-all_r, all_b))
    inv_start = np.searchsorted(all_b[order], np.arange(bin_start.shape[0] + 1)).astype(np.int64)

    return TubeSet(
        config=cfg,
        spec=spec,
        kappa=frozen(kappa),
        direction=frozen(direction),
        arc_length=frozen(arc_length),
        end=frozen(end),
        bin_start=frozen(bin_start),
        lut_bin=frozen(np.concatenate(lut_b).astype(bin_dtype)),
        lut_range=frozen(np.concatenate(lut_r).astype(np.float32)),
        lut_start=frozen(csr(lut_b)),
        whisker_bin=frozen(np.concatenate(wb).astype(bin_dtype)),
        whisker_range=frozen(np.concatenate(wr).astype(np.float32)),
        whisker_start=frozen(csr(wb)),
        extension_bin=frozen(np.concatenate(eb).astype(bin_dtype)),
        extension_range=frozen(np.concatenate(er).astype(np.float32)),
        extension_start=frozen(csr(eb)),
        rotation_bin=frozen(rot_b.astype(bin_dtype)),
        rotation_range=frozen(rot_r.astype(np.float32)),
        inv_start=frozen(inv_start),
        inv_range=frozen(all_r[order]),
        inv_flag=frozen(all_f[order].astype(np.int32)),
    )
