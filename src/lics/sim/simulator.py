"""The simulator: a Jackal rectangle with unicycle kinematics and a planar LiDAR in a BARN or DynaBARN world.

The robot's dynamics (:mod:`lics.sim.dynamics`, ``SimConfig.dynamics``): a command takes effect ``latency``
after :meth:`Simulator.step` receives it (the switch is resolved inside the step, at its exact time), the
executed velocities follow it through first-order lags (``tau_v``, ``tau_w``) under the acceleration limits
(the smaller of the controller's and the ground's), the turn rate is scaled by ``w_gain``, and
:meth:`Simulator.scan` returns the sweep of ``scan_latency`` ago, stamped then. The ``ideal`` profile (the
default of :class:`SimConfig`) has none of these: every command is executed at once and exactly.

Frames: the simulator state is in the BARN world frame; :meth:`Simulator.odometry` reports ``odom``, the world
frame translated so the reset pose is the origin (same axes, as the BARN Jackal's EKF that takes yaw from the
IMU). With the default odometry (no drift) the odom pose is the world pose minus the spawn position, exactly.

No-return beams: a beam that hits nothing within ``range_max`` reads ``inf`` (as the Hokuyo driver and the
BARN Gazebo plugin report it); set ``SimConfig.report_inf=False`` to get ``range_max`` instead. Consumers must
handle both (:func:`lics.geometry.clean_ranges` does). Obstacles closer than ``range_min`` to the laser are not
seen (the ray starts at ``range_min``, as in Gazebo); a robot that close to a cylinder has collided anyway.

Moving obstacles (``World.moving``, the DynaBARN worlds): each obstacle is where Gazebo's ``PoseAnimation`` puts
it at the *animation time* ``phase + time`` (:attr:`Simulator.animation_time`; the animation starts when the
world loads, not when the trial starts, so a reset draws the ``phase`` from the seed, uniform in
``[0, longest loop)``, unless ``SimConfig.dynabarn_phase`` fixes it). A scan sees the obstacles where they were
when it was taken (``scan_latency`` ago under such dynamics); the footprint is checked against them at every
physics sub-step, the sub-steps bounding the *relative* motion of robot and obstacles, so an obstacle that
drives into a standing robot is a collision too. :attr:`Simulator.collision_kind` says who moved into whom:
``"robot"`` when the footprint's contact point was moving toward the obstacle faster than
:data:`APPROACH_SPEED_MIN`, ``"obstacle"`` otherwise (the robot stood, turned away or backed off and was hit).
Worlds without moving obstacles run exactly the arithmetic of a static world: their results are unchanged.
"""

from __future__ import annotations

import math
import weakref
from dataclasses import dataclass, field
from typing import Any, Dict, List, Optional, Tuple

import numpy as np

from lics.sim.dynamics import Dynamics
from lics.sim.kernels import (
    add_range_noise,
    cast_moving,
    cast_rays,
    footprint_hit,
    footprint_hit_moving,
    integrate,
    integrate_moving,
    moving_positions,
)
from lics.types import Action, Pose2D, Scan, ScanSpec, wrap_angle
from lics.world import BARN_START_WORLD, World
from lics.world.moving import pack_moving

__all__ = [
    "APPROACH_SPEED_MIN",
    "COLLISION_KINDS",
    "JACKAL_LENGTH",
    "JACKAL_WIDTH",
    "SimConfig",
    "SimError",
    "Simulator",
    "animation_phase",
]

JACKAL_LENGTH = 0.508  # m, bumper to bumper
JACKAL_WIDTH = 0.430  # m, wheels included
APPROACH_SPEED_MIN = 0.05
"""m/s: a collision is the robot's (``"robot"``) when its contact point moved toward the obstacle faster than
this; otherwise the obstacle hit the robot (``"obstacle"``)."""
COLLISION_KINDS = ("robot", "obstacle")
_PHASE_STREAM = 0x44594E41  # "DYNA": the phase's own random stream, apart from the scan noise


_PACKS: weakref.WeakKeyDictionary[Any, Any] = weakref.WeakKeyDictionary()


def _pack(moving: Tuple[Any, ...]) -> Tuple[Any, np.ndarray]:
    speeds = np.array([o.max_speed() for o in moving], dtype=np.float64)
    return pack_moving(moving), speeds


