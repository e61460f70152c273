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
:func:`make_dwa` raises ``max_vel_x`` to the trial's max speed. Bad input never raises: no plan / another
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

__all__ = ["DwaConfig", "DwaError", "DwaPlanner", "make_dwa"]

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
        laser_clip: returns farther than this are not marked, m.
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
        ):
            if not getattr(self, name) > 0:
                raise DwaError("%s=%r must be positive" % (name, getattr(self, name)))
        if self.vx_samples < 1 or self.vtheta_samples < 1:
            raise DwaError("vx_samples and vtheta_samples must be ≥ 1")
        if self.escape_vel > 0:
            raise DwaError("escape_vel=%r must be ≤ 0" % (self.escape_vel,))
        if self.size / self.resolution > 1000:
            raise DwaError("size / resolution = %d cells is too many" % int(self.size / self.resolution))
        return self


def _wavefront_kernel(obstacle, seeds, nx, ny):  # pragma: no cover - compiled
    """MapGrid distances (cells, 4-connected) from the seed cells through non-obstacle cells; -1 unreachable."""
    n = nx * ny
    dist = np.full(n, -1, dtype=np.int64)
    queue = np.empty(n, dtype=np.int64)
    head = 0
    tail = 0
    for k in range(seeds.shape[0]):
        s = seeds[k]
        if dist[s] < 0 and not obstacle[s]:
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
            if dist[nb] >= 0 or obstacle[nb]:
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


if numba is not None:
    _wavefront = numba.njit(cache=True, nogil=True)(_wavefront_kernel)
    _score_compiled = numba.njit(cache=True, nogil=True)(_score_kernel)
else:  # pragma: no cover
    _wavefront = _wavefront_kernel
    _score_compiled = _score_kernel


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
        d, h = 0.5 * cfg.robot_length, 0.5 * cfg.robot_width
        # Footprint outline samples one cell apart (corners included): base_local_planner rasterises the
        # footprint polygon's edges and rejects a pose whose outline touches a lethal cell.
        nx_s = max(2, int(math.ceil(2 * d / cfg.resolution)) + 1)
        ny_s = max(2, int(math.ceil(2 * h / cfg.resolution)) + 1)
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
        self._log = ThrottledLogger(LOG, "dwa: ")
        self.debug: Dict[str, Any] = {}
        self.reset()

    def reset(self) -> None:
        self._v = 0.0
        self._w = 0.0
        self.debug = {}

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
        path = _wavefront(obstacle, np.ascontiguousarray(flat), self._n, self._n)
        goal = _wavefront(obstacle, np.array([goal_cell], dtype=np.int64), self._n, self._n)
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

    def _set(self, v: float, w: float) -> Action:
        self._v, self._w = v, w
        return Action(v, w)

    def _stop(self, why: str) -> Action:
        self._v = self._w = 0.0
        self.debug = {"mode": "stop", "why": why}
        return STOP


def make_dwa(max_v: float = 0.5, max_w: float = 1.57, **options: Any) -> DwaPlanner:
    """Builds the DWA baseline; ``max_vel_x`` is raised to ``max_v`` and ``max_vel_theta`` capped at ``max_w``.

    Options are :class:`DwaConfig` fields (they override these defaults).
    """
    names = {f.name for f in fields(DwaConfig)}
    unknown = set(options) - names
    if unknown:
        raise DwaError("unknown DWA option(s) %s; known: %s" % (", ".join(sorted(unknown)), ", ".join(sorted(names))))
    base = DwaConfig()
    values: Dict[str, Any] = {
        "max_vel_x": max(float(max_v), base.min_vel_x),
        "max_vel_theta": min(base.max_vel_theta, float(max_w)),
    }
    values.update(options)
    return DwaPlanner(DwaConfig(**values))
