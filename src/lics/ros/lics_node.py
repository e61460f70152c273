"""``lics_node``: scan + odometry + global plan in, velocity command out, through any :class:`Policy`.

Split so the logic is tested without a ROS master:

- :mod:`lics.ros.controller` (no rospy): :class:`NodeConfig`, :func:`build_policy` and :class:`LicsController`,
  which holds the latest inputs with their arrival times, checks them, runs the policy and clips its command.
  Any problem gives :data:`~lics.types.STOP` plus a one-line reason; nothing raises out of
  :meth:`LicsController.step`.
- :mod:`lics.ros.monitors` (no rospy): the scan checks and the safety check's heartbeat.
- :class:`LicsNode` (here, rospy): subscribers, tf2 (laser mount, plan frame), publishers, the control trigger.

Every public name of the two ROS-free modules is importable from here as well.

Control timing: by default (``trigger: scan``) a control step runs in the scan callback as soon as a scan
arrives and a step is due, keeping an average of ``rate`` Hz phase-locked to the scans (so the command leaves
within a millisecond or two of the scan); a timer at ``rate`` also steps when scans stop, which commands zero
velocity because the scan is stale. ``trigger: timer`` runs every step from the timer instead.

Delay: after each command made from a scan the node measures its scan-to-command delay from the stamps (the time
the command is published minus the scan's ``header.stamp``); the median of the last ``DELAY_WINDOW`` goes to the
policy as ``Observation.extras["delay"]`` (with ``~actuation_latency`` as ``extras["actuation_latency"]``), and
to ``~delay`` (std_msgs/Float64, s, latched, every 0.5 s of ROS time while it is measured) and the debug log.
"""

from __future__ import annotations

import math
import threading
from typing import Dict, Optional, Tuple

import numpy as np

from lics.policies import Policy
from lics.ros.controller import (
    DELAY_WINDOW,
    ERROR_PROBLEMS,
    LOOKAHEAD_POLICIES,
    LicsController,
    LicsNodeError,
    NodeConfig,
    StepOutput,
    Trigger,
    build_policy,
)
from lics.ros.monitors import DelayEstimator, ScanError, canonical_spec, prepare_scan, safety_problem
from lics.types import STOP, Path, Pose2D

# The names these had when they lived in this module.
_Trigger = Trigger
_ScanError = ScanError
_canonical_spec = canonical_spec

DELAY_PERIOD = 0.5  # s of ROS time between two messages on ~delay

__all__ = [
    "DELAY_WINDOW",
    "DelayEstimator",
    "ERROR_PROBLEMS",
    "LOOKAHEAD_POLICIES",
    "LicsController",
    "LicsNode",
    "LicsNodeError",
    "NodeConfig",
    "ScanError",
    "StepOutput",
    "Trigger",
    "build_policy",
    "canonical_spec",
    "main",
    "prepare_scan",
    "safety_problem",
]


