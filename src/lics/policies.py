"""The one ``Policy`` protocol and the registry of named policies.

The simulator, the benchmark and the ROS node only ever see a :class:`Policy`; they build one by name with
:func:`make_policy`. Heavy implementations (torch) are imported lazily, so the core runs without them.
"""

from __future__ import annotations

import importlib
import math
from dataclasses import dataclass
from typing import Any, Callable, Dict, List

from lics.geometry import local_goal
from lics.types import STOP, Action, Observation

try:  # Python 3.8 has typing.Protocol
    from typing import Protocol
except ImportError:  # pragma: no cover
    Protocol = object  # type: ignore[assignment,misc]

__all__ = ["Policy", "PolicyError", "GoalSeeker", "make_policy", "policy_names", "register_policy"]


class PolicyError(ValueError):
    """Unknown policy name or invalid policy options."""


class Policy(Protocol):
    """A local planner: scan + odometry + plan in, velocity command out.

    Implementations: ``lics`` (the learned Transformer), ``lics_release`` (the authors' released weights),
    ``fsmt`` (expert), ``dwa`` (baseline), ``goal`` (drive toward the local goal; a test policy), ``teleop``.
    """

    name: str

    def reset(self) -> None:
        """Forgets any state (called at the start of every trial)."""

    def act(self, obs: Observation) -> Action:
        """Returns the command ``(v, w)`` in m/s, rad/s. Must not raise on bad input: stop instead."""


@dataclass
class GoalSeeker:
    """Drives toward the local goal, ignoring obstacles: a trivial policy for testing the loop.

    Turns in place when the goal is more than ``turn_in_place`` off the heading, otherwise drives at
    ``max_v`` scaled down by the heading error.
    """

    max_v: float = 0.5  # m/s
    max_w: float = 1.57  # rad/s
    lookahead: float = 2.0  # m
    gain: float = 2.0  # rad/s per rad of heading error
    turn_in_place: float = 0.8  # rad
    name: str = "goal"

    def reset(self) -> None:
        pass

    def act(self, obs: Observation) -> Action:
        lg = local_goal(obs.plan, obs.pose, self.lookahead)
        if not lg.valid:
            return STOP
        err = math.atan2(lg.y, lg.x)
        w = max(-self.max_w, min(self.max_w, self.gain * err))
        if abs(err) > self.turn_in_place:
            return Action(0.0, w)
        return Action(self.max_v * max(0.0, math.cos(err)), w)


# name -> "module:factory". A factory takes (max_v, max_w, **options) and returns a Policy.
_REGISTRY: Dict[str, str] = {
    "goal": "lics.policies:GoalSeeker",
    "fsmt": "lics.experts.fsmt:make_fsmt",
    "dwa": "lics.experts.dwa:make_dwa",
    "lics": "lics.learning.policy:make_lics",
    "lics_paper": "lics.runtime.chains:make_lics_paper",  # the network alone (the paper's configuration)
    "lics_paper_safety": "lics.runtime.chains:make_lics_paper_safety",  # + the paper's safety check, no steering
    "lics_release": "lics.learning.release:make_release",  # the authors' released weights, their run-time rules
    "st": "lics.experts.spacetime:make_spacetime",  # space-time sampling over tracked moving obstacles
    "lics_dyn": "lics.runtime.dynamic:make_lics_dyn",  # lics, and st while a moving obstacle threatens the robot
}


def register_policy(name: str, target: str) -> None:
    """Registers ``"module:callable"`` under ``name`` (overrides an existing entry)."""
    _REGISTRY[name] = target


def policy_names() -> List[str]:
    return sorted(_REGISTRY)


def _resolve(name: str) -> Callable[..., Any]:
    try:
        target = _REGISTRY[name]
    except KeyError:
        raise PolicyError("unknown policy %r; known: %s" % (name, ", ".join(policy_names()))) from None
    module, _, attr = target.partition(":")
    return getattr(importlib.import_module(module), attr)


def make_policy(name: str, max_v: float = 0.5, max_w: float = 1.57, **options: Any) -> Policy:
    """Builds the policy registered as ``name`` for a trial's speed limits.

    Args:
        name: a registered name (see :func:`policy_names`).
        max_v: maximum forward speed of the trial, m/s.
        max_w: maximum turn rate, rad/s.
        **options: implementation-specific (e.g. ``model=`` for ``lics``).
    """
    if not (max_v > 0 and math.isfinite(max_v)):
        raise PolicyError("max_v=%r must be a positive finite speed in m/s" % (max_v,))
    if not (max_w > 0 and math.isfinite(max_w)):
        raise PolicyError("max_w=%r must be a positive finite turn rate in rad/s" % (max_w,))
    return _resolve(name)(max_v=max_v, max_w=max_w, **options)
