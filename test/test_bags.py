"""Demonstration bags: writer, reader, Debian rosbag interoperability, alignment, local-goal edge cases, errors."""

from __future__ import annotations

import dataclasses
import logging
import math
import os

import numpy as np
import pytest

from lics.barn import StepRecord
from lics.data.features import InputSpec, model_input
from lics.data.reader import (
    DemoDataset,
    ReaderConfig,
    ReaderError,
    deserialize_path,
    load_dataset,
    read_bag,
    read_bags,
)
from lics.data.schema import TOPIC_CMD, TOPIC_LABEL, TOPIC_ODOM, TOPIC_PLAN, TOPIC_SCAN, BagMeta
from lics.data.writer import BagWriter, WriterError, serialize_path, typestore, write_trial_bag
from lics.geometry import local_goal
from lics.types import Action, Path, Pose2D, Scan, ScanSpec

rosbag = pytest.importorskip("rosbag")  # Debian's python3-rosbag (the venv sees system site-packages)


def _steps(n=40, plan=None, dt=0.05, beams=720):
    plan = plan if plan is not None else Path(np.stack([np.zeros(101), np.linspace(0.0, 10.0, 101)], 1))
    out = []
    for k in range(n):
        r = np.full(beams, np.inf)
        r[k % beams: k % beams + 30] = 1.0 + 0.01 * k
        out.append(StepRecord(
            t=k * dt, scan=Scan(r, ScanSpec(beams=beams)), pose=Pose2D(0.0, 0.05 * k, math.pi / 2),
            velocity=Action(1.0, 0.0), plan=plan, command=Action(1.0 + 0.01 * k, -0.5 + 0.02 * k),
            executed=Action(1.1, -0.4)))
    return out


def _meta(**kw):
    base = dict(world="world_7", world_index=7, noise_sigma=0.25, success=True, collided=False, steps=40)
    base.update(kw)
    return BagMeta(**base)


def test_path_serialisation_is_byte_identical_to_rosbags():
    ts = typestore()
    pts = np.random.default_rng(0).random((37, 2)) * 10
    raw = serialize_path(pts, 12_345_678_901, "odom", 4)
    msg = ts.deserialize_ros1(raw, "nav_msgs/msg/Path")
    assert bytes(ts.serialize_ros1(msg, "nav_msgs/msg/Path")) == raw
    assert msg.header.stamp.sec == 12 and msg.header.stamp.nanosec == 345_678_901 and len(msg.poses) == 37
    got, frame = deserialize_path(raw)
    assert frame == "odom" and np.array_equal(got, pts)
    empty, _ = deserialize_path(serialize_path(np.zeros((0, 2)), 0, "map"))
    assert empty.shape == (0, 2)


def test_trial_bag_round_trip(tmp_path):
    path = str(tmp_path / "a.bag")
    steps = _steps()
    write_trial_bag(path, steps, _meta())
    assert not os.path.exists(path + ".part")
    s = read_bag(path)
    assert len(s) == 40 and s.label_topic == TOPIC_LABEL
    assert s.meta.world == "world_7" and s.meta.noise_sigma == 0.25 and s.meta.success
    # labels are the expert's command (not the executed one), paired with the scan of the same step
    assert np.allclose(s.actions, [(r.command.v, r.command.w) for r in steps], atol=1e-6)
    assert np.allclose(s.stamps, [r.t for r in steps])
    # inputs are exactly what the runtime builds
    for k in (0, 17, 39):
        x = model_input(steps[k].scan.ranges, 0.1, 30.0, steps[k].plan, steps[k].pose, InputSpec())
        assert np.allclose(s.goals[k], x.goal, atol=1e-6)
        assert np.allclose(s.scans[k].astype(np.float32), x.scan, atol=5e-3)
    assert s.scans.dtype == np.float16 and s.scans.max() <= 5.0


