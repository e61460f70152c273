"""``lics_node``: scan + odometry + global plan in, velocity command out, through any :class:`Policy`.

Split in two so the logic is tested without a ROS master:

- :class:`LicsController` (no rospy): holds the latest inputs with their arrival times, cleans and resamples
  scans, checks every input for staleness, runs the policy and clips its command. Any problem gives
  :data:`~lics.types.STOP` plus a one-line reason; nothing raises out of :meth:`LicsController.step`.
- :class:`LicsNode` (rospy): subscribers, tf2 (laser mount, plan frame), publishers, the control trigger.

Control timing: by default (``trigger: scan``) a control step runs in the scan callback as soon as a scan
arrives and a step is due, keeping an average of ``rate`` Hz phase-locked to the scans (so the command leaves
within a millisecond or two of the scan); a timer at ``rate`` also steps when scans stop, which commands zero
velocity because the scan is stale. ``trigger: timer`` runs every step from the timer instead.
"""

from __future__ import annotations

import math
import os
import threading
from dataclasses import dataclass, field
from typing import Any, Dict, Optional, Tuple

import numpy as np

from lics.geometry import LocalGoal, local_goal, resample_ranges
from lics.policies import Policy, make_policy
from lics.types import BARN_SCAN, STOP, Action, Observation, Path, Pose2D, Scan, ScanSpec

__all__ = [
    "LicsController",
    "LicsNode",
    "LicsNodeError",
    "NodeConfig",
    "StepOutput",
    "build_policy",
    "main",
]

# Policies whose ``lookahead`` option is the paper's local-goal distance L (FSMT's own ``lookahead`` is a
# different, shorter distance along the plan, so it is not overridden by the node's L).
LOOKAHEAD_POLICIES = ("lics", "goal")


class LicsNodeError(ValueError):
    """Invalid node configuration, or a policy that cannot be built (missing / bad model file)."""


