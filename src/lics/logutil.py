"""Throttled logging shared by the core (planners, policies) and the ROS nodes.

Control loops report the same problem (a NaN scan, an empty plan) at every step; these helpers let each kind
of message through at most once per period of wall time, so sim time at 10x does not flood the log.
"""

from __future__ import annotations

import logging
import time
from typing import Any, Callable, Dict

__all__ = ["Throttle", "ThrottledLogger"]


class Throttle:
    """Says whether a message of a given kind may be logged now (at most once per ``period`` per kind).

    Args:
        period: s between two messages of the same kind.
        clock: time source (wall clock by default).
    """

    def __init__(self, period: float = 2.0, clock: Callable[[], float] = time.monotonic) -> None:
        self.period = float(period)
        self.clock = clock
        self._last: Dict[str, float] = {}
        self.counts: Dict[str, int] = {}

    def __call__(self, kind: str) -> bool:
        self.counts[kind] = self.counts.get(kind, 0) + 1
        now = self.clock()
        last = self._last.get(kind)
        if last is None or now - last >= self.period:
            self._last[kind] = now
            return True
        return False


class ThrottledLogger:
    """Logs warnings through ``logger``, each message key at most once per ``period`` seconds of wall time.

    Args:
        logger: where the warnings go.
        prefix: put before every message (e.g. ``"fsmt: "``).
        period: s between two warnings with the same key.
    """

    def __init__(self, logger: logging.Logger, prefix: str = "", period: float = 5.0) -> None:
        self.logger = logger
        self.prefix = prefix
        self.throttle = Throttle(period)

    def warn(self, key: str, message: str, *args: Any) -> None:
        if self.throttle(key):
            self.logger.warning(self.prefix + message, *args)
