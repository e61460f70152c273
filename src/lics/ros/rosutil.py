"""Small helpers shared by the nodes: throttled problem reports and the bridge from ``logging`` to rosout."""

from __future__ import annotations

import logging
from typing import Optional

from lics.logutil import Throttle

__all__ = ["RosLogHandler", "Throttle", "install_ros_logging"]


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