@dataclass(frozen=True)
class NodeConfig:
    """Every parameter of ``lics_node`` (private namespace ``~``), loaded once at start.

    Attributes:
        policy: registered policy name (``lics``, ``fsmt``, ``dwa``, ``goal``).
        model: checkpoint path for ``lics``.
        policy_options: extra keyword options for the policy factory.
        max_v: forward speed limit, m/s.
        max_w: turn-rate limit, rad/s.
        lookahead: local-goal distance L, m (2 m in simulation, 1 m on the real Jackal); given to ``lics`` and
            ``goal`` policies and used for ``/lics/local_goal``.
        laser_clip: returns beyond this are treated as no return, m (the model was trained with 5 m; 0 = off).
        beams: scans with another beam count are resampled (min-pooling) to this many beams (0 = keep).
        max_nan_fraction: a scan with more NaN beams than this fraction is rejected (stop), else NaN = no return.
        rate: control rate, Hz.
        trigger: ``scan`` (step on scan arrival, lowest latency) or ``timer``.
        use_safety: publish on ``/lics/cmd_vel_raw`` for the safety nodelet (else straight on ``/cmd_vel``).
        cmd_topic: overrides the output topic when not empty (e.g. ``/lics/expert_cmd`` when recording).
        scan_topic, odom_topic, plan_topic: inputs.
        odom_frame, base_frame: frames of the odometry and of the robot.
        scan_timeout, odom_timeout: inputs older than this stop the robot, s.
        plan_timeout: a plan older than this stops the robot, s (0: a plan never goes stale, for planners
            that publish once per goal).
        send_goal: publish the navigation goal ``(goal_x, goal_y)`` in ``odom_frame`` on
            ``/move_base_simple/goal`` at start (the paper's stack sends the BARN goal itself).
        goal_x, goal_y: that goal, m (BARN: (0, 10) in odom).
        predicted_path_time: length of the predicted arc on ``/lics/predicted_path``, s.
    """

    policy: str = "lics"
    model: str = ""
    policy_options: Dict[str, Any] = field(default_factory=dict)
    max_v: float = 1.4
    max_w: float = 3.14
    lookahead: float = 2.0
    laser_clip: float = 5.0
    beams: int = 720
    max_nan_fraction: float = 0.5
    rate: float = 20.0
    trigger: str = "scan"
    use_safety: bool = True
    cmd_topic: str = ""
    scan_topic: str = "/front/scan"
    odom_topic: str = "/odometry/filtered"
    plan_topic: str = "/move_base/GlobalPlanner/plan"
    odom_frame: str = "odom"
    base_frame: str = "base_link"
    scan_timeout: float = 0.5
    odom_timeout: float = 0.5
    plan_timeout: float = 10.0
    send_goal: bool = False
    goal_x: float = 0.0
    goal_y: float = 10.0
    predicted_path_time: float = 1.0

    def check(self) -> NodeConfig:
        """Raises :class:`LicsNodeError` naming the first invalid value; returns ``self``."""
        for name in ("max_v", "max_w", "lookahead", "rate", "scan_timeout", "odom_timeout", "predicted_path_time"):
            val = getattr(self, name)
            if not (math.isfinite(val) and val > 0):
                raise LicsNodeError("lics_node ~%s=%r must be a positive finite number" % (name, val))
        for name in ("laser_clip", "plan_timeout"):
            val = getattr(self, name)
            if not (math.isfinite(val) and val >= 0):
                raise LicsNodeError("lics_node ~%s=%r must be >= 0 (0 disables it)" % (name, val))
        if self.beams < 0 or self.beams == 1:
            raise LicsNodeError("lics_node ~beams=%r must be 0 (keep the input's) or >= 2" % (self.beams,))
        if not 0.0 <= self.max_nan_fraction <= 1.0:
            raise LicsNodeError("lics_node ~max_nan_fraction=%r must be in [0, 1]" % (self.max_nan_fraction,))
        if self.trigger not in ("scan", "timer"):
            raise LicsNodeError("lics_node ~trigger=%r must be 'scan' or 'timer'" % (self.trigger,))
        if not self.policy:
            raise LicsNodeError("lics_node ~policy must name a policy")
        for name in ("scan_topic", "odom_topic", "plan_topic", "odom_frame", "base_frame"):
            if not getattr(self, name):
                raise LicsNodeError("lics_node ~%s must not be empty" % name)
        if not (math.isfinite(self.goal_x) and math.isfinite(self.goal_y)):
            raise LicsNodeError("lics_node goal (%r, %r) must be finite" % (self.goal_x, self.goal_y))
        return self

    @property
    def output_topic(self) -> str:
        if self.cmd_topic:
            return self.cmd_topic
        return "/lics/cmd_vel_raw" if self.use_safety else "/cmd_vel"

    @property
    def period(self) -> float:
        return 1.0 / self.rate


def build_policy(cfg: NodeConfig) -> Policy:
    """``make_policy(cfg.policy, cfg.max_v, cfg.max_w, **options)`` with the node's model and lookahead.

    Raises:
        LicsNodeError: the model file is missing, or the policy cannot be built; the text names the path.
    """
    options: Dict[str, Any] = dict(cfg.policy_options)
    if cfg.policy == "lics":
        model = os.path.expanduser(cfg.model)
        if not model:
            raise LicsNodeError("policy 'lics' needs ~model, the checkpoint path (e.g. models/lics.pt)")
        if not os.path.isfile(model):
            raise LicsNodeError("model file %s does not exist (set ~model to a LiCS checkpoint)" % model)
        options.setdefault("model", model)
        options.setdefault("background_replan", True)  # the scan → cmd path never waits for an escape search
    if cfg.policy in LOOKAHEAD_POLICIES:
        options.setdefault("lookahead", cfg.lookahead)
    try:
        return make_policy(cfg.policy, cfg.max_v, cfg.max_w, **options)
    except Exception as exc:  # any failure to build is fatal at start, with the reason
        where = " from %s" % options["model"] if "model" in options else ""
        raise LicsNodeError("cannot build policy %r%s: %s: %s" % (cfg.policy, where, type(exc).__name__, exc)) from exc


