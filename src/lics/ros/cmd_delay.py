"""A relay that delays velocity commands by a fixed time (tests: a slower transport or base than the stack's own).

:class:`DelayLine` (no rospy) holds what goes in and gives each item back ``delay`` seconds later, in order.
:class:`CmdDelayRelay` (rospy) puts it between two topics: every ``geometry_msgs/Twist`` on ``input_topic`` is
published on ``output_topic`` ``delay`` seconds of ROS time after it arrived (so in simulated time when
``use_sim_time``). The closed-loop rostest ``cmd_delay.test`` runs it between the safety check's ``/cmd_vel`` and
the simulator.
"""

from __future__ import annotations

import math
import threading
import time
from collections import deque
from typing import Any, Deque, List, Tuple

__all__ = ["CmdDelayRelay", "DelayLine"]


class DelayLine:
    """Items out ``delay`` after they went in, first in first out.

    Args:
        delay: s (>= 0).
    """

    def __init__(self, delay: float) -> None:
        if not (math.isfinite(delay) and delay >= 0):
            raise ValueError("delay=%r must be a finite number >= 0 (s)" % (delay,))
        self.delay = float(delay)
        self.queue: Deque[Tuple[float, float, Any]] = deque()  # (due, arrival, item)
        self.last_in = -math.inf

    def push(self, now: float, item: Any) -> None:
        """``item`` arrived at ``now``; a clock that moved backwards drops what was waiting (another time base)."""
        if now < self.last_in:
            self.queue.clear()
        self.last_in = now
        self.queue.append((now + self.delay, now, item))

    def pop_due(self, now: float) -> List[Tuple[float, Any]]:
        """``[(arrival, item), ...]`` of every item due at ``now``, oldest first."""
        out = []
        q = self.queue
        while q and q[0][0] <= now + 1e-9:
            _, arrival, item = q.popleft()
            out.append((arrival, item))
        return out

    def __len__(self) -> int:
        return len(self.queue)


class CmdDelayRelay:  # pragma: no cover - exercised by the cmd_delay rostest
    """``input_topic`` -> (``delay`` s of ROS time) -> ``output_topic``, for ``geometry_msgs/Twist``.

    A thread polls the ROS clock every ``poll`` s of wall time and publishes what is due; ``delays`` keeps the
    achieved delays (publish time minus arrival, s of ROS time) for a test to check.
    """

    def __init__(self, input_topic: str, output_topic: str, delay: float, poll: float = 0.001) -> None:
        import rospy
        from geometry_msgs.msg import Twist

        self.rospy = rospy
        self.line = DelayLine(delay)
        self.lock = threading.Lock()
        self.poll = float(poll)
        self.delays: List[float] = []
        self.pub = rospy.Publisher(output_topic, Twist, queue_size=10, tcp_nodelay=True)
        self.sub = rospy.Subscriber(input_topic, Twist, self._on_cmd, queue_size=10, tcp_nodelay=True)
        self.thread = threading.Thread(target=self._loop, name="cmd_delay", daemon=True)
        self.thread.start()

    def _on_cmd(self, msg) -> None:
        with self.lock:
            self.line.push(self.rospy.get_time(), msg)

    def _loop(self) -> None:
        rospy = self.rospy
        while not rospy.is_shutdown():
            now = rospy.get_time()
            with self.lock:
                due = self.line.pop_due(now)
            for arrival, msg in due:
                try:
                    self.pub.publish(msg)
                except rospy.ROSException:  # the node is shutting down: what is still queued is dropped
                    return
                self.delays.append(now - arrival)
            time.sleep(self.poll)
