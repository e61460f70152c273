"""The reference-path planner (the paper's "static" plan), the straight segment and the old planner name."""

from __future__ import annotations

import logging
import os

import numpy as np
import pytest

from lics.barn import TrialConfig, goal_odom, run_trial
from lics.planning.base import PlannerError, canonical_planner, make_planner, planner_names
from lics.planning.reference import densify, reference_path_odom
from lics.policies import make_policy
from lics.types import Pose2D
from lics.world import BARN_START_WORLD, World, generate_world


def test_planner_names_and_the_old_name():
    assert planner_names() == ["astar", "reference", "straight"]
    assert canonical_planner("static") == "straight" and canonical_planner("reference") == "reference"


def test_static_still_builds_the_straight_segment_and_warns(caplog):
    with caplog.at_level(logging.WARNING, logger="lics.planning.base"):
        p = make_planner("static")
    assert p.name == "straight"
    assert "reference" in caplog.text and "old name" in caplog.text
    p.reset(Pose2D(0.0, 0.0, 1.57), goal_odom())
    pts = p.update(None, Pose2D(0.0, 0.0, 1.57), 0.0).points
    assert np.allclose(pts[0], [0, 0]) and np.allclose(pts[-1], goal_odom()) and np.allclose(pts[:, 0], 0.0)


def test_densify_keeps_every_vertex_and_bounds_the_spacing():
    pts = np.array([[0.0, 0.0], [0.0, 0.0], [0.3, 0.0], [0.3, 0.45]])
    d = densify(pts, 0.1)
    steps = np.hypot(*np.diff(d, axis=0).T)
    assert steps.max() <= 0.1 + 1e-12 and steps.min() > 0
    for v in pts[1:]:
        assert np.min(np.hypot(*(d - v).T)) < 1e-12
    assert np.allclose(d[0], pts[0]) and np.allclose(d[-1], pts[-1])


def test_reference_plan_is_the_worlds_path_in_odom():
    world = generate_world(5)
    planner = make_planner("reference", world=world, spacing=0.05)
    planner.reset(Pose2D(0.0, 0.0, 1.57), goal_odom())
    plan = planner.update(None, Pose2D(1.0, 2.0, 0.0), 3.0)  # never replanned: the pose does not matter
    pts = plan.points
    assert plan.frame_id == "odom"
    assert np.allclose(pts[0], [0.0, 0.0]) and np.allclose(pts[-1], goal_odom())
    # every cell centre of path_N.npy is on the plan, shifted by the spawn point
    centres = world.path_points() - np.array(BARN_START_WORLD[:2])
    dist = np.min(np.hypot(pts[None, :, 0] - centres[:, None, 0], pts[None, :, 1] - centres[:, None, 1]), axis=1)
    assert dist.max() < 1e-9
    assert np.hypot(*np.diff(pts, axis=0).T).max() <= 0.05 + 1e-9
    assert planner.update(None, Pose2D(0.0, 0.0, 0.0), 9.0) is plan


def test_reference_plan_without_a_world_or_a_path_says_so():
    planner = make_planner("reference")  # building without a world only checks the options
    with pytest.raises(PlannerError, match="needs the world"):
        planner.reset(Pose2D(0.0, 0.0, 1.57), goal_odom())
    bare = World(cylinders=np.zeros((0, 2)), name="bare")
    with pytest.raises(PlannerError, match="bare has none"):
        reference_path_odom(bare)
    with pytest.raises(PlannerError, match="spacing"):
        make_planner("reference", spacing=0.0)


def test_reference_planner_loads_the_world_itself_for_the_ros_node(tmp_path):
    from lics.world import write_world

    world = generate_world(2, index=4)
    write_world(world, tmp_path, 4)
    planner = make_planner("reference", worlds_dir=str(tmp_path), world_idx=4)
    planner.reset(Pose2D(0.0, 0.0, 1.57), goal_odom())
    assert np.allclose(planner.update(None, Pose2D(0.0, 0.0, 0.0), 0.0).points, reference_path_odom(world))


def test_a_trial_with_the_reference_plan_reaches_the_goal():
    world = generate_world(3)
    r = run_trial(world, make_policy("fsmt", max_v=1.4, max_w=3.14), make_planner("reference", world=world),
                  TrialConfig(max_v=1.4, max_w=3.14, seed=0))
    assert r.success, r.out_line()


def test_the_recorder_follows_the_reference_plan(tmp_path):
    from lics.data.reader import read_bag
    from lics.data.record import RecordConfig, record
    from lics.ros.worlds import scene_world
    from lics.world import write_world

    worlds = tmp_path / "worlds"
    write_world(scene_world("empty", 0), worlds, 0)  # no obstacle: the goal-seeking test expert succeeds
    out = str(tmp_path / "demos")
    cfg = RecordConfig(expert="goal", planner="reference", trials=1, max_attempts=2, noise=0.0, max_v=1.0, max_w=1.0)
    s = record(str(worlds), [0], out, cfg, workers=1)
    assert s["bags_written"] == 1, s
    bag = read_bag(os.path.join(out, sorted(f for f in os.listdir(out) if f.endswith(".bag"))[0]))
    assert bag.meta.planner == "reference" and bag.meta.success and len(bag) > 20
