"""The robot's dynamics: how late and how faithfully the robot does what it is told.

A command sent to a real Jackal (or to the one Gazebo simulates) is not executed at once and exactly:

- ``latency`` (s): a command takes effect this long after it is issued (compute, transport, the base
  controller's cycle). The simulator resolves the switch at the exact time inside a step, so the executed
  command changes in the middle of a physics sub-step sequence, not at the next control step.
- ``tau_v``, ``tau_w`` (s): the executed velocities follow the effective command through a first-order lag
  with these time constants (the wheels' velocity loops, the body's inertia), before the acceleration limits.
- ``max_acc_v``, ``max_acc_w`` (m/s², rad/s²): the accelerations the wheels and the ground allow. The base
  controller's own limits (``SimConfig.max_acc_v`` / ``max_acc_w``, 20 / 25) still apply; the smaller wins.
- ``w_gain``: executed / commanded turn rate (skid-steer slip; the Jackal's controller turns for a track 1.5x
  the real one to make up for it).
- ``scan_latency`` (s): the age of the scan a policy receives (the laser's period, the driver, transport):
  the scan is cast from where the robot was that long ago and stamped then.

A :class:`Dynamics` is one set of these values under a name. :data:`PROFILES` holds the named ones:

- ``ideal``: all off. The robot of the package's releases up to 2026-12-21 (every command executed at once and
  exactly, 20 m/s² and 25 rad/s²); it reproduces their result lines bit for bit.
- ``gazebo``: the Jackal as the BARN harness's Gazebo simulates it, fitted to the authors' Gazebo logs where they
  constrain a value and taken from the Jackal's configuration where they do not
  (``models/calibration/dynamics/gazebo_fit.json`` and ``.md`` say which is which and where each value comes from).
- ``stress``: ``gazebo`` with its latencies and time constants doubled.

:func:`resolve_dynamics` turns a profile name plus ``KEY=VALUE`` overrides (the ``--dynamics`` and
``--dynamics-opt`` options) into a :class:`Dynamics`; an override renames it (``gazebo+latency=0.1``), so a
result never claims a profile it did not run under.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields, replace
from typing import Any, Dict, Iterable, Mapping, Optional, Union

__all__ = [
    "DEFAULT_DYNAMICS",
    "DYNAMICS_KEYS",
    "Dynamics",
    "DynamicsError",
    "PROFILES",
    "SOURCES",
    "dynamics_label",
    "parse_dynamics_opts",
    "profile_names",
    "resolve_dynamics",
]

DEFAULT_DYNAMICS = "gazebo"


class DynamicsError(ValueError):
    """An unknown profile, an unknown key or a value out of its range."""


@dataclass(frozen=True)
class Dynamics:
    """One dynamics configuration of the simulated robot (see the module docstring for each value)."""

    name: str = "ideal"
    latency: float = 0.0
    tau_v: float = 0.0
    tau_w: float = 0.0
    w_gain: float = 1.0
    scan_latency: float = 0.0
    max_acc_v: float = 20.0
    max_acc_w: float = 25.0

    def check(self) -> Dynamics:
        """Raises :class:`DynamicsError` naming the first value out of range; returns ``self``."""
        for key, lo, hi in (("latency", 0.0, 1.0), ("tau_v", 0.0, 2.0), ("tau_w", 0.0, 2.0),
                            ("w_gain", 0.1, 3.0), ("scan_latency", 0.0, 1.0), ("max_acc_v", 0.1, 100.0),
                            ("max_acc_w", 0.1, 200.0)):
            val = getattr(self, key)
            if not (isinstance(val, (int, float)) and math.isfinite(val) and lo <= val <= hi):
                raise DynamicsError("dynamics %s=%r must be a number in [%g, %g]" % (key, val, lo, hi))
        return self

    @property
    def is_ideal(self) -> bool:
        """No latency, no lag, no slip, no scan age (the acceleration limits may still differ)."""
        return self.latency == 0 and self.tau_v == 0 and self.tau_w == 0 and self.w_gain == 1 and \
            self.scan_latency == 0

    def params(self) -> Dict[str, float]:
        """The values without the name."""
        d = asdict(self)
        d.pop("name")
        return d

    def to_dict(self) -> Dict[str, Any]:
        """``{"name": ..., every value}``: what a trial record and results.json carry."""
        return asdict(self)

    @property
    def total_delay(self) -> float:
        """Scan age + command latency: how long before a command acts on the world it was computed for, s."""
        return self.latency + self.scan_latency


DYNAMICS_KEYS = tuple(f.name for f in fields(Dynamics) if f.name != "name")

# gazebo: see models/calibration/dynamics/gazebo_fit.md for the fit and SOURCES for every value.
_GAZEBO = Dynamics(name="gazebo", latency=0.03, tau_v=0.03, tau_w=0.045, w_gain=1.5, scan_latency=0.02,
                   max_acc_v=4.9, max_acc_w=11.3)

PROFILES: Dict[str, Dynamics] = {
    "ideal": Dynamics(name="ideal"),
    "gazebo": _GAZEBO,
    "stress": replace(_GAZEBO, name="stress", latency=2 * _GAZEBO.latency, tau_v=2 * _GAZEBO.tau_v,
                      tau_w=2 * _GAZEBO.tau_w, scan_latency=2 * _GAZEBO.scan_latency),
}

# Where each value of ``gazebo`` comes from (models/calibration/dynamics/gazebo_fit.md has the numbers).
SOURCES: Dict[str, str] = {
    "latency": "0.03 s, not constrained by the Gazebo logs (the released weights' log, A* 1.5 m/s: every value "
               "of 0 / 0.05 / 0.1 s within 10 % of the best fit, lics calibrate --fit; gazebo_fit.md): the "
               "node's compute and ROS transport plus, on average, half of the 20 Hz control period between "
               "a scan's arrival and the command it causes; the wheels obey the next controller update "
               "(gazebo_ros_control updates diff_drive_controller every 1 ms physics step)",
    "tau_v": "0.03 s: the MuJoCo rigid-body Jackal (tools/jackal_rigid_body.py; rigid_body.md), steps in v, "
             "fit rms 0.004 m/s; the logs do not constrain it (0 / 0.1 / 0.2 s within 10 %)",
    "tau_w": "0.045 s: the rigid body, steps in w at 1-2 m/s, fit rms 0.058 rad/s",
    "w_gain": "1.5: the rigid body with ODE's box friction law (Gazebo's), steady turn rate / command over "
              "1-2 m/s and 0.5-2 rad/s (1.43-1.58 by run; Coulomb's law 1.43): the controller turns for a track "
              "1.5x the real one (control.yaml wheel_separation_multiplier) and a box-law contact hardly slips; "
              "the logs do not constrain it (1.0 / 1.25 / 1.5 within 10 %)",
    "scan_latency": "0.02 s: the BARN laser runs at 50 Hz (a scan is 0-20 ms old when a 20 Hz control step "
                    "reads it) plus the driver and transport",
    "max_acc_v": "4.9 m/s^2 = mu g with the Jackal's wheel-ground friction mu = 0.5 (jackal.gazebo); the rigid "
                 "body's fit gives the same: the contact, not the controller's 20 m/s^2, bounds it",
    "max_acc_w": "11.3 rad/s^2: the rigid body's fit at 1-2 m/s (9.4 at rest), below the controller's 25",
}


def profile_names() -> list:
    return sorted(PROFILES)


def _number(key: str, text: Any) -> float:
    try:
        val = float(text)
    except (TypeError, ValueError):
        raise DynamicsError("dynamics %s=%r is not a number" % (key, text)) from None
    return val


def parse_dynamics_opts(items: Optional[Iterable[str]]) -> Dict[str, float]:
    """``["latency=0.1", "tau_v=0.2"]`` -> ``{"latency": 0.1, "tau_v": 0.2}`` (keys checked)."""
    out: Dict[str, float] = {}
    for item in items or ():
        key, sep, val = str(item).partition("=")
        key = key.strip()
        if not sep:
            raise DynamicsError("--dynamics-opt %r must be KEY=VALUE (keys: %s)" % (item, ", ".join(DYNAMICS_KEYS)))
        if key not in DYNAMICS_KEYS:
            raise DynamicsError("unknown dynamics key %r; known: %s" % (key, ", ".join(DYNAMICS_KEYS)))
        out[key] = _number(key, val.strip())
    return out


def dynamics_label(base: str, overrides: Mapping[str, float]) -> str:
    """``gazebo`` or ``gazebo+latency=0.1,tau_v=0.25`` (keys in their fixed order)."""
    if not overrides:
        return base
    parts = ["%s=%g" % (k, float(overrides[k])) for k in DYNAMICS_KEYS if k in overrides]
    return "%s+%s" % (base, ",".join(parts))


def resolve_dynamics(spec: Union[None, str, Dynamics, Mapping[str, Any]] = None,
                     overrides: Union[None, Mapping[str, float], Iterable[str]] = None) -> Dynamics:
    """A checked :class:`Dynamics` from a profile name (default ``gazebo``), a :class:`Dynamics`, or a dict of
    its fields (as results.json stores it), with ``overrides`` (a dict, or ``KEY=VALUE`` strings) on top.

    Raises:
        DynamicsError: an unknown profile or key, or a value out of range.
    """
    if spec is None:
        spec = DEFAULT_DYNAMICS
    if isinstance(spec, Dynamics):
        base = spec
    elif isinstance(spec, str):
        if spec not in PROFILES:
            raise DynamicsError("unknown dynamics profile %r; known: %s" % (spec, ", ".join(profile_names())))
        base = PROFILES[spec]
    elif isinstance(spec, Mapping):
        unknown = sorted(set(spec) - set(DYNAMICS_KEYS) - {"name"})
        if unknown:
            raise DynamicsError("unknown dynamics key(s) %s; known: %s"
                                % (", ".join(unknown), ", ".join(DYNAMICS_KEYS)))
        base = Dynamics(name=str(spec.get("name", "custom")),
                        **{k: _number(k, v) for k, v in spec.items() if k != "name"})
    else:
        raise DynamicsError("dynamics %r must be a profile name, a Dynamics or a dict" % (spec,))
    if overrides is not None and not isinstance(overrides, Mapping):
        overrides = parse_dynamics_opts(overrides)
    ov = {k: _number(k, v) for k, v in (overrides or {}).items()}
    unknown = sorted(set(ov) - set(DYNAMICS_KEYS))
    if unknown:
        raise DynamicsError("unknown dynamics key(s) %s; known: %s" % (", ".join(unknown), ", ".join(DYNAMICS_KEYS)))
    changed = {k: v for k, v in ov.items() if getattr(base, k) != v}
    out = replace(base, name=dynamics_label(base.name, changed), **ov) if ov else base
    return out.check()
