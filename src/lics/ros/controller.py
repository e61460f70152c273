"""The ROS-free logic of ``lics_node``: its configuration, the controller and the control trigger.

- :class:`NodeConfig`: every parameter of the node, loaded once at start (:func:`lics.ros.params.load_config`).
- :func:`build_policy`: the policy the config names, with the node's model and lookahead.
- :class:`LicsController`: holds the latest inputs with their arrival times, cleans and resamples scans
  (:mod:`lics.ros.monitors`), checks every input for staleness, runs the policy and clips its command. Any problem
  gives :data:`~lics.types.STOP` plus a one-line reason; nothing raises out of :meth:`LicsController.step`.
- :class:`Trigger`: whether a control step is due in the scan callback (average ``rate``, phase-locked to scans).

Nothing here imports rospy (the node's wiring is :mod:`lics.ros.lics_node`); it runs under Python 3.8 with the
run-time dependencies only.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from typing import Any, Dict, Optional, Tuple

import numpy as np

from lics.geometry import LocalGoal, local_goal
from lics.input_checks import OdometryJumpDetector, stamp_problem
from lics.policies import Policy, make_policy
from lics.ros.monitors import DelayEstimator, prepare_scan, safety_problem
from lics.runtime.warm import warm_kernels
from lics.safety import BlindScanMonitor
from lics.types import STOP, Action, Observation, Path, Pose2D, Scan

__all__ = [
    "DELAY_WINDOW",
    "ERROR_PROBLEMS",
    "LOOKAHEAD_POLICIES",
    "LicsController",
    "LicsNodeError",
    "NodeConfig",
    "StepOutput",
    "Trigger",
    "build_policy",
]

# The scan-to-command delay given to the policy is the median of this many recent measurements (1 s at 20 Hz).
DELAY_WINDOW = 20

# Problems logged once as an error (until they clear) instead of a throttled warning.
ERROR_PROBLEMS = ("safety_gone", "policy_fault")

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
        beams: scans with more beams are min-pooled to this many (0 = keep); scans with fewer are refused (stop):
            up-sampling would invent returns the sensor never measured.
        max_nan_fraction: a scan with more beams without data (NaN, zero, negative, below ``range_min``) than this
            fraction of the beams in the front sector (``sector_half_angle``) is refused (stop); fewer are filled
            as obstacles (``unknown_range``), never as free space.
        sector_half_angle: half-width of that sector about straight ahead, rad.
        unknown_range: a beam without data reads as the nearer of its neighbours, at most this far, m.
        min_valid_fraction: a scan with fewer valid returns than this fraction of its beams, right after one with
            many (:class:`lics.safety.BlindScanMonitor`), is a blind or covered sensor (stop; 0 = off).
        stamp_tolerance: scans and odometry stamped more than this ahead of the clock are dropped, s (older than
            ``scan_timeout`` / ``odom_timeout`` likewise).
        odom_jump_speed, odom_jump_turn_rate: a pose step faster than this is an odometry jump (stop until
            ``jump_hold`` of consistent odometry; the plan and the policy's memory are dropped), m/s and rad/s
            (0: 1.5 x ``max_v`` + 0.5 m/s and 1.5 x ``max_w`` + 1 rad/s).
        jump_hold: consistent odometry needed after a jump before driving on, s.
        goal_tolerance: within this distance of the navigation goal the robot stops and reports it reached,
            until a new goal arrives, m (0 = never stop).
        safety_timeout: with ``use_safety``, no heartbeat from the safety check for this long means it is gone:
            raw commands stop, zero goes straight to ``/cmd_vel``, s (0 = do not watch).
        safety_heartbeat_topic: the safety check's heartbeat (std_msgs/Header).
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
        actuation_latency: the time from publishing a command until the wheels act on it (transport, the safety
            check, the base controller's cycle), s; given to the policy as ``Observation.extras
            ["actuation_latency"]`` (the node cannot measure it: it ends outside the node).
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
    sector_half_angle: float = 1.5708
    unknown_range: float = 1.0
    min_valid_fraction: float = 0.02
    stamp_tolerance: float = 0.2
    odom_jump_speed: float = 0.0
    odom_jump_turn_rate: float = 0.0
    jump_hold: float = 0.5
    goal_tolerance: float = 0.5
    safety_timeout: float = 0.1
    safety_heartbeat_topic: str = "/safety_check/heartbeat"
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
    actuation_latency: float = 0.03

    def check(self) -> NodeConfig:
        """Raises :class:`LicsNodeError` naming the first invalid value; returns ``self``."""
        for name in ("max_v", "max_w", "lookahead", "rate", "scan_timeout", "odom_timeout", "predicted_path_time"):
            val = getattr(self, name)
            if not (math.isfinite(val) and val > 0):
                raise LicsNodeError("lics_node ~%s=%r must be a positive finite number" % (name, val))
        for name in ("sector_half_angle", "unknown_range"):
            val = getattr(self, name)
            if not (math.isfinite(val) and val > 0):
                raise LicsNodeError("lics_node ~%s=%r must be a positive finite number" % (name, val))
        for name in ("laser_clip", "plan_timeout", "stamp_tolerance", "odom_jump_speed", "odom_jump_turn_rate",
                     "jump_hold", "goal_tolerance", "safety_timeout", "actuation_latency"):
            val = getattr(self, name)
            if not (math.isfinite(val) and val >= 0):
                raise LicsNodeError("lics_node ~%s=%r must be >= 0 (0 disables it)" % (name, val))
        if self.beams < 0 or self.beams == 1:
            raise LicsNodeError("lics_node ~beams=%r must be 0 (keep the input's) or >= 2" % (self.beams,))
        if not 0.0 <= self.min_valid_fraction <= 1.0:
            raise LicsNodeError("lics_node ~min_valid_fraction=%r must be in [0, 1] (0: off)"
                                % (self.min_valid_fraction,))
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

    @property
    def watches_safety(self) -> bool:
        """Whether the node waits for the safety check's heartbeat before publishing raw commands."""
        return self.use_safety and not self.cmd_topic and self.safety_timeout > 0

    @property
    def min_beams(self) -> int:
        """The fewest beams a scan may have: the model's input (``beams``), or 2 when scans are kept as they are."""
        return self.beams if self.beams else 2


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
        raw: False when the command must not go to the safety check's input (it is gone): the node publishes
            zero on ``/cmd_vel`` instead.
    """

    action: Action
    problem: str = ""
    message: str = ""
    local_goal: Optional[LocalGoal] = None
    pose: Optional[Pose2D] = None
    scan_stamp: float = 0.0
    raw: bool = True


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
        self.odom_problem: Tuple[str, str] = ("", "")
        self.plan: Optional[Path] = None
        self.plan_time = -math.inf
        self.plan_problem: Tuple[str, str] = ("", "")
        self.goal: Optional[np.ndarray] = None
        self.goal_reached = False
        self.notes: Dict[str, str] = {}  # one-off informational messages (e.g. resampling), kind -> text
        self.steps = 0
        self.last_now = -math.inf
        self.heartbeat_time = -math.inf
        self.jump_time = -math.inf  # when odometry last jumped (-inf: never)
        self.blind = BlindScanMonitor(config.min_valid_fraction)
        max_speed = config.odom_jump_speed or 1.5 * config.max_v + 0.5
        max_turn = config.odom_jump_turn_rate or 1.5 * config.max_w + 1.0
        self.jumps = OdometryJumpDetector(max_speed, max_turn)
        self.delay = DelayEstimator(DELAY_WINDOW)  # scan-to-command delay, from stamps (record_delay)
        warm_kernels()  # the local goal of every step is a numba kernel: loaded now, not on the first scan

    # -- inputs --------------------------------------------------------------------------------------------
    def set_scan(self, scan: Optional[Scan], now: float, problem: str = "", message: str = "") -> None:
        """Stores a scan (already in base_link geometry) after checking and cleaning; ``problem`` marks it
        unusable. A refused scan replaces the previous one: the robot stops at the next step."""
        self.scan_time = now
        if scan is None or problem:
            self.scan = None
            self.scan_problem = (problem or "scan_invalid", message or "scan unusable")
            return
        late = stamp_problem("scan", scan.stamp, now, self.config.scan_timeout, self.config.stamp_tolerance)
        if late:
            self.scan = None
            self.scan_problem = ("scan_stamp", late)
            return
        try:
            self.scan = self._prepare(scan)
            self.scan_problem = ("", "")
        except ValueError as exc:
            self.scan = None
            self.scan_problem = (getattr(exc, "kind", "scan_invalid"), str(exc))

    def _prepare(self, scan: Scan) -> Scan:
        return prepare_scan(self.config, scan, self.blind, self.notes)

    def set_odometry(self, pose: Pose2D, velocity: Action, now: float, stamp: float = 0.0) -> None:
        """Stores the robot's pose after checking its stamp and that it did not jump."""
        late = stamp_problem("odometry", stamp, now, self.config.odom_timeout, self.config.stamp_tolerance)
        if late:
            self.pose = None
            self.odom_time = now
            self.odom_problem = ("odom_stamp", late)
            return
        jump = self.jumps.update(pose, stamp if stamp > 0 else now)
        self.pose = pose
        self.velocity = velocity
        self.odom_time = now
        if jump:
            self.jump_time = now
            self.goal_reached = False  # judged again on the new pose
            self.odom_problem = ("odom_jump", jump + "; the plan and the policy's memory are dropped")
            self.plan = None
            self.plan_problem = ("plan_after_jump", "waiting for a global plan made after the odometry jump")
            self._reset_policy()
            return
        if self.odom_problem[0] == "odom_jump" and now - self.jump_time < self.config.jump_hold:
            return  # stay stopped until the odometry has been consistent for jump_hold
        self.odom_problem = ("", "")

    def set_odometry_invalid(self, now: float, message: str) -> None:
        """A non-finite (or otherwise unusable) odometry message: the pose is unknown from now on."""
        self.pose = None
        self.odom_time = now
        self.odom_problem = ("odom_invalid", message)
        self.jumps.reset()

    def set_plan(self, plan: Optional[Path], now: float, problem: str = "", message: str = "") -> None:
        """Stores the plan, already in ``odom_frame``; ``problem`` marks it unusable (e.g. unknown frame)."""
        if self.plan_problem[0] == "plan_after_jump" and now <= self.jump_time:
            return  # a plan made before the odometry jumped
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
        self.goal_reached = False
        self._reset_policy()

    def set_safety_heartbeat(self, now: float) -> None:
        self.heartbeat_time = now

    def record_delay(self, published: float, scan_stamp: float) -> bool:
        """One measured scan-to-command delay: a command computed from the scan stamped ``scan_stamp`` was
        published at ``published`` (both ROS time, s). Returns False when the value was refused (see
        :class:`~lics.ros.monitors.DelayEstimator`)."""
        if not scan_stamp > 0:
            return False
        return self.delay.update(published, scan_stamp)

    def delay_estimate(self, now: float) -> float:
        """The scan-to-command delay the next command will have, s: the median of the measured ones, or before
        the first measurement the age of the latest scan at ``now`` (a lower bound)."""
        est = self.delay.estimate()
        if math.isfinite(est):
            return est
        if self.scan is not None and self.scan.stamp > 0:
            return max(0.0, now - self.scan.stamp)
        return 0.0

    def _reset_policy(self) -> None:
        try:
            self.policy.reset()
        except Exception:  # a policy that cannot reset is still used: nothing else to do
            pass

    def clock_jumped(self, now: float) -> str:
        """ROS time moved backwards (simulated time reset, a bag looped): every input is from another time base
        and is dropped; returns the message."""
        back = self.last_now - now
        self.last_now = now
        msg = "ROS time moved backwards by %.2f s: inputs dropped, waiting for fresh ones" % back
        self.scan, self.scan_time, self.scan_problem = None, now, ("clock_jump", msg)
        self.pose, self.odom_time, self.odom_problem = None, now, ("clock_jump", msg)
        self.jumps.reset()
        self.plan_time = now if self.plan is not None else -math.inf
        self.heartbeat_time = -math.inf if self.heartbeat_time > now else self.heartbeat_time
        self.jump_time = -math.inf
        self.delay.reset()
        return msg

    # -- the step ------------------------------------------------------------------------------------------
    def _stop(self, problem: str, message: str, **kw: Any) -> StepOutput:
        return StepOutput(STOP, problem, message + ": commanding zero velocity", **kw)

    def step(self, now: float) -> StepOutput:
        """Runs the policy on the latest inputs at time ``now`` (s) and returns the command to publish."""
        cfg = self.config
        self.steps += 1
        if now < self.last_now:
            msg = self.clock_jumped(now)
            return self._stop("clock_jump", msg, raw=not cfg.watches_safety)
        self.last_now = now
        problem, msg = safety_problem(cfg, now, self.heartbeat_time)
        if problem:
            return StepOutput(STOP, problem, msg, raw=False)
        if self.scan_problem[0]:
            return self._stop(self.scan_problem[0], self.scan_problem[1])
        if self.scan is None:
            return self._stop("no_scan", "no scan received yet on %s" % cfg.scan_topic)
        if now - self.scan_time > cfg.scan_timeout:
            age = now - self.scan_time
            return self._stop("scan_stale", "last scan is %.2f s old (> %.2f s)" % (age, cfg.scan_timeout))
        if self.odom_problem[0]:
            return self._stop(self.odom_problem[0], self.odom_problem[1], pose=self.pose)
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
        stamp = self.scan.stamp
        if self.goal is not None and cfg.goal_tolerance > 0:
            dist = math.hypot(pose.x - self.goal[0], pose.y - self.goal[1])
            if self.goal_reached or dist <= cfg.goal_tolerance:
                if not self.goal_reached:
                    self.goal_reached = True
                    self.notes["goal"] = "goal (%.2f, %.2f) reached: %.2f m away (tolerance %.2f m): stopped" % (
                        self.goal[0], self.goal[1], dist, cfg.goal_tolerance)
                return StepOutput(STOP, "", "", lg, pose, stamp)
        obs = Observation(
            scan=self.scan, pose=pose, velocity=self.velocity, plan=self.plan, goal=self.goal, stamp=now,
            extras={"delay": self.delay_estimate(now), "actuation_latency": cfg.actuation_latency},
        )
        try:
            action = self.policy.act(obs)
        except Exception as exc:  # the control loop must never die on a policy error
            return self._stop("policy_error", "policy %s raised %s: %s" % (cfg.policy, type(exc).__name__, exc),
                              local_goal=lg, pose=pose, scan_stamp=stamp)
        fault = getattr(self.policy, "fault", None)
        if fault:
            return self._stop("policy_fault", "policy %s is in an error state: %s" % (cfg.policy, fault),
                              local_goal=lg, pose=pose, scan_stamp=stamp)
        if not (isinstance(action, Action) and math.isfinite(action.v) and math.isfinite(action.w)):
            return self._stop("policy_output", "policy %s returned %r, not a finite Action" % (cfg.policy, action),
                              local_goal=lg, pose=pose, scan_stamp=stamp)
        clipped = Action(min(max(action.v, -cfg.max_v), cfg.max_v), min(max(action.w, -cfg.max_w), cfg.max_w))
        return StepOutput(clipped, "", "", lg, pose, stamp)


class Trigger:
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