def test_debian_rosbag_reads_our_bags(tmp_path):
    for comp in ("none", "bz2"):
        path = str(tmp_path / ("%s.bag" % comp))
        write_trial_bag(path, _steps(), _meta(), compression=comp)
        bag = rosbag.Bag(path)
        info = bag.get_type_and_topic_info()[1]
        assert info[TOPIC_SCAN].msg_type == "sensor_msgs/LaserScan"
        assert info[TOPIC_ODOM].msg_type == "nav_msgs/Odometry"
        assert info[TOPIC_PLAN].msg_type == "nav_msgs/Path" and info[TOPIC_PLAN].message_count == 1  # unchanged plan
        assert info[TOPIC_LABEL].message_count == 40 and info[TOPIC_CMD].msg_type == "geometry_msgs/Twist"
        msgs = [(topic, msg, t) for topic, msg, t in bag.read_messages(topics=[TOPIC_SCAN, TOPIC_LABEL])]
        bag.close()
        scan = next(m for topic, m, _ in msgs if topic == TOPIC_SCAN)
        assert len(scan.ranges) == 720 and math.isinf(scan.ranges[-1]) and scan.header.frame_id == "front_laser"
        labels = [m for topic, m, _ in msgs if topic == TOPIC_LABEL]
        assert labels[3].linear.x == pytest.approx(1.03) and msgs[-1][2].to_sec() == pytest.approx(39 * 0.05)


