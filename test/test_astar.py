"""A* on hand-made grids, the rolling scan costmap and the ``astar`` global planner (no world file, no BARN)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from lics.planning.astar import AStarError, PlanResult, make_astar, plan_on_grid, smooth_path
from lics.planning.base import make_planner
from lics.planning.costmap import Costmap, CostmapConfig, CostmapError
from lics.types import BARN_SCAN, Path, Pose2D, Scan
from scan_helpers import scan_of_circles


def octile(dx: int, dy: int) -> float:
    a, b = abs(dx), abs(dy)
    return max(a, b) + (math.sqrt(2.0) - 1.0) * min(a, b)


def test_shortest_path_on_an_open_grid_is_octile():
    blocked = np.zeros((20, 30), dtype=bool)
    res = plan_on_grid(blocked, (2, 3), (25, 10))
    assert res.found and res.message == ""
    assert res.cost == pytest.approx(octile(23, 7))
    assert tuple(res.cells[0]) == (2, 3) and tuple(res.cells[-1]) == (25, 10)
    steps = np.abs(np.diff(res.cells, axis=0))
    assert np.all(steps.max(axis=1) == 1)  # 8-connected moves only


def test_shortest_path_goes_through_the_gap_of_a_wall():
    blocked = np.zeros((21, 21), dtype=bool)
    blocked[:, 10] = True
    blocked[17, 10] = False  # the only gap, near the top
    res = plan_on_grid(blocked, (2, 2), (18, 2))
    assert res.found
    assert any(tuple(c) == (10, 17) for c in res.cells)
    assert not np.any(blocked[res.cells[:, 1], res.cells[:, 0]])
    # Through the gap: octile(start → gap) + octile(gap → goal) is the optimum.
    assert res.cost == pytest.approx(octile(8, 15) + octile(8, 15))


def test_unreachable_goal_is_a_clear_result_not_an_exception():
    blocked = np.zeros((15, 15), dtype=bool)
    blocked[4:11, 4] = blocked[4:11, 10] = True
    blocked[4, 4:11] = blocked[10, 4:11] = True  # a closed box around the goal
    res = plan_on_grid(blocked, (1, 1), (7, 7))
    assert isinstance(res, PlanResult)
    assert not res.found and res.cells.shape == (0, 2) and math.isinf(res.cost)
    assert "unreachable" in res.message
    blocked_goal = plan_on_grid(blocked, (1, 1), (4, 4))
    assert not blocked_goal.found and "blocked" in blocked_goal.message
    outside = plan_on_grid(blocked, (1, 1), (40, 4))
    assert not outside.found and "outside" in outside.message


def test_blocked_start_climbs_out_of_the_inflation_band():
    blocked = np.zeros((10, 10), dtype=bool)
    blocked[0:3, 0:3] = True
    dist = np.where(blocked, 0.5, 2.0).astype(np.float32)
    dist[0, 0] = 0.1
    res = plan_on_grid(blocked, (0, 0), (8, 8), distance=dist)
    assert res.found and tuple(res.cells[-1]) == (8, 8)


def test_smooth_path_keeps_end_points_and_spacing():
    pts = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [2.0, 1.0]])
    out = smooth_path(pts, window=3, spacing=0.05)
    assert out[0] == pytest.approx(pts[0]) and out[-1] == pytest.approx(pts[-1])
    gaps = np.hypot(*np.diff(out, axis=0).T)
    assert gaps.max() <= 0.05 + 1e-9


def test_costmap_marks_scan_returns_and_rolls_with_the_robot():
    cm = Costmap(CostmapConfig(size_x=6.0, size_y=6.0, robot_margin=1.0, recenter_distance=0.5))
    cm.reset(np.zeros(2))
    pose = Pose2D(0.0, 0.0, 0.0)
    cm.update(scan_of_circles([[1.5, 0.0]], 0.075, pose), pose)
    assert cm.distance_at(np.array([[1.45, 0.0]]))[0] < 0.06
    assert cm.distance_at(np.array([[0.5, 0.0]]))[0] > 0.8
    assert cm.follow(np.array([1.2, 0.0]))  # shifts by whole cells; the obstacle stays where it is in odom
    assert cm.distance_at(np.array([[1.45, 0.0]]))[0] < 0.06
    # A later scan that sees through the place clears it (the obstacle is gone).
    cm.update(scan_of_circles(np.zeros((0, 2)), 0.075, pose), pose)
    assert cm.distance_at(np.array([[1.45, 0.0]]))[0] > 0.5
    with pytest.raises(CostmapError):
        CostmapConfig(inflation_radius=0.9, cost_radius=0.5).check()


def _wall_with_gap():
    ys = np.arange(-2.0, 2.01, 0.1)
    wall = np.array([[x, 3.0] for x in ys if not (0.8 <= x <= 1.7)])
    return wall


def test_astar_planner_routes_through_the_gap_it_has_seen():
    planner = make_planner("astar", inflation_radius=0.3)
    start, goal = Pose2D(0.0, 0.0, math.pi / 2), np.array([0.0, 6.0])
    planner.reset(start, goal)
    wall = _wall_with_gap()
    path = None
    for k in range(3):
        pose = Pose2D(0.0, 0.2 * k, math.pi / 2)
        path = planner.update(scan_of_circles(wall, 0.075, pose), pose, 0.6 * k)
    assert isinstance(path, Path) and path.frame_id == "odom"
    pts = np.asarray(path.points)
    assert np.hypot(*(pts[0] - [0.0, 0.4])) < 0.1 and np.hypot(*(pts[-1] - goal)) < 1e-6
    crossing = pts[np.argmin(np.abs(pts[:, 1] - 3.0))]
    assert 0.8 < crossing[0] < 1.7  # through the gap
    d = np.hypot(pts[:, None, 0] - wall[None, :, 0], pts[:, None, 1] - wall[None, :, 1]).min(axis=1)
    assert d.min() > 0.2
    assert planner.last_result is not None and planner.last_result.found
    assert planner.replan_ms and all(ms > 0 for ms in planner.replan_ms)


def test_astar_planner_boxed_in_keeps_its_plan_and_logs(caplog):
    planner = make_astar()
    start = Pose2D(0.0, 0.0, math.pi / 2)
    planner.reset(start, np.array([0.0, 6.0]))
    before = np.asarray(planner.path.points).copy()
    # A closed ring around the robot (the LiDAR cannot see behind, so it is put into the map directly).
    ang = np.linspace(0, 2 * math.pi, 120, endpoint=False)
    planner.costmap.mark_points(np.stack([0.7 * np.cos(ang), 0.7 * np.sin(ang)], axis=1))
    with caplog.at_level("WARNING"):
        res = planner.replan(start, 0.0)
    assert not res.found and "unreachable" in res.message
    assert planner.failures == 1
    assert np.array_equal(np.asarray(planner.path.points), before)  # the previous plan is kept
    assert any("no path" in r.getMessage() for r in caplog.records)


def test_astar_planner_skips_a_malformed_scan():
    planner = make_astar()
    start = Pose2D(0.0, 0.0, math.pi / 2)
    planner.reset(start, np.array([0.0, 6.0]))
    bad = Scan(np.full(100, 1.0), BARN_SCAN)  # 100 ranges, spec says 720
    path = planner.update(bad, start, 0.0)
    assert len(path) > 0
    nan_scan = Scan(np.full(BARN_SCAN.beams, np.nan), BARN_SCAN)
    assert len(planner.update(nan_scan, start, 1.0)) > 0


def test_make_astar_routes_options_and_rejects_unknown_ones():
    p = make_astar(replan_period=1.0, inflation_radius=0.35)
    assert p.config.replan_period == 1.0 and p.config.costmap.inflation_radius == 0.35
    with pytest.raises(AStarError):
        make_astar(no_such_option=1)
    with pytest.raises(AStarError):
        make_astar(replan_period=-1.0)
