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
    markers_to_centres,
    obstacle_markers,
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


def test_obstacle_markers_are_cylinders_that_follow_the_moving_obstacles():
    from io import BytesIO

    from visualization_msgs.msg import Marker, MarkerArray

    from lics.world import generate_dynabarn_world

    world = generate_dynabarn_world(3, 300)
    spawn = np.array([11.0, 0.0])
    radii = np.array([o.radius for o in world.moving])
    frames = []
    for t in (0.0, 1.0):
        centres = world.obstacle_positions(t) - spawn  # world -> odom: same axes, origin at the spawn
        msg = obstacle_markers(centres, radii, "odom", 5.0 + t)
        assert isinstance(msg, MarkerArray) and len(msg.markers) == len(world.moving) >= 5
        m = msg.markers[2]
        assert (m.type, m.action, m.id, m.ns, m.header.frame_id) == (Marker.CYLINDER, Marker.ADD, 2,
                                                                       "moving_obstacles", "odom")
        assert m.header.stamp.to_sec() == pytest.approx(5.0 + t)
        assert (m.scale.x, m.scale.y, m.scale.z) == (1.0, 1.0, 1.0) and m.pose.position.z == 0.5
        assert m.pose.orientation.w == 1.0 and m.color.a > 0
        buf = BytesIO()
        msg.serialize(buf)  # a valid message on the wire
        back = MarkerArray().deserialize(buf.getvalue())
        got, got_r = markers_to_centres(back)
        np.testing.assert_allclose(got, centres)
        np.testing.assert_array_equal(got_r, radii)
        frames.append(got)
    moved = np.hypot(*(frames[1] - frames[0]).T)
    assert np.all(moved > 0.1), "every obstacle moves (0.49-1.95 m/s between key frames)"


def test_obstacle_markers_reject_bad_input_and_handle_none():
    assert obstacle_markers(np.zeros((0, 2)), np.zeros(0), "odom", 1.0).markers == []
    with pytest.raises(ConversionError, match="expected"):
        obstacle_markers(np.zeros((3, 2)), np.ones(2), "odom", 1.0)
    with pytest.raises(ConversionError, match="non-finite"):
        obstacle_markers(np.array([[np.nan, 0.0]]), np.ones(1), "odom", 1.0)
    with pytest.raises(ConversionError, match="radii"):
        obstacle_markers(np.zeros((1, 2)), np.zeros(1), "odom", 1.0)
