"""``global_planner``: the core's global planner behind move_base's interface, for stacks without move_base.

Serves the ``move_base`` action (move_base_msgs/MoveBaseAction) and ``/move_base_simple/goal`` (goals in
``odom``, or any frame tf can transform to it), integrates ``/front/scan`` + ``/odometry/filtered`` into the
planner (A* on a rolling costmap, the world's reference path, or the straight segment) and publishes
``nav_msgs/Path`` on the plan topic (default ``/move_base/GlobalPlanner/plan``, as move_base names it). The
action succeeds when the robot is within ``goal_tolerance`` of the goal. On a robot that runs a real move_base
this node is not started. The action server survives ROS time moving backwards (a simulator reset, a looping bag):
it keeps publishing ``/move_base/status`` and accepts new goals (:mod:`lics.ros.action_server`).
"""

from __future__ import annotations

import math
import threading
from dataclasses import dataclass, field
from typing import Any, Dict, Optional

import numpy as np

from lics.types import Pose2D

__all__ = ["GlobalPlannerNode", "PlannerNodeConfig", "PlannerNodeError", "build_planner", "main"]


class PlannerNodeError(ValueError):
    """Invalid planner-node parameters, or a planner that cannot be built."""


@dataclass(frozen=True)
class PlannerNodeConfig:
    """Parameters of ``global_planner`` (private namespace).

    Attributes:
        planner: ``astar`` (costmap from the scans), ``reference`` (the world's reference path; needs
            ``planner_options: {worlds_dir: ..., world_idx: N}``) or ``straight`` (segment start → goal).
        fallback: planner used when ``planner`` cannot be built (empty: fail instead).
        planner_options: keyword options of the planner factory (e.g. ``inflation_radius``).
        plan_topic: where the plan is published.
        scan_topic, odom_topic: inputs.
        odom_frame: the frame of plans and goals.
        publish_period: the plan is republished at least this often, s (a new plan goes out at once).
        update_period: scans are integrated at most this often, s (0 = every scan).
        goal_tolerance: the action succeeds within this distance of the goal, m.
        action_name: name of the action server.
        odom_jump_speed, odom_jump_turn_rate: a pose step faster than this is an odometry jump: the planner is
            reset at the new pose (its costmap, built in the old odometry frame, is dropped) and plans again,
            m/s and rad/s (the Jackal's 2.0 m/s and 4.0 rad/s with a margin).
    """

    planner: str = "astar"
    fallback: str = "straight"
    planner_options: Dict[str, Any] = field(default_factory=dict)
    plan_topic: str = "/move_base/GlobalPlanner/plan"
    scan_topic: str = "/front/scan"
    odom_topic: str = "/odometry/filtered"
    odom_frame: str = "odom"
    publish_period: float = 0.5
    update_period: float = 0.05
    goal_tolerance: float = 0.5
    action_name: str = "move_base"
    odom_jump_speed: float = 2.6
    odom_jump_turn_rate: float = 5.7

    def check(self) -> PlannerNodeConfig:
        if not self.planner:
            raise PlannerNodeError("global_planner ~planner must name a planner (astar, reference, straight)")
        for name in ("publish_period", "goal_tolerance", "odom_jump_speed", "odom_jump_turn_rate"):
            val = getattr(self, name)
            if not (math.isfinite(val) and val > 0):
                raise PlannerNodeError("global_planner ~%s=%r must be a positive finite number" % (name, val))
        if not (math.isfinite(self.update_period) and self.update_period >= 0):
            raise PlannerNodeError("global_planner ~update_period=%r must be >= 0" % (self.update_period,))
        for name in ("plan_topic", "scan_topic", "odom_topic", "odom_frame", "action_name"):
            if not getattr(self, name):
                raise PlannerNodeError("global_planner ~%s must not be empty" % name)
        return self


def build_planner(cfg: PlannerNodeConfig):
    """``make_planner(cfg.planner, **cfg.planner_options)``, or the fallback (without options) on failure.

    Returns:
        ``(planner, warning)``: the warning says why the fallback was used (empty otherwise).

    Raises:
        PlannerNodeError: neither can be built.
    """
    from lics.planning.base import make_planner

    try:
        return make_planner(cfg.planner, **cfg.planner_options), ""
    except Exception as exc:
        if not cfg.fallback or cfg.fallback == cfg.planner:
            raise PlannerNodeError("cannot build planner %r: %s: %s" % (cfg.planner, type(exc).__name__, exc)) from exc
        warning = "cannot build planner %r (%s: %s); using %r" % (cfg.planner, type(exc).__name__, exc, cfg.fallback)
    try:
        return make_planner(cfg.fallback), warning
    except Exception as exc:
        raise PlannerNodeError("cannot build fallback planner %r: %s" % (cfg.fallback, exc)) from exc


