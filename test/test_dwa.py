"""DWA baseline: window sampling, collision rejection, goal following, recovery and bad input."""

from __future__ import annotations

import logging
import math

import numpy as np
import pytest

from lics.experts.dwa import DwaConfig, DwaError, make_dwa
from lics.planning.base import straight_path
from lics.policies import make_policy
from lics.types import BARN_SCAN, STOP, Action, Observation, Path, Pose2D, Scan
from scan_helpers import scan_of_circles

ORIGIN = Pose2D()


PLAN_X = Path(straight_path(np.zeros(2), np.array([8.0, 0.0])))
EMPTY = np.zeros((0, 2))


def obs(scan, plan=PLAN_X, v=0.0, w=0.0, pose=None) -> Observation:
    return Observation(scan=scan, pose=pose or ORIGIN, velocity=Action(v, w), plan=plan)


def test_defaults_are_the_barn_harness_values_and_max_speed_is_raised():
    cfg = DwaConfig()
    assert (cfg.max_vel_x, cfg.min_vel_x, cfg.max_vel_theta) == (0.5, 0.1, 1.57)
    assert (cfg.acc_lim_x, cfg.acc_lim_theta, cfg.sim_time) == (10.0, 20.0, 2.0)
    assert (cfg.vx_samples, cfg.vtheta_samples) == (6, 20)
    assert (cfg.occdist_scale, cfg.pdist_scale, cfg.gdist_scale) == (0.1, 0.75, 1.0)
    p = make_dwa(1.8, 3.14)
    assert p.config.max_vel_x == 1.8 and p.config.max_vel_theta == 1.57
    with pytest.raises(DwaError):
        make_dwa(1.0, 3.14, no_such_option=1)
    with pytest.raises(DwaError):
        DwaConfig(min_vel_x=1.0, max_vel_x=0.5).check()


def test_follows_a_free_straight_plan_within_the_dynamic_window():
    p = make_dwa(1.4, 3.14)
    a = p.act(obs(scan_of_circles(EMPTY, 0.075), v=0.5))
    assert p.debug["mode"] == "drive"
    assert 0.5 < a.v <= 1.0 + 1e-9  # at most acc_lim_x / controller_frequency = 0.5 m/s faster
    assert abs(a.w) < 0.2


def test_steers_around_an_obstacle_on_the_plan():
    p = make_dwa(1.0, 3.14)
    a = p.act(obs(scan_of_circles([[1.2, 0.0], [1.2, 0.1], [1.2, -0.1]], 0.075), v=0.8))
    assert p.debug["mode"] == "drive"
    assert abs(a.w) > 0.1  # the straight rollout would hit the obstacle


def test_boxed_in_rotates_escapes_or_stops_without_raising():
    ang = np.linspace(-math.pi, math.pi, 120, endpoint=False)
    ring = np.stack([0.45 * np.cos(ang), 0.45 * np.sin(ang)], axis=1)
    p = make_dwa(1.0, 3.14)
    a = p.act(obs(scan_of_circles(ring, 0.075)))
    assert p.debug["mode"] in ("rotate", "escape", "stop")
    assert a.v <= 0.0
    assert p.debug["mode"] != "drive"


def test_bad_inputs_stop_or_are_cleaned(caplog):
    p = make_dwa(1.0, 3.14)
    free = scan_of_circles(EMPTY, 0.075)
    with caplog.at_level(logging.WARNING, logger="lics.experts.dwa"):
        assert p.act(obs(free, plan=None)) == STOP
        assert p.act(obs(free, plan=Path(np.zeros((0, 2))))) == STOP
        assert p.act(obs(free, plan=Path(PLAN_X.points, frame_id="map"))) == STOP
        r = np.asarray(free.ranges).copy()
        r[::5] = np.nan
        r[1::5] = 0.0
        a = p.act(obs(Scan(r, BARN_SCAN), v=0.3))
        assert math.isfinite(a.v) and a.v > 0
        a = p.act(obs(Scan(np.full(1000, np.inf), BARN_SCAN), v=0.3))
        assert math.isfinite(a.v) and a.v > 0
        far_plan = Path(straight_path(np.array([20.0, 20.0]), np.array([30.0, 20.0])))
        assert p.act(obs(free, plan=far_plan)) == STOP  # no plan point inside the local costmap
    messages = " ".join(r.getMessage() for r in caplog.records)
    assert "no plan" in messages and "frame" in messages and "resampling" in messages


def test_make_policy_builds_dwa():
    p = make_policy("dwa", max_v=1.2, max_w=3.14)
    assert p.name == "dwa" and p.config.max_vel_x == 1.2


# ---------------------------------------------------------------- the move_base profile (harness peer)


