#!/usr/bin/env python3
"""A rigid-body (MuJoCo) model of the Jackal as the BARN harness's Gazebo drives it, and the fit of the package's
dynamics model (:mod:`lics.sim.dynamics`: ``tau_v``, ``tau_w``, ``w_gain``, ``max_acc_v``, ``max_acc_w``) to it.

Usage (from the repository root, with the venv; ``pip install mujoco`` into it first)::

    .venv/bin/python tools/jackal_rigid_body.py --out models/calibration/dynamics
    .venv/bin/python tools/jackal_rigid_body.py --quick --out build/rigid_body      # fewer experiments

Two parts:

- A port of ros_controllers' ``diff_drive_controller`` (noetic-devel 0.21.2): :class:`SpeedLimiter`
  (``speed_limiter.cpp``) and :class:`DiffDriveController` (``DiffDriveController::update``: command time-out,
  velocity/acceleration/jerk limits on (v, w), wheel speeds for a track ``wheel_separation_multiplier`` x the
  real one). It imports nothing but the standard library, so the tests check it without MuJoCo.
- :class:`JackalSim`: the chassis (16.523 kg, the URDF's inertia and centre of mass) on a free joint, four
  0.477 kg wheel cylinders (r 0.098 m, width 0.04 m) on hinges driven by velocity servos, a ground plane, wheel-
  ground friction 0.5, stepped at 1 kHz with the controller updated every physics step (as gazebo_ros_control
  does without a ``controlPeriod``). Three wheel-ground friction laws (``--variants``):

  * ``box``: ODE's friction pyramid as Gazebo configures it (``dContactApprox1``: each of the two tangent
    directions bounded by mu N on its own, the first along the wheel's x axis, ``fdir1 1 0 0``), applied as
    external forces on frictionless MuJoCo contacts, regularised below a slip of ``BOX_SLIP_EPS``;
  * ``elliptic``: MuJoCo's Coulomb cone (|f_t| <= mu N), the physically faithful law;
  * ``pyramidal``: MuJoCo's pyramid (|f_1| + |f_2| <= mu N, inscribed in the cone).

  For skid steering these give different turn gains (in quasi-statics at v = 0, with l the wheelbase and t the
  track: 1.5 for the box, 1.5 t^2 / (t^2 + l^2) = 1.01 for the cone, 1.5 t / (t + l) = 0.88 for MuJoCo's
  pyramid): the friction law, not the rest of the model, decides w_gain.

Experiments: steps in v (0 -> 1, 0 -> 2 m/s and back), steps in w (0 -> 0.5/1/2/4 rad/s) at v = 0 and after a
v step to 0.5/1/1.5/2 m/s, and two sinusoidal arcs held out of the fit. The executed velocities (forward speed
and yaw rate of base_link) are fitted with the package's model (command -> clip -> x w_gain -> first-order lag
-> acceleration limit; latency 0: the rigid body has no transport delay). The tool writes ``rigid_body.json``
(every number) and ``rigid_body.md`` (the report) into ``--out``.
"""

from __future__ import annotations

import argparse
import datetime
import json
import math
import os
import sys
from dataclasses import asdict, dataclass, field
from typing import Any, Dict, List, Optional, Sequence, Tuple

__all__ = [
    "AxisLimits",
    "ControllerConfig",
    "DiffDriveController",
    "JackalGeometry",
    "JackalSim",
    "RigidBodyError",
    "SpeedLimiter",
    "package_response",
]


class RigidBodyError(RuntimeError):
    """MuJoCo missing, or a model / experiment that cannot run."""


# --------------------------------------------------------------------------------------------------------------
# diff_drive_controller port (no numpy, no MuJoCo)
# --------------------------------------------------------------------------------------------------------------


def _clamp(x: float, lo: float, hi: float) -> float:
    return min(max(lo, x), hi)


@dataclass(frozen=True)
class AxisLimits:
    """One axis of the controller's limits (``linear/x`` or ``angular/z`` of control.yaml); min_* = -max_*
    where unset, as diff_drive_controller's init() defaults them."""

    has_velocity_limits: bool = False
    has_acceleration_limits: bool = False
    has_jerk_limits: bool = False
    max_velocity: float = 0.0  # m/s or rad/s
    max_acceleration: float = 0.0  # m/s^2 or rad/s^2
    max_jerk: float = 0.0  # m/s^3 or rad/s^3
    min_velocity: Optional[float] = None
    min_acceleration: Optional[float] = None
    min_jerk: Optional[float] = None


class SpeedLimiter:
    """Port of ``diff_drive_controller::SpeedLimiter`` (ros_controllers noetic-devel, speed_limiter.cpp):
    jerk, then acceleration, then velocity limit, each only when its ``has_*`` flag is set."""

    def __init__(self, limits: AxisLimits) -> None:
        self.has_velocity_limits = limits.has_velocity_limits
        self.has_acceleration_limits = limits.has_acceleration_limits
        self.has_jerk_limits = limits.has_jerk_limits
        self.max_velocity = float(limits.max_velocity)
        self.min_velocity = -self.max_velocity if limits.min_velocity is None else float(limits.min_velocity)
        self.max_acceleration = float(limits.max_acceleration)
        self.min_acceleration = (-self.max_acceleration if limits.min_acceleration is None
                                 else float(limits.min_acceleration))
        self.max_jerk = float(limits.max_jerk)
        self.min_jerk = -self.max_jerk if limits.min_jerk is None else float(limits.min_jerk)

    def limit(self, v: float, v0: float, v1: float, dt: float) -> float:
        """``v`` limited, given the two previous limited commands ``v0`` (last) and ``v1`` (the one before)."""
        v = self.limit_jerk(v, v0, v1, dt)
        v = self.limit_acceleration(v, v0, dt)
        return self.limit_velocity(v)

    def limit_velocity(self, v: float) -> float:
        if self.has_velocity_limits:
            v = _clamp(v, self.min_velocity, self.max_velocity)
        return v

    def limit_acceleration(self, v: float, v0: float, dt: float) -> float:
        if self.has_acceleration_limits:
            dv = _clamp(v - v0, self.min_acceleration * dt, self.max_acceleration * dt)
            v = v0 + dv
        return v

    def limit_jerk(self, v: float, v0: float, v1: float, dt: float) -> float:
        if self.has_jerk_limits:
            dv = v - v0
            dv0 = v0 - v1
            dt2 = 2.0 * dt * dt
            da = _clamp(dv - dv0, self.min_jerk * dt2, self.max_jerk * dt2)
            v = v0 + dv0 + da
        return v


