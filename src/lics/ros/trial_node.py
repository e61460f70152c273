"""``barn_trial``: the BARN harness's ``run.py`` against ROS topics.

Waits for the stack (odometry, and the ``move_base`` action server when ``use_action``), sends the goal
``(0, 10)`` in ``odom`` (through the action, or ``/move_base_simple/goal``), then applies the BARN protocol of
:mod:`lics.barn` on the robot's world-frame pose: the clock starts after 0.1 m of motion, success within 1 m of
the goal, a ``/collision`` message ends the trial, timeout after ``timeout`` s of ROS (simulated) time. It prints
the harness's result line, appends it to ``out_file``, publishes it on ``~result`` (latched), optionally draws
the trajectory PNG, and exits. The closing log line names the robot's dynamics the simulator ran under (from its
latched ``/barn_sim/dynamics``), and so does the recorded metadata (``extra["dynamics"]``); the result line
itself is the harness's, unchanged.

DynaBARN worlds (indices 300-359, moving obstacles) follow run.py's protocol for them: spawn (11, 0) facing the
back wall, goal ``(-20, 0)`` in ``odom`` (the world point (-9, 0)), reached within 1 m, the 100 s clock started
after 0.1 m of motion; the result line's ``nav_metric`` is run.py's for these worlds
(:func:`lics.world.dynabarn.harness_nav_metric`: 0.125 for every success), and the log also gives the score with
the intended T* of 10 s (:func:`lics.world.dynabarn.intended_nav_metric`).

The judging logic is :class:`TrialJudge` (no rospy), tested with pytest.
"""

from __future__ import annotations

import math
import os
import sys
import threading
import time
from dataclasses import dataclass
from typing import List, Optional, Tuple

import numpy as np

from lics.barn import GOAL_RADIUS, START_DISTANCE, TrialResult, score
from lics.ros.worlds import goal_in_odom, is_dynabarn, world_goal, world_start
from lics.types import STOP, Action, Pose2D
from lics.world import World
from lics.world.dynabarn import harness_nav_metric, intended_nav_metric

__all__ = ["BarnTrialNode", "TrialJudge", "TrialNodeConfig", "TrialNodeError", "append_line", "main"]


class TrialNodeError(ValueError):
    """Invalid trial-node parameters, or the stack did not come up in time."""


@dataclass(frozen=True)
class TrialNodeConfig:
    """Parameters of ``barn_trial`` (private namespace).

    Attributes:
        worlds_dir, world_idx, seed, scene: the world, exactly as given to ``barn_sim`` (for T* and the PNG).
        timeout: trial time limit, s of ROS time from the clock start.
        use_action: send the goal through the ``move_base`` action (else ``/move_base_simple/goal``).
        wait_timeout: wall seconds to wait for the stack before giving up (exit status 1).
        out_file: the harness's ``out.txt`` to append the result line to (empty: none).
        png: trajectory picture to write (empty: none).
        ground_truth_topic: world-frame pose of the robot (the simulator's); empty = odometry + spawn offset.
        odom_topic, collision_topic, plan_topic: inputs.
        metadata: when recording, publish the demonstration's :class:`lics.data.schema.BagMeta` (with the
            outcome) on ``/lics/metadata`` at the end; the fields below describe the recording.
        expert, noise_sigma, max_v, max_w, lookahead, planner, label_topic: recorded in the metadata.
    """

    worlds_dir: str = ""
    world_idx: int = 0
    seed: int = 0
    scene: str = ""
    timeout: float = 100.0
    use_action: bool = True
    wait_timeout: float = 60.0
    out_file: str = ""
    png: str = ""
    ground_truth_topic: str = "/barn_sim/ground_truth"
    odom_topic: str = "/odometry/filtered"
    collision_topic: str = "/collision"
    plan_topic: str = "/move_base/GlobalPlanner/plan"
    metadata: bool = False
    expert: str = "fsmt"
    noise_sigma: float = 0.0
    max_v: float = 2.0
    max_w: float = 3.14
    lookahead: float = 2.0
    planner: str = "astar"
    label_topic: str = "/lics/expert_cmd"

    def check(self) -> TrialNodeConfig:
        for name in ("timeout", "wait_timeout"):
            val = getattr(self, name)
            if not (math.isfinite(val) and val > 0):
                raise TrialNodeError("barn_trial ~%s=%r must be a positive finite number" % (name, val))
        return self