def test_default_profile_is_unchanged_and_move_base_profile_has_the_harness_values():
    assert make_dwa(0.5, 3.14).config == make_dwa(0.5, 3.14, profile="lics").config
    assert not DwaConfig().harness and DwaConfig().footprint_padding == 0.0
    cfg = make_dwa(0.5, 3.14, profile="move_base").config
    assert cfg.harness and cfg.meter_scoring
    assert (cfg.robot_length, cfg.robot_width, cfg.footprint_padding) == (0.42, 0.33, 0.1)
    assert (cfg.inflation_radius, cfg.size, cfg.laser_clip, cfg.raytrace_range) == (0.30, 10.0, 2.5, 3.0)
    assert (cfg.escape_vel, cfg.sim_granularity, cfg.angular_sim_granularity) == (-0.5, 0.02, 0.02)
    assert make_dwa(0.5, 3.14, profile="move_base", escape_vel=-0.2).config.escape_vel == -0.2
    with pytest.raises(DwaError):
        make_dwa(0.5, 3.14, profile="nope")
    p = make_policy("dwa", max_v=0.5, max_w=3.14, profile="move_base")
    assert p.config.harness


def test_move_base_drives_a_free_plan_and_keeps_clear_of_obstacles():
    p = make_dwa(0.5, 3.14, profile="move_base")
    a = p.act(obs(scan_of_circles(EMPTY, 0.075)))
    assert p.debug["mode"] == "drive" and a.v == pytest.approx(0.5) and a.w == 0.0
    # An obstacle beside the path: occdist dominates (meter scoring), so the robot turns away or slows down.
    p.reset()
    a = p.act(obs(scan_of_circles([[1.0, 0.35]], 0.075), v=0.5))
    assert p.debug["mode"] == "drive"
    assert a.w < 0 or a.v < 0.5


def test_move_base_remembers_marks_out_of_view_and_clears_them_by_ray_tracing():
    p = make_dwa(0.5, 3.14, profile="move_base")
    p.act(obs(scan_of_circles([[1.5, 0.0]], 0.075)))
    assert p._marks.shape[0] > 0
    # Turned around (the obstacle is now behind, out of the 270° field of view): the mark stays.
    behind = Pose2D(0.0, 0.0, math.pi)
    p.act(obs(scan_of_circles(EMPTY, 0.075), pose=behind))
    assert p._marks.shape[0] > 0
    # Facing it again with it gone: beams that return from a wall behind it clear the cells on their way
    # (a beam without a return clears nothing, as costmap_2d without inf_is_valid).
    wall = [[2.9, y] for y in np.linspace(-1.0, 1.0, 41)]
    for _ in range(2):
        p.act(obs(scan_of_circles(wall, 0.075)))
    centres = (p._marks + 0.5) * p.config.resolution
    assert not np.any(np.hypot(centres[:, 0] - 1.5, centres[:, 1]) < 0.2)
    # Returns beyond obstacle_range (2.5 m) are never marked.
    p.reset()
    p.act(obs(scan_of_circles([[4.0, 0.0]], 0.075)))
    assert p._marks.shape[0] == 0


def test_move_base_boxed_in_backs_up_then_aborts_after_the_patience():
    ang = np.linspace(-math.pi, math.pi, 120, endpoint=False)
    ring = scan_of_circles(np.stack([0.3 * np.cos(ang), 0.3 * np.sin(ang)], axis=1), 0.075)
    p = make_dwa(0.5, 3.14, profile="move_base", controller_patience=0.5)
    a = p.act(obs(ring))
    # The centre is within the inscribed radius: nothing reaches the goal, not even the back-up (cost −2).
    assert a == STOP and p.debug["mode"] == "stop"
    for _ in range(12):
        p.act(obs(ring))
    assert p._aborted
    assert p.act(obs(scan_of_circles(EMPTY, 0.075))) == STOP  # the goal stays aborted
    p.reset()
    assert p.act(obs(scan_of_circles(EMPTY, 0.075))).v > 0


def test_move_base_escape_backs_up_through_a_blocked_front():
    # A wall across the front at 0.42 m: every forward rollout and rotation hits it, the centre is free.
    wall = scan_of_circles([[0.42, y] for y in np.linspace(-1.0, 1.0, 41)] + [[0.0, 0.6], [0.0, -0.6]], 0.075)
    p = make_dwa(0.5, 3.14, profile="move_base")
    a = p.act(obs(wall))
    assert p.debug["mode"] == "escape" and a == Action(-0.5, 0.0) and p._escaping
    # In escape mode no forward trajectory is tried until the robot has moved 0.1 m (or turned 0.1 rad).
    p.act(obs(scan_of_circles(EMPTY, 0.075), v=-0.5))
    assert p.debug["mode"] != "drive"
    a = p.act(obs(scan_of_circles(EMPTY, 0.075), pose=Pose2D(-0.2, 0.0, 0.0), v=-0.5))
    assert not p._escaping
