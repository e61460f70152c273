"""``barn_sim``: the package's simulator behind the BARN Jackal's topics, with a simulated clock.

Publishes ``/front/scan`` (sensor_msgs/LaserScan, frame ``front_laser``), ``/odometry/filtered`` (odom →
base_link), tf ``odom → base_link`` and the static ``base_link → front_laser``, ``/collision`` (std_msgs/Bool,
as the BARN harness reads it), ``/clock`` (the nodes run with ``use_sim_time``), and for the trial judge the
ground truth ``/barn_sim/ground_truth`` (nav_msgs/Odometry in the world frame) and ``/barn_sim/collision_point``.
In a DynaBARN world (indices 300-359: moving cylinders, :mod:`lics.world.dynabarn`) the robot spawns at the
world's own spawn and the node also publishes the moving obstacles where they are at the current simulated time,
as a visualization_msgs/MarkerArray of cylinders in the odom frame on ``~obstacles_topic`` (``/lics/obstacles``),
at ``~obstacles_rate`` Hz of simulated time.
Subscribes ``/cmd_vel``. Simulated time advances at ``real_time_factor`` × wall time (> 1 is faster than real
time) in physics ticks of ``1 / physics_rate`` s; the robot holds the last command (zero after ``cmd_timeout``,
like the Jackal's base controller).

The robot's dynamics (:mod:`lics.sim.dynamics`: command latency, velocity lags, turn gain, scan age) come from
``~dynamics`` (a profile: ``gazebo``, the default, ``ideal`` or ``stress``) with ``~dynamics_opt`` on top
(``"latency=0.1,tau_v=0.25"`` or a dict); the node logs them once and publishes them (JSON of
:meth:`~lics.sim.dynamics.Dynamics.to_dict`, latched) on ``/barn_sim/dynamics``. Scans are stamped with the
time of the sweep (``scan_latency`` before the clock under such dynamics).
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass
from typing import Any, Dict, Optional

import numpy as np

from lics.types import STOP, Action, Pose2D, ScanSpec

__all__ = ["BarnSimNode", "SimNodeConfig", "SimNodeError", "main"]


class SimNodeError(ValueError):
    """Invalid simulator-node parameters."""


@dataclass(frozen=True)
class SimNodeConfig:
    """Parameters of ``barn_sim`` (private namespace).

    Attributes:
        worlds_dir: BARN or DynaBARN folder to load ``world_idx`` from; empty = a generated world (``seed``; a
            DynaBARN-like world for the indices 300-359).
        world_idx: world index (label of a generated world).
        seed: generator seed, and seed of the scan noise.
        scene: a test scene (``empty``, ``wall``) instead of a world.
        real_time_factor: simulated seconds per wall second (> 1 runs faster than real time).
        physics_rate: simulation ticks per simulated second, Hz (the command is applied per tick).
        scan_rate: LiDAR rate, Hz (the BARN Jackal's laser runs at 50 Hz).
        odom_rate: odometry / tf / collision rate, Hz.
        cmd_timeout: a command older than this (sim time) is replaced by zero, s (0 = hold forever).
        scan_noise: σ of the range noise, m.
        beams: LiDAR beam count over the BARN field of view (720; the UST-20LX has 1081).
        clock_start: simulated time of the first tick, s (ROS treats time 0 as "no clock yet").
        odom_frame, base_frame, laser_frame: frame names.
        laser_x, laser_z: laser mount on base_link, m.
        dynamics: the robot's dynamics profile (:data:`lics.sim.dynamics.PROFILES`: ``gazebo``, ``ideal``,
            ``stress``).
        dynamics_opt: overrides of its values: ``"latency=0.1,tau_v=0.25"`` (commas or spaces between
            ``KEY=VALUE`` items), a list of such items, or a dict ``{latency: 0.1}``; empty: none.
        obstacles_topic: MarkerArray of the moving obstacles (DynaBARN worlds only).
        obstacles_rate: how often it is published, Hz of simulated time.
        dynabarn_phase: the moving obstacles' animation time at the start, s; negative = drawn from ``seed`` (the
            animation starts when Gazebo loads the world, so a harness trial starts at a varying phase).
    """

    worlds_dir: str = ""
    world_idx: int = 0
    seed: int = 0
    scene: str = ""
    real_time_factor: float = 1.0
    physics_rate: float = 100.0
    scan_rate: float = 50.0
    odom_rate: float = 50.0
    cmd_timeout: float = 0.25
    scan_noise: float = 0.001
    beams: int = 720
    clock_start: float = 1.0
    odom_frame: str = "odom"
    base_frame: str = "base_link"
    laser_frame: str = "front_laser"
    laser_x: float = 0.055
    laser_z: float = 0.24
    dynamics: str = "gazebo"
    dynamics_opt: Any = ""
    obstacles_topic: str = "/lics/obstacles"
    obstacles_rate: float = 10.0
    dynabarn_phase: float = -1.0

    def check(self) -> SimNodeConfig:
        for name in ("real_time_factor", "physics_rate", "scan_rate", "odom_rate", "clock_start", "obstacles_rate"):
            val = getattr(self, name)
            if not (math.isfinite(val) and val > 0):
                raise SimNodeError("barn_sim ~%s=%r must be a positive finite number" % (name, val))
        if self.scan_rate > self.physics_rate or self.odom_rate > self.physics_rate:
            raise SimNodeError(
                "barn_sim ~scan_rate and ~odom_rate must not exceed ~physics_rate=%r Hz" % self.physics_rate
            )
        if not (math.isfinite(self.cmd_timeout) and self.cmd_timeout >= 0):
            raise SimNodeError("barn_sim ~cmd_timeout=%r must be >= 0 (0 disables it)" % (self.cmd_timeout,))
        if not (math.isfinite(self.scan_noise) and self.scan_noise >= 0):
            raise SimNodeError("barn_sim ~scan_noise=%r must be >= 0" % (self.scan_noise,))
        if self.beams < 2:
            raise SimNodeError("barn_sim ~beams=%r must be >= 2" % (self.beams,))
        if not math.isfinite(self.dynabarn_phase):
            raise SimNodeError("barn_sim ~dynabarn_phase=%r must be a time in s (negative: drawn from ~seed)"
                               % (self.dynabarn_phase,))
        self.resolved_dynamics()
        return self

    def dynamics_overrides(self) -> Dict[str, Any]:
        """``~dynamics_opt`` as a dict (keys and numbers not yet checked: :meth:`resolved_dynamics` does).

        Raises:
            SimNodeError: not a string, a list of strings or a dict; an item without ``=``.
        """
        opt = self.dynamics_opt
        if opt is None or opt == "" or opt == [] or opt == {}:
            return {}
        if isinstance(opt, dict):
            return {str(k).strip(): v for k, v in opt.items()}
        if isinstance(opt, str):
            items = [i for i in opt.replace(",", " ").replace(";", " ").split() if i]
        elif isinstance(opt, (list, tuple)) and all(isinstance(i, str) for i in opt):
            items = [i.strip() for i in opt if i.strip()]
        else:
            raise SimNodeError("barn_sim ~dynamics_opt=%r must be a string \"KEY=VALUE,KEY=VALUE\" "
                               "(e.g. \"latency=0.1,tau_v=0.25\"), a list of KEY=VALUE strings or a dict" % (opt,))
        out: Dict[str, Any] = {}
        for item in items:
            key, sep, val = item.partition("=")
            if not sep or not key.strip():
                raise SimNodeError("barn_sim ~dynamics_opt=%r: item %r must be KEY=VALUE, e.g. \"latency=0.1\""
                                   % (opt, item))
            out[key.strip()] = val.strip()
        return out

    def resolved_dynamics(self):
        """The :class:`lics.sim.dynamics.Dynamics` of ``~dynamics`` + ``~dynamics_opt``.

        Raises:
            SimNodeError: an unknown profile or key, a value that is not a number or out of its range; the text
                names the parameter, the value and what is expected.
        """
        from lics.sim.dynamics import DynamicsError, profile_names, resolve_dynamics

        if not isinstance(self.dynamics, str) or not self.dynamics:
            raise SimNodeError("barn_sim ~dynamics=%r must name a dynamics profile (%s)"
                               % (self.dynamics, ", ".join(profile_names())))
        overrides = self.dynamics_overrides()
        try:
            return resolve_dynamics(self.dynamics, overrides)
        except DynamicsError as exc:
            which = "~dynamics=%r" % self.dynamics if self.dynamics not in profile_names() else \
                "~dynamics_opt=%r" % (self.dynamics_opt,)
            raise SimNodeError("barn_sim %s: %s" % (which, exc)) from None

    def scan_spec(self) -> ScanSpec:
        return ScanSpec(beams=self.beams, mount=Pose2D(self.laser_x, 0.0, 0.0))


class _Every:
    """Fires once every ``period`` of simulated time (no drift: due times advance by whole periods)."""

    def __init__(self, period: float, start: float) -> None:
        self.period = period
        self.next = start

    def __call__(self, t: float) -> bool:
        if t + 1e-9 >= self.next:
            self.next += self.period
            if self.next <= t:
                self.next = t + self.period
            return True
        return False


class BarnSimNode:  # pragma: no cover - exercised by the rostests
    """Runs the :class:`lics.sim.Simulator` loop and publishes the BARN topics."""

    def __init__(self, config: SimNodeConfig) -> None:
        import dataclasses

        import rospy
        import tf2_ros
        from geometry_msgs.msg import PointStamped, Twist
        from nav_msgs.msg import Odometry
        from rosgraph_msgs.msg import Clock
        from sensor_msgs.msg import LaserScan
        from std_msgs.msg import Bool, String
        from visualization_msgs.msg import MarkerArray

        from lics.ros.worlds import select_world, world_start
        from lics.sim import SimConfig, Simulator

        self.rospy = rospy
        self.cfg = config
        self.world = select_world(config.worlds_dir, config.world_idx, config.seed, config.scene)
        self.dynamics = config.resolved_dynamics()
        sim_cfg = dataclasses.replace(SimConfig(), scan=config.scan_spec(), scan_noise=config.scan_noise,
                                      dynamics=self.dynamics,
                                      dynabarn_phase=config.dynabarn_phase if config.dynabarn_phase >= 0 else None)
        self.sim = Simulator(self.world, sim_cfg, seed=config.seed)
        self.sim.reset(Pose2D(*world_start(self.world)))
        self.moving_count = len(self.world.moving)
        self.cmd = STOP
        self.cmd_time = -math.inf
        self.clock_pub = rospy.Publisher("/clock", Clock, queue_size=10)
        self.scan_pub = rospy.Publisher("/front/scan", LaserScan, queue_size=1, tcp_nodelay=True)
        self.odom_pub = rospy.Publisher("/odometry/filtered", Odometry, queue_size=1, tcp_nodelay=True)
        self.truth_pub = rospy.Publisher("/barn_sim/ground_truth", Odometry, queue_size=1)
        self.collision_pub = rospy.Publisher("/collision", Bool, queue_size=1)
        self.contact_pub = rospy.Publisher("/barn_sim/collision_point", PointStamped, queue_size=1, latch=True)
        self.dynamics_pub = rospy.Publisher("/barn_sim/dynamics", String, queue_size=1, latch=True)
        self.dynamics_pub.publish(String(data=json.dumps(self.dynamics.to_dict(), sort_keys=True)))
        self.obstacles_pub = None
        if self.moving_count:
            self.obstacles_pub = rospy.Publisher(config.obstacles_topic, MarkerArray, queue_size=1, latch=True)
        self.tf_pub = tf2_ros.TransformBroadcaster()
        self.static_tf = tf2_ros.StaticTransformBroadcaster()
        rospy.Subscriber("/cmd_vel", Twist, self._on_cmd, queue_size=1, tcp_nodelay=True)
        self._msgs = (Clock, Bool)
        rospy.loginfo(
            "barn_sim: %s (%d cylinders), %.1fx real time, scan %g Hz, physics %g Hz",
            self.world.name, self.world.cylinders.shape[0], config.real_time_factor, config.scan_rate,
            config.physics_rate,
        )  # fmt: skip
        if self.moving_count:
            rospy.loginfo("barn_sim: %d moving obstacles, animation time %.2f s at the start; markers on %s",
                          self.moving_count, self.sim.animation_time, config.obstacles_topic)
        d = self.dynamics
        rospy.loginfo(
            "barn_sim: dynamics %s: latency %g s, tau_v %g s, tau_w %g s, w_gain %g, scan_latency %g s, "
            "max_acc_v %g m/s^2, max_acc_w %g rad/s^2", d.name, d.latency, d.tau_v, d.tau_w, d.w_gain,
            d.scan_latency, d.max_acc_v, d.max_acc_w,
        )  # fmt: skip

    def _on_cmd(self, msg) -> None:
        self.cmd = Action(float(msg.linear.x), float(msg.angular.z))
        self.cmd_time = self.sim.time

    def _publish_obstacles(self, origin: Pose2D, t: float) -> None:
        from lics.ros.convert import obstacle_markers

        # The world's axes with the origin at the spawn: the odom frame of an odometry without drift.
        centres = self.sim.moving_positions() - np.array([origin.x, origin.y])
        self.obstacles_pub.publish(obstacle_markers(centres, self.sim.moving_radii, self.cfg.odom_frame, t))

    def run(self) -> None:
        from lics.ros.convert import odometry_msg, point_stamped, scan_to_msg, time_from_sec, transform_stamped

        rospy, cfg, sim = self.rospy, self.cfg, self.sim
        clock_cls, bool_cls = self._msgs
        dt = 1.0 / cfg.physics_rate
        t0 = cfg.clock_start
        self.static_tf.sendTransform(
            transform_stamped(cfg.base_frame, cfg.laser_frame, Pose2D(cfg.laser_x, 0.0, 0.0), t0, z=cfg.laser_z)
        )
        scan_due = _Every(1.0 / cfg.scan_rate, t0)
        odom_due = _Every(1.0 / cfg.odom_rate, t0)
        obstacles_due = _Every(1.0 / cfg.obstacles_rate, t0)
        origin = sim.pose_world
        wall0 = time.monotonic()
        sim_at_wall0 = 0.0
        reported_collision = False
        last_lag_warn = -math.inf
        while not rospy.is_shutdown():
            t = t0 + sim.time
            self.clock_pub.publish(clock_cls(clock=time_from_sec(t)))
            if odom_due(t):
                pose, vel = sim.odometry()
                self.odom_pub.publish(odometry_msg(pose, vel, t, cfg.odom_frame, cfg.base_frame))
                self.tf_pub.sendTransform(transform_stamped(cfg.odom_frame, cfg.base_frame, pose, t))
                truth = sim.pose_world
                self.truth_pub.publish(odometry_msg(truth, sim.velocity, t, "world", cfg.base_frame))
                self.collision_pub.publish(bool_cls(data=bool(sim.collided)))
            if self.obstacles_pub is not None and obstacles_due(t):
                self._publish_obstacles(origin, t)
            if sim.collided and not reported_collision:
                reported_collision = True
                p = sim.collision_point if sim.collision_point is not None else (origin.x, origin.y)
                self.contact_pub.publish(point_stamped(float(p[0]), float(p[1]), "world", t))
                rospy.logwarn("barn_sim: collision at (%.2f, %.2f) in the world frame, t = %.2f s", p[0], p[1], t)
            if scan_due(t):
                scan = sim.scan()  # stamped when it was swept: scan_latency ago under such dynamics
                self.scan_pub.publish(scan_to_msg(scan, cfg.laser_frame, t0 + scan.stamp))
            cmd = self.cmd
            if cfg.cmd_timeout > 0 and sim.time - self.cmd_time > cfg.cmd_timeout:
                cmd = STOP
            sim.step(cmd, dt)
            # Pace simulated time against the wall clock; if the machine cannot keep up, run as fast as it can.
            ahead = (sim.time - sim_at_wall0) / cfg.real_time_factor - (time.monotonic() - wall0)
            if ahead > 0:
                time.sleep(ahead)
            elif ahead < -0.5:
                now = time.monotonic()
                if now - last_lag_warn > 10.0:
                    rospy.logwarn("barn_sim: cannot keep %.1fx real time; running as fast as possible",
                                  cfg.real_time_factor)
                    last_lag_warn = now
                wall0, sim_at_wall0 = now, sim.time


def main(argv: Optional[list] = None) -> int:  # pragma: no cover - the nodes/barn_sim entry point
    import rospy

    from lics.ros.params import ParamError, load_config, rospy_getter
    from lics.ros.rosutil import install_ros_logging

    rospy.init_node("barn_sim", argv=argv)
    install_ros_logging()
    try:
        cfg = load_config(SimNodeConfig, rospy_getter("~"))
        node = BarnSimNode(cfg)
    except (ParamError, ValueError) as exc:
        rospy.logfatal("barn_sim: %s", exc)
        return 1
    try:
        node.run()
    except rospy.ROSInterruptException:
        pass
    return 0