def _packed(world: World) -> Tuple[Any, np.ndarray]:
    """The world's moving obstacles packed for the kernels and their speed bounds ``(m,)``, once per world object
    (bounding the speeds costs more than a short trial's set-up should)."""
    if not world.moving:
        return _pack(())
    try:
        hit = _PACKS.get(world)
    except TypeError:  # not weak-referenceable: pack every time
        return _pack(world.moving)
    if hit is None or hit[0] is not world.moving:
        hit = (world.moving, _pack(world.moving))
        _PACKS[world] = hit
    return hit[1]


def animation_phase(seed: int, longest_loop: float) -> float:
    """The animation time at a trial's start drawn from ``seed``: uniform in ``[0, longest_loop)`` s.

    Its own generator (seeded by ``seed`` and a fixed stream number), so drawing it leaves the scan-noise and
    odometry streams of the same seed untouched. 0 when ``longest_loop`` is 0 (no moving obstacles).
    """
    if not (longest_loop > 0):
        return 0.0
    rng = np.random.default_rng([int(seed) & 0xFFFFFFFF, _PHASE_STREAM])
    return float(rng.uniform(0.0, float(longest_loop)))


class SimError(ValueError):
    """Invalid simulator configuration or input (non-finite command, bad dt)."""


@dataclass(frozen=True)
class SimConfig:
    """Parameters of the simulator (defaults: the BARN Jackal).

    Attributes:
        length, width: footprint rectangle centred on base_link, m.
        max_v, max_w: velocity limits applied to every command, m/s and rad/s.
        max_acc_v, max_acc_w: acceleration limits, m/s² and rad/s².
        physics_dt: largest physics sub-step, s.
        max_move: largest motion of any footprint point between two collision checks, m.
        scan: the LiDAR geometry (beams, field of view, range limits, mount on base_link).
        scan_noise: σ of the Gaussian range noise, m (0 disables it).
        report_inf: no-return beams read ``inf`` (True, like the real driver) or ``range_max`` (False).
        odom_noise_v: σ of the relative error of the odometry's travelled distance per step (0 = exact).
        odom_noise_w: σ of the relative error of the odometry's rotation per step (0 = exact).
        dynamics: latency, lags, turn gain, scan age and ground-bound accelerations
            (:class:`lics.sim.dynamics.Dynamics`; default ``ideal``: none).
        dynabarn_phase: the animation time of the moving obstacles at a reset, s; None (default) draws it from
            the seed (:func:`animation_phase`). No effect in a world without moving obstacles.
    """

    length: float = JACKAL_LENGTH
    width: float = JACKAL_WIDTH
    max_v: float = 2.0
    max_w: float = 4.0
    max_acc_v: float = 20.0
    max_acc_w: float = 25.0
    physics_dt: float = 0.01
    max_move: float = 0.015
    scan: ScanSpec = field(default_factory=ScanSpec)
    scan_noise: float = 0.001
    report_inf: bool = True
    odom_noise_v: float = 0.0
    odom_noise_w: float = 0.0
    dynamics: Dynamics = field(default_factory=Dynamics)
    dynabarn_phase: Optional[float] = None

    def check(self) -> None:
        """Raises :class:`SimError` naming the first inconsistent value."""
        positive = ("length", "width", "max_v", "max_w", "max_acc_v", "max_acc_w", "physics_dt", "max_move")
        for name in positive:
            val = getattr(self, name)
            if not (isinstance(val, (int, float)) and math.isfinite(val) and val > 0):
                raise SimError("SimConfig.%s=%r must be a positive finite number" % (name, val))
        for name in ("scan_noise", "odom_noise_v", "odom_noise_w"):
            val = getattr(self, name)
            if not (math.isfinite(val) and val >= 0):
                raise SimError("SimConfig.%s=%r must be >= 0" % (name, val))
        if not isinstance(self.dynamics, Dynamics):
            raise SimError("SimConfig.dynamics=%r must be a lics.sim.dynamics.Dynamics" % (self.dynamics,))
        try:
            self.dynamics.check()
        except ValueError as exc:
            raise SimError("SimConfig.dynamics: %s" % exc) from None
        ph = self.dynabarn_phase
        if ph is not None and not (isinstance(ph, (int, float)) and math.isfinite(ph) and ph >= 0):
            raise SimError("SimConfig.dynabarn_phase=%r must be None or an animation time >= 0 s" % (ph,))
        s = self.scan
        if s.beams < 1:
            raise SimError("SimConfig.scan.beams=%r must be >= 1" % (s.beams,))
        if s.beams > 1 and not (s.angle_max > s.angle_min):
            raise SimError("scan angle_max %r must exceed angle_min %r" % (s.angle_max, s.angle_min))
        if s.angle_max - s.angle_min > 2 * math.pi + 1e-9:
            raise SimError("scan field of view %g rad exceeds 2 pi" % (s.angle_max - s.angle_min))
        if not (0 <= s.range_min < s.range_max and math.isfinite(s.range_max)):
            raise SimError("scan range [%r, %r] must satisfy 0 <= min < max < inf" % (s.range_min, s.range_max))


