"""The run-time layers as steps of one control cycle, composed by :class:`lics.learning.policy.LicsPolicy`.

A layer has two hooks, called every control step in the chain's order:

- ``plan(obs, plan, ctx) -> plan``: before the network, may replace the plan the local goal is taken from
  (the guide);
- ``command(obs, action, ctx) -> action``: after the network, may replace its command (the stall recovery with
  the blind-side memory, a safety check). The policy clips every layer's command to the trial's limits.

``ctx`` (:class:`StepContext`) is what one step's layers share: the time and whether the guide ran. Layers are
built from a :class:`lics.runtime.chains.Chain` by :func:`lics.runtime.chains.build_layers`; nothing else wires
them.
"""

from __future__ import annotations

import math
from typing import Any, List, Optional

import numpy as np

from lics.types import Action, Observation, Path

__all__ = ["CheckLayer", "GuideLayer", "RecoveryLayer", "StepContext"]


class StepContext:
    """What the layers of one control step share.

    Attributes:
        guide_ran: the guide integrated this step's scan and plan (a way out can be asked for).
        guide_plan: the guide's path while it guides, ``(n, 2)`` odom, else None.
        pose: the pose the network's local goal is taken from when a layer predicted one (the motion layer),
            else None (the measured pose).
        max_v: the trial's speed limit, m/s.
    """

    __slots__ = ("guide_plan", "guide_ran", "max_v", "pose")

    def __init__(self, max_v: float = 0.0) -> None:
        self.max_v = float(max_v)
        self.guide_ran = False
        self.guide_plan: Optional[np.ndarray] = None
        self.pose: Optional[Any] = None


class GuideLayer:
    """The escape memory (:class:`lics.runtime.guide.EscapeMemory`): while it guides, the local goal comes from its
    A* path on a costmap of the scans seen so far instead of the given plan."""

    name = "guide"
    recovering = False

    def __init__(self, memory: Any) -> None:
        self.memory = memory

    def reset(self) -> None:
        self.memory.reset()

    def plan(self, obs: Observation, plan: Any, ctx: StepContext) -> Any:
        if plan is None or len(plan) == 0 or not math.isfinite(float(obs.stamp)):
            return plan
        pts = np.asarray(plan.points, dtype=np.float64).reshape(-1, 2)
        if not np.all(np.isfinite(pts)):
            return plan
        guide, guided = self.memory.guide(obs.scan, obs.pose, pts, float(obs.stamp))
        ctx.guide_ran = True
        if not guided:
            return plan
        ctx.guide_plan = guide
        return Path(guide, frame_id=plan.frame_id)

    def command(self, obs: Observation, action: Action, ctx: StepContext) -> Action:
        return action


class RecoveryLayer:
    """The stall recovery (:class:`lics.runtime.recovery.StallRecovery`) and its blind-side memory.

    A recovery that starts asks ``guide`` (the chain's :class:`GuideLayer`, if any) for the way out and reports a
    stuck event to it, as FSMT's recoveries do; the network's reversals into what the laser saw behind the robot
    are taken out (:meth:`StallRecovery.blind_safe`).
    """

    name = "recovery"

    def __init__(self, recovery: Any, guide: Optional[GuideLayer] = None) -> None:
        self.recovery = recovery
        self.guide = guide
        self.recovering = False

    def reset(self) -> None:
        self.recovery.reset()
        self.recovering = False

    def plan(self, obs: Observation, plan: Any, ctx: StepContext) -> Any:
        return plan

    def command(self, obs: Observation, action: Action, ctx: StepContext) -> Action:
        if not math.isfinite(float(obs.stamp)):
            return action
        rec = self.recovery
        memory = self.guide.memory if self.guide is not None else None
        mv, mw = (float(obs.velocity.v), float(obs.velocity.w)) if obs.velocity is not None else (0.0, 0.0)
        now = float(obs.stamp)
        before = rec.recoveries
        asked: List[bool] = []

        def way_out() -> Optional[np.ndarray]:  # called only when a recovery starts: a stuck event + its path
            asked.append(True)
            if memory is None:
                return None
            if not ctx.guide_ran:  # no usable plan this step: no memory path either
                memory.stuck(now)
                return None
            return memory.way_out(obs.pose, now)

        v, w, self.recovering = rec.filter(action.v, action.w, obs.scan, mv, now, mw, obs.pose, guide=way_out)
        if memory is not None and rec.recoveries > before and not asked:
            memory.stuck(now)  # as FSMT reports its recoveries: guide from now on
        # a reversal into something the laser saw a moment ago but cannot see now: turn in place, or stop
        v, w = rec.blind_safe(v, w, obs.pose)
        return Action(v, w)


class CheckLayer:
    """A safety check inside the chain (:class:`lics.safety.SafetyCheck`; the paper's: steering off)."""

    name = "safety"
    recovering = False

    def __init__(self, config: Any) -> None:
        from lics.safety import SafetyCheck

        self.check = SafetyCheck(config.check())
        self.interventions = 0

    def reset(self) -> None:
        self.interventions = 0

    def plan(self, obs: Observation, plan: Any, ctx: StepContext) -> Any:
        return plan

    def command(self, obs: Observation, action: Action, ctx: StepContext) -> Action:
        safe = self.check.filter(obs.scan, action)
        if safe != action:
            self.interventions += 1
        return safe
