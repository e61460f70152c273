"""Conversions between ROS messages and the core types (no rospy: only the message classes and genpy).

Every function is pure, so it is tested with real message classes and no ROS master. Frames follow REP 105:
``odom`` (the odometry frame), ``base_link`` (the robot, x forward), the laser's own frame for scans.
"""

from __future__ import annotations

import math
from typing import Optional, Tuple

import genpy
import numpy as np
from geometry_msgs.msg import (
    Point,
    PointStamped,
    Pose,
    PoseStamped,
    Quaternion,
    Transform,
    TransformStamped,
    Twist,
    Vector3,
)
from nav_msgs.msg import Odometry
from nav_msgs.msg import Path as PathMsg
from sensor_msgs.msg import LaserScan
from visualization_msgs.msg import Marker, MarkerArray

from lics.types import Action, Path, Pose2D, Scan, ScanSpec

__all__ = [
    "ConversionError",
    "action_to_twist",
    "arc_points",
    "markers_to_centres",
    "obstacle_markers",
    "odometry_msg",
    "odometry_to_pose",
    "path_from_msg",
    "path_to_msg",
    "point_stamped",
    "pose2d_from_pose",
    "pose2d_from_transform",
    "pose_stamped",
    "quaternion_from_yaw",
    "scan_from_msg",
    "scan_to_msg",
    "stamp_to_sec",
    "time_from_sec",
    "transform_stamped",
    "twist_to_action",
    "yaw_from_quaternion",
]


_ORIGIN = Pose2D()


class ConversionError(ValueError):
    """A message that cannot be converted (wrong frame, too few beams, non-finite values); the text says which."""


def time_from_sec(t: float) -> genpy.Time:
    """``genpy.Time`` (the type of ``header.stamp``) from seconds."""
    return genpy.Time.from_sec(max(0.0, float(t)))


def stamp_to_sec(stamp: genpy.Time) -> float:
    return float(stamp.to_sec())


def yaw_from_quaternion(q: Quaternion) -> float:
    """Yaw (rotation about z) of a quaternion, rad; roll and pitch are ignored (planar robot)."""
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def quaternion_from_yaw(yaw: float) -> Quaternion:
    return Quaternion(0.0, 0.0, math.sin(0.5 * yaw), math.cos(0.5 * yaw))


def pose2d_from_pose(pose: Pose) -> Pose2D:
    return Pose2D(float(pose.position.x), float(pose.position.y), yaw_from_quaternion(pose.orientation))


def pose2d_from_transform(transform: Transform) -> Pose2D:
    """The planar part of a ``geometry_msgs/Transform`` (child frame expressed in the parent)."""
    t = transform.translation
    return Pose2D(float(t.x), float(t.y), yaw_from_quaternion(transform.rotation))


def transform_stamped(parent: str, child: str, pose: Pose2D, stamp: float, z: float = 0.0) -> TransformStamped:
    """``parent → child`` with ``pose`` the child frame in the parent."""
    msg = TransformStamped()
    msg.header.stamp = time_from_sec(stamp)
    msg.header.frame_id = parent
    msg.child_frame_id = child
    msg.transform = Transform(Vector3(pose.x, pose.y, z), quaternion_from_yaw(pose.yaw))
    return msg


def scan_from_msg(msg: LaserScan, mount: Pose2D = _ORIGIN) -> Scan:
    """A :class:`Scan` with the message's own geometry.

    The field of view is taken from ``angle_min`` and ``angle_increment`` (``angle_max`` of real drivers is
    sometimes off by one beam). Ranges are kept as they are (nan / inf / out of limits mean "no return";
    consumers clean them).

    Args:
        msg: the scan.
        mount: the laser frame in base_link (from tf).

    Raises:
        ConversionError: fewer than 2 beams, or a non-finite / zero angle increment or range limit.
    """
    ranges = np.asarray(msg.ranges, dtype=np.float64)
    n = int(ranges.shape[0])
    if n < 2:
        raise ConversionError("scan in frame %r has %d beams; need at least 2" % (msg.header.frame_id, n))
    inc = float(msg.angle_increment)
    if not (math.isfinite(inc) and inc != 0.0 and math.isfinite(msg.angle_min)):
        raise ConversionError(
            "scan in frame %r has angle_min=%r, angle_increment=%r" % (msg.header.frame_id, msg.angle_min, inc)
        )
    if not (math.isfinite(msg.range_min) and math.isfinite(msg.range_max) and 0.0 <= msg.range_min < msg.range_max):
        raise ConversionError(
            "scan in frame %r has range_min=%r, range_max=%r" % (msg.header.frame_id, msg.range_min, msg.range_max)
        )
    spec = ScanSpec(
        beams=n,
        angle_min=float(msg.angle_min),
        angle_max=float(msg.angle_min) + inc * (n - 1),
        range_min=float(msg.range_min),
        range_max=float(msg.range_max),
        mount=mount,
    )
    return Scan(ranges, spec, stamp_to_sec(msg.header.stamp))


