"""DWA baseline: base_local_planner's trajectory rollout with ``dwa: true``, as the BARN harness configures it.

Every control step:

1. A local costmap (``size`` × ``size`` m, robot-centred, in base_link) is built from the current scan:
   occupied cells at the returns, inflated as costmap_2d does (254 lethal, 253 within the inscribed radius,
   ``252·exp(−cost_scaling_factor·(d − r_inscribed))`` out to ``inflation_radius``).
2. The global plan is transformed into base_link and pruned behind the robot; the path map and the goal map
   are base_local_planner's MapGrid distances (cells, 4-connected wavefront through non-obstacle cells) from
   the plan cells and from the last plan point inside the local map.
3. The dynamic window (``dwa``: one control period of acceleration around the current velocity, clipped to
   the limits) is sampled with ``vx_samples × vtheta_samples`` constant velocities, each rolled out for
   ``sim_time`` every ``sim_granularity`` metres / ``angular_sim_granularity`` radians.
4. A trajectory is invalid if the footprint outline (sampled every cell) touches a lethal cell or its end is
   unreachable on either map; otherwise its cost is ``pdist_scale·path_dist + gdist_scale·goal_dist +
   occdist_scale·max footprint cost``. The cheapest wins; with none valid the robot rotates in place toward
   the plan (if the rotation is free) or backs off at ``escape_vel``.

Defaults are the BARN harness's (``max_vel_x 0.5, min_vel_x 0.1, max_vel_theta 1.57, acc_lim_x 10,
acc_lim_theta 20, sim_time 2.0, vx_samples 6, vtheta_samples 20, occdist 0.1, pdist 0.75, gdist 1.0``);
:func:`make_dwa` raises ``max_vel_x`` to the trial's max speed.

This default (profile ``lics``) is not what move_base runs: it scores distances per cell (the harness sets
``meter_scoring: true``, so obstacle cost outweighs progress 20 times more there), uses the unpadded Jackal
footprint and a 0.5 m inflation, a scan-only 6 m costmap marked to 8 m, constant-velocity arcs checked for
reachability only at their end, and its own rotate / back-off rule. ``make_dwa(profile="move_base")``
(``lics bench --policy-opt dwa:profile=move_base``) runs :data:`MOVE_BASE`: base_local_planner's
``TrajectoryPlanner`` (ros-planning/navigation, noetic-devel) with the harness's parameter files — see
``docs/dwa-peer.md``. Bad input never raises: no plan / another
frame → stop; nan, inf and out-of-range readings are no returns; a beam count that differs from the spec is
resampled (all logged, throttled).
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, fields
from typing import Any, Dict, Optional, Tuple

import numpy as np

from lics.distance_transform import distance_cells
from lics.experts.plan_input import plan_points
from lics.geometry import resample_ranges
from lics.logutil import ThrottledLogger
from lics.types import STOP, Action, Observation

try:
    import numba
except ImportError:  # pragma: no cover
    numba = None

__all__ = ["DwaConfig", "DwaError", "DwaPlanner", "MOVE_BASE", "PROFILES", "make_dwa"]

LOG = logging.getLogger(__name__)

LETHAL = 254
INSCRIBED = 253


class DwaError(ValueError):
    """Invalid DWA configuration."""


@dataclass(frozen=True)
class DwaConfig:
    """Parameters of the DWA baseline (names and units as base_local_planner's).

    Attributes:
        max_vel_x, min_vel_x: forward speed limits, m/s.
        max_vel_theta: turn-rate limit, rad/s.
        min_in_place_vel_theta: smallest in-place rotation rate, rad/s.
        escape_vel: backing-off speed when nothing is valid, m/s (negative).
        acc_lim_x, acc_lim_theta: acceleration limits, m/s² and rad/s².
        sim_time: rollout horizon, s.
        sim_granularity: rollout step along the path, m.
        angular_sim_granularity: rollout step in heading, rad.
        vx_samples, vtheta_samples: samples of the dynamic window.
        pdist_scale, gdist_scale, occdist_scale: cost weights (distances in cells, cost 0–254).
        controller_frequency: the control rate the dynamic window assumes, Hz.
        size: local costmap width and height, m.
        resolution: local costmap cell, m.
        inflation_radius: costmap inflation radius, m.
        cost_scaling_factor: exponential decay of the inflation cost, 1/m.
        robot_length, robot_width: footprint, m.
        laser_clip: returns farther than this are not marked, m (move_base: ``obstacle_range``).
        harness: run base_local_planner's ``TrajectoryPlanner`` as move_base runs it (see :data:`MOVE_BASE`):
            a rolling obstacle layer that remembers marks and clears them by ray tracing, Euler rollouts from
            the current velocity, every rollout point checked against the path and goal maps, the in-place
            rotation / escape / oscillation logic, and the controller patience. ``False``: the package's
            original DWA (constant-velocity arcs, scan-only costmap), kept so earlier results reproduce.
        footprint_padding: added to each side of the footprint (costmap_2d ``footprint_padding``), m.
        meter_scoring: ``pdist_scale`` and ``gdist_scale`` per metre (multiplied by the resolution).
        raytrace_range: (harness) how far a beam clears remembered marks, m.
        heading_lookahead: (harness) how far ahead in-place rotations are scored, m.
        oscillation_reset_dist, escape_reset_dist, escape_reset_theta: (harness) base_local_planner's.
        controller_patience: (harness) with no valid trajectory for this long move_base gives up the goal
            (the harness runs without recovery behaviours): the robot stops for good, s; 0 = never.
    """

    max_vel_x: float = 0.5
    min_vel_x: float = 0.1
    max_vel_theta: float = 1.57
    min_in_place_vel_theta: float = 0.314
    escape_vel: float = -0.1
    acc_lim_x: float = 10.0
    acc_lim_theta: float = 20.0
    sim_time: float = 2.0
    sim_granularity: float = 0.025
    angular_sim_granularity: float = 0.1
    vx_samples: int = 6
    vtheta_samples: int = 20
    pdist_scale: float = 0.75
    gdist_scale: float = 1.0
    occdist_scale: float = 0.1
    controller_frequency: float = 20.0
    size: float = 6.0
    resolution: float = 0.05
    inflation_radius: float = 0.5
    cost_scaling_factor: float = 10.0
    robot_length: float = 0.508
    robot_width: float = 0.430
    laser_clip: float = 8.0
    harness: bool = False
    footprint_padding: float = 0.0
    meter_scoring: bool = False
    raytrace_range: float = 3.0
    heading_lookahead: float = 0.325
    oscillation_reset_dist: float = 0.05
    escape_reset_dist: float = 0.1
    escape_reset_theta: float = 0.1
    controller_patience: float = 15.0

    def check(self) -> DwaConfig:
        """Raises :class:`DwaError` on inconsistent values; returns ``self``."""
        if not (0 <= self.min_vel_x <= self.max_vel_x and self.max_vel_x > 0):
            raise DwaError("need 0 ≤ min_vel_x (%r) ≤ max_vel_x (%r), max_vel_x > 0" % (self.min_vel_x, self.max_vel_x))
        for name in (
            "max_vel_theta",
            "acc_lim_x",
            "acc_lim_theta",
            "sim_time",
            "sim_granularity",
            "angular_sim_granularity",
            "controller_frequency",
            "size",
            "resolution",
            "inflation_radius",
            "cost_scaling_factor",
            "robot_length",
            "robot_width",
            "laser_clip",
            "raytrace_range",
        ):
            if not getattr(self, name) > 0:
                raise DwaError("%s=%r must be positive" % (name, getattr(self, name)))
        if self.vx_samples < 1 or self.vtheta_samples < 1:
            raise DwaError("vx_samples and vtheta_samples must be ≥ 1")
        if self.footprint_padding < 0 or self.controller_patience < 0:
            raise DwaError("footprint_padding and controller_patience must be ≥ 0")
        if self.escape_vel > 0:
            raise DwaError("escape_vel=%r must be ≤ 0" % (self.escape_vel,))
        if self.size / self.resolution > 1000:
            raise DwaError("size / resolution = %d cells is too many" % int(self.size / self.resolution))
        return self


#: The BARN harness's move_base (``jackal_helper/launch/move_base_DWA.launch`` of the-barn-challenge):
#: ``TrajectoryPlannerROS`` with ``base_local_planner_params.yaml`` (dwa, meter_scoring, escape_vel −0.5,
#: sim/angular granularity 0.02), ``costmap_common_params.yaml`` (footprint 0.42 × 0.33 m padded by 0.1 m,
#: inflation_radius 0.30, obstacle_range 2.5, raytrace_range 3.0) and ``local_costmap_params.yaml`` (a 10 × 10 m
#: rolling window at 0.05 m); ``move_base_params.yaml``: controller_frequency 20, controller_patience 15, no
#: recovery behaviours.
MOVE_BASE: Dict[str, Any] = {
    "harness": True,
    "max_vel_x": 0.5,
    "min_vel_x": 0.1,
    "max_vel_theta": 1.57,
    "min_in_place_vel_theta": 0.314,
    "escape_vel": -0.5,
    "acc_lim_x": 10.0,
    "acc_lim_theta": 20.0,
    "sim_time": 2.0,
    "sim_granularity": 0.02,
    "angular_sim_granularity": 0.02,
    "vx_samples": 6,
    "vtheta_samples": 20,
    "pdist_scale": 0.75,
    "gdist_scale": 1.0,
    "occdist_scale": 0.1,
    "meter_scoring": True,
    "controller_frequency": 20.0,
    "size": 10.0,
    "resolution": 0.05,
    "inflation_radius": 0.30,
    "cost_scaling_factor": 10.0,
    "robot_length": 0.42,
    "robot_width": 0.33,
    "footprint_padding": 0.1,
    "laser_clip": 2.5,
    "raytrace_range": 3.0,
    "heading_lookahead": 0.325,
    "oscillation_reset_dist": 0.05,
    "escape_reset_dist": 0.1,
    "escape_reset_theta": 0.1,
    "controller_patience": 15.0,
}

#: Named configurations for ``make_dwa(profile=...)``: ``lics`` (the package's DWA, the default) and
#: ``move_base`` (a faithful peer of move_base's DWA as the BARN harness runs it).
PROFILES: Dict[str, Dict[str, Any]] = {"lics": {}, "move_base": MOVE_BASE}


def _wavefront_kernel(blocked, seeds, nx, ny, seed_blocked):  # pragma: no cover - compiled
    """Grid distances (cells, 4-connected, +1 a cell) from the seed cells, never entering a blocked cell; -1 =
    unreachable or blocked. ``seed_blocked``: a seed in a blocked cell is 0 and spreads (base_local_planner's
    MapGrid, whose seeds count whatever their cost); otherwise it is dropped."""
    n = nx * ny
    dist = np.full(n, -1, dtype=np.int64)
    queue = np.empty(n, dtype=np.int64)
    head = 0
    tail = 0
    for k in range(seeds.shape[0]):
        s = seeds[k]
        if dist[s] < 0 and (seed_blocked or not blocked[s]):
            dist[s] = 0
            queue[tail] = s
            tail += 1
    while head < tail:
        cur = queue[head]
        head += 1
        cx = cur % nx
        cy = cur // nx
        d = dist[cur] + 1
        for j in range(4):
            x = cx + (1 if j == 0 else -1 if j == 1 else 0)
            y = cy + (1 if j == 2 else -1 if j == 3 else 0)
            if x < 0 or y < 0 or x >= nx or y >= ny:
                continue
            nb = y * nx + x
            if dist[nb] >= 0 or blocked[nb]:
                continue
            dist[nb] = d
            queue[tail] = nb
            tail += 1
    return dist


def _score_kernel(vx, vth, steps, dt, cost, n, half, res, ox, oy, path, goal, use_maps, pdist, gdist, occdist):
    """Rolls out each (vx, vth) for ``steps`` steps of ``dt`` (exact arcs) and scores it; inf = invalid."""
    n_traj = vx.shape[0]
    out = np.empty(n_traj)
    k_pts = ox.shape[0]
    for i in range(n_traj):
        v = vx[i]
        w = vth[i]
        occ = 0.0
        valid = True
        x = 0.0
        y = 0.0
        for k in range(1, steps + 1):
            t = k * dt
            th = w * t
            if abs(w) < 1e-6:
                x = v * t
                y = 0.0
            else:
                x = v / w * math.sin(th)
                y = v / w * (1.0 - math.cos(th))
            c = math.cos(th)
            s = math.sin(th)
            for m in range(k_pts):
                px = x + c * ox[m] - s * oy[m]
                py = y + s * ox[m] + c * oy[m]
                ii = int(math.floor((px + half) / res))
                jj = int(math.floor((py + half) / res))
                if ii < 0 or jj < 0 or ii >= n or jj >= n:
                    continue
                fc = cost[jj, ii]
                if fc >= 254.0:
                    valid = False
                    break
                if fc > occ:
                    occ = fc
            if not valid:
                break
        if not valid:
            out[i] = np.inf
            continue
        total = occdist * occ
        if use_maps:
            ei = int(math.floor((x + half) / res))
            ej = int(math.floor((y + half) / res))
            if ei < 0 or ej < 0 or ei >= n or ej >= n:
                out[i] = np.inf
                continue
            pd = path[ej, ei]
            gd = goal[ej, ei]
            if pd < 0 or gd < 0:
                out[i] = np.inf
                continue
            total += pdist * pd + gdist * gd
        out[i] = total
    return out


def _mb_rollout_kernel(
    vx, vth, v0, w0, acc_x, acc_th, sim_time, gran, agran, cost, n, half, res, ox, oy, path, goal, pdist, gdist, occdist
):  # pragma: no cover - compiled
    """base_local_planner's ``generateTrajectory`` (no heading scoring) for each sample, robot at the origin.

    Euler steps from the current velocity ``(v0, w0)`` toward the sample within the acceleration limits; every
    point is checked (centre inside the map, the footprint outline free of lethal cells, the centre reachable
    on the path and the goal maps). Returns ``(cost, endpoint)``: cost −1 (collision / off the map), −2 (no
    path to the goal), else ``pdist·path + gdist·goal + occdist·max cost``; the endpoint is the last point.
    """
    n_traj = vx.shape[0]
    out = np.empty(n_traj)
    end = np.zeros((n_traj, 3))
    k_pts = ox.shape[0]
    for i in range(n_traj):
        vs = vx[i]
        ws = vth[i]
        steps = int(max(abs(vs) * sim_time / gran, abs(ws) / agran) + 0.5)
        if steps == 0:
            steps = 1
        dt = sim_time / steps
        x = 0.0
        y = 0.0
        th = 0.0
        v = v0
        w = w0
        occ = 0.0
        pd = 0.0
        gd = 0.0
        status = 0.0
        for _k in range(steps):
            ci = int(math.floor((x + half) / res))
            cj = int(math.floor((y + half) / res))
            if ci < 0 or cj < 0 or ci >= n or cj >= n:
                status = -1.0
                break
            c = math.cos(th)
            s = math.sin(th)
            fp = 0.0
            for m in range(k_pts):
                ii = int(math.floor((x + c * ox[m] - s * oy[m] + half) / res))
                jj = int(math.floor((y + s * ox[m] + c * oy[m] + half) / res))
                if ii < 0 or jj < 0 or ii >= n or jj >= n:
                    status = -1.0
                    break
                fc = cost[jj, ii]
                if fc >= 254.0:
                    status = -1.0
                    break
                if fc > fp:
                    fp = fc
            if status < 0:
                break
            if fp > occ:
                occ = fp
            if cost[cj, ci] > occ:
                occ = cost[cj, ci]
            pc = path[cj, ci]
            gc = goal[cj, ci]
            if pc < 0 or gc < 0:
                status = -2.0
                break
            pd = pc
            gd = gc
            end[i, 0] = x
            end[i, 1] = y
            end[i, 2] = th
            if vs >= v:
                v = min(vs, v + acc_x * dt)
            else:
                v = max(vs, v - acc_x * dt)
            if ws >= w:
                w = min(ws, w + acc_th * dt)
            else:
                w = max(ws, w - acc_th * dt)
            x += v * math.cos(th) * dt
            y += v * math.sin(th) * dt
            th += w * dt
        if status < 0:
            out[i] = status
        else:
            out[i] = pdist * pd + gdist * gd + occdist * occ
    return out, end


if numba is not None:
    _wavefront = numba.njit(cache=True, nogil=True)(_wavefront_kernel)
    _score_compiled = numba.njit(cache=True, nogil=True)(_score_kernel)
    _mb_rollout = numba.njit(cache=True, nogil=True)(_mb_rollout_kernel)
else:  # pragma: no cover
    _wavefront = _wavefront_kernel
    _score_compiled = _score_kernel
    _mb_rollout = _mb_rollout_kernel


class DwaPlanner:
    """The ``dwa`` :class:`~lics.policies.Policy`.

    Attributes:
        debug: the last step's decision (``mode``, ``valid`` trajectories, ``cost`` of the best).
    """

    name = "dwa"

    def __init__(self, config: Optional[DwaConfig] = None) -> None:
        self.config = (config or DwaConfig()).check()
        cfg = self.config
        self._n = int(round(cfg.size / cfg.resolution))
        self._half = 0.5 * self._n * cfg.resolution
        d = 0.5 * cfg.robot_length + cfg.footprint_padding
        h = 0.5 * cfg.robot_width + cfg.footprint_padding
        # Footprint outline samples one cell apart (corners included): base_local_planner rasterises the
        # footprint polygon's edges and rejects a pose whose outline touches a lethal cell. The harness mode
        # samples every half cell, closer to the rasterised edges.
        step = cfg.resolution * (0.5 if cfg.harness else 1.0)
        nx_s = max(2, int(math.ceil(2 * d / step)) + 1)
        ny_s = max(2, int(math.ceil(2 * h / step)) + 1)
        xs = np.linspace(-d, d, nx_s)
        ys = np.linspace(-h, h, ny_s)
        outline = np.vstack(
            [
                np.stack([xs, np.full_like(xs, h)], 1),
                np.stack([xs, np.full_like(xs, -h)], 1),
                np.stack([np.full_like(ys, d), ys], 1),
                np.stack([np.full_like(ys, -d), ys], 1),
            ]
        )
        self._outline = np.unique(np.round(outline, 6), axis=0)
        self._inscribed = h
        # Cells whose centres lie inside the footprint (MapGrid's ``within_robot``: not obstacles for the path map).
        centres = (np.arange(self._n) + 0.5) * cfg.resolution - self._half
        cx, cy = np.meshgrid(centres, centres)
        self._within = ((np.abs(cx) <= d) & (np.abs(cy) <= h)).reshape(-1)
        self._log = ThrottledLogger(LOG, "dwa: ")
        self.debug: Dict[str, Any] = {}
        self.reset()

    def reset(self) -> None:
        self._v = 0.0
        self._w = 0.0
        self.debug = {}
        # move_base state (harness mode): the obstacle layer's marks (odom cells), the oscillation and escape
        # flags of TrajectoryPlanner, the controller patience.
        self._marks = np.zeros((0, 2), dtype=np.int64)
        self._flags = {"rotating_left": False, "rotating_right": False, "stuck_left": False, "stuck_right": False}
        self._prev = (0.0, 0.0)
        self._escaping = False
        self._escape_pose = (0.0, 0.0, 0.0)
        self._failing_for = 0.0
        self._aborted = False

    def act(self, obs: Observation) -> Action:
        """One control step; never raises on bad input (stops and logs instead)."""
        try:
            return self._act(obs)
        except Exception:  # noqa: BLE001 - the control loop must not die
            LOG.exception("dwa: unexpected error; stopping")
            self._v = self._w = 0.0
            return STOP

    # ------------------------------------------------------------------ costmap
    def _costmap(self, obs: Observation) -> Optional[np.ndarray]:
        cfg = self.config
        scan = obs.scan
        spec = scan.spec
        r = np.asarray(scan.ranges, dtype=np.float64).reshape(-1)
        if r.shape[0] == 0:
            self._log.warn("empty", "scan has no ranges; stopping")
            return None
        with np.errstate(invalid="ignore"):
            bad = ~np.isfinite(r) | (r < spec.range_min) | (r > spec.range_max)
        if np.any(bad & ~np.isposinf(r)):
            self._log.warn("bad", "%d ranges are nan, zero or out of range; treated as no return", int(bad.sum()))
        r = np.where(bad, np.inf, r)
        if r.shape[0] != spec.beams:
            self._log.warn("beams", "scan has %d ranges, spec says %d; resampling", r.shape[0], spec.beams)
            r = resample_ranges(np.minimum(r, 1e9), spec.beams)
            r[r >= 1e9] = np.inf
        ok = np.isfinite(r) & (r <= cfg.laser_clip)
        ang = spec.angles()[ok]
        pts = np.stack([r[ok] * np.cos(ang), r[ok] * np.sin(ang)], axis=1)
        pts = spec.mount.to_parent(pts)
        occ = np.zeros((self._n, self._n), dtype=np.uint8)
        ij = np.floor((pts + self._half) / cfg.resolution).astype(np.int64)
        inside = (ij[:, 0] >= 0) & (ij[:, 0] < self._n) & (ij[:, 1] >= 0) & (ij[:, 1] < self._n)
        occ[ij[inside, 1], ij[inside, 0]] = 1
        if not occ.any():
            dist = np.full(occ.shape, 1e6, dtype=np.float32)
        else:
            dist = distance_cells(occ) * np.float32(cfg.resolution)
        cost = np.zeros(occ.shape, dtype=np.float64)
        near = dist <= cfg.inflation_radius
        cost[near] = 252.0 * np.exp(-cfg.cost_scaling_factor * np.maximum(dist[near] - self._inscribed, 0.0))
        cost[dist <= self._inscribed] = INSCRIBED
        cost[occ > 0] = LETHAL
        return cost

    def _maps(self, obs: Observation, cost: np.ndarray) -> Optional[Tuple[np.ndarray, np.ndarray]]:
        cfg = self.config
        plan = obs.plan
        local = obs.pose.to_local(np.asarray(plan.points, dtype=np.float64))
        i0 = int(np.argmin(np.hypot(local[:, 0], local[:, 1])))
        local = local[i0:]
        ij = np.floor((local + self._half) / cfg.resolution).astype(np.int64)
        inside = (ij[:, 0] >= 0) & (ij[:, 0] < self._n) & (ij[:, 1] >= 0) & (ij[:, 1] < self._n)
        if not np.any(inside):
            return None
        # The plan up to where it first leaves the local map (as base_local_planner's transformed plan).
        first_out = np.nonzero(~inside)[0]
        stop = int(first_out[0]) if first_out.size else ij.shape[0]
        if stop == 0:
            return None
        cells = ij[:stop]
        obstacle = (cost >= INSCRIBED).reshape(-1)
        flat = cells[:, 1] * self._n + cells[:, 0]
        free = np.nonzero(~obstacle[flat])[0]
        if free.size == 0:
            return None
        # The local goal: the last plan point in the map, moved back along the plan out of any obstacle.
        goal_cell = flat[int(free[-1])]
        path = _wavefront(obstacle, np.ascontiguousarray(flat), self._n, self._n, False)
        goal = _wavefront(obstacle, np.array([goal_cell], dtype=np.int64), self._n, self._n, False)
        return path.reshape(self._n, self._n), goal.reshape(self._n, self._n)

    # ------------------------------------------------------------------ rollouts
    def _steps(self, vx: np.ndarray, vth: np.ndarray) -> int:
        cfg = self.config
        return int(
            math.ceil(
                max(
                    float(np.max(np.abs(vx))) * cfg.sim_time / cfg.sim_granularity,
                    float(np.max(np.abs(vth))) * cfg.sim_time / cfg.angular_sim_granularity,
                    1.0,
                )
            )
        )

    def _score(
        self,
        vx: np.ndarray,
        vth: np.ndarray,
        cost: np.ndarray,
        maps: Optional[Tuple[np.ndarray, np.ndarray]],
    ) -> np.ndarray:
        """Cost ``(N,)`` of the constant-velocity rollouts of ``(vx, vth)`` (inf = invalid).

        Without ``maps`` only collisions and the obstacle cost count (rotations, escapes).
        """
        cfg = self.config
        steps = self._steps(vx, vth)
        if maps is None:
            path = goal = np.zeros((1, 1), dtype=np.int64)
        else:
            path, goal = maps
        return _score_compiled(
            np.ascontiguousarray(vx, dtype=np.float64),
            np.ascontiguousarray(vth, dtype=np.float64),
            steps,
            cfg.sim_time / steps,
            cost,
            self._n,
            self._half,
            cfg.resolution,
            np.ascontiguousarray(self._outline[:, 0]),
            np.ascontiguousarray(self._outline[:, 1]),
            path,
            goal,
            maps is not None,
            cfg.pdist_scale,
            cfg.gdist_scale,
            cfg.occdist_scale,
        )

    # ------------------------------------------------------------------ the step
    def _act(self, obs: Observation) -> Action:
        cfg = self.config
        if cfg.harness:
            return self._act_move_base(obs)
        pts, why = plan_points(obs.plan, self._log)
        if pts is None:
            return self._stop(why)
        pose = obs.pose
        if not all(math.isfinite(x) for x in (pose.x, pose.y, pose.yaw)):
            self._log.warn("pose", "pose is not finite; stopping")
            return self._stop("bad-pose")
        cost = self._costmap(obs)
        if cost is None:
            return self._stop("bad-scan")
        # Cells the footprint outline already touches cannot resolve a contact closer than one cell; they do
        # not block (otherwise one return within a cell of the bumper freezes every trajectory forever).
        oc = np.floor((self._outline + self._half) / cfg.resolution).astype(np.int64)
        touched = cost[oc[:, 1], oc[:, 0]] >= LETHAL
        if np.any(touched):
            cost[oc[touched, 1], oc[touched, 0]] = INSCRIBED
        maps = self._maps(obs, cost)
        if maps is None:
            self._log.warn("off-map", "no plan point inside the local costmap; stopping")
            return self._stop("plan-off-map")
        period = 1.0 / cfg.controller_frequency
        v0 = obs.velocity.v if math.isfinite(obs.velocity.v) else self._v
        w0 = obs.velocity.w if math.isfinite(obs.velocity.w) else self._w
        v_lo = max(cfg.min_vel_x, v0 - cfg.acc_lim_x * period)
        v_hi = min(cfg.max_vel_x, v0 + cfg.acc_lim_x * period)
        if v_hi < v_lo:  # below min_vel_x (e.g. standing still): the window starts at min_vel_x
            v_lo = v_hi = max(cfg.min_vel_x, min(cfg.max_vel_x, v_lo))
        w_lo = max(-cfg.max_vel_theta, w0 - cfg.acc_lim_theta * period)
        w_hi = min(cfg.max_vel_theta, w0 + cfg.acc_lim_theta * period)
        vs = np.linspace(v_lo, v_hi, cfg.vx_samples) if cfg.vx_samples > 1 else np.array([v_hi])
        ws = np.linspace(w_lo, w_hi, cfg.vtheta_samples) if cfg.vtheta_samples > 1 else np.array([0.0])
        vv, ww = np.meshgrid(vs, ws, indexing="ij")
        vv, ww = vv.reshape(-1), ww.reshape(-1)
        total = self._score(vv, ww, cost, maps)
        k = int(np.argmin(total))
        self.debug = {"valid": int(np.isfinite(total).sum()), "cost": float(total[k])}
        if math.isfinite(total[k]):
            self.debug["mode"] = "drive"
            return self._set(float(vv[k]), float(ww[k]))
        # Nothing valid forward: rotate in place toward the plan if that is free, else back off.
        near = obs.pose.to_local(pts)
        i0 = int(np.argmin(np.hypot(near[:, 0], near[:, 1])))
        ahead = near[i0:]
        far = np.nonzero(np.hypot(ahead[:, 0], ahead[:, 1]) >= 1.0)[0]
        target = ahead[int(far[0])] if far.size else ahead[-1]
        direction = 1.0 if math.atan2(target[1], target[0]) >= 0 else -1.0
        rate = min(cfg.max_vel_theta, abs(w0) + cfg.acc_lim_theta * period)
        w_rot = direction * max(cfg.min_in_place_vel_theta, rate)
        rot = self._score(np.array([0.0]), np.array([w_rot]), cost, None)
        if math.isfinite(rot[0]):
            self.debug["mode"] = "rotate"
            return self._set(0.0, w_rot)
        back = self._score(np.array([cfg.escape_vel]), np.array([0.0]), cost, None)
        if math.isfinite(back[0]):
            self.debug["mode"] = "escape"
            return self._set(cfg.escape_vel, 0.0)
        self.debug.update(mode="stop", why="stuck")
        self._log.warn("stuck", "no valid trajectory, rotation or escape; stopping")
        return self._stop("stuck")

    # ------------------------------------------------------------------ move_base (harness mode)
    def _scan_points(self, obs: Observation) -> Optional[Tuple[np.ndarray, np.ndarray, Any]]:
        """``(ranges, beam angles, the laser's mount pose)``, invalid ranges as inf; None (logged) if empty."""
        scan = obs.scan
        spec = scan.spec
        r = np.asarray(scan.ranges, dtype=np.float64).reshape(-1)
        if r.shape[0] == 0:
            self._log.warn("empty", "scan has no ranges; stopping")
            return None
        with np.errstate(invalid="ignore"):
            bad = ~np.isfinite(r) | (r < spec.range_min) | (r > spec.range_max)
        if np.any(bad & ~np.isposinf(r)):
            self._log.warn("bad", "%d ranges are nan, zero or out of range; treated as no return", int(bad.sum()))
        r = np.where(bad, np.inf, r)
        if r.shape[0] != spec.beams:
            self._log.warn("beams", "scan has %d ranges, spec says %d; resampling", r.shape[0], spec.beams)
            r = resample_ranges(np.minimum(r, 1e9), spec.beams)
            r[r >= 1e9] = np.inf
        ang = spec.angles()
        return r, ang, spec.mount

    def _costmap_move_base(self, obs: Observation) -> Optional[np.ndarray]:
        """The local costmap of move_base: a rolling window (``size``, odom-aligned) whose obstacle layer marks
        returns within ``laser_clip`` (obstacle_range), keeps them while the robot moves and clears a mark
        only when a later beam passes through it (within ``raytrace_range``); inflated as costmap_2d does.
        Returned in base_link like :meth:`_costmap`."""
        cfg = self.config
        got = self._scan_points(obs)
        if got is None:
            return None
        r, ang, mount = got
        res = cfg.resolution
        pose = obs.pose
        sensor = pose.compose(mount)
        # Clearing: remembered marks that a beam now passes through (the beam's own end cell is kept).
        marks = self._marks
        if marks.shape[0]:
            centres = (marks.astype(np.float64) + 0.5) * res
            local = sensor.to_local(centres)
            dist = np.hypot(local[:, 0], local[:, 1])
            spec = obs.scan.spec
            inc = (spec.angle_max - spec.angle_min) / max(1, spec.beams - 1)
            k = np.rint((np.arctan2(local[:, 1], local[:, 0]) - spec.angle_min) / inc).astype(np.int64)
            in_fov = (k >= 0) & (k < r.shape[0])
            beam = np.where(in_fov, r[np.clip(k, 0, r.shape[0] - 1)], np.inf)
            reach = np.minimum(beam, cfg.raytrace_range)
            cleared = np.isfinite(beam) & (dist < reach - res)
            # The rolling window: marks outside it are forgotten.
            rel = centres - np.array([pose.x, pose.y])
            inside = (np.abs(rel[:, 0]) < 0.5 * cfg.size) & (np.abs(rel[:, 1]) < 0.5 * cfg.size)
            marks = marks[~cleared & inside]
        # Marking: returns within obstacle_range of the sensor.
        ok = np.isfinite(r) & (r <= cfg.laser_clip)
        if np.any(ok):
            pts = np.stack([r[ok] * np.cos(ang[ok]), r[ok] * np.sin(ang[ok])], axis=1)
            world = sensor.to_parent(pts)
            new = np.floor(world / res).astype(np.int64)
            marks = np.unique(np.vstack([marks, new]), axis=0) if marks.shape[0] else np.unique(new, axis=0)
        self._marks = marks
        occ = np.zeros((self._n, self._n), dtype=np.uint8)
        if marks.shape[0]:
            local = pose.to_local((marks.astype(np.float64) + 0.5) * res)
            ij = np.floor((local + self._half) / res).astype(np.int64)
            inside = (ij[:, 0] >= 0) & (ij[:, 0] < self._n) & (ij[:, 1] >= 0) & (ij[:, 1] < self._n)
            occ[ij[inside, 1], ij[inside, 0]] = 1
        if not occ.any():
            return np.zeros(occ.shape, dtype=np.float64)
        dist = distance_cells(occ) * np.float32(res)
        cost = np.zeros(occ.shape, dtype=np.float64)
        near = dist <= cfg.inflation_radius
        cost[near] = np.floor(252.0 * np.exp(-cfg.cost_scaling_factor * np.maximum(dist[near] - self._inscribed, 0.0)))
        cost[dist <= self._inscribed] = INSCRIBED
        cost[occ > 0] = LETHAL
        return cost

    def _plan_move_base(self, pts: np.ndarray, pose) -> np.ndarray:
        """TrajectoryPlannerROS's plan: transformGlobalPlan (from the first point within half the window, up
        to the first one beyond it), prunePlan (drop points before the first within 1 m), in base_link."""
        local = pose.to_local(pts)
        d2 = local[:, 0] ** 2 + local[:, 1] ** 2
        thr = (0.5 * self.config.size) ** 2
        within = np.nonzero(d2 <= thr)[0]
        if within.size == 0:
            return local[:0]
        i0 = int(within[0])
        beyond = np.nonzero(d2[i0:] > thr)[0]
        local = local[i0 : i0 + int(beyond[0])] if beyond.size else local[i0:]
        near = np.nonzero(local[:, 0] ** 2 + local[:, 1] ** 2 < 1.0)[0]
        return local[int(near[0]) :] if near.size else local[:0]

    def _maps_move_base(self, plan: np.ndarray, cost: np.ndarray) -> Optional[Tuple[np.ndarray, np.ndarray]]:
        """MapGrid path and goal distances (cells; −1 = unreachable) from the plan at the map's resolution."""
        res = self.config.resolution
        # adjustPlanResolution: points at most one cell apart.
        dense = [plan[:1]]
        for a, b in zip(plan[:-1], plan[1:]):
            seg = float(np.hypot(*(b - a)))
            if seg > res:
                k = int(math.ceil(seg / res))
                t = np.arange(1, k)[:, None] / k
                dense.append(a + t * (b - a))
            dense.append(b[None])
        dense = np.vstack(dense)
        ij = np.floor((dense + self._half) / res).astype(np.int64)
        inside = (ij[:, 0] >= 0) & (ij[:, 0] < self._n) & (ij[:, 1] >= 0) & (ij[:, 1] < self._n)
        if not np.any(inside):
            return None
        start = int(np.argmax(inside))
        out = np.nonzero(~inside[start:])[0]
        stop = start + int(out[0]) if out.size else ij.shape[0]
        cells = ij[start:stop]
        flat = np.ascontiguousarray(cells[:, 1] * self._n + cells[:, 0])
        blocked = (cost >= INSCRIBED).reshape(-1)
        path = _wavefront(blocked & ~self._within, flat, self._n, self._n, True)
        goal = _wavefront(blocked, flat[-1:].copy(), self._n, self._n, True)
        return path.reshape(self._n, self._n), goal.reshape(self._n, self._n)

    def _rollouts(self, vx, vth, v0, w0, cost, maps):
        cfg = self.config
        scale = cfg.resolution if cfg.meter_scoring else 1.0
        return _mb_rollout(
            np.ascontiguousarray(vx, dtype=np.float64),
            np.ascontiguousarray(vth, dtype=np.float64),
            float(v0),
            float(w0),
            cfg.acc_lim_x,
            cfg.acc_lim_theta,
            cfg.sim_time,
            cfg.sim_granularity,
            cfg.angular_sim_granularity,
            cost,
            self._n,
            self._half,
            cfg.resolution,
            np.ascontiguousarray(self._outline[:, 0]),
            np.ascontiguousarray(self._outline[:, 1]),
            maps[0],
            maps[1],
            cfg.pdist_scale * scale,
            cfg.gdist_scale * scale,
            cfg.occdist_scale,
        )

    def _fail_move_base(self, why: str) -> Action:
        """No valid command this cycle: move_base sends nothing (the base stops) and, past the controller
        patience without recovery behaviours, aborts the goal."""
        cfg = self.config
        self._failing_for += 1.0 / cfg.controller_frequency
        if cfg.controller_patience > 0 and self._failing_for > cfg.controller_patience:
            self._aborted = True
            self._log.warn("abort", "no valid control for %.1f s: move_base aborts the goal", self._failing_for)
        return self._stop(why)

    def _act_move_base(self, obs: Observation) -> Action:
        """One cycle of move_base's controller with TrajectoryPlannerROS (``createTrajectories``)."""
        cfg = self.config
        if self._aborted:
            return self._stop("aborted")
        pts, why = plan_points(obs.plan, self._log)
        if pts is None:
            return self._stop(why)
        pose = obs.pose
        if not all(math.isfinite(x) for x in (pose.x, pose.y, pose.yaw)):
            self._log.warn("pose", "pose is not finite; stopping")
            return self._stop("bad-pose")
        cost = self._costmap_move_base(obs)
        if cost is None:
            return self._stop("bad-scan")
        plan = self._plan_move_base(pts, pose)
        if plan.shape[0] == 0:
            self._log.warn("off-map", "no plan point within 1 m / inside the local costmap; stopping")
            return self._fail_move_base("plan-off-map")
        maps = self._maps_move_base(plan, cost)
        if maps is None:
            return self._fail_move_base("plan-off-map")
        period = 1.0 / cfg.controller_frequency
        v0 = obs.velocity.v if math.isfinite(obs.velocity.v) else self._v
        w0 = obs.velocity.w if math.isfinite(obs.velocity.w) else self._w
        x, y, theta = pose.x, pose.y, pose.yaw
        # The dynamic window (dwa: one controller period), max_vel_x capped by the distance to the plan's end.
        final = float(np.hypot(*plan[-1]))
        max_vx = min(cfg.max_vel_x, final / cfg.sim_time)
        max_vx = max(min(max_vx, v0 + cfg.acc_lim_x * period), cfg.min_vel_x)
        min_vx = max(cfg.min_vel_x, v0 - cfg.acc_lim_x * period)
        max_vth = min(cfg.max_vel_theta, w0 + cfg.acc_lim_theta * period)
        min_vth = max(-cfg.max_vel_theta, w0 - cfg.acc_lim_theta * period)
        dvx = (max_vx - min_vx) / (cfg.vx_samples - 1) if cfg.vx_samples > 1 else 0.0
        dvth = (max_vth - min_vth) / (cfg.vtheta_samples - 1) if cfg.vtheta_samples > 1 else 0.0
        flags = self._flags
        best_v, best_w, best_cost = 0.0, 0.0, -1.0
        n_valid = 0
        if not self._escaping:
            # For every vx: the straight one first, then vtheta_samples − 1 turn rates from min_vel_theta up.
            vs, ws = [], []
            for i in range(cfg.vx_samples):
                vx = min_vx + i * dvx
                vs.append(vx)
                ws.append(0.0)
                for j in range(cfg.vtheta_samples - 1):
                    vs.append(vx)
                    ws.append(min_vth + j * dvth)
            c, _ = self._rollouts(np.array(vs), np.array(ws), v0, w0, cost, maps)
            n_valid = int(np.sum(c >= 0))
            for k in range(c.shape[0]):  # the first cheapest wins (strict <), as base_local_planner
                if c[k] >= 0 and (c[k] < best_cost or best_cost < 0):
                    best_v, best_w, best_cost = vs[k], ws[k], float(c[k])
        # In-place rotations: taken when not worse and turning toward the goal (heading_lookahead ahead).
        samp = np.array([min_vth + i * dvth for i in range(cfg.vtheta_samples)])
        floor = cfg.min_in_place_vel_theta
        limited = np.where(samp > 0, np.maximum(samp, floor), np.minimum(samp, -floor))
        rc, rend = self._rollouts(np.zeros_like(samp), limited, v0, w0, cost, maps)
        heading_dist = math.inf
        goal_map = maps[1]
        best_is_rotation = False
        for i in range(samp.shape[0]):
            if not (rc[i] >= 0 and (rc[i] <= best_cost or best_cost < 0) and (samp[i] > dvth or samp[i] < -dvth)):
                continue
            xr = rend[i, 0] + cfg.heading_lookahead * math.cos(rend[i, 2])
            yr = rend[i, 1] + cfg.heading_lookahead * math.sin(rend[i, 2])
            ci = int(math.floor((xr + self._half) / cfg.resolution))
            cj = int(math.floor((yr + self._half) / cfg.resolution))
            if not (0 <= ci < self._n and 0 <= cj < self._n):
                continue
            g = goal_map[cj, ci]
            ahead = float(g) if g >= 0 else float(self._n * self._n)  # unreachable: obstacleCosts()
            if ahead < heading_dist:
                # (sic: a right turn checks stuck_left, as base_local_planner does)
                if (samp[i] < 0 and not flags["stuck_left"]) or (samp[i] > 0 and not flags["stuck_right"]):
                    best_v, best_w, best_cost = 0.0, float(limited[i]), float(rc[i])
                    heading_dist = ahead
                    best_is_rotation = True
        self.debug = {"valid": n_valid, "cost": best_cost}
        if best_cost >= 0:
            if not best_v > 0:
                if best_w < 0:
                    if flags["rotating_right"]:
                        flags["stuck_right"] = True
                    flags["rotating_right"] = True
                elif best_w > 0:
                    if flags["rotating_left"]:
                        flags["stuck_left"] = True
                    flags["rotating_left"] = True
                self._prev = (x, y)
            self._reset_oscillation(x, y)
            self._check_escape(x, y, theta)
            self._failing_for = 0.0
            self.debug["mode"] = "rotate" if best_is_rotation else "drive"
            return self._set(best_v, best_w)
        # Nothing valid: back up at escape_vel (even through a collision), in escape mode until moved away.
        bc, _ = self._rollouts(np.array([cfg.escape_vel]), np.array([0.0]), v0, w0, cost, maps)
        back = float(bc[0])
        self._reset_oscillation(x, y)
        if not self._escaping and back > -2.0:
            self._escape_pose = (x, y, theta)
            self._escaping = True
        self._check_escape(x, y, theta)
        if back == -1.0:
            back = 1.0
        if back < 0:
            self.debug.update(mode="stop", why="no-path")
            return self._fail_move_base("no-path")
        self._failing_for = 0.0
        self.debug["mode"] = "escape"
        return self._set(cfg.escape_vel, 0.0)

    def _reset_oscillation(self, x: float, y: float) -> None:
        if math.hypot(x - self._prev[0], y - self._prev[1]) > self.config.oscillation_reset_dist:
            for k in self._flags:
                self._flags[k] = False

    def _check_escape(self, x: float, y: float, theta: float) -> None:
        ex, ey, eth = self._escape_pose
        dth = abs((theta - eth + math.pi) % (2.0 * math.pi) - math.pi)
        if math.hypot(x - ex, y - ey) > self.config.escape_reset_dist or dth > self.config.escape_reset_theta:
            self._escaping = False

    def _set(self, v: float, w: float) -> Action:
        self._v, self._w = v, w
        return Action(v, w)

    def _stop(self, why: str) -> Action:
        self._v = self._w = 0.0
        self.debug = {"mode": "stop", "why": why}
        return STOP


def make_dwa(max_v: float = 0.5, max_w: float = 1.57, profile: str = "lics", **options: Any) -> DwaPlanner:
    """Builds the DWA baseline; ``max_vel_x`` is raised to ``max_v`` and ``max_vel_theta`` capped at ``max_w``.

    Args:
        profile: a name of :data:`PROFILES`: ``lics`` (default; the package's DWA as before) or ``move_base``
            (:data:`MOVE_BASE`, move_base's DWA as the BARN harness runs it).
        **options: :class:`DwaConfig` fields (they override the profile's values).
    """
    if profile not in PROFILES:
        raise DwaError("unknown DWA profile %r; known: %s" % (profile, ", ".join(sorted(PROFILES))))
    names = {f.name for f in fields(DwaConfig)}
    unknown = set(options) - names
    if unknown:
        raise DwaError("unknown DWA option(s) %s; known: %s" % (", ".join(sorted(unknown)), ", ".join(sorted(names))))
    base = DwaConfig(**PROFILES[profile])
    values: Dict[str, Any] = dict(PROFILES[profile])
    values.update(
        {
            "max_vel_x": max(float(max_v), base.min_vel_x),
            "max_vel_theta": min(base.max_vel_theta, float(max_w)),
        }
    )
    values.update(options)
    return DwaPlanner(DwaConfig(**values))
