"""Message conversions of lics.ros with the real ROS message classes (no master needed)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from geometry_msgs.msg import Twist
from nav_msgs.msg import Path as PathMsg
from sensor_msgs.msg import LaserScan

from lics.ros.convert import (
    ConversionError,
    action_to_twist,
    arc_points,
    odometry_msg,
    odometry_to_pose,
    path_from_msg,
    path_to_msg,
    pose2d_from_transform,
    quaternion_from_yaw,
    scan_from_msg,
    scan_to_msg,
    transform_stamped,
    twist_to_action,
    yaw_from_quaternion,
)
from lics.types import BARN_SCAN, Action, Path, Pose2D, Scan


@pytest.mark.parametrize("yaw", [0.0, 1.57, -3.0, math.pi - 1e-9, 2.5])
def test_quaternion_round_trip(yaw):
    assert yaw_from_quaternion(quaternion_from_yaw(yaw)) == pytest.approx(yaw)


def test_scan_round_trip_keeps_geometry_and_inf():
    ranges = np.linspace(0.2, 10.0, BARN_SCAN.beams)
    ranges[5] = np.inf
    scan = Scan(ranges, BARN_SCAN, stamp=12.5)
    msg = scan_to_msg(scan, "front_laser")
    assert isinstance(msg, LaserScan) and msg.header.frame_id == "front_laser"
    assert msg.header.stamp.to_sec() == pytest.approx(12.5)
    back = scan_from_msg(msg, Pose2D(0.055, 0.0, 0.0))
    assert back.spec.beams == 720
    assert back.spec.angle_min == pytest.approx(BARN_SCAN.angle_min, abs=1e-6)
    assert back.spec.angle_increment == pytest.approx(BARN_SCAN.angle_increment, rel=1e-6)
    assert back.spec.mount == Pose2D(0.055, 0.0, 0.0)
    assert np.isinf(back.ranges[5])
    assert back.ranges[100] == pytest.approx(ranges[100], rel=1e-6)  # float32 on the wire


def test_scan_geometry_comes_from_the_increment_not_angle_max():
    msg = LaserScan()
    msg.header.frame_id = "laser"
    msg.angle_min, msg.angle_increment, msg.angle_max = -1.0, 0.5, 9.0  # angle_max is wrong
    msg.range_min, msg.range_max = 0.1, 10.0
    msg.ranges = [1.0] * 5
    scan = scan_from_msg(msg)
    assert scan.spec.angle_max == pytest.approx(1.0)
    assert scan.spec.angles().tolist() == pytest.approx([-1.0, -0.5, 0.0, 0.5, 1.0])


@pytest.mark.parametrize(
    "field, value, beams",
    [("angle_increment", 0.0, 5), ("angle_increment", float("nan"), 5), ("range_max", 0.0, 5), (None, None, 1)],
)
def test_bad_scan_messages_raise_with_the_frame(field, value, beams):
    msg = LaserScan()
    msg.header.frame_id = "front_laser"
    msg.angle_min, msg.angle_increment = -1.0, 0.5
    msg.range_min, msg.range_max = 0.1, 10.0
    msg.ranges = [1.0] * beams
    if field:
        setattr(msg, field, value)
    with pytest.raises(ConversionError, match="front_laser"):
        scan_from_msg(msg)


def test_odometry_round_trip_and_nan_rejected():
    msg = odometry_msg(Pose2D(1.0, -2.0, 0.7), Action(0.5, -0.2), 3.0)
    assert (msg.header.frame_id, msg.child_frame_id) == ("odom", "base_link")
    pose, vel = odometry_to_pose(msg)
    assert (pose.x, pose.y) == (1.0, -2.0) and pose.yaw == pytest.approx(0.7)
    assert vel == Action(0.5, -0.2)
    msg.pose.pose.position.x = float("nan")
    with pytest.raises(ConversionError, match="non-finite"):
        odometry_to_pose(msg)


def test_path_round_trip_and_frame_check():
    pts = np.array([[0.0, 0.0], [0.0, 1.0], [1.0, 2.0]])
    msg = path_to_msg(Path(pts, "odom", 2.0))
    assert isinstance(msg, PathMsg) and msg.header.frame_id == "odom" and len(msg.poses) == 3
    assert yaw_from_quaternion(msg.poses[0].pose.orientation) == pytest.approx(math.pi / 2)
    back = path_from_msg(msg, expected_frame="odom")
    assert back.frame_id == "odom" and np.allclose(back.points, pts)
    with pytest.raises(ConversionError, match="'odom', expected 'map'"):
        path_from_msg(msg, expected_frame="map")
    msg.header.frame_id = ""
    for p in msg.poses:
        p.header.frame_id = ""
    with pytest.raises(ConversionError, match="no frame_id"):
        path_from_msg(msg)


def test_empty_path_converts_to_empty():
    msg = PathMsg()
    msg.header.frame_id = "/odom"
    path = path_from_msg(msg)
    assert len(path) == 0 and path.frame_id == "odom"


def test_twist_and_transform():
    assert twist_to_action(action_to_twist(Action(0.3, -1.2))) == Action(0.3, -1.2)
    assert isinstance(action_to_twist(Action()), Twist)
    tf = transform_stamped("base_link", "front_laser", Pose2D(0.055, 0.0, 0.1), 1.0, z=0.24)
    mount = pose2d_from_transform(tf.transform)
    assert (mount.x, mount.y) == (0.055, 0.0) and mount.yaw == pytest.approx(0.1)
    assert tf.transform.translation.z == 0.24


def test_arc_points_follow_the_unicycle():
    pose = Pose2D(1.0, 2.0, math.pi / 2)
    straight = arc_points(pose, Action(1.0, 0.0), 1.0, 3)
    assert np.allclose(straight, [[1.0, 2.0], [1.0, 2.5], [1.0, 3.0]])
    turn = arc_points(Pose2D(), Action(1.0, 1.0), math.pi, 5)
    assert np.allclose(turn[-1], [0.0, 2.0], atol=1e-9)  # half a circle of radius 1