def scan_to_msg(scan: Scan, frame_id: str = "front_laser", stamp: Optional[float] = None) -> LaserScan:
    """A ``sensor_msgs/LaserScan`` of ``scan`` (ranges as float32; ``inf`` stays ``inf``)."""
    spec = scan.spec
    msg = LaserScan()
    msg.header.stamp = time_from_sec(scan.stamp if stamp is None else stamp)
    msg.header.frame_id = frame_id
    msg.angle_min = spec.angle_min
    msg.angle_max = spec.angle_max
    msg.angle_increment = spec.angle_increment
    msg.range_min = spec.range_min
    msg.range_max = spec.range_max
    msg.ranges = np.asarray(scan.ranges, dtype=np.float32).tolist()
    return msg


def odometry_to_pose(msg: Odometry) -> Tuple[Pose2D, Action]:
    """Pose of the child frame in the odometry frame and the body-frame velocity ``(v, w)``.

    Raises:
        ConversionError: a non-finite pose or velocity.
    """
    pose = pose2d_from_pose(msg.pose.pose)
    vel = Action(float(msg.twist.twist.linear.x), float(msg.twist.twist.angular.z))
    if not all(math.isfinite(x) for x in (pose.x, pose.y, pose.yaw, vel.v, vel.w)):
        raise ConversionError("odometry has non-finite values: pose %s, velocity %s" % (pose, vel))
    return pose, vel


def odometry_msg(
    pose: Pose2D, velocity: Action, stamp: float, frame_id: str = "odom", child_frame_id: str = "base_link"
) -> Odometry:
    msg = Odometry()
    msg.header.stamp = time_from_sec(stamp)
    msg.header.frame_id = frame_id
    msg.child_frame_id = child_frame_id
    msg.pose.pose.position = Point(pose.x, pose.y, 0.0)
    msg.pose.pose.orientation = quaternion_from_yaw(pose.yaw)
    msg.twist.twist.linear.x = velocity.v
    msg.twist.twist.angular.z = velocity.w
    return msg


def path_from_msg(msg: PathMsg, expected_frame: Optional[str] = None) -> Path:
    """A :class:`Path` of the poses' positions, in the message's frame.

    Args:
        msg: the plan.
        expected_frame: if given, the message must be in this frame (no transform is done here).

    Raises:
        ConversionError: an empty ``frame_id``, another frame than ``expected_frame``, or non-finite points.
    """
    frame = msg.header.frame_id.lstrip("/")
    if not frame and msg.poses:
        frame = msg.poses[0].header.frame_id.lstrip("/")
    if not frame:
        raise ConversionError("plan has no frame_id")
    if expected_frame is not None and frame != expected_frame.lstrip("/"):
        raise ConversionError("plan is in frame %r, expected %r" % (frame, expected_frame))
    pts = np.array([[p.pose.position.x, p.pose.position.y] for p in msg.poses], dtype=np.float64).reshape(-1, 2)
    if not np.isfinite(pts).all():
        raise ConversionError("plan in frame %r has non-finite points" % frame)
    return Path(pts, frame, stamp_to_sec(msg.header.stamp))


def path_to_msg(path: Path, stamp: Optional[float] = None, frame_id: Optional[str] = None) -> PathMsg:
    """A ``nav_msgs/Path``; each pose faces the next point (the last keeps the previous heading)."""
    pts = np.asarray(path.points, dtype=np.float64).reshape(-1, 2)
    msg = PathMsg()
    msg.header.stamp = time_from_sec(path.stamp if stamp is None else stamp)
    msg.header.frame_id = frame_id or path.frame_id
    yaw = 0.0
    for i in range(pts.shape[0]):
        if i + 1 < pts.shape[0]:
            d = pts[i + 1] - pts[i]
            if d[0] != 0.0 or d[1] != 0.0:
                yaw = math.atan2(d[1], d[0])
        ps = PoseStamped()
        ps.header = msg.header
        ps.pose.position = Point(float(pts[i, 0]), float(pts[i, 1]), 0.0)
        ps.pose.orientation = quaternion_from_yaw(yaw)
        msg.poses.append(ps)
    return msg


def twist_to_action(msg: Twist) -> Action:
    return Action(float(msg.linear.x), float(msg.angular.z))


def action_to_twist(action: Action) -> Twist:
    msg = Twist()
    msg.linear.x = float(action.v)
    msg.angular.z = float(action.w)
    return msg