class TrialJudge:
    """The BARN protocol on a stream of world-frame poses (the harness's ``run.py`` loop).

    The spawn, the goal and the score are the world's: BARN's, or for a DynaBARN world (indices 300-359) run.py's
    DynaBARN ones (spawn (11, 0), goal (-9, 0), run.py's ``nav_metric`` of 0.125 for every success).

    Args:
        world: the world (for the spawn, the goal, T*, the index and the name).
        timeout: s from the clock start (from the first pose when the robot never moves).
    """

    def __init__(self, world: World, timeout: float = 100.0) -> None:
        self.world = world
        self.timeout = float(timeout)
        self.dynabarn = is_dynabarn(world)
        self.start = np.array(world_start(world)[:2], dtype=np.float64)
        self.goal = np.array(world_goal(world), dtype=np.float64)
        self.goal_radius = float(world.goal_radius) if self.dynabarn else GOAL_RADIUS  # type: ignore[attr-defined]
        self.t_first: Optional[float] = None
        self.t_start: Optional[float] = None
        self.trajectory: List[Tuple[float, float, float]] = []
        self.velocities: List[Tuple[float, float]] = []
        self.collided = False
        self.collision_point: Optional[np.ndarray] = None
        self.success = False
        self.t_end: Optional[float] = None

    @property
    def done(self) -> bool:
        return self.t_end is not None

    def on_pose(self, t: float, pose_world: Pose2D, velocity: Action = STOP) -> bool:
        """Feeds one pose at ROS time ``t``; returns True once the trial has ended."""
        if self.done:
            return True
        if self.t_first is None:
            self.t_first = t
        self.trajectory.append((pose_world.x, pose_world.y, pose_world.yaw))
        self.velocities.append((velocity.v, velocity.w))
        moved = math.hypot(pose_world.x - self.start[0], pose_world.y - self.start[1])
        if self.t_start is None and moved >= START_DISTANCE:
            self.t_start = t
        if math.hypot(pose_world.x - self.goal[0], pose_world.y - self.goal[1]) < self.goal_radius:
            self.success = True
            self.t_end = t
        elif t - (self.t_start if self.t_start is not None else self.t_first) >= self.timeout:
            self.t_end = t
        return self.done

    def on_collision(self, t: float, point: Optional[np.ndarray] = None) -> None:
        if self.done:
            return
        self.collided = True
        self.collision_point = None if point is None else np.asarray(point, dtype=np.float64).reshape(2)
        self.t_end = t

    def result(self) -> TrialResult:
        """The :class:`~lics.barn.TrialResult` (call once :attr:`done`)."""
        t_end = self.t_end if self.t_end is not None else (self.t_first or 0.0)
        t0 = self.t_start if self.t_start is not None else (self.t_first if self.t_first is not None else t_end)
        elapsed = max(0.0, t_end - t0)
        if self.dynabarn:  # run.py's score for these worlds; T* recorded is the intended 10 s
            t_star = float(self.world.optimal_time())
            nav_metric = harness_nav_metric(self.success, elapsed)
        else:
            try:
                t_star = self.world.optimal_time() if self.world.path_cells is not None else float("nan")
            except ValueError:
                t_star = float("nan")
            nav_metric = score(self.success, elapsed, t_star)
        return TrialResult(
            world_idx=int(self.world.index) if self.world.index is not None else -1,
            success=self.success,
            collided=self.collided and not self.success,
            timeout=not self.success and not self.collided,
            time=float(elapsed),
            nav_metric=nav_metric,
            optimal_time=float(t_star),
            trajectory=np.array(self.trajectory, dtype=np.float64).reshape(-1, 3),
            collision_point=self.collision_point,
            steps=len(self.trajectory),
            velocities=np.array(self.velocities, dtype=np.float64).reshape(-1, 2),
            world_name=self.world.name,
        )


def append_line(path: str, line: str) -> None:
    """Appends ``line`` to ``path`` (one write, so concurrent trials do not interleave), creating folders."""
    folder = os.path.dirname(os.path.abspath(path))
    os.makedirs(folder, exist_ok=True)
    with open(path, "a", encoding="utf-8") as f:
        f.write(line.rstrip("\n") + "\n")


