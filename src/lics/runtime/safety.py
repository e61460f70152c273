"""The safety check as a run-time layer: any :class:`lics.policies.Policy`, its commands vetted against the scan.

:data:`PAPER_SAFETY` is the paper's check (§II-C): linear / radial ROI, time to collision; when unsafe slow
down, rotate in place, back up or stop — :class:`lics.safety.SafetyCheck` with its steering off
(``steer_range = 0``) on the footprint itself (``margin = 0``). The package's shipped check steers a blocked
command to the nearest free arc first; it runs downstream of the policy (the C++ nodelet on the robot,
``lics bench --safety on`` in simulation).
"""

from __future__ import annotations

import logging
from typing import Any, Optional

from lics.safety import SafetyCheck, SafetyConfig
from lics.types import STOP, Action, Observation

__all__ = ["PAPER_SAFETY", "SafetyLayer"]

log = logging.getLogger(__name__)

# The paper's check: its recovery order, no steering, and the footprint itself (l x h bumper to bumper, wheels
# included) with no extra margin. With the 3 cm margin of the shipped (steering) check, the network stopped in
# front of gaps it passes: generated validation worlds 30000+0..29, reference path, 24/30 and 26/30 successes at
# 1.2 / 2.0 m/s (all failures timeouts) against 30/30 and 29/30 for the network alone; with margin 0, 30/30 and
# 29/30, and 59/60 and 60/60 on worlds 30000+30..89 at 1.6 / 2.0 m/s (network alone 59/60 twice, one collision
# each), never a collision.
PAPER_SAFETY = SafetyConfig(steer_range=0.0, margin=0.0)


class SafetyLayer:
    """``inner`` with every command passed through :class:`lics.safety.SafetyCheck` (``config``).

    The layer keeps the inner policy's name and forwards the attributes the trial loop reads (``guide_plan``).
    A check that fails (it never should) stops the robot for that step and logs once.
    """

    def __init__(self, inner: Any, config: Optional[SafetyConfig] = None, name: Optional[str] = None) -> None:
        self.inner = inner
        self.check = SafetyCheck((config or PAPER_SAFETY).check())
        self.name = name or getattr(inner, "name", "policy")
        self.interventions = 0  # commands the check changed
        self._failed = False

    @property
    def guide_plan(self) -> Any:
        return getattr(self.inner, "guide_plan", None)

    def reset(self) -> None:
        self.inner.reset()
        self.interventions = 0

    def act(self, obs: Observation) -> Action:
        cmd = self.inner.act(obs)
        try:
            safe = self.check.filter(obs.scan, cmd)
        except Exception as exc:  # noqa: BLE001 - a failed check stops the robot, never the loop
            if not self._failed:
                self._failed = True
                log.warning("safety layer failed (%s: %s); stopping for this step", type(exc).__name__, exc)
            return STOP
        if safe != cmd:
            self.interventions += 1
        return safe

    def __getattr__(self, item: str) -> Any:  # the inner policy's other attributes (errors, backend, ...)
        if item == "inner":
            raise AttributeError(item)
        return getattr(self.inner, item)