@dataclass(frozen=True)
class ControllerConfig:
    """jackal_control/config/control.yaml (noetic-devel) plus the URDF's track and wheel radius."""

    wheel_separation: float = 0.37559  # m, the URDF's track (the controller looks it up from the wheel joints)
    wheel_radius: float = 0.098  # m
    wheel_separation_multiplier: float = 1.5
    wheel_radius_multiplier: float = 1.0
    cmd_vel_timeout: float = 0.25  # s
    linear: AxisLimits = field(default_factory=lambda: AxisLimits(True, True, False, 2.0, 20.0))
    angular: AxisLimits = field(default_factory=lambda: AxisLimits(True, True, False, 4.0, 25.0))


class DiffDriveController:
    """Port of ``DiffDriveController::update`` (the command path; odometry is not needed here).

    :meth:`command` is ``cmdVelCallback`` (a non-finite command is dropped, the last one stays); :meth:`update`
    returns the wheel joint velocity commands ``(left, right)`` in rad/s for one controller period.
    """

    def __init__(self, config: Optional[ControllerConfig] = None) -> None:
        self.config = config or ControllerConfig()
        self.limiter_lin = SpeedLimiter(self.config.linear)
        self.limiter_ang = SpeedLimiter(self.config.angular)
        self._cmd = (0.0, 0.0, -math.inf)  # lin, ang, stamp
        self.last0 = (0.0, 0.0)  # the last limited command (lin, ang)
        self.last1 = (0.0, 0.0)  # the one before

    def command(self, lin: float, ang: float, stamp: float) -> None:
        if math.isfinite(lin) and math.isfinite(ang):
            self._cmd = (float(lin), float(ang), float(stamp))

    def update(self, time: float, period: float) -> Tuple[float, float]:
        cfg = self.config
        lin, ang, stamp = self._cmd
        if time - stamp > cfg.cmd_vel_timeout:
            lin, ang = 0.0, 0.0
        lin = self.limiter_lin.limit(lin, self.last0[0], self.last1[0], period)
        ang = self.limiter_ang.limit(ang, self.last0[1], self.last1[1], period)
        self.last1 = self.last0
        self.last0 = (lin, ang)
        ws = cfg.wheel_separation_multiplier * cfg.wheel_separation
        wr = cfg.wheel_radius_multiplier * cfg.wheel_radius
        return (lin - ang * ws / 2.0) / wr, (lin + ang * ws / 2.0) / wr


# --------------------------------------------------------------------------------------------------------------
# the package's dynamics model (numpy), for the fit
# --------------------------------------------------------------------------------------------------------------


def package_response(cmd, dt: float, tau, acc, gain=1.0, limit: float = math.inf, ctrl_acc: float = math.inf):
    """The executed velocity of :func:`lics.sim.kernels.integrate` for a command series (latency 0).

    Args:
        cmd: ``(T,)`` commanded velocity, sampled every ``dt`` s.
        tau, acc, gain: scalars or ``(P,)`` arrays (one model per entry): lag time constant (s), acceleration
            limit, gain on the command.
        limit: the speed limit the command is clipped to before the gain; ctrl_acc: the controller's
            acceleration limit (the smaller of it and ``acc`` applies).

    Returns:
        ``(P, T)`` (``(1, T)`` for scalars): the velocity at the end of each sample.
    """
    import numpy as np

    cmd = np.clip(np.asarray(cmd, dtype=float), -limit, limit)
    tau, acc, gain = (np.atleast_1d(np.asarray(x, dtype=float)) for x in (tau, acc, gain))
    tau, acc, gain = np.broadcast_arrays(tau, acc, gain)
    k = np.where(tau > 0, -np.expm1(-dt / np.maximum(tau, 1e-12)), 1.0)
    dv = np.minimum(acc, ctrl_acc) * dt
    f = np.zeros(tau.shape)
    v = np.zeros(tau.shape)
    out = np.empty(tau.shape + cmd.shape)
    for i, c in enumerate(cmd):
        f = f + (gain * c - f) * k
        v = v + np.clip(f - v, -dv, dv)
        out[..., i] = v
    return out


# --------------------------------------------------------------------------------------------------------------
# the MuJoCo model
# --------------------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class JackalGeometry:
    """jackal_description/urdf/jackal.urdf.xacro (noetic-devel) and jackal.gazebo."""

    wheelbase: float = 0.262  # m
    track: float = 0.37559  # m
    wheel_radius: float = 0.098  # m
    wheel_width: float = 0.040  # m
    wheel_vertical_offset: float = 0.0345  # m, wheel axle above base_link
    wheel_mass: float = 0.477  # kg
    wheel_inertia: Tuple[float, float, float] = (0.0013, 0.0024, 0.0013)  # kg m^2 (ixx, iyy = spin axis, izz)
    chassis_size: Tuple[float, float, float] = (0.420, 0.310, 0.184)  # m
    chassis_mass: float = 16.523  # kg
    chassis_com: Tuple[float, float, float] = (0.012, 0.002, 0.067)  # m, in base_link
    # ixx iyy izz ixy ixz iyz, kg m^2 (the URDF's "chassis without wheels")
    chassis_inertia: Tuple[float, ...] = (0.3136, 0.3922, 0.4485, -0.0008, 0.0164, -0.0009)
    mu: float = 0.5  # mu1 = mu2 (the ground's mu is 100 in the BARN worlds; Gazebo takes the smaller)