class BarnTrialNode:  # pragma: no cover - exercised by the rostests
    """Runs one trial against the ROS stack."""

    def __init__(self, config: TrialNodeConfig, world: World) -> None:
        import rospy
        from geometry_msgs.msg import PointStamped
        from nav_msgs.msg import Odometry
        from nav_msgs.msg import Path as PathMsg
        from std_msgs.msg import Bool, String

        self.rospy = rospy
        self.cfg = config
        self.world = world
        self.judge = TrialJudge(world, config.timeout)
        self.lock = threading.Lock()
        self.started = False
        self.have_pose = threading.Event()
        self.contact: Optional[np.ndarray] = None
        self.plan = None
        self.dynamics: Optional[dict] = None  # the simulator's dynamics (Dynamics.to_dict()), once received
        self.result_pub = rospy.Publisher("~result", String, queue_size=1, latch=True)
        topic = config.ground_truth_topic or config.odom_topic
        rospy.Subscriber(topic, Odometry, self._on_pose, queue_size=10)
        rospy.Subscriber(config.collision_topic, Bool, self._on_collision, queue_size=10)
        rospy.Subscriber("/barn_sim/collision_point", PointStamped, self._on_contact, queue_size=1)
        rospy.Subscriber(config.plan_topic, PathMsg, self._on_plan, queue_size=1)
        rospy.Subscriber("/barn_sim/dynamics", String, self._on_dynamics, queue_size=1)

    def _on_dynamics(self, msg) -> None:
        import json

        try:
            d = json.loads(msg.data)
        except ValueError:
            d = None
        if isinstance(d, dict) and d.get("name"):
            self.dynamics = d

    @property
    def dynamics_name(self) -> str:
        """The simulator's dynamics label (``gazebo``, ``gazebo+latency=0.1``), or ``unknown`` (not heard)."""
        return str(self.dynamics["name"]) if self.dynamics else "unknown"

    def _on_pose(self, msg) -> None:
        from lics.ros.convert import odometry_to_pose

        pose, vel = odometry_to_pose(msg)
        if not self.cfg.ground_truth_topic:  # odom keeps the world's axes, origin at the spawn
            pose = Pose2D(pose.x + self.judge.start[0], pose.y + self.judge.start[1], pose.yaw)
        self.have_pose.set()
        with self.lock:
            if self.started:
                self.judge.on_pose(msg.header.stamp.to_sec(), pose, vel)

    def _on_collision(self, msg) -> None:
        if not msg.data:
            return
        with self.lock:
            if self.started:
                self.judge.on_collision(self.rospy.get_time(), self.contact)

    def _on_contact(self, msg) -> None:
        self.contact = np.array([msg.point.x, msg.point.y])
        with self.lock:
            if self.judge.collided:
                self.judge.collision_point = self.contact

    def _on_plan(self, msg) -> None:
        from lics.ros.convert import ConversionError, path_from_msg

        try:
            self.plan = path_from_msg(msg)
        except ConversionError:
            pass

    def _send_goal(self) -> None:
        from lics.ros.convert import pose_stamped

        rospy = self.rospy
        g = goal_in_odom(self.world)  # BARN (0, 10); DynaBARN (-20, 0)
        heading = world_start(self.world)[2] if self.judge.dynabarn else math.pi / 2
        target = pose_stamped(Pose2D(float(g[0]), float(g[1]), heading), "odom", rospy.get_time())
        if self.cfg.use_action:
            import actionlib
            from move_base_msgs.msg import MoveBaseAction, MoveBaseGoal

            client = actionlib.SimpleActionClient("move_base", MoveBaseAction)
            if not client.wait_for_server(rospy.Duration(self.cfg.wait_timeout)):
                raise TrialNodeError("no move_base action server after %.0f s" % self.cfg.wait_timeout)
            client.send_goal(MoveBaseGoal(target_pose=target))
            self.client = client  # keep the goal alive
        else:
            from geometry_msgs.msg import PoseStamped

            pub = rospy.Publisher("/move_base_simple/goal", PoseStamped, queue_size=1, latch=True)
            pub.publish(target)
            self.goal_pub = pub
        rospy.loginfo("barn_trial: goal (%.1f, %.1f) in odom sent; world %s", g[0], g[1], self.world.name)

    def run(self) -> TrialResult:
        rospy = self.rospy

        deadline = time.monotonic() + self.cfg.wait_timeout
        while not self.have_pose.wait(0.1):
            if rospy.is_shutdown():
                raise TrialNodeError("shut down before the stack came up")
            if time.monotonic() > deadline:
                raise TrialNodeError("no pose on %s after %.0f s" % (self.cfg.ground_truth_topic or self.cfg.odom_topic,
                                                                     self.cfg.wait_timeout))
        self._send_goal()
        with self.lock:
            self.started = True
        while not rospy.is_shutdown():
            with self.lock:
                if self.judge.done:
                    break
            time.sleep(0.01)
        with self.lock:
            result = self.judge.result()
        line = result.out_line()
        self.result_pub.publish(line)
        if self.cfg.metadata:
            self._publish_metadata(result)
        if self.cfg.out_file:
            append_line(self.cfg.out_file, line)
        if self.cfg.png:
            try:
                from lics.sim.render import render_trial_png

                render_trial_png(self.world, result, self.cfg.png, plan=self.plan)
                rospy.loginfo("barn_trial: trajectory written to %s", self.cfg.png)
            except Exception as exc:  # the result line matters more than the picture
                rospy.logerr("barn_trial: could not write %s: %s", self.cfg.png, exc)
        return result


    def _publish_metadata(self, result: TrialResult) -> None:
        from std_msgs.msg import String

        from lics.data.schema import BagMeta

        cfg = self.cfg
        meta = BagMeta(
            source="sim", expert=cfg.expert, label_topic=cfg.label_topic, world=self.world.name,
            world_index=self.world.index, noise_sigma=cfg.noise_sigma, max_v=cfg.max_v, max_w=cfg.max_w,
            lookahead=cfg.lookahead, planner=cfg.planner, seed=cfg.seed, success=bool(result.success),
            collided=bool(result.collided), timeout=bool(result.timeout), time=float(result.time),
            nav_metric=float(result.nav_metric), steps=int(result.steps),
            extra={"recorded_by": "barn_trial (ROS)", "dynamics": self.dynamics or {"name": "unknown"}},
        )  # fmt: skip
        pub = self.rospy.Publisher("/lics/metadata", String, queue_size=1, latch=True)
        deadline = time.monotonic() + 2.0
        while pub.get_num_connections() == 0 and time.monotonic() < deadline:
            time.sleep(0.02)  # the bag recorder subscribes by name; give it a moment to connect
        pub.publish(String(data=meta.to_json()))
        time.sleep(0.5)  # wall time: the recorder must write it before the launch shuts down
        self.meta_pub = pub