class LicsNode:  # pragma: no cover - exercised by the rostests
    """The rospy wiring around a :class:`LicsController`."""

    def __init__(self, config: NodeConfig, policy: Policy) -> None:
        import rospy
        import tf2_ros
        from geometry_msgs.msg import PointStamped, PoseStamped, Twist
        from move_base_msgs.msg import MoveBaseActionGoal
        from nav_msgs.msg import Odometry
        from nav_msgs.msg import Path as PathMsg
        from sensor_msgs.msg import LaserScan
        from std_msgs.msg import Float64, Header

        from lics.ros.rosutil import Throttle

        self.rospy = rospy
        self.cfg = config
        self.controller = LicsController(config, policy)
        self.lock = threading.Lock()
        self.throttle = Throttle(2.0)
        self.trigger = _Trigger(config.period)
        self.tf_buffer = tf2_ros.Buffer(cache_time=rospy.Duration(10.0))
        self.tf_listener = tf2_ros.TransformListener(self.tf_buffer)
        self.tf_errors = (tf2_ros.LookupException, tf2_ros.ConnectivityException, tf2_ros.ExtrapolationException)
        self.mounts: Dict[str, Pose2D] = {}
        self.raw_plan: Optional[Path] = None
        self.raw_plan_time = -math.inf
        self.cmd_pub = rospy.Publisher(config.output_topic, Twist, queue_size=1, tcp_nodelay=True)
        # Only while the safety check is gone: zero straight to the base (never a raw command).
        self.stop_pub = (rospy.Publisher("/cmd_vel", Twist, queue_size=1, tcp_nodelay=True)
                         if config.watches_safety else None)
        self.once: Dict[str, str] = {}  # problems logged once as errors until they clear (kind -> message)
        self.goal_viz_pub = rospy.Publisher("/lics/local_goal", PointStamped, queue_size=1)
        self.path_viz_pub = rospy.Publisher("/lics/predicted_path", PathMsg, queue_size=1)
        self.goal_pub = rospy.Publisher("/move_base_simple/goal", PoseStamped, queue_size=1, latch=True)
        self.delay_pub = rospy.Publisher("~delay", Float64, queue_size=1, latch=True)
        self._float_msg = Float64
        self.delay_time = -math.inf  # when ~delay was last published (ROS time)
        self.delay_count = 0  # measurements then
        rospy.Subscriber(config.odom_topic, Odometry, self._on_odom, queue_size=1, tcp_nodelay=True)
        rospy.Subscriber(config.plan_topic, PathMsg, self._on_plan, queue_size=1)
        rospy.Subscriber("/move_base_simple/goal", PoseStamped, self._on_simple_goal, queue_size=1)
        rospy.Subscriber("/move_base/goal", MoveBaseActionGoal, self._on_action_goal, queue_size=1)
        rospy.Subscriber(config.scan_topic, LaserScan, self._on_scan, queue_size=1, tcp_nodelay=True,
                         buff_size=1 << 20)
        if config.watches_safety:
            rospy.Subscriber(config.safety_heartbeat_topic, Header, self._on_heartbeat, queue_size=5,
                             tcp_nodelay=True)
        # Not rospy.Timer: its thread dies when ROS time moves backwards (ROSTimeMovedBackwardsException).
        self.timer = threading.Thread(target=self._timer_loop, name="lics_node_timer", daemon=True)
        self.timer.start()
        rospy.loginfo("lics_node: policy %s (max_v %.2f m/s, max_w %.2f rad/s, L %.2f m, %s Hz on %s) -> %s",
                      config.policy, config.max_v, config.max_w, config.lookahead, config.rate, config.trigger,
                      config.output_topic)
        if config.send_goal:
            self._send_goal()

    # -- callbacks -----------------------------------------------------------------------------------------
    def _now(self) -> float:
        return self.rospy.get_time()

    def _mount(self, frame: str) -> Tuple[Optional[Pose2D], str]:
        if frame == self.cfg.base_frame:
            return Pose2D(), ""
        cached = self.mounts.get(frame)
        if cached is not None:
            return cached, ""
        from lics.ros.convert import pose2d_from_transform

        try:
            tf = self.tf_buffer.lookup_transform(self.cfg.base_frame, frame, self.rospy.Time(0))
        except self.tf_errors as exc:
            return None, "no transform %s <- %s (%s)" % (self.cfg.base_frame, frame or "''", exc)
        mount = pose2d_from_transform(tf.transform)
        self.mounts[frame] = mount  # the laser mount is static
        return mount, ""

    def _on_scan(self, msg) -> None:
        from lics.ros.convert import ConversionError, scan_from_msg

        mount, error = self._mount(msg.header.frame_id.lstrip("/"))
        with self.lock:
            now = self._now()  # read under the lock: steps see a monotonic clock unless it really jumps
            if now < self.trigger.last_step:  # the clock moved backwards: re-arm the scan trigger
                self.trigger = _Trigger(self.cfg.period)
            if mount is None:
                self.controller.set_scan(None, now, "scan_tf", error)
            else:
                try:
                    self.controller.set_scan(scan_from_msg(msg, mount), now)
                except ConversionError as exc:
                    self.controller.set_scan(None, now, "scan_invalid", str(exc))
            if self.cfg.trigger == "scan" and self.trigger.due(now):
                self._step(now)

    def _on_odom(self, msg) -> None:
        from lics.ros.convert import ConversionError, odometry_to_pose, stamp_to_sec

        now = self._now()
        try:
            pose, vel = odometry_to_pose(msg)
        except ConversionError as exc:
            with self.lock:
                self.controller.set_odometry_invalid(now, str(exc))
            return
        with self.lock:
            self.controller.set_odometry(pose, vel, now, stamp_to_sec(msg.header.stamp))

    def _on_heartbeat(self, _msg) -> None:
        # No lock: a slow policy step must not delay the heartbeat it is judged by (a float store is atomic).
        self.controller.set_safety_heartbeat(self._now())

    def _on_plan(self, msg) -> None:
        from lics.ros.convert import ConversionError, path_from_msg

        now = self._now()
        try:
            plan = path_from_msg(msg)
        except ConversionError as exc:
            with self.lock:
                self.controller.set_plan(None, now, "plan_invalid", str(exc))
            return
        with self.lock:
            self.raw_plan, self.raw_plan_time = plan, now
            self._refresh_plan(now)

    def _refresh_plan(self, now: float) -> None:
        """(Re)expresses the latest plan in odom (a plan in another frame is transformed every step)."""
        plan = self.raw_plan
        if plan is None:
            return
        if plan.frame_id == self.cfg.odom_frame:
            if self.controller.plan is not plan:
                self.controller.set_plan(plan, self.raw_plan_time)
            return
        from lics.ros.convert import pose2d_from_transform

        try:
            tf = self.tf_buffer.lookup_transform(self.cfg.odom_frame, plan.frame_id, self.rospy.Time(0))
        except self.tf_errors as exc:
            msg = "global plan is in frame %r with no transform to %s (%s)" % (plan.frame_id, self.cfg.odom_frame, exc)
            self.controller.set_plan(None, self.raw_plan_time, "plan_frame", msg)
            return
        pts = pose2d_from_transform(tf.transform).to_parent(plan.points)
        self.controller.set_plan(Path(pts, self.cfg.odom_frame, plan.stamp), self.raw_plan_time)

    def _on_simple_goal(self, msg) -> None:
        self._set_goal_msg(msg.header.frame_id, msg.pose)

    def _on_action_goal(self, msg) -> None:
        self._set_goal_msg(msg.goal.target_pose.header.frame_id, msg.goal.target_pose.pose)

    def _set_goal_msg(self, frame: str, pose) -> None:
        from lics.ros.convert import pose2d_from_pose

        goal = pose2d_from_pose(pose)
        if frame.lstrip("/") not in ("", self.cfg.odom_frame):
            self._report("goal_frame", "goal in frame %r is only shown, not used (the plan carries it)" % frame)
            return
        with self.lock:
            self.controller.set_goal(np.array([goal.x, goal.y]))

    def _timer_loop(self) -> None:
        rospy = self.rospy
        while not rospy.is_shutdown():
            try:
                rospy.sleep(self.cfg.period)
            except rospy.ROSTimeMovedBackwardsException:
                pass  # the step below sees the jump, drops the inputs and says so
            except rospy.ROSInterruptException:
                return
            try:
                self._on_timer(None)
            except Exception as exc:  # the timer must outlive any error
                self._report("timer", "control timer step failed: %s: %s" % (type(exc).__name__, exc))

    def _on_timer(self, _event) -> None:
        with self.lock:
            now = self._now()
            if now < self.trigger.last_step:  # the clock moved backwards: re-arm the scan trigger
                self.trigger = _Trigger(self.cfg.period)
                self.trigger.last_step = -math.inf
            if self.cfg.trigger == "timer" or now - self.trigger.last_step > 1.5 * self.cfg.period:
                self._step(now)

    # -- the step ------------------------------------------------------------------------------------------
    def _step(self, now: float) -> None:
        """Runs one control step and publishes (called with the lock held). Never raises."""
        from lics.ros.convert import action_to_twist

        if now < self.trigger.last_step:  # the clock moved backwards: re-arm the scan trigger
            self.trigger = _Trigger(self.cfg.period)
        self.trigger.last_step = now
        try:
            if self.raw_plan is not None and self.raw_plan.frame_id != self.cfg.odom_frame:
                self._refresh_plan(now)
            out = self.controller.step(now)
        except Exception as exc:  # belt and braces: the controller itself does not raise
            msg = "internal error %s: %s: commanding zero velocity" % (type(exc).__name__, exc)
            out = StepOutput(STOP, "internal", msg, raw=not self.cfg.watches_safety)
        if out.raw:
            self.cmd_pub.publish(action_to_twist(out.action))
            if not out.problem and out.scan_stamp > 0:  # a command made from a scan: how old that scan now is
                self.controller.record_delay(self._now(), out.scan_stamp)
        elif self.stop_pub is not None:
            self.stop_pub.publish(action_to_twist(STOP))
        if out.problem in ERROR_PROBLEMS:
            if self.once.get(out.problem) != out.message.split(":")[0]:
                self.once[out.problem] = out.message.split(":")[0]
                self.rospy.logerr("lics_node: %s", out.message)
        elif out.problem:
            self._report(out.problem, out.message)
        for kind in [k for k in self.once if k != out.problem]:
            del self.once[kind]
            self.rospy.loginfo("lics_node: %s cleared", kind.replace("_", " "))
        for kind, note in list(self.controller.notes.items()):
            if note:
                self.rospy.loginfo("lics_node: %s", note)
                self.controller.notes[kind] = ""
        try:
            self._publish_viz(out, now)
        except Exception as exc:
            self._report("viz", "could not publish the RViz topics: %s" % exc)
        try:
            self._publish_delay(now)
        except Exception as exc:
            self._report("delay", "could not publish ~delay: %s" % exc)

    def _publish_viz(self, out: StepOutput, now: float) -> None:
        from lics.ros.convert import arc_points, path_to_msg, point_stamped

        if out.local_goal is not None and out.local_goal.valid and self.goal_viz_pub.get_num_connections():
            self.goal_viz_pub.publish(point_stamped(out.local_goal.x, out.local_goal.y, self.cfg.base_frame,
                                                    out.scan_stamp or now))
        if out.pose is not None and self.path_viz_pub.get_num_connections():
            pts = arc_points(out.pose, out.action, self.cfg.predicted_path_time)
            self.path_viz_pub.publish(path_to_msg(Path(pts, self.cfg.odom_frame), now))

    def _publish_delay(self, now: float) -> None:
        """The measured scan-to-command delay on ``~delay`` (its median, s) and at debug level, every
        ``DELAY_PERIOD`` of ROS time."""
        est = self.controller.delay
        if est.count == self.delay_count or (self.delay_time <= now < self.delay_time + DELAY_PERIOD):
            return
        self.delay_time, self.delay_count = now, est.count
        median = est.estimate()
        self.delay_pub.publish(self._float_msg(data=median))
        self.rospy.logdebug("lics_node: scan-to-command delay %.1f ms (median of the last %d), last %.1f ms; "
                            "actuation latency %.1f ms (~actuation_latency)", 1e3 * median, len(est.values),
                            1e3 * est.last, 1e3 * self.cfg.actuation_latency)

    def _report(self, kind: str, message: str) -> None:
        if self.throttle(kind):
            n = self.throttle.counts.get(kind, 1)
            self.rospy.logwarn("lics_node: %s%s", message, " (%d times so far)" % n if n > 1 else "")

    def _send_goal(self) -> None:
        from lics.ros.convert import pose_stamped

        goal = Pose2D(self.cfg.goal_x, self.cfg.goal_y, math.pi / 2)
        self.goal_pub.publish(pose_stamped(goal, self.cfg.odom_frame, self._now()))
        with self.lock:
            self.controller.set_goal(np.array([goal.x, goal.y]))
        self.rospy.loginfo("lics_node: sent the goal (%.2f, %.2f) in %s on /move_base_simple/goal",
                           goal.x, goal.y, self.cfg.odom_frame)


def main(argv: Optional[list] = None) -> int:  # pragma: no cover - the nodes/lics_node entry point
    """Entry point of ``nodes/lics_node``: loads the config and the policy, spins. Returns the exit status."""
    import rospy

    from lics.ros.params import ParamError, load_config, rospy_getter
    from lics.ros.rosutil import install_ros_logging, tune_for_latency

    rospy.init_node("lics_node", argv=argv)
    install_ros_logging()
    try:
        cfg = load_config(NodeConfig, rospy_getter("~"))
    except ParamError as exc:
        rospy.logfatal("lics_node: invalid parameter: %s", exc)
        return 2
    try:
        policy = build_policy(cfg)
    except LicsNodeError as exc:
        rospy.logfatal("lics_node: %s", exc)
        return 1
    LicsNode(cfg, policy)
    tune_for_latency()
    rospy.spin()
    return 0