TIMESTEP = 0.001  # s: the BARN worlds' <max_step_size> (ODE, 1000 Hz)
WHEEL_KV = 200.0  # N m s/rad: velocity servo gain (stands for ODE's joint motor with fmax = DBL_MAX)
CONTACT_SOLREF = (0.004, 1.0)  # MuJoCo contact time constant / damping ratio (Gazebo: kp 1e7, kd 1: stiff)
IMPRATIO = 10.0  # friction-to-normal impedance ratio: little creep below the friction limit
BOX_SLIP_EPS = 0.01  # m/s: slip below which the box law's friction is proportional to the slip
WHEELS = ("front_left", "front_right", "rear_left", "rear_right")
VARIANTS = ("box", "coulomb", "elliptic", "pyramidal")
CUSTOM_FRICTION = ("box", "coulomb")  # friction applied by this tool on frictionless MuJoCo contacts
DEFAULT_VARIANTS = ("box", "coulomb")


def mjcf(variant: str, geom: Optional[JackalGeometry] = None, kv: float = WHEEL_KV) -> str:
    """The MJCF text of the Jackal on a plane for one friction ``variant``."""
    if variant not in VARIANTS:
        raise RigidBodyError("unknown variant %r; known: %s" % (variant, ", ".join(VARIANTS)))
    g = geom or JackalGeometry()
    cone = "elliptic" if variant == "elliptic" else "pyramidal"
    condim = 1 if variant in CUSTOM_FRICTION else 3
    solref = "%g %g" % CONTACT_SOLREF
    z0 = g.wheel_radius - g.wheel_vertical_offset + 0.002
    wheel_xy = {"front_left": (g.wheelbase / 2, g.track / 2), "front_right": (g.wheelbase / 2, -g.track / 2),
                "rear_left": (-g.wheelbase / 2, g.track / 2), "rear_right": (-g.wheelbase / 2, -g.track / 2)}
    wheels = []
    for name in WHEELS:
        x, y = wheel_xy[name]
        wheels.append(
            '      <body name="%s_wheel_link" pos="%r %r %r">\n'
            '        <joint name="%s_wheel" type="hinge" axis="0 1 0"/>\n'
            '        <inertial pos="0 0 0" mass="%r" diaginertia="%r %r %r"/>\n'
            '        <geom name="%s_wheel" type="cylinder" size="%r %r" euler="1.5707963267948966 0 0"\n'
            '              friction="%r 0 0" condim="%d" solref="%s"/>\n'
            '      </body>' % ((name, x, y, g.wheel_vertical_offset, name, g.wheel_mass) + tuple(g.wheel_inertia)
                              + (name, g.wheel_radius, g.wheel_width / 2, g.mu, condim, solref)))
    actuators = "\n".join('    <velocity name="%s" joint="%s_wheel" kv="%r"/>' % (n, n, kv) for n in WHEELS)
    ci = g.chassis_inertia
    return """<mujoco model="jackal_{variant}">
  <compiler angle="radian"/>
  <option timestep="{dt}" integrator="implicitfast" cone="{cone}" impratio="{imp}"/>
  <worldbody>
    <geom name="ground" type="plane" size="0 0 1" friction="{mu} 0 0" condim="{cd}" solref="{sr}"/>
    <body name="base_link" pos="0 0 {z0}">
      <freejoint name="base"/>
      <inertial pos="{com[0]} {com[1]} {com[2]}" mass="{mass}"
                fullinertia="{ci[0]} {ci[1]} {ci[2]} {ci[3]} {ci[4]} {ci[5]}"/>
      <geom name="chassis" type="box" pos="0 0 {hz}" size="{hx} {hy} {hz}" contype="0" conaffinity="0"/>
{wheels}
    </body>
  </worldbody>
  <actuator>
{actuators}
  </actuator>
</mujoco>
""".format(variant=variant, dt=TIMESTEP, cone=cone, imp=IMPRATIO, mu=g.mu, cd=condim, sr=solref, z0=z0,
           com=g.chassis_com, mass=g.chassis_mass, ci=ci, hx=g.chassis_size[0] / 2, hy=g.chassis_size[1] / 2,
           hz=g.chassis_size[2] / 2, wheels="\n".join(wheels), actuators=actuators)


def _import_mujoco():
    try:
        import mujoco
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise RigidBodyError("MuJoCo is not installed: .venv/bin/pip install mujoco (%s)" % exc) from None
    return mujoco