def _debian_bag(path, beams=1081, with_joy=True, plan_topic="/move_base/NavfnROS/plan", deadman=lambda k: True):
    """A bag as a real Jackal records it with Debian's rosbag: Hokuyo scan, NavfnROS plan, /cmd_vel, /joy."""
    import rospy
    from geometry_msgs.msg import PoseStamped, Twist
    from nav_msgs.msg import Odometry
    from nav_msgs.msg import Path as PathMsg
    from sensor_msgs.msg import Joy, LaserScan

    bag = rosbag.Bag(path, "w")
    try:
        plan = PathMsg()
        plan.header.frame_id = "odom"
        for y in np.linspace(0.0, 0.5, 11):  # a plan shorter than the lookahead
            p = PoseStamped()
            p.header.frame_id = "odom"
            p.pose.position.x, p.pose.position.y, p.pose.orientation.w = 0.0, float(y), 1.0
            plan.poses.append(p)
        for k in range(30):
            t = rospy.Time(100 + k // 20, (k % 20) * 50_000_000)
            if k == 0:
                plan.header.stamp = t
                bag.write(plan_topic, plan, t)
            od = Odometry()
            od.header.stamp, od.header.frame_id, od.child_frame_id = t, "odom", "base_link"
            od.pose.pose.orientation.z, od.pose.pose.orientation.w = math.sin(math.pi / 4), math.cos(math.pi / 4)
            bag.write("/odometry/filtered", od, t)
            if with_joy:
                joy = Joy()
                joy.header.stamp = t
                joy.axes = [0.0, 0.5, 0.0, -0.25, 0.0, 0.0]
                joy.buttons = [0] * 13
                joy.buttons[4] = 1 if deadman(k) else 0
                bag.write("/joy", joy, t)
            cmd = Twist()
            cmd.linear.x, cmd.angular.z = 0.25, -0.35
            bag.write("/cmd_vel", cmd, t)
            sc = LaserScan()
            sc.header.stamp, sc.header.frame_id = t + rospy.Duration(0, 1_000_000), "front_laser"
            sc.angle_min, sc.angle_max = -2.35619, 2.35619
            sc.angle_increment = (sc.angle_max - sc.angle_min) / (beams - 1)
            sc.range_min, sc.range_max = 0.1, 30.0
            r = np.full(beams, 8.0)
            r[540] = 0.7  # one thin obstacle straight ahead, seen by a single beam
            r[10] = float("nan")
            sc.ranges = r.tolist()
            bag.write("/front/scan", sc, t + rospy.Duration(0, 1_000_000))
    finally:
        bag.close()


def test_debian_rosbag_robot_bag_through_our_reader(tmp_path):
    path = str(tmp_path / "jackal.bag")
    _debian_bag(path, deadman=lambda k: k < 20)
    s = read_bag(path)
    assert s.meta is None and s.label_topic == TOPIC_CMD and s.beams_in == 1081
    assert len(s) == 20 and s.skipped == {"deadman_released": 10}  # only samples with the deadman held
    assert s.scans.shape == (20, 720)
    assert s.scans[0].min() == pytest.approx(0.7, abs=1e-3)  # the single-beam obstacle survives min-pooling
    assert s.scans[0].max() == pytest.approx(5.0)  # clipped; NaN read as free
    assert np.allclose(s.actions, [0.25, -0.35])
    # plan shorter than L: the goal is its last point, (0, 0.5) in odom = straight ahead of a robot facing +y
    assert np.allclose(s.goals, [1.0, 0.0], atol=1e-6)
    # and the same reader on a bag without /joy uses every scan
    path2 = str(tmp_path / "nojoy.bag")
    _debian_bag(path2, with_joy=False, beams=720)
    assert len(read_bag(path2)) == 30


def test_alignment_uses_latest_messages_at_or_before_each_scan(tmp_path):
    path = str(tmp_path / "order.bag")
    plan = Path(np.stack([np.zeros(50), np.linspace(0.0, 10.0, 50)], 1))
    with BagWriter(path) as bag:
        bag.plan(0.0, plan)
        for k in range(10):
            t = 1.0 + 0.1 * k
            bag.twist(TOPIC_LABEL, t, Action(0.1 * k, 0.0))  # label written before its scan
            bag.scan(t, Scan(np.full(720, 2.0)))
            bag.odometry(t - 0.01, Pose2D(0.0, 0.0, math.pi / 2), Action())
        bag.twist(TOPIC_LABEL, 5.0, Action(9.0, 9.0))  # after the last scan: never used
    s = read_bag(path)
    assert np.allclose(s.actions[:, 0], 0.1 * np.arange(10))
    s2 = read_bag(path, ReaderConfig(label_delay=0.1))  # the command that answered each scan 0.1 s later
    assert np.allclose(s2.actions[:9, 0], 0.1 * np.arange(1, 10))


@pytest.mark.parametrize("pts, pose, expect", [
    (np.array([[0.0, 0.5], [0.0, 1.0]]), Pose2D(0, 0, math.pi / 2), (1.0, 0.0)),  # shorter than L: last point
    (np.array([[0.0, -3.0], [0.0, -1.0], [0.0, 0.0], [0.0, 2.5], [0.0, 4.0]]), Pose2D(0, 0, math.pi / 2),
     (1.0, 0.0)),  # plan starting behind the robot: followed forwards
    (np.array([[-3.0, 0.0]]), Pose2D(0, 0, math.pi / 2), (0.0, 1.0)),  # plan behind/left of a robot facing +y
])
def test_reader_local_goal_edge_cases_match_the_shared_function(tmp_path, pts, pose, expect):
    path = str(tmp_path / "g.bag")
    with BagWriter(path) as bag:
        bag.plan(0.0, Path(pts))
        bag.scan(0.1, Scan(np.full(720, 2.0)))
        bag.odometry(0.1, pose, Action())
        bag.twist(TOPIC_CMD, 0.1, Action(0.2, 0.1))
    s = read_bag(path)
    lg = local_goal(Path(pts), pose, 2.0)
    assert np.allclose(s.goals[0], lg.unit, atol=1e-6)
    assert np.allclose(s.goals[0], expect, atol=1e-6)


def test_empty_plan_gives_no_sample_and_a_clear_error(tmp_path):
    path = str(tmp_path / "empty_plan.bag")
    with BagWriter(path) as bag:
        bag.plan(0.0, Path(np.zeros((0, 2))))
        for k in range(3):
            bag.scan(0.1 * k, Scan(np.full(720, 2.0)))
            bag.odometry(0.1 * k, Pose2D(), Action())
            bag.twist(TOPIC_CMD, 0.1 * k, Action(0.2, 0.1))
    with pytest.raises(ReaderError, match="empty_plan.bag: no usable sample out of 3 scans .*empty_plan: 3"):
        read_bag(path)


def test_corrupt_truncated_and_incomplete_bags_give_clear_errors(tmp_path, caplog):
    good = str(tmp_path / "good.bag")
    write_trial_bag(good, _steps(), _meta())
    data = open(good, "rb").read()
    trunc = str(tmp_path / "truncated.bag")
    with open(trunc, "wb") as f:
        f.write(data[: len(data) // 2])
    with pytest.raises(ReaderError, match="truncated.bag is not a readable ROS 1 bag"):
        read_bag(trunc)
    junk = str(tmp_path / "junk.bag")
    with open(junk, "wb") as f:
        f.write(b"not a bag at all" * 100)
    with pytest.raises(ReaderError, match="junk.bag is not a readable ROS 1 bag"):
        read_bag(junk)
    flipped = bytearray(data)
    flipped[len(data) - 200: len(data) - 100] = b"\xff" * 100  # damage the index
    bad = str(tmp_path / "damaged.bag")
    with open(bad, "wb") as f:
        f.write(bytes(flipped))
    with pytest.raises(ReaderError, match="damaged.bag"):
        read_bag(bad)
    noodom = str(tmp_path / "no_odom.bag")
    with BagWriter(noodom) as bag:
        bag.scan(0.0, Scan(np.full(720, 2.0)))
        bag.plan(0.0, Path(np.zeros((2, 2))))
        bag.twist(TOPIC_CMD, 0.0, Action())
    with pytest.raises(ReaderError, match=r"no_odom.bag lacks required topic\(s\) odom \(/odometry/filtered\)"):
        read_bag(noodom)
    with pytest.raises(ReaderError, match="missing.bag: no such bag"):
        read_bag(str(tmp_path / "missing.bag"))
    # a folder with one bad bag: skip it by default (named in the warning, counted), or fail with strict
    with pytest.raises(ReaderError, match="truncated.bag"):
        read_bags([good, trunc], strict=True)
    with caplog.at_level(logging.WARNING, logger="lics.data.reader"):
        ds = read_bags([good, trunc])
    assert len(ds.bags) == 1 and [s["bag"] for s in ds.skipped_bags] == [trunc]
    assert "truncated.bag" in ds.skipped_bags[0]["error"] and "truncated.bag" in caplog.text
    assert "skipped 1 of 2 bags" in caplog.text
    assert len(read_bags([good, trunc], skip_bad=True).bags) == 1  # the older spelling still works
    with pytest.raises(ReaderError, match="none of the 1 bags gave samples"):
        read_bags([trunc])


def test_writer_is_atomic_and_refuses_lz4(tmp_path):
    path = str(tmp_path / "x.bag")
    with pytest.raises(RuntimeError, match="boom"):
        with BagWriter(path) as bag:
            bag.scan(0.0, Scan(np.full(720, 2.0)))
            raise RuntimeError("boom")
    assert not os.path.exists(path) and not os.path.exists(path + ".part")
    with pytest.raises(WriterError, match="lz4"):
        BagWriter(path, compression="lz4")
    write_trial_bag(path, _steps(3), _meta())
    with pytest.raises(WriterError, match="exists"):
        BagWriter(path)


def test_dataset_cache_split_by_world_and_npz_round_trip(tmp_path):
    d = tmp_path / "demos"
    for w in range(4):
        for k in range(2):
            write_trial_bag(str(d / ("world_%04d_a%02d.bag" % (w, k))), _steps(10), _meta(world="world_%d" % w))
    ds = load_dataset(str(d))
    assert len(ds) == 80 and len(ds.bags) == 8
    cache = list((d / ".cache").glob("dataset-*.npz"))
    assert len(cache) == 1
    again = load_dataset(str(d))
    assert np.array_equal(again.scans, ds.scans)
    train, val = ds.split(0.25, by="world", seed=1)
    worlds = np.array([b["world"] for b in ds.bags])
    assert len(val) == 20 and not set(worlds[ds.bag_index[train]]) & set(worlds[ds.bag_index[val]])
    npz = str(tmp_path / "d.npz")
    ds.save(npz)
    back, _ = DemoDataset.load(npz)
    assert np.array_equal(back.actions, ds.actions) and back.bags == ds.bags
    write_trial_bag(str(d / "world_0009_a00.bag"), _steps(5), _meta(world="world_9"))
    assert len(load_dataset(str(d))) == 85  # the cache key changed with the bag list


def test_guide_plan_is_recorded_and_gives_the_local_goal_while_it_guides(tmp_path):
    steps = _steps()
    guide = Path(np.stack([np.linspace(0.0, -5.0, 51), np.full(51, 1.0)], 1))  # off to the side
    steps = [dataclasses.replace(s, guide=guide if 10 <= k < 20 else None) for k, s in enumerate(steps)]
    path = str(tmp_path / "g.bag")
    write_trial_bag(path, steps, _meta())
    s = read_bag(path)
    for k in (5, 12, 19, 25):
        plan = guide if 10 <= k < 20 else steps[k].plan
        x = model_input(steps[k].scan.ranges, 0.1, 30.0, plan, steps[k].pose, InputSpec())
        assert np.allclose(s.goals[k], x.goal, atol=1e-6), k
    assert not np.allclose(s.goals[12], s.goals[25], atol=0.1)
    off = read_bag(path, ReaderConfig(use_guide=False))  # the global plan only
    x = model_input(steps[12].scan.ranges, 0.1, 30.0, steps[12].plan, steps[12].pose, InputSpec())
    assert np.allclose(off.goals[12], x.goal, atol=1e-6)
    # Debian's rosbag sees the guide as a nav_msgs/Path topic: one path when it starts, an empty one when it ends
    with rosbag.Bag(path) as bag:
        msgs = [m for _, m, _ in bag.read_messages(topics=["/lics/guide_plan"])]
    assert [len(m.poses) for m in msgs] == [51, 0]


def test_data_sets_concatenate_with_unique_bag_names_and_a_shared_world_split(tmp_path):
    a = read_bags([_one_bag(tmp_path, "a.bag", "world_1"), _one_bag(tmp_path, "b.bag", "world_2")],
                  root=str(tmp_path))
    b = read_bags([_one_bag(tmp_path, "c.bag", "world_1")], root=str(tmp_path))
    both = DemoDataset.concat([a, b], ["astar", "static"])
    assert len(both) == len(a) + len(b)
    assert [x["name"] for x in both.bags] == ["astar/a.bag", "astar/b.bag", "static/c.bag"]
    assert np.array_equal(both.actions[len(a):], b.actions) and both.bag_index.max() == 2
    tr, va = both.split(0.5, by="world", seed=0)
    worlds = {both.bags[i]["world"] for i in set(both.bag_index[va].tolist())}
    assert len(worlds) == 1 and not worlds & {both.bags[i]["world"] for i in set(both.bag_index[tr].tolist())}
    other = DemoDataset(a.scans, a.goals, a.actions, a.velocities, a.bag_index, a.bags, InputSpec(beams=360))
    with pytest.raises(ReaderError, match="input spec"):
        DemoDataset.concat([a, other])


def _one_bag(tmp_path, name, world):
    path = str(tmp_path / name)
    write_trial_bag(path, _steps(8), _meta(world=world))
    return path
