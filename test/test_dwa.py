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