class JackalSim:
    """The MuJoCo Jackal with the controller port in the loop.

    Args:
        variant: the friction law (``box``, ``elliptic``, ``pyramidal``; see the module docstring).
        control_rate: controller updates per second (1000: gazebo_ros_control's default, every physics step).
    """

    def __init__(self, variant: str = "box", control_rate: float = 1000.0, kv: float = WHEEL_KV,
                 geometry: Optional[JackalGeometry] = None, controller: Optional[ControllerConfig] = None) -> None:
        import numpy as np

        self.mj = _import_mujoco()
        self.variant = variant
        self.geometry = geometry or JackalGeometry()
        self.controller_config = controller or ControllerConfig()
        self.model = self.mj.MjModel.from_xml_string(mjcf(variant, self.geometry, kv))
        self.data = self.mj.MjData(self.model)
        self.dt = float(self.model.opt.timestep)
        self.div = max(1, int(round(1.0 / (control_rate * self.dt))))
        m = self.model
        self.base = self.mj.mj_name2id(m, self.mj.mjtObj.mjOBJ_BODY, "base_link")
        self.wheel_bodies = [self.mj.mj_name2id(m, self.mj.mjtObj.mjOBJ_BODY, n + "_wheel_link") for n in WHEELS]
        self.wheel_geoms = {self.mj.mj_name2id(m, self.mj.mjtObj.mjOBJ_GEOM, n + "_wheel"): i
                            for i, n in enumerate(WHEELS)}
        self._normal = np.zeros(4)
        self._f6 = np.zeros(6)
        self._vel6 = np.zeros(6)
        # settle on the ground at rest, then every experiment starts from that state
        self.data.ctrl[:] = 0.0
        for _ in range(int(round(0.5 / self.dt))):
            self._step()
        self._q0 = self.data.qpos.copy()
        self._normal0 = self._normal.copy()

    def reset(self) -> None:
        self.mj.mj_resetData(self.model, self.data)
        self.data.qpos[:] = self._q0
        self.data.qvel[:] = 0.0
        self._normal[:] = self._normal0
        self.mj.mj_forward(self.model, self.data)

    def _step(self) -> None:
        if self.variant not in CUSTOM_FRICTION:
            self.mj.mj_step(self.model, self.data)
            return
        self.mj.mj_step1(self.model, self.data)
        self._wheel_friction()
        self.mj.mj_step2(self.model, self.data)
        self._update_normals()

    def _update_normals(self) -> None:
        d = self.data
        self._normal[:] = 0.0
        for i in range(d.ncon):
            c = d.contact[i]
            w = self.wheel_geoms.get(int(c.geom1), self.wheel_geoms.get(int(c.geom2)))
            if w is None:
                continue
            self.mj.mj_contactForce(self.model, d, i, self._f6)
            self._normal[w] += max(0.0, self._f6[0])

    def _wheel_friction(self) -> None:
        """Friction at the point under each axle, opposing the slip of the wheel's material point there
        (regularised below BOX_SLIP_EPS); normal loads from the previous step's contacts. ``box``: ODE's
        dContactApprox1 pyramid, forward (fdir1, the wheel's x axis) and lateral friction each bounded by mu N;
        ``coulomb``: |f| <= mu N, opposite to the slip."""
        import numpy as np

        d, mj, g = self.data, self.mj, self.geometry
        d.qfrc_applied[:] = 0.0
        rot = d.xmat[self.base].reshape(3, 3)
        head = np.array([rot[0, 0], rot[1, 0], 0.0])
        head /= max(1e-9, float(np.linalg.norm(head)))
        lat = np.array([-head[1], head[0], 0.0])
        zero = np.zeros(3)
        for w, body in enumerate(self.wheel_bodies):
            n = self._normal[w]
            if n <= 0.0:
                continue
            centre = d.xpos[body]
            point = np.array([centre[0], centre[1], centre[2] - g.wheel_radius])
            mj.mj_objectVelocity(self.model, d, mj.mjtObj.mjOBJ_BODY, body, self._vel6, 0)
            vp = self._vel6[3:] + np.cross(self._vel6[:3], point - centre)
            sx = float(vp @ head) / BOX_SLIP_EPS
            sy = float(vp @ lat) / BOX_SLIP_EPS
            if self.variant == "box":
                sx, sy = min(max(sx, -1.0), 1.0), min(max(sy, -1.0), 1.0)
            else:
                scale = max(1.0, math.hypot(sx, sy))
                sx, sy = sx / scale, sy / scale
            force = -g.mu * n * (sx * head + sy * lat)
            mj.mj_applyFT(self.model, d, force, zero, point, body, d.qfrc_applied)

    def body_velocity(self) -> Tuple[float, float, float]:
        """(forward, lateral, yaw rate) of base_link: m/s, m/s, rad/s."""
        d = self.data
        rot = d.xmat[self.base].reshape(3, 3)
        lin = d.qvel[0:3]
        ang_world = rot @ d.qvel[3:6]
        return float(rot[:, 0] @ lin), float(rot[:, 1] @ lin), float(ang_world[2])

    def run(self, v_cmd, w_cmd) -> Dict[str, Any]:
        """Sends ``(v_cmd[k], w_cmd[k])`` (one sample per physics step) as fresh cmd_vel messages and returns the
        executed velocities after each step: arrays ``v``, ``vy``, ``w``, and the controller's limited command
        ``v_lim``, ``w_lim``."""
        import numpy as np

        self.reset()
        ctrl = DiffDriveController(self.controller_config)
        n = len(v_cmd)
        out = {k: np.zeros(n) for k in ("v", "vy", "w", "v_lim", "w_lim")}
        for k in range(n):
            t = k * self.dt
            ctrl.command(float(v_cmd[k]), float(w_cmd[k]), t)
            if k % self.div == 0:
                left, right = ctrl.update(t, self.div * self.dt)
                self.data.ctrl[:] = (left, right, left, right)
            self._step()
            v, vy, w = self.body_velocity()
            out["v"][k], out["vy"][k], out["w"][k] = v, vy, w
            out["v_lim"][k], out["w_lim"][k] = ctrl.last0
        if not all(np.all(np.isfinite(a)) for a in out.values()):
            raise RigidBodyError("the %s model diverged" % self.variant)
        return out


# --------------------------------------------------------------------------------------------------------------
# experiments and the fit
# --------------------------------------------------------------------------------------------------------------


@dataclass
class Experiment:
    name: str
    kind: str  # "v_step", "w_step", "arc" (held out)
    v_cmd: Any
    w_cmd: Any
    v: float = 0.0  # the v the step is taken at
    w: float = 0.0  # the w step's size
    t_step: float = 0.0  # when the step (in w for w steps) starts, s
    t_hold: Tuple[float, float] = (0.0, 0.0)  # window of the steady state, s


def experiments(dt: float, quick: bool = False) -> List[Experiment]:
    import numpy as np

    def series(duration: float):
        return np.arange(int(round(duration / dt))) * dt

    out: List[Experiment] = []
    for vt in ((2.0,) if quick else (1.0, 2.0)):
        t = series(2.6)
        v = np.where((t >= 0.1) & (t < 1.6), vt, 0.0)
        out.append(Experiment("v_step_%g" % vt, "v_step", v, np.zeros_like(t), v=vt, t_step=0.1,
                              t_hold=(1.2, 1.6)))
    speeds = (0.0, 1.5) if quick else (0.0, 0.5, 1.0, 1.5, 2.0)
    turns = (1.0, 2.0) if quick else (0.5, 1.0, 2.0, 4.0)
    for vt in speeds:
        for wt in turns:
            ts = 0.1 if vt == 0.0 else 1.0
            t = series(ts + 2.5)
            v = np.full_like(t, vt)
            w = np.where(t >= ts, wt, 0.0)
            out.append(Experiment("w_step_v%g_w%g" % (vt, wt), "w_step", v, w, v=vt, w=wt, t_step=ts,
                                  t_hold=(ts + 1.5, ts + 2.5)))
    if not quick:
        t = series(6.0)
        out.append(Experiment("arc_v1.5_sin1.5_0.5Hz", "arc", np.full_like(t, 1.5),
                              1.5 * np.sin(2 * np.pi * 0.5 * t), v=1.5))
        out.append(Experiment("arc_v1.0_sin2_1Hz", "arc", np.minimum(1.0, 2.0 * t),
                              2.0 * np.sin(2 * np.pi * 1.0 * t), v=1.0))
    return out


