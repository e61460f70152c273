"""The FSMT expert: free-space motion tubes checked in sensor space (Rodrigues et al. 2022, KU Leuven's BARN entry).

Every control step:

1. The scan is cleaned (nan, inf, 0 and out-of-range readings → free) and pooled into the LUT bins of the
   precomputed :class:`~lics.experts.tubes.TubeSet`; each tube gets its whisker level (−1 blocked) and, for
   forward tubes, its extension level (how far its straight continuation is free).
2. The local goal is taken ``lookahead`` (0.75 m) along the plan (:func:`lics.geometry.local_goal`, with the
   lookahead grown to √(lateral² + L²) when the robot is off the plan, so the goal lies 0.75 m along the plan
   from its nearest point); the plan's tangent there is the reference heading.
3. Among the free forward tubes a lexicographic ranking with small tolerances picks one: (a) distance from
   the tube's end footprint to the local goal, plus ``extension_penalty`` per missing continuation level
   below ``extension_required`` (a tube into a dead-end pocket looks farther from the goal than one that leads
   on) and the visit penalty (below), within ``goal_tolerance``; (b) whisker level (clearance); (c) heading
   error of the end pose to the plan; (d) change of curvature from the previous command; (e) distance of the
   end pose to the goal (continuous tie-break).
4. Speed from the fraction of free forward tubes, between ``min_speed`` and ``max_speed``, lowered by the
   chosen tube's clearance and extension and by the turn-rate limit, then acceleration-limited; ``ω = v·κ``.
5. Recovery when no forward tube is free: brake; rotate in place toward the plan while the rotation circle is
   free (or toward the more open side when the plan is straight ahead) until a free tube that leads on faces
   the goal; otherwise back up along the free backward tube with the most clearance until the rotation
   circle is free, then rotate.

Light memory (the published method is memoryless; following the *static* straight plan, a purely reactive
planner gets trapped or loops in BARN's maze-like worlds, which ``escape_memory=False`` measures):

- *tabu*: where the robot got stuck, tubes ending nearby are avoided for ``tabu_time``;
- *visits*: time spent per 0.25 m cell; tube ends in visited cells look farther from the goal;
- *escape*: after a stuck event, or when the distance to the plan's end has not shrunk by ``progress_min``
  in ``progress_window``, the local goal is taken for ``escape_time`` from an A* path on a costmap of the scans
  seen so far (every ``memory_every``-th scan; the ``astar`` planner's code) instead of the given plan.
  ``escape_memory=False`` turns the escape off; ``tabu_time=0`` and ``visit_weight=0`` the rest of the memory.

Bad input never raises: no plan / an empty plan / a plan in another frame → stop; nan, inf and zero ranges →
free; a scan whose beam count differs from its spec → resampled to the spec; a scan of another sensor spec →
a LUT is built for it. Each case is logged (throttled).
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, fields, replace
from typing import Any, Dict, List, Optional, Tuple

import numpy as np

try:
    import numba
except ImportError:  # pragma: no cover
    numba = None

from lics.experts.escape import EscapeConfig, EscapeMemory
from lics.experts.plan_input import plan_points
from lics.experts.tubes import TubeSet, TubeSetConfig, build_tubes
from lics.geometry import local_goal, resample_ranges
from lics.logutil import ThrottledLogger
from lics.types import BARN_SCAN, STOP, Action, Observation, Path, Scan, ScanSpec

__all__ = ["FsmtConfig", "FsmtError", "FsmtPlanner", "make_fsmt"]

LOG = logging.getLogger(__name__)


class FsmtError(ValueError):
    """Invalid FSMT configuration."""


@dataclass(frozen=True)
class FsmtConfig:
    """Every limit and weight of the FSMT expert (SI units, angles in rad).

    Speeds given as ratios are multiplied by the trial's ``max_speed`` (see :meth:`for_speed`), so one config
    serves the whole 1.2–2.0 m/s sweep.

    Attributes:
        max_speed: top forward speed, m/s (the trial's max_v).
        max_turn_rate: top turn rate, rad/s (the trial's max_w).
        min_speed_ratio: forward speed when few tubes are free, × max_speed.
        free_fraction_full: fraction of free forward tubes at (and above) which full speed is allowed.
        clearance_speed: speed factor per whisker level (index = level 0..M), × the free-fraction speed.
        accel: acceleration limit, m/s².
        decel: deceleration limit, m/s².
        turn_accel: limit on the change of ω, rad/s².
        lookahead: local goal distance along the plan, m.
        extension_required: continuation levels a tube needs to count as leading on.
        extension_penalty: added to the goal distance per missing continuation level, m.
        extension_speed: speed factor per extension level of the chosen tube (index = level 0..E).
        goal_tolerance: tolerance of the end-footprint goal distance, m (ranking step a).
        heading_tolerance: tolerance of the heading error, rad (ranking step c).
        curvature_tolerance: tolerance of the curvature change, 1/m (ranking step d).
        rotate_speed: in-place rotation rate in recovery, rad/s.
        rotate_open_angle: if the plan lies within this bearing, recovery turns toward the more open side, rad.
        rotate_exit_angle: a recovery rotation ends once a free tube ends within this angle of the goal bearing.
        rotate_time_max: ... or after this long, s.
        backup_speed_ratio: backing-up speed in recovery, × max_speed.
        backup_distance: a back-up manoeuvre goes on until it covered this distance and the rotation circle is
            free, m.
        backup_time_max: ... or until this long, s.
        goal_along_plan: when the robot is off the plan, take the local goal ``lookahead`` along the plan from
            the nearest plan point (lookahead √(lateral² + L²)) instead of the nearest point itself.
        tabu_ahead: where the robot gets stuck (no forward tube free), the point this far ahead is remembered, m.
        tabu_radius: tubes ending within this distance of a remembered point are avoided while others exist, m.
        tabu_time: how long a stuck point is remembered, s.
        tabu_max: at most this many stuck points are remembered.
        visit_weight: added to a tube's goal distance per second the robot already spent near its end, m/s
            (a light memory that breaks loops: places visited before look farther from the goal).
        visit_cap: the time spent that counts at most, s.
        visit_cell: cell size of the visit memory, m.
        visit_extent: the visit memory covers ±this around the odom origin, m.
        escape_memory: after getting stuck, follow an A* path on a costmap of the scans seen so far (the same
            :class:`~lics.planning.astar.AStarPlanner` as the ``astar`` global planner) instead of the given
            plan, for ``escape_time``; the given plan guides again afterwards.
        escape_time: how long after the last stuck event the memory path guides, s.
        progress_window: no progress toward the plan's end by ``progress_min`` within this long counts as
            stuck too (loops in the open), s.
        progress_min: the progress that resets the watchdog, m.
        memory_every: integrate every N-th scan into the memory costmap.
        memory_range: the memory costmap marks returns and clears free space up to this range, m.
        memory_inflation: lethal radius of the memory costmap, m (wider than the robot's half width plus the tube
            margin, so the escape path avoids gaps the tubes cannot pass).
        escape_replan_period: replan the memory path this often while it guides, s.
        control_period: assumed step when the observation stamps give none, s.
        follow_odometry: take the acceleration limits and the braking from the measured velocity
            (``Observation.velocity``) instead of the previous command. For labelling states another policy
            drives (DAgger: ``lics record --model``), where the expert's previous command is not what the robot
            did; the recorder turns it on there. Off by default: driving itself, the previous command is the
            plan the limits are about.
        tubes: tube geometry (forward/backward arcs, whisker margins).
    """

    max_speed: float = 2.0  # m/s
    max_turn_rate: float = 3.14  # rad/s
    min_speed_ratio: float = 0.3
    free_fraction_full: float = 0.1
    clearance_speed: Tuple[float, ...] = (0.85, 1.0, 1.0, 1.0)
    accel: float = 10.0  # m/s²
    decel: float = 20.0  # m/s²
    turn_accel: float = 25.0  # rad/s²
    lookahead: float = 0.75  # m
    extension_required: int = 2
    extension_penalty: float = 0.3  # m
    extension_speed: Tuple[float, ...] = (0.85, 1.0, 1.0, 1.0)
    goal_tolerance: float = 0.1  # m
    heading_tolerance: float = math.radians(12.0)  # rad
    curvature_tolerance: float = 0.4  # 1/m
    rotate_speed: float = 3.0  # rad/s
    rotate_open_angle: float = math.radians(15.0)  # rad
    rotate_exit_angle: float = math.radians(45.0)  # rad
    rotate_time_max: float = 4.0  # s
    backup_speed_ratio: float = 0.3
    backup_distance: float = 0.15  # m
    backup_time_max: float = 3.0  # s
    goal_along_plan: bool = True
    tabu_ahead: float = 0.4  # m
    tabu_radius: float = 0.5  # m
    tabu_time: float = 30.0  # s
    tabu_max: int = 20
    visit_weight: float = 0.3  # m/s
    visit_cap: float = 2.0  # s
    visit_cell: float = 0.25  # m
    visit_extent: float = 20.0  # m
    escape_memory: bool = True
    # the shared escape memory's settings (defaults: lics.experts.escape.EscapeConfig)
    escape_time: float = EscapeConfig.escape_time
    progress_window: float = EscapeConfig.progress_window
    progress_min: float = EscapeConfig.progress_min
    memory_every: int = EscapeConfig.memory_every
    memory_range: float = EscapeConfig.memory_range
    memory_inflation: float = EscapeConfig.memory_inflation
    escape_replan_period: float = EscapeConfig.replan_period
    control_period: float = 0.05  # s
    follow_odometry: bool = False
    tubes: TubeSetConfig = TubeSetConfig()

    @classmethod
    def for_speed(cls, max_v: float, max_w: float, **options: Any) -> FsmtConfig:
        """The config for a trial with limits ``(max_v, max_w)``; ``options`` override fields (or tube fields)."""
        names = {f.name for f in fields(cls)}
        tube_names = {f.name for f in fields(TubeSetConfig)}
        own: Dict[str, Any] = {}
        tube: Dict[str, Any] = {}
        for key, val in options.items():
            if key in names:
                own[key] = val
            elif key in tube_names:
                tube[key] = val
            else:
                raise FsmtError(
                    "unknown FSMT option %r; known: %s" % (key, ", ".join(sorted((names | tube_names) - {"tubes"})))
                )
        cfg = cls(max_speed=float(max_v), max_turn_rate=float(max_w), **own)
        if tube:
            cfg = replace(cfg, tubes=replace(cfg.tubes, **tube))
        return cfg.check()

    @property
    def min_speed(self) -> float:
        return self.min_speed_ratio * self.max_speed

    @property
    def backup_speed(self) -> float:
        return self.backup_speed_ratio * self.max_speed

    def escape_config(self) -> EscapeConfig:
        """The settings of the shared :class:`~lics.experts.escape.EscapeMemory`."""
        return EscapeConfig(
            escape_time=self.escape_time, progress_window=self.progress_window, progress_min=self.progress_min,
            memory_every=max(1, self.memory_every), memory_range=self.memory_range,
            memory_inflation=self.memory_inflation, inscribed_radius=0.5 * self.tubes.robot_width + 0.03,
            replan_period=self.escape_replan_period,
        )

    def check(self) -> FsmtConfig:
        """Raises :class:`FsmtError` on inconsistent values; returns ``self``."""
        if not (self.max_speed > 0 and math.isfinite(self.max_speed)):
            raise FsmtError("max_speed=%r m/s must be positive and finite" % (self.max_speed,))
        if not (self.max_turn_rate > 0 and math.isfinite(self.max_turn_rate)):
            raise FsmtError("max_turn_rate=%r rad/s must be positive and finite" % (self.max_turn_rate,))
        if not (0.0 <= self.min_speed_ratio <= 1.0):
            raise FsmtError("min_speed_ratio=%r must be in [0, 1]" % (self.min_speed_ratio,))
        if not (0.0 < self.free_fraction_full <= 1.0):
            raise FsmtError("free_fraction_full=%r must be in (0, 1]" % (self.free_fraction_full,))
        if len(self.clearance_speed) != len(self.tubes.whisker_margins) + 1:
            raise FsmtError(
                "clearance_speed needs one factor per whisker level 0..%d (%d values), got %d"
                % (len(self.tubes.whisker_margins), len(self.tubes.whisker_margins) + 1, len(self.clearance_speed))
            )
        if len(self.extension_speed) != len(self.tubes.extension_lengths) + 1:
            raise FsmtError(
                "extension_speed needs one factor per extension level 0..%d, got %d"
                % (len(self.tubes.extension_lengths), len(self.extension_speed))
            )
        if not (0 <= self.extension_required <= len(self.tubes.extension_lengths)):
            n_ext = len(self.tubes.extension_lengths)
            raise FsmtError("extension_required=%r must be in [0, %d]" % (self.extension_required, n_ext))
        if any(not (0.0 < f <= 1.0) for f in tuple(self.clearance_speed) + tuple(self.extension_speed)):
            raise FsmtError("clearance_speed and extension_speed factors must be in (0, 1]")
        for name in ("accel", "decel", "turn_accel", "lookahead", "rotate_speed", "control_period"):
            if not getattr(self, name) > 0:
                raise FsmtError("%s=%r must be positive" % (name, getattr(self, name)))
        for name in (
            "goal_tolerance",
            "extension_penalty",
            "heading_tolerance",
            "curvature_tolerance",
            "backup_distance",
            "backup_time_max",
            "tabu_ahead",
            "tabu_radius",
            "tabu_time",
            "tabu_max",
            "visit_weight",
            "visit_cap",
            "escape_time",
            "escape_replan_period",
            "memory_range",
            "memory_inflation",
            "progress_window",
            "progress_min",
        ):
            if getattr(self, name) < 0:
                raise FsmtError("%s=%r must be ≥ 0" % (name, getattr(self, name)))
        if not (0.0 < self.backup_speed_ratio <= 1.0):
            raise FsmtError("backup_speed_ratio=%r must be in (0, 1]" % (self.backup_speed_ratio,))
        try:
            self.tubes.check()
        except ValueError as exc:
            raise FsmtError("tubes: %s" % exc) from exc
        return self


def _rank_kernel(  # pragma: no cover - compiled
    cand, end, kappa, levels, ext, gx, gy, heading, prev_kappa, d, h, ext_req, ext_pen, goal_tol, head_tol,
    curv_tol, use_visit, visits, px, py, pc, ps, v_extent, v_cell, v_weight, v_cap,
):
    """Lexicographic tube ranking; returns the chosen tube index (one pass per criterion over ``cand``)."""
    n = cand.shape[0]
    fd = np.empty(n)
    herr = np.empty(n)
    dk = np.empty(n)
    gd = np.empty(n)
    nv = visits.shape[0]
    for j in range(n):
        i = cand[j]
        ex, ey, eth = end[i, 0], end[i, 1], end[i, 2]
        c, s = math.cos(eth), math.sin(eth)
        dx, dy = gx - ex, gy - ey
        u = max(abs(c * dx + s * dy) - d, 0.0)
        v = max(abs(-s * dx + c * dy) - h, 0.0)
        f = math.sqrt(u * u + v * v) + ext_pen * max(ext_req - ext[i], 0.0)
        if use_visit:
            wx = px + pc * ex - ps * ey
            wy = py + ps * ex + pc * ey
            ci = int(math.floor((wx + v_extent) / v_cell))
            cj = int(math.floor((wy + v_extent) / v_cell))
            if 0 <= ci < nv and 0 <= cj < nv:
                f += min(visits[cj, ci], v_cap) * v_weight
        fd[j] = f
        e = eth - heading
        herr[j] = abs(math.atan2(math.sin(e), math.cos(e)))
        dk[j] = abs(kappa[i] - prev_kappa)
        gd[j] = math.sqrt(dx * dx + dy * dy)
    keep = fd <= fd.min() + goal_tol
    best_lvl = -2
    for j in range(n):
        if keep[j] and levels[cand[j]] > best_lvl:
            best_lvl = levels[cand[j]]
    for j in range(n):
        if levels[cand[j]] < best_lvl:
            keep[j] = False
    for arr, tol in ((herr, head_tol), (dk, curv_tol)):
        lo = np.inf
        for j in range(n):
            if keep[j] and arr[j] < lo:
                lo = arr[j]
        for j in range(n):
            if arr[j] > lo + tol:
                keep[j] = False
    best = -1
    bd = np.inf
    for j in range(n):
        if keep[j] and gd[j] < bd:
            bd = gd[j]
            best = cand[j]
    return best


if numba is not None:
    _rank_compiled = numba.njit(cache=True, nogil=True)(_rank_kernel)
else:  # pragma: no cover
    _rank_compiled = _rank_kernel


class FsmtPlanner:
    """The ``fsmt`` :class:`~lics.policies.Policy`.

    Attributes:
        config: the limits and weights.
        tubes: the tube set for the last scan spec seen.
        debug: what the last step decided (``mode``, ``tube``, ``free_fraction``, ``levels``).
    """

    name = "fsmt"

    def __init__(self, config: Optional[FsmtConfig] = None, spec: ScanSpec = BARN_SCAN) -> None:
        self.config = (config or FsmtConfig()).check()
        self.tubes: TubeSet = build_tubes(self.config.tubes, spec)
        self._fwd = np.nonzero(self.tubes.forward)[0]
        self._bwd = np.nonzero(~self.tubes.forward)[0]
        self._prepare_geometry()
        self._log = ThrottledLogger(LOG, "fsmt: ")
        self.debug: Dict[str, Any] = {}
        self.reset()

    def _prepare_geometry(self) -> None:
        ts = self.tubes
        self._end = np.asarray(ts.end)
        self._end_c = np.cos(self._end[:, 2])
        self._end_s = np.sin(self._end[:, 2])
        self._kappa_all = np.ascontiguousarray(ts.kappa, dtype=np.float64)
        self._half = (0.5 * ts.config.robot_length, 0.5 * ts.config.robot_width)

    def reset(self) -> None:
        self._v = 0.0
        self._w = 0.0
        self._kappa = 0.0
        self._stamp: Optional[float] = None
        self._mode = "drive"
        self._mode_since = -math.inf
        self._mode_pose: Optional[Any] = None
        self._rot_dir = 0.0
        self._backup_tube = -1
        self._tabu_points: List[Tuple[float, np.ndarray]] = []
        n = int(math.ceil(2.0 * self.config.visit_extent / self.config.visit_cell))
        self._visits = np.zeros((n, n), dtype=np.float64)
        self._escape = EscapeMemory(self.config.escape_config())
        self.guide_plan: Optional[np.ndarray] = None
        self.debug = {}

    # ------------------------------------------------------------------ inputs
    def _ranges(self, scan: Scan) -> Optional[np.ndarray]:
        """Cleaned ranges for the tube set's spec (invalid → inf), rebuilding the LUT for a new spec."""
        spec = scan.spec
        r = np.asarray(scan.ranges, dtype=np.float64).reshape(-1)
        if r.shape[0] == 0:
            self._log.warn("empty-scan", "scan has no ranges; stopping")
            return None
        if spec != self.tubes.spec:
            self._log.warn("spec", "scan spec %s differs from the LUT's; building a LUT for it", spec)
            self.tubes = build_tubes(self.config.tubes, spec)
            self._fwd = np.nonzero(self.tubes.forward)[0]
            self._bwd = np.nonzero(~self.tubes.forward)[0]
            self._prepare_geometry()
        bad = ~np.isfinite(r) | (r < spec.range_min) | (r > spec.range_max)
        if np.any(bad & ~np.isposinf(r)):
            self._log.warn("bad-ranges", "%d ranges are nan, zero or out of range; treated as free", int(bad.sum()))
        r = np.where(bad, np.inf, r)
        if r.shape[0] != spec.beams:
            self._log.warn(
                "beams", "scan has %d ranges but its spec says %d beams; resampling", r.shape[0], spec.beams
            )
            r = resample_ranges(np.minimum(r, 1e9), spec.beams)
            r[r >= 1e9] = np.inf
        return r

    # ------------------------------------------------------------------ the step
    def act(self, obs: Observation) -> Action:
        """One control step; never raises on bad input (stops and logs instead)."""
        try:
            return self._act(obs)
        except Exception:  # noqa: BLE001 - the control loop must not die; this is a bug worth a traceback
            LOG.exception("fsmt: unexpected error; stopping")
            self._v, self._w = 0.0, 0.0
            return STOP

    def _dt(self, stamp: float) -> float:
        dt = self.config.control_period
        if self._stamp is not None and math.isfinite(stamp):
            step = stamp - self._stamp
            if 1e-4 < step < 0.5:
                dt = step
        self._stamp = stamp if math.isfinite(stamp) else self._stamp
        return dt

    def _act(self, obs: Observation) -> Action:
        cfg = self.config
        dt = self._dt(float(obs.stamp))
        now = self._stamp or 0.0
        pose = obs.pose
        if cfg.follow_odometry:
            vel = obs.velocity
            if math.isfinite(vel.v) and math.isfinite(vel.w):
                self._v, self._w = float(vel.v), float(vel.w)
        if not all(math.isfinite(x) for x in (pose.x, pose.y, pose.yaw)):
            self._log.warn("pose", "pose %s is not finite; stopping", pose)
            return self._stop("bad-pose")
        pts, why = plan_points(obs.plan, self._log)
        if pts is None:
            return self._stop(why)
        r = self._ranges(obs.scan)
        if r is None:
            return self._stop("bad-scan")
        ts = self.tubes
        rb = ts.bin_ranges(r)
        levels, ext = ts.evaluate(rb)
        guided = False
        if cfg.escape_memory:
            pts, guided = self._escape.guide(obs.scan, pose, pts, now)
        self.guide_plan = pts if guided else None

        local = pose.to_local(pts)
        d2 = local[:, 0] ** 2 + local[:, 1] ** 2
        i0 = int(np.argmin(d2))
        lateral = math.sqrt(float(d2[i0]))
        lookahead = math.hypot(lateral, cfg.lookahead) if cfg.goal_along_plan else cfg.lookahead
        # local_goal on the plan from its nearest point up to the first point beyond the lookahead: the same
        # answer as on the whole plan, without transforming every point again.
        far = np.nonzero(d2[i0:] >= lookahead * lookahead)[0]
        stop = i0 + int(far[0]) + 1 if far.size else pts.shape[0]
        lg = local_goal(Path(pts[i0:stop]), pose, lookahead)
        gx, gy = lg.x, lg.y
        plan_heading = self._plan_heading(local, gx, gy)

        fwd = self._fwd
        free = fwd[levels[fwd] >= 0]
        frac = float(free.shape[0]) / max(1, fwd.shape[0])
        # While the memory path guides, it already knows the dead ends: tabu and visit penalties are off.
        drivable = free[~self._tabu(free, pose, now)] if free.size and not guided else free
        self.debug = {
            "levels": levels,
            "extension": ext,
            "free_fraction": frac,
            "goal": (gx, gy),
            "plan_heading": plan_heading,
            "tabu": len(self._tabu_points),
            "escape": guided,
        }
        self._visit(pose, dt)
        rot_free = ts.rotation_free(rb)
        if (
            drivable.size
            and not self._backing_up(levels, rot_free, pose, gx, gy, now)
            and not self._rotating(drivable, ext, rot_free, gx, gy, now)
        ):
            self._mode = "drive"
            best = self._rank(drivable, levels, ext, gx, gy, plan_heading, None if guided else pose)
            return self._drive(best, levels, ext, frac, dt)
        return self._recover(levels, rot_free, rb, pose, gx, gy, dt, now)

    # ------------------------------------------------------------------ tabu memory
    def _tabu(self, tubes: np.ndarray, pose: Any, now: float) -> np.ndarray:
        """``(n,)`` bool: tubes whose end lies near a place where the robot got stuck recently."""
        cfg = self.config
        self._tabu_points = [(t, p) for t, p in self._tabu_points if now - t <= cfg.tabu_time]
        if not self._tabu_points:
            return np.zeros(tubes.shape[0], dtype=bool)
        ends = pose.to_parent(self._end[tubes, :2])
        out = np.zeros(tubes.shape[0], dtype=bool)
        for _, p in self._tabu_points:
            out |= np.hypot(ends[:, 0] - p[0], ends[:, 1] - p[1]) < cfg.tabu_radius
        return out

    def _visit_cells(self, pts: np.ndarray) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
        cfg = self.config
        ij = np.floor((pts + cfg.visit_extent) / cfg.visit_cell).astype(np.int64)
        n = self._visits.shape[0]
        ok = (ij[:, 0] >= 0) & (ij[:, 0] < n) & (ij[:, 1] >= 0) & (ij[:, 1] < n)
        return ij[:, 0], ij[:, 1], ok

    def _visit(self, pose: Any, dt: float) -> None:
        if self.config.visit_weight <= 0:
            return
        i, j, ok = self._visit_cells(np.array([[pose.x, pose.y]]))
        if ok[0]:
            self._visits[j[0], i[0]] += dt

    def _visit_penalty(self, tubes: np.ndarray, pose: Any) -> np.ndarray:
        cfg = self.config
        if cfg.visit_weight <= 0:
            return np.zeros(tubes.shape[0])
        i, j, ok = self._visit_cells(pose.to_parent(self._end[tubes, :2]))
        out = np.zeros(tubes.shape[0])
        out[ok] = np.minimum(self._visits[j[ok], i[ok]], cfg.visit_cap) * cfg.visit_weight
        return out

    def _remember_stuck(self, pose: Any, now: float) -> None:
        cfg = self.config
        p = pose.to_parent(np.array([[cfg.tabu_ahead, 0.0]]))[0]
        self._tabu_points.append((now, p))
        del self._tabu_points[: max(0, len(self._tabu_points) - cfg.tabu_max)]

    # ------------------------------------------------------------------ ranking and driving
    def _plan_heading(self, local: np.ndarray, gx: float, gy: float) -> float:
        """Heading of the plan (base_link, rad) at the local goal: the tangent of the plan there."""
        if local.shape[0] < 2:
            return math.atan2(gy, gx)
        i = int(np.argmin((local[:, 0] - gx) ** 2 + (local[:, 1] - gy) ** 2))
        a = local[max(i - 2, 0)]
        b = local[min(i + 2, local.shape[0] - 1)]
        if np.hypot(*(b - a)) < 1e-6:
            return math.atan2(gy, gx)
        return math.atan2(b[1] - a[1], b[0] - a[0])

    def _rank(
        self,
        cand: np.ndarray,
        levels: np.ndarray,
        ext: np.ndarray,
        gx: float,
        gy: float,
        heading: float,
        pose: Optional[Any],
    ) -> int:
        """The lexicographic ranking (see the module docstring); ``pose`` None = no visit penalty."""
        cfg = self.config
        d, h = self._half
        use_visit = pose is not None and cfg.visit_weight > 0
        px, py, pc, ps = (pose.x, pose.y, math.cos(pose.yaw), math.sin(pose.yaw)) if use_visit else (0.0, 0.0, 1.0, 0.0)
        return int(
            _rank_compiled(
                np.ascontiguousarray(cand, dtype=np.int64),
                self._end,
                self._kappa_all,
                levels,
                ext,
                float(gx),
                float(gy),
                float(heading),
                float(self._kappa),
                d,
                h,
                float(cfg.extension_required),
                float(cfg.extension_penalty),
                float(cfg.goal_tolerance),
                float(cfg.heading_tolerance),
                float(cfg.curvature_tolerance),
                use_visit,
                self._visits,
                px,
                py,
                pc,
                ps,
                float(cfg.visit_extent),
                float(cfg.visit_cell),
                float(cfg.visit_weight),
                float(cfg.visit_cap),
            )
        )

    def _drive(self, tube: int, levels: np.ndarray, ext: np.ndarray, frac: float, dt: float) -> Action:
        cfg = self.config
        kappa = float(self.tubes.kappa[tube])
        v = cfg.min_speed + (cfg.max_speed - cfg.min_speed) * min(1.0, frac / cfg.free_fraction_full)
        v *= cfg.clearance_speed[int(levels[tube])] * cfg.extension_speed[int(ext[tube])]
        if abs(kappa) > 1e-9:
            v = min(v, cfg.max_turn_rate / abs(kappa))
        v = self._limit_v(v, dt)
        self._kappa = kappa
        self.debug.update(mode="drive", tube=tube, kappa=kappa)
        return self._command(v, v * kappa, dt)

    def _limit_v(self, v: float, dt: float) -> float:
        cfg = self.config
        lo = self._v - cfg.decel * dt
        hi = self._v + cfg.accel * dt
        return min(max(v, lo), hi)

    def _command(self, v: float, w: float, dt: float) -> Action:
        cfg = self.config
        if self._mode == "drive" and self._v > 0:
            dw = cfg.turn_accel * dt
            w = min(max(w, self._w - dw), self._w + dw)
        w = min(max(w, -cfg.max_turn_rate), cfg.max_turn_rate)
        v = min(max(v, -cfg.max_speed), cfg.max_speed)
        self._v, self._w = v, w
        return Action(v, w)

    def _stop(self, why: str) -> Action:
        self._v, self._w = 0.0, 0.0
        self.debug = {"mode": "stop", "why": why}
        return STOP

    # ------------------------------------------------------------------ recovery
    def _set_mode(self, mode: str, pose: Any, now: float) -> None:
        if mode != self._mode:
            self._mode = mode
            self._mode_since = now
            self._mode_pose = pose

    def _backing_up(self, levels: np.ndarray, rot_free: bool, pose: Any, gx: float, gy: float, now: float) -> bool:
        """Whether an ongoing back-up manoeuvre goes on (until the rotation circle is free and it went far enough).

        A backward tube that became blocked is swapped for another free one; with none left the manoeuvre ends.
        """
        cfg = self.config
        if self._mode != "backup" or self._backup_tube < 0:
            return False
        if now - self._mode_since >= cfg.backup_time_max:
            return False
        p0 = self._mode_pose
        moved = math.hypot(pose.x - p0.x, pose.y - p0.y) if p0 is not None else 0.0
        if moved >= cfg.backup_distance and rot_free:
            return False
        if levels[self._backup_tube] < 0:
            self._backup_tube = self._pick_backup(levels, gx, gy)
        return self._backup_tube >= 0

    def _pick_backup(self, levels: np.ndarray, gx: float, gy: float) -> int:
        """The free backward tube with the most clearance that turns the robot most toward the goal (-1: none)."""
        bwd = self._bwd
        free = bwd[levels[bwd] >= 0]
        if not free.size:
            return -1
        lvl = levels[free]
        top = free[lvl == lvl.max()]
        bearing = math.atan2(gy, gx)
        err = np.abs(np.arctan2(np.sin(self._end[top, 2] - bearing), np.cos(self._end[top, 2] - bearing)))
        return int(top[int(np.argmin(err))])

    def _rotating(
        self, drivable: np.ndarray, ext: np.ndarray, rot_free: bool, gx: float, gy: float, now: float
    ) -> bool:
        """Whether the recovery (still) needs an in-place rotation: until a free tube that leads on (at least one
        extension level) ends facing the goal.

        After a finished back-up manoeuvre too: driving on at once would take the robot back where it got stuck.
        """
        cfg = self.config
        if self._mode not in ("rotate", "backup") or not rot_free:
            return False
        if self._mode == "rotate" and now - self._mode_since >= cfg.rotate_time_max:
            return False
        bearing = math.atan2(gy, gx)
        err = np.abs(np.arctan2(np.sin(self._end[drivable, 2] - bearing), np.cos(self._end[drivable, 2] - bearing)))
        return not bool(np.any((err <= cfg.rotate_exit_angle) & (ext[drivable] >= 1)))

    def _recover(
        self, levels: np.ndarray, rot_free: bool, rb: np.ndarray, pose: Any, gx: float, gy: float, dt: float, now: float
    ) -> Action:
        cfg = self.config
        if self._mode in ("drive", "brake"):
            if self._v > 1e-3:
                # Still rolling forward: brake first (the deceleration limit makes this one or two steps).
                v = self._limit_v(0.0, dt)
                self._mode = "brake"
                self.debug.update(mode="brake")
                return self._command(v, v * self._kappa, dt)
            self._remember_stuck(pose, now)
            self._escape.stuck(now)  # guide with a fresh memory path from now on
            self._rot_dir = 0.0
        if self._backing_up(levels, rot_free, pose, gx, gy, now):
            return self._backup(self._backup_tube, dt)
        if rot_free:
            if self._mode != "rotate" or self._rot_dir == 0.0:
                self._rot_dir = self._rotation_direction(rb, gx, gy)
            self._set_mode("rotate", pose, now)
            self.debug.update(mode="rotate", direction=self._rot_dir)
            self._kappa = 0.0
            return self._command(0.0, self._rot_dir * cfg.rotate_speed, dt)
        tube = self._pick_backup(levels, gx, gy)
        if tube >= 0:
            self._backup_tube = tube
            self._set_mode("backup", pose, now)
            return self._backup(tube, dt)
        self._set_mode("stuck", pose, now)
        self._log.warn("stuck", "no forward or backward tube free and the rotation circle is blocked; stopping")
        return self._stop("stuck")

    def _backup(self, tube: int, dt: float) -> Action:
        kappa = float(self.tubes.kappa[tube])
        v = -self.config.backup_speed
        self._kappa = 0.0
        self.debug.update(mode="backup", tube=tube, kappa=kappa)
        return self._command(v, v * kappa, dt)

    def _rotation_direction(self, rb: np.ndarray, gx: float, gy: float) -> float:
        cfg = self.config
        bearing = math.atan2(gy, gx)
        if abs(bearing) > cfg.rotate_open_angle:
            return 1.0 if bearing > 0 else -1.0
        # The plan is straight ahead but blocked: turn toward the more open side (clearance clipped at 3 m).
        clip = np.minimum(rb, 3.0)
        half = clip.shape[0] // 2
        right, left = float(np.sum(clip[:half])), float(np.sum(clip[half:]))
        return 1.0 if left >= right else -1.0


def make_fsmt(max_v: float = 2.0, max_w: float = 3.14, **options: Any) -> FsmtPlanner:
    """Builds the FSMT expert for a trial's limits; ``options`` are :class:`FsmtConfig` / tube fields.

    Example: ``make_fsmt(1.4, 3.14, min_speed_ratio=0.4, forward_length=0.9)``.
    """
    return FsmtPlanner(FsmtConfig.for_speed(max_v, max_w, **options))