@dataclass(frozen=True)
class StepOutput:
    """One control step's result.

    Attributes:
        action: the command to publish (STOP when ``problem`` is set).
        problem: a short key of what is wrong (``""`` when all is well), for throttling.
        message: the human-readable reason.
        local_goal: the local goal in base_link (None when there is no pose / plan).
        pose: base_link in odom used for the step (None without odometry).
        scan_stamp: the stamp of the scan the step used, s.
    """

    action: Action
    problem: str = ""
    message: str = ""
    local_goal: Optional[LocalGoal] = None
    pose: Optional[Pose2D] = None
    scan_stamp: float = 0.0


def _canonical_spec(spec: ScanSpec) -> ScanSpec:
    """The exact BARN geometry for a scan whose float32 message fields only approximate it.

    Policies cache per-geometry tables (FSMT's LUT): a spec that differs from ``BARN_SCAN`` by float32 rounding
    would make them rebuild the table on the first scan, a pause of seconds.
    """
    ref = BARN_SCAN
    if spec.beams == ref.beams and all(
        abs(getattr(spec, f) - getattr(ref, f)) < 1e-5 for f in ("angle_min", "angle_max", "range_min", "range_max")
    ):
        return ScanSpec(ref.beams, ref.angle_min, ref.angle_max, ref.range_min, ref.range_max, spec.mount)
    return spec