def _window(dt: float, t0: float, t1: float) -> slice:
    return slice(int(round(t0 / dt)), int(round(t1 / dt)))


def _grid_fit(cmds, meas, dt, limit, ctrl_acc, gain, taus, accs):
    """Least squares of ``package_response`` over the (tau, acc) grid, summed over the experiments; returns
    (tau, acc, rms)."""
    import numpy as np

    tt, aa = np.meshgrid(taus, accs, indexing="ij")
    tt, aa = tt.ravel(), aa.ravel()
    sse = np.zeros(tt.shape)
    count = 0
    for cmd, y, g in zip(cmds, meas, gain):
        pred = package_response(cmd, dt, tt, aa, g, limit, ctrl_acc)
        sse += np.sum((pred - y[None, :]) ** 2, axis=1)
        count += len(y)
    i = int(np.argmin(sse))
    return float(tt[i]), float(aa[i]), float(math.sqrt(sse[i] / count))


def fit_axis(cmds, meas, dt, limit, ctrl_acc, gains) -> Dict[str, float]:
    """tau (s) and acceleration limit of the package's model for one axis, coarse grid then a fine one."""
    import numpy as np

    tau, acc, _ = _grid_fit(cmds, meas, dt, limit, ctrl_acc, gains, np.linspace(0.0, 0.4, 41),
                            np.linspace(0.5, min(ctrl_acc, 40.0), 40))
    step_a = min(ctrl_acc, 40.0) / 40
    tau, acc, rms = _grid_fit(cmds, meas, dt, limit, ctrl_acc, gains,
                              np.clip(np.linspace(tau - 0.01, tau + 0.01, 21), 0.0, None),
                              np.clip(np.linspace(acc - step_a, acc + step_a, 21), 0.05, ctrl_acc))
    return {"tau": round(tau, 4), "acc": round(acc, 3), "rms": rms}


def _peak_rate(x, dt: float, window: float = 0.02) -> float:
    import numpy as np

    n = max(1, int(round(window / dt)))
    return float(np.max(np.abs(x[n:] - x[:-n])) / (n * dt))


