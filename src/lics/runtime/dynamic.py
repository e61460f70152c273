"""``lics_dyn``: the shipped LiCS chain, and the space-time planner when a moving obstacle threatens the robot.

One :class:`~lics.runtime.tracker.ObstacleTracker` takes in every scan. A moving track is a *threat* when it is
within ``threat_range`` of the robot and, over the next ``threat_horizon`` s, its predicted circle (constant
velocity) comes within ``threat_clear`` of the robot's footprint circle on either of two hypotheses: the robot
standing where it is, or driving on at its measured velocity. While a threat lasts, and for ``hold`` s after the
last one, :class:`~lics.experts.spacetime.SpaceTimePlanner` (sharing the tracker) drives; otherwise the shipped
``lics`` chain does. The ``lics`` chain runs every step either way, so its memories (guide, stall recovery,
blind-side memory, the motion layer's measurements) stay current, and with no threat its command is passed on
unchanged: in a static world ``lics_dyn`` drives exactly as ``lics``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Any, Dict, Optional

from lics.experts.spacetime import SpaceTimePlanner, make_spacetime
from lics.runtime.tracker import ObstacleTracker, TrackerConfig
from lics.types import Action, Observation

__all__ = ["DynamicSwitch", "SwitchConfig", "SwitchError", "make_lics_dyn"]


class SwitchError(ValueError):
    """Invalid switch configuration or options."""


@dataclass(frozen=True)
class SwitchConfig:
    """When :class:`DynamicSwitch` hands over to the space-time planner.

    Attributes:
        threat_range: moving tracks farther than this are no threat, m.
        threat_horizon: how far ahead the tracks and the robot are predicted, s.
        threat_clear: a track is a threat when its circle comes this close to the robot's circle, m.
        robot_radius: the robot's circle (the footprint's half diagonal), m.
        hold: the space-time planner keeps driving this long after the last threat, s.
        dt: prediction step, s.
    """

    threat_range: float = 5.0
    threat_horizon: float = 2.5
    threat_clear: float = 1.0
    robot_radius: float = 0.34
    hold: float = 1.0
    dt: float = 0.1

    def check(self) -> SwitchConfig:
        """Raises :class:`SwitchError` naming the first value out of range; returns ``self``."""
        for name in ("threat_range", "threat_horizon", "dt"):
            if not getattr(self, name) > 0:
                raise SwitchError("%s=%r must be positive" % (name, getattr(self, name)))
        for name in ("threat_clear", "robot_radius", "hold"):
            if getattr(self, name) < 0:
                raise SwitchError("%s=%r must be >= 0" % (name, getattr(self, name)))
        return self


class DynamicSwitch:
    """The ``lics_dyn`` :class:`~lics.policies.Policy`; see the module docstring.

    Attributes:
        debug: ``mode`` (``lics`` or ``st``), ``threats`` (tracks that threaten now), and the space-time
            planner's own ``debug`` while it drives.
        switches: how many steps of the current trial the space-time planner drove.
    """

    def __init__(self, lics: Any, spacetime: SpaceTimePlanner, tracker: ObstacleTracker,
                 config: Optional[SwitchConfig] = None, name: str = "lics_dyn") -> None:
        self.lics = lics
        self.spacetime = spacetime
        self.tracker = tracker
        self.config = (config or SwitchConfig()).check()
        self.name = name
        self._until = -math.inf
        self.switches = 0
        self.debug: Dict[str, Any] = {}

    @property
    def guide_plan(self) -> Any:
        """The LiCS chain's guide path (odom, ``(n, 2)``) while it has one, else ``None`` (for recorders)."""
        return getattr(self.lics, "guide_plan", None)

    def reset(self) -> None:
        self.lics.reset()
        self.spacetime.reset()
        self.tracker.reset()
        self._until = -math.inf
        self.switches = 0
        self.debug = {}

    def threats(self, obs: Observation) -> int:
        """How many moving tracks threaten the robot now (see the module docstring)."""
        cfg = self.config
        pose = obs.pose
        v = float(obs.velocity.v) if math.isfinite(obs.velocity.v) else 0.0
        c, s = math.cos(pose.yaw), math.sin(pose.yaw)
        steps = int(math.ceil(cfg.threat_horizon / cfg.dt))
        age = max(0.0, float(obs.stamp) - float(self.tracker.stamp)) if math.isfinite(self.tracker.stamp) else 0.0
        count = 0
        for tr in self.tracker.tracks(moving_only=True):
            if math.hypot(tr.x - pose.x, tr.y - pose.y) > cfg.threat_range:
                continue
            near = cfg.threat_clear + cfg.robot_radius + tr.radius
            for k in range(steps + 1):
                t = k * cfg.dt
                ox = tr.x + tr.vx * (t + age)
                oy = tr.y + tr.vy * (t + age)
                if (math.hypot(ox - pose.x, oy - pose.y) <= near
                        or math.hypot(ox - pose.x - c * v * t, oy - pose.y - s * v * t) <= near):
                    count += 1
                    break
        return count

    def act(self, obs: Observation) -> Action:
        pose = obs.pose
        if all(math.isfinite(q) for q in (pose.x, pose.y, pose.yaw)):
            self.tracker.update_from(obs)
        cmd = self.lics.act(obs)
        n = self.threats(obs)
        now = float(obs.stamp)
        if n:
            self._until = now + self.config.hold
        if now <= self._until:
            st_cmd = self.spacetime.act(obs)
            self.switches += 1
            self.debug = {"mode": "st", "threats": n, "st": dict(self.spacetime.debug)}
            return st_cmd
        self.debug = {"mode": "lics", "threats": 0}
        return cmd


def make_lics_dyn(max_v: float = 1.5, max_w: float = 1.57, **options: Any) -> DynamicSwitch:
    """Builds ``lics_dyn`` for a trial's limits.

    Args:
        **options: ``st_KEY`` for a :class:`~lics.experts.spacetime.SpaceTimeConfig` field, ``tracker_KEY`` for a
            :class:`~lics.runtime.tracker.TrackerConfig` field, ``switch_KEY`` for a :class:`SwitchConfig` field;
            everything else goes to :func:`lics.learning.policy.make_lics` (``model``, ``chain``, ...).
    """
    from lics.learning.policy import make_lics

    st_opts = {k[3:]: v for k, v in options.items() if k.startswith("st_")}
    tr_opts = {k[8:]: v for k, v in options.items() if k.startswith("tracker_")}
    sw_opts = {k[7:]: v for k, v in options.items() if k.startswith("switch_")}
    rest = {k: v for k, v in options.items() if not k.startswith(("st_", "tracker_", "switch_"))}
    known = {f.name for f in fields(SwitchConfig)}
    unknown = set(sw_opts) - known
    if unknown:
        raise SwitchError("unknown switch option(s) %s; known: %s"
                          % (", ".join(sorted(unknown)), ", ".join(sorted(known))))
    tnames = {f.name for f in fields(TrackerConfig)}
    if set(tr_opts) - tnames:
        raise SwitchError("unknown tracker option(s) %s; known: %s"
                          % (", ".join(sorted(set(tr_opts) - tnames)), ", ".join(sorted(tnames))))
    tracker = ObstacleTracker(TrackerConfig(**{k: type(getattr(TrackerConfig, k))(v) for k, v in tr_opts.items()}))
    spacetime = make_spacetime(max_v=max_v, max_w=max_w, tracker=tracker, **st_opts)
    lics = make_lics(max_v=max_v, max_w=max_w, **rest)
    config = SwitchConfig(**{k: float(v) for k, v in sw_opts.items()})
    return DynamicSwitch(lics, spacetime, tracker, config)

