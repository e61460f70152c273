"""Small helpers shared by the nodes: throttled problem reports and the bridge from ``logging`` to rosout."""

from __future__ import annotations

import logging
import time
from typing import Callable, Dict, Optional

__all__ = ["RosLogHandler", "Throttle", "install_ros_logging"]


class Throttle:
    """Says whether a message of a given kind may be logged now (at most once per ``period`` per kind).

    Args:
        period: s between two messages of the same kind.
        clock: time source (wall clock by default, so sim time at 10× does not flood the log).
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


class RosLogHandler(logging.Handler):
    """Forwards records of the ``lics`` loggers (policies, planners) to rospy's log functions (rosout)."""

    def emit(self, record: logging.LogRecord) -> None:  # pragma: no cover - needs a running node
        import rospy

        try:
            msg = self.format(record)
        except Exception:
            msg = record.getMessage()
        if record.levelno >= logging.ERROR:
            rospy.logerr(msg)
        elif record.levelno >= logging.WARNING:
            rospy.logwarn(msg)
        elif record.levelno >= logging.INFO:
            rospy.loginfo(msg)
        else:
            rospy.logdebug(msg)


def install_ros_logging(level: int = logging.INFO, logger_name: str = "lics") -> Optional[logging.Handler]:
    """Attaches one :class:`RosLogHandler` to the ``lics`` logger (idempotent)."""
    logger = logging.getLogger(logger_name)
    for h in logger.handlers:
        if isinstance(h, RosLogHandler):
            return h
    handler = RosLogHandler()
    handler.setFormatter(logging.Formatter("%(name)s: %(message)s"))
    logger.addHandler(handler)
    logger.setLevel(level)
    logger.propagate = False
    return handler
