"""An actionlib ``SimpleActionServer`` that survives ROS time moving backwards (a simulator reset, a looping bag).

actionlib's Python servers assume a clock that only moves forward:

- the ``ActionServer`` publishes ``<ns>/status`` from a ``rospy.Timer``; when ROS time jumps back its thread
  raises ``ROSTimeMovedBackwardsException`` and dies, and ``/move_base/status`` goes silent for good (action
  clients then judge the server gone);
- the ``SimpleActionServer`` cancels a new goal stamped before the goal it pursues: after a jump back every new
  goal is stamped before the last one, so none is ever accepted again;
- the ``ActionServer`` cancels new goals stamped before its last cancel request, which after a jump lies ahead of
  the clock.

:class:`TimeJumpSafeActionServer` mends the three: :meth:`~TimeJumpSafeActionServer.start` replaces the status
timer with a resetting one (``rospy.Timer(reset=True)``) whose callback never raises; a goal stamped ahead of the
clock (before the jump) no longer outranks a new one; and when the status timer sees the clock go back, the last
cancel stamp and the status list's removal times that lie ahead of the clock are brought back to it, with one
warning naming the jump. Everything else is ``SimpleActionServer``'s.
"""

from __future__ import annotations

from typing import Callable, Optional

import actionlib
import rospy

__all__ = ["TimeJumpSafeActionServer"]

CANCELED_TEXT = "This goal was canceled because another goal was received by the simple action server"


class TimeJumpSafeActionServer(actionlib.SimpleActionServer):  # pragma: no cover - exercised by the rostests
    """``SimpleActionServer(name, spec, auto_start=False)`` (goal-callback style) that outlives time jumps.

    Args:
        name: the action's namespace (``move_base``).
        spec: the action type (``MoveBaseAction``).
        log_name: prefix of its log lines (the node's name).
        on_time_jump: called with the jump (s, > 0) when the status timer sees ROS time move backwards.
    """

    def __init__(self, name: str, spec, log_name: str = "", on_time_jump: Optional[Callable[[float], None]] = None):
        super().__init__(name, spec, auto_start=False)
        self.log_name = log_name or name
        self.on_time_jump = on_time_jump
        self.time_jumps = 0
        self._last_status_time: Optional[rospy.Time] = None

    # -- status ----------------------------------------------------------------------------------------------
    def start(self) -> None:
        super().start()
        srv = self.action_server
        with srv.lock:
            old = srv.status_timer
            if old is None or not srv.status_frequency > 0:
                return
            old.shutdown()
            srv.status_timer = rospy.Timer(rospy.Duration(1.0 / srv.status_frequency), self._publish_status,
                                           reset=True)

    def _publish_status(self, _event) -> None:
        try:
            self._check_clock()
            self.action_server.publish_status_async(None)
        except Exception as exc:  # the status thread must outlive any error
            rospy.logwarn_throttle(5.0, "%s: could not publish the action status: %s: %s"
                                   % (self.log_name, type(exc).__name__, exc))

    def _check_clock(self) -> None:
        now = rospy.Time.now()
        last, self._last_status_time = self._last_status_time, now
        if last is None or now >= last:
            return
        back = (last - now).to_sec()
        srv = self.action_server
        with srv.lock:
            if srv.last_cancel > now:  # a cancel "before stamp" from the old time base would cancel every new goal
                srv.last_cancel = rospy.Time()
            for st in srv.status_list:
                if st.handle_destruction_time > now:
                    st.handle_destruction_time = now
        self.time_jumps += 1
        rospy.logwarn("%s: ROS time moved backwards by %.2f s: the action server goes on (status published, new "
                      "goals accepted)" % (self.log_name, back))
        if self.on_time_jump is not None:
            self.on_time_jump(back)

    # -- goals -----------------------------------------------------------------------------------------------
    def _outranks(self, other, goal, now: rospy.Time) -> bool:
        """Whether the goal ``other`` (current or next) makes the new ``goal`` void: it was stamped later, and
        not ahead of the clock (a stamp ahead of the clock was made before ROS time moved backwards)."""
        if not other.get_goal():
            return False
        stamp = other.get_goal_id().stamp
        return stamp > goal.get_goal_id().stamp and stamp <= now

    def internal_goal_callback(self, goal) -> None:
        """``SimpleActionServer.internal_goal_callback`` with :meth:`_outranks` for the stamp comparison."""
        now = rospy.Time.now()
        with self.execute_condition:
            try:
                if self._outranks(self.current_goal, goal, now) or self._outranks(self.next_goal, goal, now):
                    goal.set_canceled(None, CANCELED_TEXT)
                    return
                if self.next_goal.get_goal() and (not self.current_goal.get_goal() or
                                                  self.next_goal != self.current_goal):
                    self.next_goal.set_canceled(None, CANCELED_TEXT)
                self.next_goal = goal
                self.new_goal = True
                self.new_goal_preempt_request = False
                if self.is_active():
                    self.preempt_request = True
                    if self.preempt_callback:
                        self.preempt_callback()
                if self.goal_callback:
                    self.goal_callback()
                self.execute_condition.notify()
            except Exception as exc:
                rospy.logerr("%s: goal callback failed: %s: %s" % (self.log_name, type(exc).__name__, exc))