class LicsController:
    """The node's logic without ROS: latest inputs, validity checks, the policy call.

    Args:
        config: the node config.
        policy: any :class:`Policy`.
    """

    def __init__(self, config: NodeConfig, policy: Policy) -> None:
        self.config = config
        self.policy = policy
        self.scan: Optional[Scan] = None
        self.scan_time = -math.inf
        self.scan_problem: Tuple[str, str] = ("", "")
        self.pose: Optional[Pose2D] = None
        self.velocity = STOP
        self.odom_time = -math.inf
        self.plan: Optional[Path] = None
        self.plan_time = -math.inf
        self.plan_problem: Tuple[str, str] = ("", "")
        self.goal: Optional[np.ndarray] = None
        self.notes: Dict[str, str] = {}  # one-off informational messages (e.g. resampling), kind -> text
        self.steps = 0

    # -- inputs --------------------------------------------------------------------------------------------
    def set_scan(self, scan: Optional[Scan], now: float, problem: str = "", message: str = "") -> None:
        """Stores a scan (already in base_link geometry) after cleaning; ``problem`` marks it unusable."""
        self.scan_time = now
        if scan is None or problem:
            self.scan = None
            self.scan_problem = (problem or "scan_invalid", message or "scan unusable")
            return
        try:
            self.scan = self._prepare(scan)
            self.scan_problem = ("", "")
        except ValueError as exc:
            self.scan = None
            self.scan_problem = ("scan_invalid", str(exc))

    def _prepare(self, scan: Scan) -> Scan:
        cfg = self.config
        spec = scan.spec
        r = np.array(scan.ranges, dtype=np.float64).reshape(-1)
        n = r.shape[0]
        nan = int(np.count_nonzero(np.isnan(r)))
        if n and nan > cfg.max_nan_fraction * n:
            raise ValueError("scan has %d of %d beams NaN (more than %.0f%%)" % (nan, n, 100 * cfg.max_nan_fraction))
        # No return (inf), NaN and readings outside the driver's limits are all "nothing seen here".
        bad = ~np.isfinite(r) | (r < spec.range_min) | (r > spec.range_max)
        if cfg.laser_clip > 0:
            bad |= r > cfg.laser_clip
        r[bad] = np.inf
        if cfg.beams and n != cfg.beams:
            if "resample" not in self.notes:
                self.notes["resample"] = "resampling %d-beam scans to %d beams (min-pooling)" % (n, cfg.beams)
            r = resample_ranges(r, cfg.beams)
            spec = ScanSpec(cfg.beams, spec.angle_min, spec.angle_max, spec.range_min, spec.range_max, spec.mount)
        return Scan(r, _canonical_spec(spec), scan.stamp)

    def set_odometry(self, pose: Pose2D, velocity: Action, now: float) -> None:
        self.pose = pose
        self.velocity = velocity
        self.odom_time = now

    def set_plan(self, plan: Optional[Path], now: float, problem: str = "", message: str = "") -> None:
        """Stores the plan, already in ``odom_frame``; ``problem`` marks it unusable (e.g. unknown frame)."""
        self.plan_time = now
        if problem or plan is None:
            self.plan = None
            self.plan_problem = (problem or "plan_invalid", message or "plan unusable")
            return
        self.plan = plan
        self.plan_problem = ("", "")
        if self.goal is None and len(plan):
            self.goal = np.asarray(plan.points, dtype=np.float64)[-1].copy()

    def set_goal(self, goal: np.ndarray) -> None:
        """A new navigation goal (odom): the policy forgets its state."""
        self.goal = np.asarray(goal, dtype=np.float64).reshape(2).copy()
        try:
            self.policy.reset()
        except Exception:  # a policy that cannot reset is still used: nothing else to do
            pass

    # -- the step ------------------------------------------------------------------------------------------
    def _stop(self, problem: str, message: str, **kw: Any) -> StepOutput:
        return StepOutput(STOP, problem, message + ": commanding zero velocity", **kw)

    def step(self, now: float) -> StepOutput:
        """Runs the policy on the latest inputs at time ``now`` (s) and returns the command to publish."""
        cfg = self.config
        self.steps += 1
        if self.scan_problem[0]:
            return self._stop(self.scan_problem[0], self.scan_problem[1])
        if self.scan is None:
            return self._stop("no_scan", "no scan received yet on %s" % cfg.scan_topic)
        if now - self.scan_time > cfg.scan_timeout:
            age = now - self.scan_time
            return self._stop("scan_stale", "last scan is %.2f s old (> %.2f s)" % (age, cfg.scan_timeout))
        if self.pose is None:
            return self._stop("no_odom", "no odometry received yet on %s" % cfg.odom_topic)
        if now - self.odom_time > cfg.odom_timeout:
            age = now - self.odom_time
            return self._stop("odom_stale", "odometry is %.2f s old (> %.2f s)" % (age, cfg.odom_timeout))
        pose = self.pose
        if self.plan_problem[0]:
            return self._stop(self.plan_problem[0], self.plan_problem[1], pose=pose)
        if self.plan is None:
            return self._stop("no_plan", "no global plan received yet on %s" % cfg.plan_topic, pose=pose)
        if len(self.plan) == 0:
            return self._stop("plan_empty", "the global plan is empty", pose=pose)
        if cfg.plan_timeout > 0 and now - self.plan_time > cfg.plan_timeout:
            age = now - self.plan_time
            return self._stop("plan_stale", "global plan is %.1f s old (> %.1f s)" % (age, cfg.plan_timeout), pose=pose)
        lg = local_goal(self.plan, pose, cfg.lookahead)
        obs = Observation(
            scan=self.scan, pose=pose, velocity=self.velocity, plan=self.plan, goal=self.goal, stamp=now
        )
        stamp = self.scan.stamp
        try:
            action = self.policy.act(obs)
        except Exception as exc:  # the control loop must never die on a policy error
            return self._stop("policy_error", "policy %s raised %s: %s" % (cfg.policy, type(exc).__name__, exc),
                              local_goal=lg, pose=pose, scan_stamp=stamp)
        if not (isinstance(action, Action) and math.isfinite(action.v) and math.isfinite(action.w)):
            return self._stop("policy_output", "policy %s returned %r, not a finite Action" % (cfg.policy, action),
                              local_goal=lg, pose=pose, scan_stamp=stamp)
        clipped = Action(min(max(action.v, -cfg.max_v), cfg.max_v), min(max(action.w, -cfg.max_w), cfg.max_w))
        return StepOutput(clipped, "", "", lg, pose, stamp)