class GlobalPlannerNode:  # pragma: no cover - exercised by the rostests
    """Scans and odometry into the planner; the move_base action and simple goal in; the plan out."""

    def __init__(self, config: PlannerNodeConfig, planner: Any) -> None:
        import rospy
        import tf2_ros
        from geometry_msgs.msg import PoseStamped
        from move_base_msgs.msg import MoveBaseAction
        from nav_msgs.msg import Odometry
        from nav_msgs.msg import Path as PathMsg
        from sensor_msgs.msg import LaserScan

        from lics.ros.action_server import TimeJumpSafeActionServer
        from lics.ros.rosutil import Throttle

        self.rospy = rospy
        self.cfg = config
        self.planner = planner
        self.lock = threading.Lock()
        self.throttle = Throttle(2.0)
        self.pose: Optional[Pose2D] = None
        self.goal: Optional[np.ndarray] = None
        self.pending_goal: Optional[np.ndarray] = None
        self.path = None
        self.last_publish = -math.inf
        self.last_update = -math.inf
        self.tf_buffer = tf2_ros.Buffer(cache_time=rospy.Duration(10.0))
        self.tf_listener = tf2_ros.TransformListener(self.tf_buffer)
        self.tf_errors = (tf2_ros.LookupException, tf2_ros.ConnectivityException, tf2_ros.ExtrapolationException)
        self.mounts: Dict[str, Pose2D] = {}
        from lics.input_checks import OdometryJumpDetector

        self.jumps = OdometryJumpDetector(config.odom_jump_speed, config.odom_jump_turn_rate)
        self.plan_pub = rospy.Publisher(config.plan_topic, PathMsg, queue_size=1, latch=True)
        # actionlib's own SimpleActionServer stops publishing its status and refuses every new goal once ROS time
        # has moved backwards (lics.ros.action_server says why); this one goes on.
        self.server = TimeJumpSafeActionServer(config.action_name, MoveBaseAction, log_name="global_planner",
                                               on_time_jump=self._on_time_jump)
        self.server.register_goal_callback(self._on_action_goal)
        self.server.register_preempt_callback(self._on_preempt)
        rospy.Subscriber(config.odom_topic, Odometry, self._on_odom, queue_size=1)
        rospy.Subscriber(config.scan_topic, LaserScan, self._on_scan, queue_size=1, buff_size=1 << 20)
        rospy.Subscriber("/move_base_simple/goal", PoseStamped, self._on_simple_goal, queue_size=1)
        self.server.start()
        rospy.loginfo("global_planner: %s planner, plan on %s, action %s", getattr(planner, "name", "?"),
                      config.plan_topic, config.action_name)

    def _on_time_jump(self, _back: float) -> None:
        """ROS time moved backwards (seen by the action server's status timer): odometry stamps restart."""
        with self.lock:
            self.jumps.reset()
            self.last_update = self.last_publish = -math.inf

    # -- goals ---------------------------------------------------------------------------------------------
    def _goal_in_odom(self, pose_stamped) -> Optional[np.ndarray]:
        from lics.ros.convert import pose2d_from_pose, pose2d_from_transform

        frame = pose_stamped.header.frame_id.lstrip("/") or self.cfg.odom_frame
        p = pose2d_from_pose(pose_stamped.pose)
        if frame == self.cfg.odom_frame:
            return np.array([p.x, p.y])
        try:
            tf = self.tf_buffer.lookup_transform(self.cfg.odom_frame, frame, self.rospy.Time(0),
                                                 self.rospy.Duration(0.5))
        except self.tf_errors as exc:
            self.rospy.logerr("global_planner: goal in frame %r cannot be transformed to %s: %s", frame,
                              self.cfg.odom_frame, exc)
            return None
        q = pose2d_from_transform(tf.transform).compose(p)
        return np.array([q.x, q.y])

    def _start(self, goal: np.ndarray) -> None:
        """(Re)starts planning toward ``goal`` (odom), now if the pose is known, else at the first odometry."""
        with self.lock:
            if self.pose is None:
                self.pending_goal = goal
                return
            self.goal = goal
            self.pending_goal = None
            self.planner.reset(self.pose, goal)
            self.last_update = -math.inf
        self.rospy.loginfo("global_planner: new goal (%.2f, %.2f) in %s", goal[0], goal[1], self.cfg.odom_frame)

    def _on_action_goal(self) -> None:
        goal_msg = self.server.accept_new_goal()
        goal = self._goal_in_odom(goal_msg.target_pose)
        if goal is None:
            self.server.set_aborted(text="goal frame %r has no transform to %s"
                                    % (goal_msg.target_pose.header.frame_id, self.cfg.odom_frame))
            return
        self._start(goal)

    def _on_preempt(self) -> None:
        with self.lock:
            self.goal = None
        self.server.set_preempted()

    def _on_simple_goal(self, msg) -> None:
        goal = self._goal_in_odom(msg)
        if goal is None:
            return
        if self.server.is_active():
            self.server.set_aborted(text="superseded by a goal on /move_base_simple/goal")
        self._start(goal)

    # -- inputs --------------------------------------------------------------------------------------------
    def _on_odom(self, msg) -> None:
        from lics.ros.convert import ConversionError, odometry_to_pose, pose_stamped

        try:
            pose, _ = odometry_to_pose(msg)
        except ConversionError as exc:
            self._report("odom", str(exc))
            self.jumps.reset()
            return
        pending = None
        stamp = msg.header.stamp.to_sec() or self.rospy.get_time()
        with self.lock:
            jump = self.jumps.update(pose, stamp)
            self.pose = pose
            pending = self.pending_goal
            goal = self.goal
            if jump and goal is not None:
                self.planner.reset(pose, goal)  # the costmap was built in the odometry frame that just jumped
                self.path = None
                self.last_update = -math.inf
        if jump:
            self.rospy.logwarn("global_planner: %s: replanning from the new pose", jump)
        if pending is not None:
            self._start(pending)
            return
        if goal is not None and self.server.is_active():
            from move_base_msgs.msg import MoveBaseFeedback

            self.server.publish_feedback(MoveBaseFeedback(base_position=pose_stamped(pose, self.cfg.odom_frame,
                                                                                      self.rospy.get_time())))
            if math.hypot(pose.x - goal[0], pose.y - goal[1]) <= self.cfg.goal_tolerance:
                self.server.set_succeeded(text="within %.2f m of the goal" % self.cfg.goal_tolerance)

    def _mount(self, frame: str) -> Optional[Pose2D]:
        from lics.ros.convert import pose2d_from_transform

        if frame in self.mounts:
            return self.mounts[frame]
        try:
            tf = self.tf_buffer.lookup_transform("base_link", frame, self.rospy.Time(0))
        except self.tf_errors as exc:
            self._report("tf", "no transform base_link <- %s (%s): scan not integrated" % (frame, exc))
            return None
        self.mounts[frame] = pose2d_from_transform(tf.transform)
        return self.mounts[frame]

    def _on_scan(self, msg) -> None:
        from lics.ros.convert import ConversionError, path_to_msg, scan_from_msg

        now = self.rospy.get_time()
        with self.lock:
            if self.goal is None or self.pose is None:
                return
            if now < self.last_update or now < self.last_publish:  # ROS time moved backwards: re-arm
                self.last_update = self.last_publish = -math.inf
            if now - self.last_update < self.cfg.update_period:
                return
            mount = self._mount(msg.header.frame_id.lstrip("/") or "base_link")
            if mount is None:
                return
            try:
                scan = scan_from_msg(msg, mount)
            except ConversionError as exc:
                self._report("scan", "%s: scan not integrated" % exc)
                return
            self.last_update = now
            try:
                path = self.planner.update(scan, self.pose, now)
            except Exception as exc:  # keep the previous plan; the node must not die
                self._report("planner", "planner %s failed: %s: %s" % (getattr(self.planner, "name", "?"),
                                                                       type(exc).__name__, exc))
                return
            fresh = path is not self.path
            self.path = path
            if path is None or not (fresh or now - self.last_publish >= self.cfg.publish_period):
                return
            self.last_publish = now
            msg_out = path_to_msg(path, now, self.cfg.odom_frame)
        self.plan_pub.publish(msg_out)

    def _report(self, kind: str, message: str) -> None:
        if self.throttle(kind):
            self.rospy.logwarn("global_planner: %s", message)


def main(argv: Optional[list] = None) -> int:  # pragma: no cover - the nodes/global_planner entry point
    import rospy

    from lics.ros.params import ParamError, load_config, rospy_getter
    from lics.ros.rosutil import install_ros_logging

    rospy.init_node("global_planner", argv=argv)
    install_ros_logging()
    try:
        cfg = load_config(PlannerNodeConfig, rospy_getter("~"))
        planner, warning = build_planner(cfg)
    except (ParamError, PlannerNodeError) as exc:
        rospy.logfatal("global_planner: %s", exc)
        return 1
    if warning:
        rospy.logwarn("global_planner: %s", warning)
    GlobalPlannerNode(cfg, planner)
    rospy.spin()
    return 0
