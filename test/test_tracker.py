"""The moving-obstacle tracker: velocity from simulated scans, and quiet in static scenes (every world is built
or generated here)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from lics.barn import TrialConfig, run_trial
from lics.planning.base import make_planner
from lics.policies import make_policy
from lics.runtime.tracker import ObstacleTracker, TrackerConfig, TrackerError, segment_scan
from lics.sim import SimConfig, Simulator
from lics.sim.dynamics import resolve_dynamics
from lics.types import Action, Observation, Pose2D
from lics.world import World, generate_world
from lics.world import dynabarn as D
from lics.world.moving import MovingObstacle


def line_obstacle(start, velocity, seconds=40, radius=0.5):
    """A cylinder moving at constant ``velocity`` from ``start``: collinear key frames one second apart (the
    Catmull-Rom tangents inside are then the step itself: constant speed)."""
    t = np.arange(seconds + 1, dtype=np.float64)
    rows = np.stack([t, start[0] + velocity[0] * t, start[1] + velocity[1] * t], axis=1)
    return MovingObstacle(radius=radius, keyframes=rows, loop_s=float(seconds), name="easylibobs_0")


def open_sim(*moving, phase=2.0, seed=0):
    world = World(cylinders=np.zeros((0, 2)), moving=tuple(moving), name="open")
    sim = Simulator(world, SimConfig(dynabarn_phase=phase, dynamics=resolve_dynamics("gazebo")), seed=seed)
    sim.reset(Pose2D(0.0, 0.0, 0.0))
    return sim


@pytest.mark.parametrize("velocity", [(0.0, 1.0), (-1.2, 0.6), (0.6, -0.3), (-1.9, 0.0)])
def test_velocity_of_a_moving_cylinder_is_estimated_from_scans(velocity):
    start = (4.0 - 2.0 * velocity[0], -2.0 * velocity[1])  # at (4, 0) after 2 s of animation
    sim = open_sim(line_obstacle(start, velocity))
    tracker = ObstacleTracker()
    for _ in range(30):  # 1.5 s standing, the obstacle passing in front of the robot
        pose, _vel = sim.odometry()
        tracker.update(sim.scan(), pose)
        sim.step(Action(0.0, 0.0), 0.05)
    moving = tracker.tracks(moving_only=True)
    assert len(moving) == 1
    tr = moving[0]
    true = sim.moving_positions()[0]  # odom = world here (the robot started at the origin)
    # the track is at the last scan's time, one step ago
    assert math.hypot(tr.x + tr.vx * 0.05 - true[0], tr.y + tr.vy * 0.05 - true[1]) < 0.12
    assert math.hypot(tr.vx - velocity[0], tr.vy - velocity[1]) < 0.15
    assert tr.radius == pytest.approx(0.5, abs=0.1)
    # prediction: constant velocity
    ahead = tracker.predict(tracker.stamp + 1.0)
    assert ahead.shape == (1, 2)
    assert ahead[0] == pytest.approx([tr.x + tr.vx, tr.y + tr.vy])
    mask = tracker.moving_mask()
    assert mask.shape == (720,) and 5 < int(mask.sum()) < 200


def test_the_tracker_follows_while_the_robot_drives():
    sim = open_sim(line_obstacle((6.0, -4.0), (0.0, 1.0)), phase=0.0)
    tracker = ObstacleTracker()
    for _ in range(40):
        pose, _vel = sim.odometry()
        tracker.update(sim.scan(), pose)
        sim.step(Action(0.8, 0.0), 0.05)
    moving = tracker.tracks(moving_only=True)
    assert len(moving) == 1
    assert math.hypot(moving[0].vx - 0.0, moving[0].vy - 1.0) < 0.2


def test_a_standing_robot_in_a_dynabarn_field_without_obstacles_has_no_track():
    world = D.DynaBarnWorld(cylinders=np.zeros((0, 2)), walls=D.standard_walls(), index=300, name="world_300",
                            moving=())
    sim = Simulator(world, SimConfig(dynabarn_phase=0.0), seed=1)
    sim.reset(Pose2D(*D.START_WORLD))
    tracker = ObstacleTracker()
    for _ in range(20):
        pose, _vel = sim.odometry()
        tracker.update(sim.scan(), pose)
        sim.step(Action(0.5, 0.3), 0.05)
    assert tracker.tracks() == []  # the walls are long structure


@pytest.mark.parametrize("seed", [1000, 1002])
def test_static_barn_worlds_give_no_moving_track_while_the_robot_drives(seed):
    world = generate_world(seed, index=seed)
    tracker = ObstacleTracker()
    seen = {"steps": 0, "moving": 0, "tracks": 0}

    def feed(rec):
        tracker.update_from(Observation(scan=rec.scan, pose=rec.pose, velocity=rec.velocity, stamp=rec.t))
        seen["steps"] += 1
        seen["tracks"] += len(tracker.tracks())
        seen["moving"] += len(tracker.tracks(moving_only=True))

    policy = make_policy("lics", max_v=2.0, max_w=3.14)
    cfg = TrialConfig(max_v=2.0, seed=seed, sim=SimConfig(dynamics=resolve_dynamics("gazebo")))  # scans lag
    result = run_trial(world, policy, make_planner("reference", world), cfg, on_step=feed)
    assert result.success and seen["steps"] > 50
    assert seen["tracks"] > 0  # the clutter is tracked ...
    assert seen["moving"] == 0  # ... and none of it moves


def test_segmentation_cuts_at_gaps_and_missing_returns():
    angles = np.linspace(-0.05, 0.05, 11)  # 4 cm apart at 4 m
    r = np.array([2.0, 2.0, 2.0, np.inf, 2.0, 2.0, 4.0, 4.0, 4.0, 4.0, 4.0])
    valid = np.isfinite(r)
    assert segment_scan(r, angles, valid, 0.25, 0.03) == [(0, 3), (4, 6), (6, 11)]
    assert segment_scan(r, angles, np.zeros(11, dtype=bool), 0.25, 0.03) == []


def test_a_scan_not_newer_than_the_last_is_ignored_and_bad_config_is_refused():
    sim = open_sim(line_obstacle((4.0, -2.0), (0.0, 1.0)))
    tracker = ObstacleTracker()
    scan = sim.scan()
    pose, _ = sim.odometry()
    tracker.update(scan, pose)
    n = len(tracker.tracks())
    tracker.update(scan, pose)
    assert len(tracker.tracks()) == n == 1 and tracker.tracks()[0].moving is False  # one scan: not confirmed
    tracker.update(scan, Pose2D(float("nan"), 0.0, 0.0), stamp=scan.stamp + 1.0)  # a bad pose: skipped
    assert tracker.stamp == scan.stamp
    with pytest.raises(TrackerError, match="max_extent"):
        TrackerConfig(max_extent=0.0).check()