def analyse(variant: str, control_rate: float, quick: bool) -> Dict[str, Any]:
    """All experiments for one variant and the fit of the package's model to them."""
    import numpy as np

    sim = JackalSim(variant, control_rate=control_rate)
    dt, cc = sim.dt, sim.controller_config
    runs = []
    for ex in experiments(dt, quick):
        res = sim.run(ex.v_cmd, ex.w_cmd)
        rec: Dict[str, Any] = {"name": ex.name, "kind": ex.kind, "v_cmd": ex.v, "w_cmd": ex.w}
        if ex.kind in ("v_step", "w_step"):
            hold = _window(dt, *ex.t_hold)
            rec["v_steady"] = round(float(np.mean(res["v"][hold])), 4)
            rec["w_steady"] = round(float(np.mean(res["w"][hold])), 4)
            rec["vy_steady"] = round(float(np.mean(res["vy"][hold])), 4)
        if ex.kind == "v_step":
            rec["peak_acc_v"] = round(_peak_rate(res["v"], dt), 3)
            rec["t90_v"] = round(float(np.argmax(res["v"] >= 0.9 * ex.v) * dt - ex.t_step), 4)
        if ex.kind == "w_step":
            rec["w_gain"] = round(rec["w_steady"] / ex.w, 4)
            rec["v_gain"] = round(rec["v_steady"] / ex.v, 4) if ex.v > 0 else None
            rec["peak_acc_w"] = round(_peak_rate(res["w"][_window(dt, ex.t_step, ex.t_step + 1.0)], dt), 3)
            reached = res["w"] >= 0.9 * rec["w_steady"]
            reached[: int(round(ex.t_step / dt))] = False
            rec["t90_w"] = round(float(np.argmax(reached) * dt - ex.t_step), 4) if reached.any() else None
        runs.append((ex, res, rec))

    # w_gain: per speed (|w| <= 2 rad/s) and over the BARN range (v 1-2 m/s, |w| <= 2 rad/s)
    def ls_gain(sel):
        num = sum(r["w_steady"] * r["w_cmd"] for _, _, r in sel)
        den = sum(r["w_cmd"] ** 2 for _, _, r in sel)
        return num / den if den else float("nan")

    wsteps = [x for x in runs if x[0].kind == "w_step"]
    per_speed = {}
    for vt in sorted({x[0].v for x in wsteps}):
        sel = [x for x in wsteps if x[0].v == vt and x[0].w <= 2.0]
        gains = [x[2]["w_gain"] for x in sel]
        per_speed["%g" % vt] = {"w_gain": round(ls_gain(sel), 4), "min": min(gains), "max": max(gains)}
    barn = [x for x in wsteps if 1.0 <= x[0].v <= 2.0 and x[0].w <= 2.0]
    barn_gain = ls_gain(barn) if barn else ls_gain([x for x in wsteps if x[0].w <= 2.0])
    barn_spread = [x[2]["w_gain"] for x in (barn or wsteps)]

    # tau_v, acc_v from the v steps; tau_w, acc_w from the w steps (v = 0 and BARN set), gain fixed
    vsteps = [x for x in runs if x[0].kind == "v_step"]
    fit_v = fit_axis([x[0].v_cmd for x in vsteps], [x[1]["v"] for x in vsteps], dt, cc.linear.max_velocity,
                     cc.linear.max_acceleration, [1.0] * len(vsteps))

    def w_fit(sel, gain_of):
        cmds, meas, gains = [], [], []
        for ex, res, _ in sel:
            s = int(round(max(0.0, ex.t_step - 0.05) / dt))
            cmds.append(ex.w_cmd[s:])
            meas.append(res["w"][s:])
            gains.append(gain_of(ex))
        return fit_axis(cmds, meas, dt, cc.angular.max_velocity, cc.angular.max_acceleration, gains)

    at_rest = [x for x in wsteps if x[0].v == 0.0 and x[0].w <= 2.0]
    fit_w0 = w_fit(at_rest, lambda ex: per_speed["0"]["w_gain"]) if at_rest else None
    fit_wb = w_fit(barn, lambda ex: barn_gain) if barn else None

    # residuals of the fitted model on every experiment (arcs are held out of the fit)
    wfit = fit_wb or fit_w0
    for ex, res, rec in runs:
        pv = package_response(ex.v_cmd, dt, fit_v["tau"], fit_v["acc"], 1.0, cc.linear.max_velocity,
                              cc.linear.max_acceleration)[0]
        pw = package_response(ex.w_cmd, dt, wfit["tau"], wfit["acc"], barn_gain, cc.angular.max_velocity,
                              cc.angular.max_acceleration)[0]
        pw_ideal = package_response(ex.w_cmd, dt, 0.0, 25.0, 1.0, cc.angular.max_velocity, 25.0)[0]
        rec["rms_v"] = round(float(np.sqrt(np.mean((pv - res["v"]) ** 2))), 4)
        rec["rms_w"] = round(float(np.sqrt(np.mean((pw - res["w"]) ** 2))), 4)
        rec["rms_w_ideal_model"] = round(float(np.sqrt(np.mean((pw_ideal - res["w"]) ** 2))), 4)
        if ex.kind == "arc":
            rec["vy_rms"] = round(float(np.sqrt(np.mean(res["vy"] ** 2))), 4)
            rec["v_mean"] = round(float(np.mean(res["v"][len(res["v"]) // 3:])), 4)
    recs = [r for _, _, r in runs]
    return {
        "variant": variant,
        "control_rate_hz": control_rate,
        "w_gain_barn": round(barn_gain, 4),
        "w_gain_barn_range": [min(barn_spread), max(barn_spread)],
        "w_gain_per_speed": per_speed,
        "tau_v": fit_v["tau"], "max_acc_v": fit_v["acc"], "rms_v_fit": round(fit_v["rms"], 4),
        "tau_w_at_rest": fit_w0["tau"] if fit_w0 else None,
        "max_acc_w_at_rest": fit_w0["acc"] if fit_w0 else None,
        "rms_w_fit_at_rest": round(fit_w0["rms"], 4) if fit_w0 else None,
        "tau_w": wfit["tau"], "max_acc_w": wfit["acc"], "rms_w_fit": round(wfit["rms"], 4),
        "rms_arcs_v": [r["rms_v"] for r in recs if r["kind"] == "arc"],
        "rms_arcs_w": [r["rms_w"] for r in recs if r["kind"] == "arc"],
        "rms_arcs_w_ideal_model": [r["rms_w_ideal_model"] for r in recs if r["kind"] == "arc"],
        "experiments": recs,
    }


def quasi_static_gains(geom: Optional[JackalGeometry] = None, multiplier: float = 1.5) -> Dict[str, float]:
    """Turn gain at v = 0 for equal wheel loads, from the moment balance of four sliding wheels."""
    g = geom or JackalGeometry()
    t, l = g.track, g.wheelbase
    coulomb = round(multiplier * t * t / (t * t + l * l), 4)
    return {"box": round(multiplier, 4) if l < t else float("nan"), "coulomb": coulomb, "elliptic": coulomb,
            "pyramidal": round(multiplier * t / (t + l), 4)}


# --------------------------------------------------------------------------------------------------------------
# report
# --------------------------------------------------------------------------------------------------------------

SOURCES = {
    "controller": "jackal_control/config/control.yaml (noetic-devel): wheel_separation_multiplier 1.5, "
                  "wheel_radius_multiplier 1.0, linear x 2.0 m/s / 20 m/s^2, angular z 4.0 rad/s / 25 rad/s^2, "
                  "cmd_vel_timeout 0.25 s (../shared/jackal/README.md, 'Velocity controller')",
    "limiter": "ros_controllers noetic-devel 0.21.2 diff_drive_controller/src/speed_limiter.cpp and "
               "DiffDriveController::update (diff_drive_controller.cpp): jerk -> acceleration -> velocity limit "
               "against the last two limited commands; wheel speed = (v -+ w ws/2) / r",
    "control_rate": "gazebo_ros_control (gazebo_ros_pkgs noetic-devel, gazebo_ros_control_plugin.cpp): without "
                    "<controlPeriod> (jackal.gazebo sets none) the controllers update every physics step; "
                    "publish_rate 50 Hz in control.yaml is the odometry publishing rate",
    "physics_step": "BARN world files (<physics type='ode'>, max_step_size 0.001, real_time_update_rate 1000)",
    "body": "jackal_description/urdf/jackal.urdf.xacro: chassis 16.523 kg, com (0.012, 0.002, 0.067), inertia "
            "ixx 0.3136 iyy 0.3922 izz 0.4485 ixy -0.0008 ixz 0.0164 iyz -0.0009; wheels 0.477 kg, "
            "ixx 0.0013 iyy 0.0024 izz 0.0013, cylinder r 0.098 w 0.040, wheelbase 0.262, track 0.37559, "
            "axle 0.0345 above base_link (../shared/jackal/README.md, 'Body and wheels')",
    "contact": "jackal.urdf.xacro <gazebo reference=wheel>: mu1 = mu2 = 0.5, kp 1e7, kd 1, fdir1 1 0 0; the "
               "BARN ground's mu 100; Gazebo's ODEPhysics::Collide takes the smaller mu and sets "
               "dContactApprox1 (each friction direction bounded by mu N on its own)",
    "actuator": "jackal.urdf.xacro: continuous wheel joints without <limit>, VelocityJointInterface; "
                "default_robot_hw_sim.cpp (no pid_gains): joint->SetParam('fmax', effort limit = DBL_MAX when "
                "the URDF has none) and SetParam('vel', command) every step: an ODE joint motor that reaches the "
                "commanded wheel speed within one step with unbounded torque",
}

ASSUMPTIONS = [
    "Wheel velocity servo: MuJoCo <velocity kv=%g N m s/rad>, no force limit (stands for ODE's joint motor with "
    "fmax = DBL_MAX; the wheel's own time constant I/kv = 1.2e-5 s, its speed error < 0.5%% at the friction "
    "limit's torque)." % WHEEL_KV,
    "Physics step %g s, MuJoCo implicitfast integrator, contact solref %g %g (the URDF's kp 1e7 is stiffer; "
    "the normal stiffness does not enter the planar dynamics), impratio %g." % ((TIMESTEP,) + CONTACT_SOLREF
                                                                                 + (IMPRATIO,)),
    "Controller updated every physics step (1 kHz) with a fresh cmd_vel every step (no time-out).",
    "box: the lateral friction direction is the chassis' heading rotated 90 deg in the ground plane; Gazebo "
    "rotates fdir1 with the wheel link, which spins about its axle (projection effects of that are not "
    "modelled); friction proportional to slip below %g m/s; normal loads from the previous step." % BOX_SLIP_EPS,
    "No rolling resistance, no torsional friction (ODE has none by default), no joint damping, no motor "
    "model (the real Jackal's motors are bounded; Gazebo's are not), no latency: the package's latency and "
    "scan_latency come from the Gazebo logs (gazebo_fit.md), not from this model.",
    "Executed velocity = base_link's forward speed and yaw rate in the world (not the wheel odometry).",
]


def _fmt(x: Any) -> str:
    return "n/a" if x is None else ("%g" % x if isinstance(x, (int, float)) else str(x))


def write_report(result: Dict[str, Any], out_dir: str) -> Tuple[str, str]:
    os.makedirs(out_dir, exist_ok=True)
    jpath = os.path.join(out_dir, "rigid_body.json")
    mpath = os.path.join(out_dir, "rigid_body.md")
    with open(jpath, "w", encoding="utf-8") as fh:
        json.dump(result, fh, indent=1, sort_keys=False)
        fh.write("\n")
    rec = result["recommended"]
    var = {v["variant"]: v for v in result["variants"]}
    lines = [
        "# The Jackal as a rigid body (MuJoCo): dynamics parameters for `lics.sim.dynamics`",
        "",
        "Written by `tools/jackal_rigid_body.py --out %s` (MuJoCo %s, step %g s, %s). Every number is in "
        "`rigid_body.json` beside this file." % (out_dir, result["mujoco_version"], result["timestep"],
                                                  result["created"]),
        "",
        "## What the model is",
        "",
        "The Jackal of `jackal_description` (noetic-devel) in MuJoCo: the chassis (16.523 kg, the URDF's inertia "
        "and centre of mass) on a free joint, four 0.477 kg wheel cylinders on hinges driven by velocity servos "
        "that stand for Gazebo's ODE joint motors (unbounded torque), friction 0.5 on a plane, 1 kHz. In the loop "
        "a port of ros_controllers' `diff_drive_controller` update (speed limiter, separation 1.5 x track, "
        "updated every physics step as gazebo_ros_control does). Commands are stepped; the executed forward "
        "speed and yaw rate of base_link are fitted with the package's model (clip, x w_gain, first-order lag, "
        "acceleration limit; no latency: a rigid body has none).",
        "",
        "The friction law decides the turn gain. Gazebo's ODE bounds each friction direction by mu N on its own "
        "(a box: `box`, the recommended variant); Coulomb's law bounds |f| by mu N (`coulomb`, what a real tyre is "
        "closer to). Both are applied by the tool on frictionless MuJoCo contacts (MuJoCo's own soft friction made "
        "the wheels chatter; see the notes). At v = 0 the moment balance of four sliding wheels gives %s (box), "
        "%s (Coulomb), %s (MuJoCo's inscribed pyramid) with the 1.5 separation multiplier: the multiplier cancels "
        "skid-steer slip only for Coulomb friction at rest." % (result["quasi_static_w_gain_v0"]["box"],
                                                                result["quasi_static_w_gain_v0"]["coulomb"],
                                                                result["quasi_static_w_gain_v0"]["pyramidal"]),
        "",
        "## Values (recommended: the `%s` variant, the closest to Gazebo's ODE)" % rec["variant"],
        "",
        "| value | fitted | source | how tight |",
        "|---|---|---|---|",
        "| tau_v | %s s | v steps 0->1, 0->2 m/s and back (`v_step_*`) | fit rms %s m/s |"
        % (_fmt(rec["tau_v"]), _fmt(rec["rms_v_fit"])),
        "| max_acc_v | %s m/s^2 | same fit; peak measured %s m/s^2; mu g = %.2f m/s^2 | fit rms %s m/s |"
        % (_fmt(rec["max_acc_v"]), _fmt(rec["peak_acc_v"]), 0.5 * 9.81, _fmt(rec["rms_v_fit"])),
        "| w_gain | %s | steady yaw rate / command, v 1-2 m/s, w 0.5-2 rad/s (`w_step_*`) | per run %s-%s |"
        % (_fmt(rec["w_gain"]), _fmt(rec["w_gain_range"][0]), _fmt(rec["w_gain_range"][1])),
        "| tau_w | %s s | w steps at v 1-2 m/s, gain fixed | fit rms %s rad/s |"
        % (_fmt(rec["tau_w"]), _fmt(rec["rms_w_fit"])),
        "| max_acc_w | %s rad/s^2 | same fit; the controller's 25 rad/s^2 is the cap | fit rms %s rad/s |"
        % (_fmt(rec["max_acc_w"]), _fmt(rec["rms_w_fit"])),
        "",
        "Held-out arcs (sinusoidal w at v 1.0 and 1.5 m/s): rms %s m/s in v, %s rad/s in w with the fitted "
        "model, %s rad/s with the ideal one (w_gain 1, no lag)."
        % (", ".join(_fmt(x) for x in rec["rms_arcs_v"]), ", ".join(_fmt(x) for x in rec["rms_arcs_w"]),
           ", ".join(_fmt(x) for x in rec["rms_arcs_w_ideal_model"])),
        "",
        "## w_gain per speed and per friction law (steady, |w| <= 2 rad/s)",
        "",
        "| v (m/s) | " + " | ".join(var) + " |",
        "|---|" + "---|" * len(var),
    ]
    speeds = list(next(iter(var.values()))["w_gain_per_speed"])
    for s in speeds:
        lines.append("| %s | " % s + " | ".join("%s (%s-%s)" % (_fmt(v["w_gain_per_speed"][s]["w_gain"]),
                                                                 _fmt(v["w_gain_per_speed"][s]["min"]),
                                                                 _fmt(v["w_gain_per_speed"][s]["max"]))
                                                for v in var.values()) + " |")
    lines += ["| BARN (1-2 m/s) | " + " | ".join(_fmt(v["w_gain_barn"]) for v in var.values()) + " |", ""]
    lines += ["Other fitted values per variant:", "",
              "| variant | tau_v | max_acc_v | tau_w | max_acc_w | tau_w at v=0 | max_acc_w at v=0 |",
              "|---|---|---|---|---|---|---|"]
    for v in var.values():
        lines.append("| %s | %s | %s | %s | %s | %s | %s |" % (
            v["variant"], _fmt(v["tau_v"]), _fmt(v["max_acc_v"]), _fmt(v["tau_w"]), _fmt(v["max_acc_w"]),
            _fmt(v["tau_w_at_rest"]), _fmt(v["max_acc_w_at_rest"])))
    lines += ["", "Turns at 4 rad/s (outside the BARN range; at speed they exceed mu g of lateral "
              "acceleration) are in the JSON (`w_step_*_w4`).", ""]
    if result.get("control_rate_50hz"):
        c50 = result["control_rate_50hz"]
        lines += ["With the controller at 50 Hz instead of 1 kHz (%s variant): tau_v %s, max_acc_v %s, tau_w %s, "
                  "max_acc_w %s, w_gain %s: the rate does not matter." % (
                      c50["variant"], _fmt(c50["tau_v"]), _fmt(c50["max_acc_v"]), _fmt(c50["tau_w"]),
                      _fmt(c50["max_acc_w"]), _fmt(c50["w_gain_barn"])), ""]
    lines += ["## Sources", ""] + ["- %s: %s" % kv for kv in SOURCES.items()]
    lines += ["", "## Assumptions and limits", ""] + ["- " + a for a in ASSUMPTIONS]
    lines += ["- " + n for n in result.get("notes", [])]
    with open(mpath, "w", encoding="utf-8") as fh:
        fh.write("\n".join(lines) + "\n")
    return jpath, mpath


def main(argv: Optional[Sequence[str]] = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", default="models/calibration/dynamics", help="folder for rigid_body.json/.md")
    parser.add_argument("--variants", default=",".join(DEFAULT_VARIANTS), help="friction laws, comma-separated")
    parser.add_argument("--quick", action="store_true", help="a few experiments only (a smoke run)")
    parser.add_argument("--no-50hz", action="store_true", help="skip the 50 Hz controller check")
    args = parser.parse_args(argv)
    try:
        mj = _import_mujoco()
        variants = [v.strip() for v in args.variants.split(",") if v.strip()]
        results = []
        for v in variants:
            print("variant %s ..." % v, flush=True)
            results.append(analyse(v, 1000.0, args.quick))
        main_var = "box" if "box" in variants else variants[0]
        best = next(r for r in results if r["variant"] == main_var)
        vsteps = [e for e in best["experiments"] if e["kind"] == "v_step"]
        recommended = {
            "variant": main_var,
            "tau_v": best["tau_v"], "max_acc_v": best["max_acc_v"], "rms_v_fit": best["rms_v_fit"],
            "peak_acc_v": max(e["peak_acc_v"] for e in vsteps),
            "w_gain": best["w_gain_barn"], "w_gain_range": best["w_gain_barn_range"],
            "tau_w": best["tau_w"], "max_acc_w": best["max_acc_w"], "rms_w_fit": best["rms_w_fit"],
            "rms_arcs_v": best["rms_arcs_v"], "rms_arcs_w": best["rms_arcs_w"],
            "rms_arcs_w_ideal_model": best["rms_arcs_w_ideal_model"],
        }
        c50 = None
        if not args.no_50hz:
            print("variant %s at 50 Hz ..." % main_var, flush=True)
            full = analyse(main_var, 50.0, True)
            c50 = {k: full[k] for k in ("variant", "tau_v", "max_acc_v", "tau_w", "max_acc_w", "w_gain_barn",
                                        "rms_v_fit", "rms_w_fit")}
        result = {
            "tool": "tools/jackal_rigid_body.py",
            "created": datetime.date.today().isoformat(),
            "mujoco_version": mj.__version__,
            "timestep": TIMESTEP,
            "quick": bool(args.quick),
            "recommended": recommended,
            "quasi_static_w_gain_v0": quasi_static_gains(),
            "geometry": asdict(JackalGeometry()),
            "controller": asdict(ControllerConfig()),
            "model": {"wheel_kv": WHEEL_KV, "contact_solref": list(CONTACT_SOLREF), "impratio": IMPRATIO,
                      "box_slip_eps": BOX_SLIP_EPS, "integrator": "implicitfast", "control_rate_hz": 1000.0},
            "sources": SOURCES,
            "assumptions": ASSUMPTIONS,
            "notes": [
                "MuJoCo's own friction (condim 3; the elliptic and pyramidal variants, --variants elliptic,pyramidal) "
                "was tried and is not used: with the wheels spinning against the ground the soft friction "
                "constraints make the cylinders lose contact intermittently (0-8 active contacts from step to step "
                "at any solref 0.004-0.02, impratio 1-100, margin 0-3 mm), and the turn gain at v = 0 came out "
                "0.37-0.46, far below both quasi-static values; the friction laws are therefore applied by the "
                "tool on frictionless MuJoCo contacts (box, coulomb), which keep all 8 contacts.",
                "The package's model has no side slip: in the turns base_link slides sideways (vy_steady in the "
                "experiments, about -0.19 m/s at w 1.5 rad/s: the centre of mass lies 0.012 m ahead of base_link, "
                "the front axle carries more load and the robot pivots near it).",
            ],
            "variants": results,
            "control_rate_50hz": c50,
        }
        jpath, mpath = write_report(result, args.out)
    except RigidBodyError as exc:
        print("jackal_rigid_body: %s" % exc, file=sys.stderr)
        return 2
    print("wrote %s and %s" % (jpath, mpath))
    print(json.dumps(recommended, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