class _Trigger:
    """Decides in the scan callback whether a control step is due (average ``rate``, phase-locked to scans)."""

    def __init__(self, period: float) -> None:
        self.period = period
        self.tolerance = 0.5 * period  # a scan up to half a period early still triggers (delivery jitter)
        self.next_due: Optional[float] = None
        self.last_step = -math.inf

    def due(self, now: float) -> bool:
        if self.next_due is None or now >= self.next_due - self.tolerance:
            nd = (self.next_due if self.next_due is not None else now) + self.period
            self.next_due = nd if nd > now else now + self.period  # fell behind (scans stopped): restart the phase
            return True
        return False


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
        self.goal_viz_pub = rospy.Publisher("/lics/local_goal", PointStamped, queue_size=1)
        self.path_viz_pub = rospy.Publisher("/lics/predicted_path", PathMsg, queue_size=1)
        self.goal_pub = rospy.Publisher("/move_base_simple/goal", PoseStamped, queue_size=1, latch=True)
        rospy.Subscriber(config.odom_topic, Odometry, self._on_odom, queue_size=1, tcp_nodelay=True)
        rospy.Subscriber(config.plan_topic, PathMsg, self._on_plan, queue_size=1)
        rospy.Subscriber("/move_base_simple/goal", PoseStamped, self._on_simple_goal, queue_size=1)
        rospy.Subscriber("/move_base/goal", MoveBaseActionGoal, self._on_action_goal, queue_size=1)
        rospy.Subscriber(config.scan_topic, LaserScan, self._on_scan, queue_size=1, tcp_nodelay=True,
                         buff_size=1 << 20)
        self.timer = rospy.Timer(rospy.Duration(config.period), self._on_timer)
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

        now = self._now()
        mount, error = self._mount(msg.header.frame_id.lstrip("/"))
        with self.lock:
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
        from lics.ros.convert import ConversionError, odometry_to_pose

        now = self._now()
        try:
            pose, vel = odometry_to_pose(msg)
        except ConversionError as exc:
            self._report("odom_invalid", str(exc))
            return
        with self.lock:
            self.controller.set_odometry(pose, vel, now)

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

    def _on_timer(self, _event) -> None:
        now = self._now()
        with self.lock:
            if self.cfg.trigger == "timer" or now - self.trigger.last_step > 1.5 * self.cfg.period:
                self._step(now)

    # -- the step ------------------------------------------------------------------------------------------
    def _step(self, now: float) -> None:
        """Runs one control step and publishes (called with the lock held). Never raises."""
        from lics.ros.convert import action_to_twist

        self.trigger.last_step = now
        try:
            if self.raw_plan is not None and self.raw_plan.frame_id != self.cfg.odom_frame:
                self._refresh_plan(now)
            out = self.controller.step(now)
        except Exception as exc:  # belt and braces: the controller itself does not raise
            msg = "internal error %s: %s: commanding zero velocity" % (type(exc).__name__, exc)
            out = StepOutput(STOP, "internal", msg)
        self.cmd_pub.publish(action_to_twist(out.action))
        if out.problem:
            self._report(out.problem, out.message)
        for kind, note in list(self.controller.notes.items()):
            if note:
                self.rospy.loginfo("lics_node: %s", note)
                self.controller.notes[kind] = ""
        try:
            self._publish_viz(out, now)
        except Exception as exc:
            self._report("viz", "could not publish the RViz topics: %s" % exc)

    def _publish_viz(self, out: StepOutput, now: float) -> None:
        from lics.ros.convert import arc_points, path_to_msg, point_stamped

        if out.local_goal is not None and out.local_goal.valid and self.goal_viz_pub.get_num_connections():
            self.goal_viz_pub.publish(point_stamped(out.local_goal.x, out.local_goal.y, self.cfg.base_frame,
                                                    out.scan_stamp or now))
        if out.pose is not None and self.path_viz_pub.get_num_connections():
            pts = arc_points(out.pose, out.action, self.cfg.predicted_path_time)
            self.path_viz_pub.publish(path_to_msg(Path(pts, self.cfg.odom_frame), now))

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