def pose_stamped(pose: Pose2D, frame_id: str, stamp: float) -> PoseStamped:
    msg = PoseStamped()
    msg.header.stamp = time_from_sec(stamp)
    msg.header.frame_id = frame_id
    msg.pose.position = Point(pose.x, pose.y, 0.0)
    msg.pose.orientation = quaternion_from_yaw(pose.yaw)
    return msg


def point_stamped(x: float, y: float, frame_id: str, stamp: float) -> PointStamped:
    msg = PointStamped()
    msg.header.stamp = time_from_sec(stamp)
    msg.header.frame_id = frame_id
    msg.point = Point(float(x), float(y), 0.0)
    return msg


def arc_points(pose: Pose2D, action: Action, duration: float, samples: int = 11) -> np.ndarray:
    """Where the robot would be, held at ``action`` from ``pose``, at ``samples`` times in ``[0, duration]``.

    Returns:
        ``(samples, 2)`` in the frame of ``pose``.
    """
    ts = np.linspace(0.0, duration, max(2, samples))
    v, w = action.v, action.w
    if abs(w) < 1e-9:
        local = np.stack([v * ts, np.zeros_like(ts)], axis=1)
    else:
        local = np.stack([v / w * np.sin(w * ts), v / w * (1.0 - np.cos(w * ts))], axis=1)
    return pose.to_parent(local)



OBSTACLE_COLOR = (0.9, 0.2, 0.1, 0.8)
"""RGBA of the moving obstacles' markers (Gazebo/Red, as the DynaBARN world files paint them)."""


def obstacle_markers(
    centres: np.ndarray,
    radii: np.ndarray,
    frame_id: str,
    stamp: float,
    height: float = 1.0,
    ns: str = "moving_obstacles",
    color: Tuple[float, float, float, float] = OBSTACLE_COLOR,
) -> MarkerArray:
    """The moving obstacles as a ``visualization_msgs/MarkerArray`` of upright cylinders.

    Marker ``i`` (namespace ``ns``, id ``i``) is obstacle ``i``, so each message moves the previous one's markers
    in RViz; the cylinders stand on the ground (centre at ``height / 2``).

    Args:
        centres: ``(k, 2)`` obstacle centres in ``frame_id``, m.
        radii: ``(k,)`` radii, m.
        frame_id: the frame of ``centres`` (the simulator's odom frame).
        stamp: ROS time of the positions, s.
        height: cylinder height, m (the DynaBARN cylinders are 1 m high).

    Raises:
        ConversionError: shapes that do not match, non-finite centres, radii that are not positive.
    """
    pts = np.asarray(centres, dtype=np.float64)
    r = np.asarray(radii, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 2 or r.shape != (pts.shape[0],):
        raise ConversionError("obstacle centres %s and radii %s: expected (k, 2) and (k,)"
                              % (pts.shape, r.shape))
    if not np.isfinite(pts).all():
        raise ConversionError("obstacle centres in frame %r have non-finite values" % frame_id)
    if not (np.isfinite(r).all() and (r > 0).all()):
        raise ConversionError("obstacle radii must be positive and finite, got %s" % r[~(np.isfinite(r) & (r > 0))])
    if not (math.isfinite(height) and height > 0):
        raise ConversionError("obstacle marker height %r must be positive" % (height,))
    out = MarkerArray()
    t = time_from_sec(stamp)
    for i in range(pts.shape[0]):
        m = Marker()
        m.header.stamp = t
        m.header.frame_id = frame_id
        m.ns = ns
        m.id = i
        m.type = Marker.CYLINDER
        m.action = Marker.ADD
        m.pose.position = Point(float(pts[i, 0]), float(pts[i, 1]), 0.5 * float(height))
        m.pose.orientation = Quaternion(0.0, 0.0, 0.0, 1.0)
        m.scale = Vector3(2.0 * float(r[i]), 2.0 * float(r[i]), float(height))
        m.color.r, m.color.g, m.color.b, m.color.a = (float(c) for c in color)
        out.markers.append(m)
    return out


def markers_to_centres(msg: MarkerArray, ns: str = "moving_obstacles") -> Tuple[np.ndarray, np.ndarray]:
    """``(centres (k, 2), radii (k,))`` of the cylinder markers of ``ns`` in ``msg``, by id (the inverse of
    :func:`obstacle_markers`)."""
    ms = sorted((m for m in msg.markers if m.ns == ns and m.type == Marker.CYLINDER and m.action == Marker.ADD),
                key=lambda m: m.id)
    centres = np.array([[m.pose.position.x, m.pose.position.y] for m in ms], dtype=np.float64).reshape(-1, 2)
    radii = np.array([0.5 * m.scale.x for m in ms], dtype=np.float64)
    return centres, radii