class Simulator:
    """A Jackal in a world: ``reset``, then alternate ``step`` (commands) and ``scan`` / ``odometry``.

    Args:
        world: the obstacles (world frame), static ones and the moving ones of ``world.moving``.
        config: simulator parameters (checked here).
        seed: seed of the noise generator (scan noise and odometry drift) and of the obstacles' phase.

    Attributes:
        time: simulated time since the reset, s.
        phase: the moving obstacles' animation time at the reset, s (0 without moving obstacles).
        collided: the footprint has touched an obstacle (the robot then stays where it touched).
        collision_point: ``(2,)`` world-frame contact point, or None.
        collision_index: the obstacle touched: static cylinders ``0..n-1``, walls ``n..n+m-1``, moving obstacles
            ``n+m+j``; -1 without a collision.
        collision_kind: ``"robot"`` (the robot moved into the obstacle; always for a static one) or
            ``"obstacle"`` (a moving obstacle hit it while it stood, turned away or backed off); None.
        collision_info: ``{"kind", "moving", "obstacle", "robot_v", "robot_w", "robot_toward",
            "obstacle_toward", "animation_time"}``: the robot's ``(v, w)`` in the colliding sub-step, the approach
            speeds (m/s) of its contact point and of the obstacle along the contact normal, the obstacle's index
            (among the moving ones when ``moving``); the velocities are nan in a world without moving obstacles.
    """

    def __init__(self, world: World, config: Optional[SimConfig] = None, seed: int = 0) -> None:
        self.config = config or SimConfig()
        self.config.check()
        self.world = world
        self._cyl = np.ascontiguousarray(world.cylinders, dtype=np.float64).reshape(-1, 2)
        self._walls = np.ascontiguousarray(world.walls, dtype=np.float64).reshape(-1, 4)
        self._radius = float(world.radius)
        spec = self.config.scan
        self._angles = spec.angles() if spec.beams > 1 else np.array([spec.angle_min])
        self._inc = spec.angle_increment if spec.beams > 1 else 1.0
        self._cos = np.cos(self._angles)
        self._sin = np.sin(self._angles)
        self._ranges = np.empty(spec.beams, dtype=np.float64)
        self._zeros = np.zeros(spec.beams, dtype=np.float64)
        self._no_return = math.inf if self.config.report_inf else float(spec.range_max)
        dyn = self.config.dynamics
        self.dynamics = dyn
        self._lim = np.array(
            [min(self.config.max_acc_v, dyn.max_acc_v), min(self.config.max_acc_w, dyn.max_acc_w),
             self.config.physics_dt, self.config.max_move, dyn.tau_v, dyn.tau_w]
        )
        # commands not yet in effect: (time they take effect, v, w); the first is the one in effect now
        self._pending: List[Tuple[float, float, float]] = [(-math.inf, 0.0, 0.0)]
        # (time, x, y, yaw) at the end of recent steps, for the scan of scan_latency ago
        self._history: List[Tuple[float, float, float, float]] = []
        self._hl = 0.5 * self.config.length
        self._hw = 0.5 * self.config.width
        self._contact = np.zeros(5)  # point (2), robot (v, w) before contact, animation time of contact
        self._state = np.zeros(7)
        self._moving, self._speeds = _packed(world)
        self._active = np.zeros(self._moving.count, dtype=np.int64)
        self._n_static = self._cyl.shape[0] + self._walls.shape[0]
        self._mpos = np.zeros((self._moving.count, 2))
        self._mpos_scan = np.zeros((self._moving.count, 2))
        self._longest_loop = float(self._moving.loop_s.max()) if self._moving.count else 0.0
        self._seed = int(seed)
        self._last_noise: Optional[np.ndarray] = None
        self.phase = 0.0
        self._rng = np.random.default_rng(seed)
        self._origin = (0.0, 0.0)
        self._odom = Pose2D()
        self._odom_vel = Action()
        self.time = 0.0
        self.collided = False
        self.collision_point: Optional[np.ndarray] = None
        self.collision_index = -1
        self.collision_kind: Optional[str] = None
        self.collision_info: Optional[Dict[str, Any]] = None
        self.reset(Pose2D(*getattr(world, "start", BARN_START_WORLD)))  # a DynaBARN world has its own spawn

    # ------------------------------------------------------------------------------------------------
    def reset(self, pose_world: Pose2D, seed: Optional[int] = None, phase: Optional[float] = None) -> bool:
        """Places the robot at rest at ``pose_world`` and makes it the odom origin; clears time and collision.

        Args:
            pose_world: the spawn pose, world frame.
            seed: a new seed for the noise (and, without a ``phase``, for the obstacles' phase); None keeps the
                current generator and seed.
            phase: the moving obstacles' animation time at this reset, s; ``SimConfig.dynabarn_phase`` wins
                over it, and without either it is drawn from the seed (:func:`animation_phase`).

        Returns:
            True when the footprint already overlaps an obstacle there (the state is then collided).
        """
        if seed is not None:
            self._rng = np.random.default_rng(seed)
            self._seed = int(seed)
        if phase is not None and not (math.isfinite(phase) and phase >= 0):
            raise SimError("reset phase=%r must be an animation time >= 0 s" % (phase,))
        if self._moving.count == 0:
            self.phase = 0.0
        elif self.config.dynabarn_phase is not None:
            self.phase = float(self.config.dynabarn_phase)
        elif phase is not None:
            self.phase = float(phase)
        else:
            self.phase = animation_phase(self._seed, self._longest_loop)
        if not all(math.isfinite(v) for v in (pose_world.x, pose_world.y, pose_world.yaw)):
            raise SimError("reset pose %s is not finite" % (pose_world,))
        self._state[:] = (pose_world.x, pose_world.y, wrap_angle(pose_world.yaw), 0.0, 0.0, 0.0, 0.0)
        self._pending = [(-math.inf, 0.0, 0.0)]
        self._history = [(0.0, self._state[0], self._state[1], self._state[2])]
        self._origin = (pose_world.x, pose_world.y)
        self._odom = Pose2D(0.0, 0.0, wrap_angle(pose_world.yaw))
        self._odom_vel = Action()
        self.time = 0.0
        self.collided = False
        self.collision_point = None
        self.collision_index = -1
        self.collision_kind = None
        self.collision_info = None
        if self._moving.count:
            self._contact[2:5] = (0.0, 0.0, self.phase)
            self._update_positions(self.phase, self._mpos)
            hit = footprint_hit_moving(
                self._state[0], self._state[1], self._state[2], self._hl, self._hw,
                self._cyl, self._radius, self._walls, self._mpos, self._moving.radii, self._contact,
            )  # fmt: skip
        else:
            hit = footprint_hit(
                self._state[0], self._state[1], self._state[2], self._hl, self._hw,
                self._cyl, self._radius, self._walls, self._contact,
            )  # fmt: skip
        if hit >= 0:
            self._mark_collision(hit)
        return self.collided

    def _mark_collision(self, hit: int) -> None:
        self.collided = True
        self.collision_index = int(hit)
        self.collision_point = self._contact[:2].copy()
        self._classify_collision(hit)

    def _classify_collision(self, hit: int) -> None:
        """Who moved into whom: the approach speeds of the robot's contact point and of the obstacle along the
        contact normal (from the contact point toward the obstacle)."""
        s = self._state
        px, py = float(self._contact[0]), float(self._contact[1])
        cx, cy, yaw = float(s[0]), float(s[1]), float(s[2])
        moving = hit >= self._n_static
        n_cyl = self._cyl.shape[0]
        if moving:
            j = hit - self._n_static
            v, w, t_hit = float(self._contact[2]), float(self._contact[3]), float(self._contact[4])
            ox, oy = float(self._mpos[j, 0]), float(self._mpos[j, 1])
        else:
            if self._moving.count:
                v, w, t_hit = float(self._contact[2]), float(self._contact[3]), float(self._contact[4])
            else:  # a static world's kernel does not report the velocities at contact: only the kind is known
                v, w, t_hit = math.nan, math.nan, self.time
            if hit < n_cyl:
                ox, oy = float(self._cyl[hit, 0]), float(self._cyl[hit, 1])
            else:  # a wall: the normal points from the robot's centre through the contact point
                ox, oy = px + (px - cx), py + (py - cy)
        nx, ny = ox - px, oy - py
        norm = math.hypot(nx, ny)
        if norm < 1e-9:  # the contact point is the obstacle's centre: use the robot centre -> contact direction
            nx, ny = px - cx, py - cy
            norm = math.hypot(nx, ny)
        nx, ny = (nx / norm, ny / norm) if norm > 1e-9 else (math.cos(yaw), math.sin(yaw))
        # velocity of the footprint point at the contact: v along the heading plus w x (contact - centre)
        vpx = v * math.cos(yaw) - w * (py - cy)
        vpy = v * math.sin(yaw) + w * (px - cx)
        robot_toward = vpx * nx + vpy * ny if math.isfinite(v) else math.nan
        obstacle_toward = 0.0
        if moving:
            # the obstacle's velocity: the one-sided difference of smaller size, so that a loop's wrap (a jump back
            # to the first key frame) next to the contact does not read as a huge speed
            eps = 1e-3
            a = self._moving_at(t_hit - eps)[j]
            c = self._moving_at(t_hit)[j]
            b = self._moving_at(t_hit + eps)[j]
            back, ahead = (c - a) / eps, (b - c) / eps
            vo = back if math.hypot(back[0], back[1]) <= math.hypot(ahead[0], ahead[1]) else ahead
            obstacle_toward = -(float(vo[0]) * nx + float(vo[1]) * ny)
        kind = "robot" if (robot_toward > APPROACH_SPEED_MIN or not moving) else "obstacle"
        self.collision_kind = kind
        self.collision_info = {
            "kind": kind,
            "moving": bool(moving),
            "obstacle": int(hit - self._n_static) if moving else int(hit),
            "robot_v": v,
            "robot_w": w,
            "robot_toward": float(robot_toward),
            "obstacle_toward": float(obstacle_toward),
            "animation_time": float(t_hit),
        }

    # ------------------------------------------------------------------------------------------------
    def _update_positions(self, t: float, out: np.ndarray) -> np.ndarray:
        m = self._moving
        moving_positions(float(t), m.keyframes, m.tangents, m.offsets, m.loop_s, out)
        return out

    def _moving_at(self, t: float) -> np.ndarray:
        return self._update_positions(t, np.zeros((self._moving.count, 2)))

    @property
    def animation_time(self) -> float:
        """The moving obstacles' animation time now, s: ``phase + time``."""
        return self.phase + self.time

    def moving_positions(self) -> np.ndarray:
        """Centres ``(k, 2)`` of the moving obstacles now (world frame, m); ``(0, 2)`` when there are none."""
        if not self._moving.count:
            return np.zeros((0, 2))
        return self._moving_at(self.animation_time)

    @property
    def moving_radii(self) -> np.ndarray:
        """Radii ``(k,)`` of the moving obstacles, m (a copy)."""
        return self._moving.radii.copy()

    # ------------------------------------------------------------------------------------------------
    @property
    def pose_world(self) -> Pose2D:
        """base_link in the world frame."""
        s = self._state
        return Pose2D(float(s[0]), float(s[1]), float(s[2]))

    @property
    def velocity(self) -> Action:
        """The true current ``(v, w)``."""
        return Action(float(self._state[3]), float(self._state[4]))

    def step(self, cmd: Action, dt: float) -> bool:
        """Issues ``cmd`` now and advances ``dt`` seconds (speed and acceleration limits, the dynamics,
        sub-stepped collision checks).

        A non-finite command component is treated as 0 (the robot's base controller ignores garbage).
        With a ``latency``, the command takes effect that long after now (possibly inside this step, possibly in
        a later one); until then the earlier commands act. After a collision the robot stays where it touched the
        obstacle; time still advances.

        Returns:
            True when the robot is in collision (now or earlier).
        """
        if not (dt > 0 and math.isfinite(dt)):
            raise SimError("step dt=%r must be a positive finite duration in s" % (dt,))
        cfg = self.config
        v = float(cmd.v) if math.isfinite(cmd.v) else 0.0
        w = float(cmd.w) if math.isfinite(cmd.w) else 0.0
        v = min(max(v, -cfg.max_v), cfg.max_v)
        w = min(max(w, -cfg.max_w), cfg.max_w)
        dyn = self.dynamics
        t0 = self.time
        self.time += dt
        if self.collided:
            self._odom_vel = Action()
            return True
        s = self._state
        x0, y0, yaw0 = float(s[0]), float(s[1]), float(s[2])
        w = w * dyn.w_gain if dyn.w_gain != 1.0 else w
        pending = self._pending
        pending.append((t0 + dyn.latency, v, w))
        t1 = t0 + dt
        eps = 1e-9
        # the command in effect at t0: the last one whose time has come
        while len(pending) > 1 and pending[1][0] <= t0 + eps:
            pending.pop(0)
        hit = -1
        t = t0
        while True:
            _, vc, wc = pending[0]
            t_next = pending[1][0] if len(pending) > 1 else math.inf
            t_end = t1 if t_next >= t1 - eps else t_next
            if t_end >= t1:
                h = dt if t == t0 else t1 - t  # one segment: exactly dt, as the lag-free robot steps
            else:
                h = t_end - t
            if h > 0:
                if self._moving.count:
                    m = self._moving
                    hit = integrate_moving(s, vc, wc, h, self._lim, self._hl, self._hw, self._cyl, self._radius,
                                           self._walls, self._contact, self.phase + t, m.keyframes, m.tangents,
                                           m.offsets, m.loop_s, m.radii, self._speeds, self._mpos, self._active)
                else:
                    hit = integrate(s, vc, wc, h, self._lim, self._hl, self._hw, self._cyl, self._radius,
                                    self._walls, self._contact)
                if hit >= 0:
                    break
            if t_end >= t1:
                break
            t = t_end
            pending.pop(0)
        if hit >= 0:
            self._mark_collision(hit)
        if dyn.scan_latency > 0:
            hist = self._history
            hist.append((self.time, float(s[0]), float(s[1]), float(s[2])))
            while len(hist) > 2 and hist[1][0] <= self.time - dyn.scan_latency - 1e-9:
                hist.pop(0)
        self._update_odometry(x0, y0, yaw0, dt)
        return self.collided

    def _update_odometry(self, x0: float, y0: float, yaw0: float, dt: float) -> None:
        s = self._state
        cfg = self.config
        if cfg.odom_noise_v == 0.0 and cfg.odom_noise_w == 0.0:
            self._odom = Pose2D(float(s[0]) - self._origin[0], float(s[1]) - self._origin[1], float(s[2]))
            self._odom_vel = Action(float(s[3]), float(s[4]))
            return
        # Relative motion of this step in the old base frame, corrupted multiplicatively, then accumulated.
        c, sn = math.cos(yaw0), math.sin(yaw0)
        dx, dy = float(s[0]) - x0, float(s[1]) - y0
        lx, ly = c * dx + sn * dy, -sn * dx + c * dy
        dyaw = wrap_angle(float(s[2]) - yaw0)
        ev, ew = self._rng.normal(0.0, 1.0, 2)
        kv = 1.0 + cfg.odom_noise_v * ev
        kw = 1.0 + cfg.odom_noise_w * ew
        self._odom = self._odom.compose(Pose2D(lx * kv, ly * kv, dyaw * kw))
        self._odom_vel = Action(float(s[3]) * kv, float(s[4]) * kw)

    def odometry(self) -> Tuple[Pose2D, Action]:
        """``(pose, velocity)`` of base_link in odom (``/odometry/filtered``)."""
        return self._odom, self._odom_vel

    # ------------------------------------------------------------------------------------------------
    def _scan_pose(self) -> Tuple[float, float, float]:
        """Where the robot was ``scan_latency`` ago (linear between the step ends around that time)."""
        s = self._state
        lag = self.dynamics.scan_latency
        if lag <= 0 or self.collided:
            return float(s[0]), float(s[1]), float(s[2])
        t = self.time - lag
        hist = self._history
        if t <= hist[0][0]:
            return hist[0][1], hist[0][2], hist[0][3]
        for i in range(1, len(hist)):
            ta, xa, ya, qa = hist[i - 1]
            tb, xb, yb, qb = hist[i]
            if t <= tb:
                u = (t - ta) / (tb - ta) if tb > ta else 1.0
                return xa + u * (xb - xa), ya + u * (yb - ya), qa + u * wrap_angle(qb - qa)
        return float(s[0]), float(s[1]), float(s[2])

    def ranges(self, moving: bool = True) -> np.ndarray:
        """Noise-free exact ranges ``(H,)`` (``inf`` = no return) from the current pose, or from the pose of
        ``scan_latency`` ago under such dynamics; a view, reused.

        Args:
            moving: include the moving obstacles (where they were when the scan was taken); False: the static
                world only.
        """
        spec = self.config.scan
        px, py, pyaw = self._scan_pose()
        c, sn = math.cos(pyaw), math.sin(pyaw)
        mx, my = spec.mount.x, spec.mount.y
        ox = px + c * mx - sn * my
        oy = py + sn * mx + c * my
        cast_rays(
            ox, oy, pyaw + spec.mount.yaw, self._cos, self._sin, spec.angle_min, self._inc,
            self._cyl, self._radius, self._walls, spec.range_min, spec.range_max, self._ranges,
        )  # fmt: skip
        if moving and self._moving.count:
            self._update_positions(self.animation_time - self.dynamics.scan_latency, self._mpos_scan)
            cast_moving(ox, oy, pyaw + spec.mount.yaw, self._cos, self._sin, spec.angle_min, self._inc,
                        self._mpos_scan, self._moving.radii, spec.range_min, spec.range_max, self._ranges)
        return self._ranges

    def scan(self) -> Scan:
        """One LiDAR sweep with Gaussian range noise (σ = ``scan_noise``): from the current pose, or under a
        ``scan_latency`` from the pose of that long ago and stamped then.

        Noisy ranges are clipped to ``[range_min, range_max]``; beams with no return read ``inf`` (or
        ``range_max`` with ``report_inf=False``).
        """
        cfg = self.config
        spec = cfg.scan
        exact = self.ranges()
        noise = self._rng.standard_normal(exact.shape[0]) if cfg.scan_noise > 0 else self._zeros
        self._last_noise = noise
        r = np.empty_like(exact)
        add_range_noise(exact, noise, cfg.scan_noise, spec.range_min, spec.range_max, self._no_return, r)
        lag = self.dynamics.scan_latency
        return Scan(ranges=r, spec=spec, stamp=self.time - lag if lag > 0 else self.time)

    def static_scan(self) -> Scan:
        """The last :meth:`scan` without the moving obstacles: the same pose, stamp and noise draws, the static
        world only (what a map of the walls alone would show; the trial protocol gives it to the global planner
        in a world with moving obstacles). Draws no random numbers."""
        cfg = self.config
        spec = cfg.scan
        exact = self.ranges(moving=False)
        noise = self._last_noise
        if noise is None or noise.shape[0] != exact.shape[0]:
            noise = self._zeros
        r = np.empty_like(exact)
        add_range_noise(exact, noise, cfg.scan_noise, spec.range_min, spec.range_max, self._no_return, r)
        lag = self.dynamics.scan_latency
        return Scan(ranges=r, spec=spec, stamp=self.time - lag if lag > 0 else self.time)

    def in_collision(self, pose_world: Pose2D) -> bool:
        """Whether the footprint at ``pose_world`` overlaps an obstacle, the moving ones where they are now (does
        not change the state)."""
        tmp = np.zeros(2)
        if self._moving.count:
            return footprint_hit_moving(
                pose_world.x, pose_world.y, pose_world.yaw, self._hl, self._hw, self._cyl, self._radius,
                self._walls, self.moving_positions(), self._moving.radii, tmp,
            ) >= 0  # fmt: skip
        hit = footprint_hit(
            pose_world.x, pose_world.y, pose_world.yaw, self._hl, self._hw,
            self._cyl, self._radius, self._walls, tmp,
        )  # fmt: skip
        return hit >= 0
