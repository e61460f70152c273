"""Small helpers shared by the nodes: throttled problem reports and the bridge from ``logging`` to rosout."""

from __future__ import annotations

import logging
from typing import Optional

from lics.logutil import Throttle

__all__ = ["RosLogHandler", "Throttle", "install_ros_logging", "joy_publisher"]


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


def tune_for_latency(switch_interval: float = 0.0005) -> None:
    """Makes a rospy node's control path less jittery (call once, after start-up).

    - The GIL switch interval drops from CPython's 5 ms to ``switch_interval``: rospy runs every subscription in
      its own thread, so the scan callback otherwise waits up to 5 ms (and several times over) for the odometry
      thread or rospy's own threads to hand over the interpreter.
    - ``gc.freeze()`` moves everything built at start-up (torch / onnxruntime modules, the policy, message
      classes) out of the collector's reach, so a full collection stays short while the node runs.
    """
    import gc
    import sys

    sys.setswitchinterval(float(switch_interval))
    gc.collect()
    gc.freeze()


def joy_publisher(frame_id: str, topic: str = "joy"):
    """A ``sensor_msgs/Joy`` publisher on ``topic`` and the callback that publishes a driver's value.

    Returns ``(publisher, publish)``; ``publish(value)`` sends ``value.axes`` / ``value.buttons`` stamped now in
    ``frame_id`` (the gamepad and keyboard drivers' output, ``joy_node``'s message).
    """
    import rospy
    from sensor_msgs.msg import Joy

    pub = rospy.Publisher(topic, Joy, queue_size=10)

    def publish(value) -> None:
        msg = Joy(axes=list(value.axes), buttons=list(value.buttons))
        msg.header.stamp = rospy.Time.now()
        msg.header.frame_id = frame_id
        pub.publish(msg)

    return pub, publish
