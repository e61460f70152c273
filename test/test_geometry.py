"""Local goal, scan cleaning and resampling: the shared geometry of node, dataset and simulator."""

from __future__ import annotations

import math

import numpy as np
import pytest

from lics.geometry import clean_ranges, local_goal, resample_ranges
from lics.types import Path, Pose2D


def test_local_goal_first_point_beyond_lookahead():
    plan = Path(np.array([[0.0, y] for y in np.arange(0.0, 10.01, 0.5)]))
    lg = local_goal(plan, Pose2D(0.0, 0.0, math.pi / 2), 2.0)
    assert lg.valid
    assert lg.x == pytest.approx(2.0) and lg.y == pytest.approx(0.0, abs=1e-12)
    assert lg.unit == pytest.approx((1.0, 0.0))


def test_local_goal_plan_shorter_than_lookahead_takes_last_point():
    plan = Path(np.array([[0.0, 0.0], [0.5, 0.5]]))
    lg = local_goal(plan, Pose2D(0.0, 0.0, 0.0), 2.0)
    assert (lg.x, lg.y) == pytest.approx((0.5, 0.5))
    assert math.hypot(*lg.unit) == pytest.approx(1.0)


def test_local_goal_plan_behind_robot_is_followed_forwards():
    # The robot already passed the first half of the plan; the goal must lie ahead along the plan.
    plan = Path(np.array([[x, 0.0] for x in np.arange(-5.0, 5.01, 0.25)]))
    lg = local_goal(plan, Pose2D(0.0, 0.0, 0.0), 2.0)
    assert lg.x == pytest.approx(2.0)


@pytest.mark.parametrize("plan", [None, Path(np.zeros((0, 2)))])
def test_local_goal_empty_plan_is_invalid(plan):
    assert not local_goal(plan, Pose2D(), 2.0).valid


def test_clean_ranges_maps_invalid_to_fill():
    r = clean_ranges(np.array([np.nan, np.inf, 0.0, 1.0, 40.0]), 0.1, 30.0, 5.0)
    assert r.tolist() == [5.0, 5.0, 5.0, 1.0, 5.0]


def test_resample_1081_to_720_keeps_thin_obstacle():
    r = np.full(1081, 5.0)
    r[517] = 0.7  # one beam sees a thin cylinder
    out = resample_ranges(r, 720)
    assert out.shape == (720,)
    assert out.min() == pytest.approx(0.7)
    assert np.count_nonzero(out < 5.0) == 1


def test_local_goal_sparse_plan_interpolates_ahead_not_behind():
    # Plan points every 3 m; the robot sits between two of them. The goal is 2 m ahead ON the plan.
    plan = Path(np.array([[0.0, 0.0], [3.0, 0.0], [6.0, 0.0]]))
    lg = local_goal(plan, Pose2D(1.5, 0.0, 0.0), 2.0)
    assert (lg.x, lg.y) == pytest.approx((2.0, 0.0))


def test_local_goal_off_plan_robot_gets_point_on_circle():
    plan = Path(np.array([[x, 1.0] for x in np.arange(0.0, 10.01, 0.05)]))
    lg = local_goal(plan, Pose2D(0.0, 0.0, 0.0), 2.0)
    assert lg.distance == pytest.approx(2.0, abs=1e-6)
    assert lg.y == pytest.approx(1.0)
    assert lg.x == pytest.approx(math.sqrt(3.0), abs=1e-6)


def test_local_goal_nan_plan_is_invalid():
    plan = Path(np.array([[0.0, 0.0], [np.nan, 1.0]]))
    assert not local_goal(plan, Pose2D(), 2.0).valid