def main(argv: Optional[list] = None) -> int:  # pragma: no cover - the nodes/barn_trial entry point
    import rospy

    from lics.ros.params import ParamError, load_config, rospy_getter
    from lics.ros.rosutil import install_ros_logging
    from lics.ros.worlds import select_world

    rospy.init_node("barn_trial", argv=argv)
    install_ros_logging()
    try:
        cfg = load_config(TrialNodeConfig, rospy_getter("~"))
        world = select_world(cfg.worlds_dir, cfg.world_idx, cfg.seed, cfg.scene)
        node = BarnTrialNode(cfg, world)
        result = node.run()
    except (ParamError, TrialNodeError, ValueError) as exc:
        rospy.logfatal("barn_trial: %s", exc)
        return 1
    line = result.out_line()
    rospy.loginfo("barn_trial: %s (%s, T = %.2f s, T* = %.2f s, dynamics %s)", line, result.outcome, result.time,
                  result.optimal_time, node.dynamics_name)
    if node.judge.dynabarn:
        rospy.loginfo("barn_trial: DynaBARN world: nav_metric %.4f is run.py's for these worlds; with T* = %.0f s "
                      "the score is %.4f", result.nav_metric, result.optimal_time,
                      intended_nav_metric(result.success, result.time))
    sys.stdout.write("BARN result: %s\n" % line)
    sys.stdout.flush()
    time.sleep(0.2)  # let the latched result reach its subscribers (wall time: the clock may have stopped)
    return 0
