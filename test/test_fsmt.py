"""FSMT expert: tube geometry, the sensor-space LUT, tube choice, recovery, bad input, one closed-loop trial."""

from __future__ import annotations

import logging
import math

import cv2
import numpy as np
import pytest

from lics.barn import TrialConfig, run_trial
from lics.experts.fsmt import FsmtConfig, FsmtError, make_fsmt
from lics.experts.tubes import TubeError, TubeSetConfig, build_tubes, tube_polygon
from lics.planning.base import StaticPlanner, straight_path
from lics.policies import make_policy
from lics.types import BARN_SCAN, STOP, Action, Observation, Path, Pose2D, Scan, ScanSpec
from lics.world import generate_world
from scan_helpers import scan_of_circles

ORIGIN = Pose2D()


PLAN_X = Path(straight_path(np.zeros(2), np.array([8.0, 0.0])))


def obs(scan: Scan, plan=PLAN_X, v: float = 0.0, stamp: float = 0.0) -> Observation:
    return Observation(scan=scan, pose=Pose2D(), velocity=Action(v, 0.0), plan=plan, stamp=stamp)


@pytest.fixture(scope="module")
def tubes():
    return build_tubes(TubeSetConfig())


# ------------------------------------------------------------------------------------------------ geometry
def test_straight_tube_is_a_rectangle():
    poly = tube_polygon(0.0, 0.75, 1, half_length=0.254, half_width=0.215)
    assert poly.shape == (4, 2)
    assert sorted(map(tuple, np.round(poly, 9))) == sorted(
        [(-0.254, -0.215), (1.004, -0.215), (1.004, 0.215), (-0.254, 0.215)]
    )
    back = tube_polygon(0.0, 0.35, -1, half_length=0.254, half_width=0.215)
    assert back[:, 0].min() == pytest.approx(-0.604) and back[:, 0].max() == pytest.approx(0.254)


@pytest.mark.parametrize("heading_deg", [10.0, 45.0, 90.0])
def test_curved_tube_lies_between_the_inner_and_outer_arcs(heading_deg):
    ell, d, h = 0.75, 0.254, 0.215
    kappa = math.radians(heading_deg) / ell
    R = 1.0 / kappa
    poly = tube_polygon(kappa, ell, 1, d, h, arc_step=0.005)
    rho = np.hypot(poly[:, 0], poly[:, 1] - R)  # distance to the ICR (0, R)
    assert rho.min() == pytest.approx(R - h, abs=1e-6)  # r_i = |R| - w/2
    assert rho.max() == pytest.approx(math.hypot(d, R + h), abs=1e-6)  # r_o = sqrt(d_front² + (|R| + w/2)²)
    mirrored = tube_polygon(-kappa, ell, 1, d, h, arc_step=0.005)
    assert np.allclose(np.sort(mirrored[:, 1]), np.sort(-poly[:, 1]))


def test_tube_set_has_the_published_fan(tubes):
    fwd = tubes.forward
    assert int(fwd.sum()) == 361  # 0–90° each side in 0.5° steps
    headings = np.degrees(tubes.end[fwd, 2])
    assert headings.min() == pytest.approx(-90.0) and headings.max() == pytest.approx(90.0)
    assert np.allclose(np.diff(np.sort(headings)), 0.5)
    assert np.allclose(tubes.arc_length[fwd], 0.75)
    assert int((~fwd).sum()) > 0 and np.all(tubes.end[~fwd, 0] < 0)  # backward tubes drive backward


def test_lut_flags_a_known_obstacle(tubes):
    straight = int(np.argmin(np.abs(tubes.kappa) + 10 * (tubes.direction < 0)))
    beams, ranges = tubes.lut(straight)
    assert beams.size > 0 and np.all(ranges > 0)
    r = tubes.bin_ranges(np.asarray(scan_of_circles([[0.9, 0.0]], 0.075).ranges))
    whisk, _ = tubes.evaluate(r)
    assert whisk[straight] == -1
    fwd = np.nonzero(tubes.forward)[0]
    sharp = fwd[np.argmax(np.abs(tubes.kappa[fwd]))]
    assert whisk[sharp] >= 0  # a 90° turn does not reach (0.9, 0)
    free = tubes.bin_ranges(np.full(BARN_SCAN.beams, np.inf))
    w_free, e_free = tubes.evaluate(free)
    assert np.all(w_free == tubes.levels) and np.all(e_free[tubes.forward] == tubes.extensions)


def test_lut_never_calls_a_tube_free_that_an_obstacle_point_lies_in(tubes):
    rng = np.random.default_rng(3)
    spec = BARN_SCAN
    cfg = tubes.config
    fwd = np.nonzero(tubes.forward)[0][::20]
    dm, hm = 0.5 * cfg.robot_length + cfg.margin, 0.5 * cfg.robot_width + cfg.margin
    polys = {int(i): tubes.polygon(int(i), cfg.margin).astype(np.float32) for i in fwd}
    missed = far_blocked = far_total = 0
    for _ in range(300):
        b = int(rng.integers(0, spec.beams))
        rho = float(rng.uniform(0.15, 1.6))
        ang = spec.angles()[b]
        p = (spec.mount.x + rho * math.cos(ang), spec.mount.y + rho * math.sin(ang))
        if abs(p[0]) <= dm and abs(p[1]) <= hm:
            continue  # inside the grown footprint: not a tube check (see TubeSetConfig.margin)
        ranges = np.full(spec.beams, np.inf)
        ranges[b] = rho
        whisk, _ = tubes.evaluate(tubes.bin_ranges(ranges))
        for i, poly in polys.items():
            dist = cv2.pointPolygonTest(poly.reshape(-1, 1, 2), p, True)
            if dist > 1e-4 and whisk[i] >= 0:
                missed += 1
            if dist < -0.1:
                far_total += 1
                far_blocked += int(whisk[i] < 0)
    assert missed == 0
    assert far_total > 100 and far_blocked / far_total < 0.05  # conservative, but not blindly so


def test_inverted_lut_check_equals_the_per_tube_check(tubes):
    rng = np.random.default_rng(0)
    for _ in range(10):
        circles = rng.uniform([-1.0, -2.0], [3.0, 2.0], size=(int(rng.integers(1, 25)), 2))
        circles = circles[np.hypot(circles[:, 0], circles[:, 1]) > 0.45]
        r = tubes.bin_ranges(np.asarray(scan_of_circles(circles, 0.075).ranges))
        a, b = tubes.evaluate(r), tubes.evaluate_direct(r)
        assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])


def test_tube_config_check_rejects_impossible_geometry():
    with pytest.raises(TubeError):
        TubeSetConfig(forward_length=0.2, max_heading=math.pi / 2).check()  # radius below the half width
    with pytest.raises(TubeError):
        TubeSetConfig(whisker_margins=(0.1, 0.05)).check()


# ------------------------------------------------------------------------------------------------ decisions
def test_fsmt_picks_the_obvious_gap():
    ys = np.arange(-3.0, 3.01, 0.1)
    wall = np.array([[1.0, y] for y in ys if not (0.4 <= y <= 1.2)])  # a wall across the plan, gap on the left
    p = make_fsmt(1.4, 3.14)
    a = p.act(obs(scan_of_circles(wall, 0.075), v=0.5))
    assert p.debug["mode"] == "drive"
    assert a.v > 0 and a.w > 0.3  # turning left, into the gap
    # The chosen tube ends beside the gap, not in front of the wall.
    end = p.tubes.end[p.debug["tube"]]
    assert end[1] > 0.2


def test_fsmt_drives_straight_at_full_speed_in_the_open():
    p = make_fsmt(1.6, 3.14)
    a = None
    for k in range(10):
        a = p.act(obs(scan_of_circles(np.zeros((0, 2)), 0.075), v=1.6, stamp=0.05 * k))
    assert a.v == pytest.approx(1.6) and abs(a.w) < 1e-6


def test_fsmt_speed_limits_scale_with_the_trial_speed():
    slow, fast = FsmtConfig.for_speed(1.2, 3.14), FsmtConfig.for_speed(2.0, 3.14)
    assert fast.min_speed / slow.min_speed == pytest.approx(2.0 / 1.2)
    assert fast.backup_speed / slow.backup_speed == pytest.approx(2.0 / 1.2)
    with pytest.raises(FsmtError):
        FsmtConfig.for_speed(1.4, 3.14, no_such_option=1)
    with pytest.raises(FsmtError):
        FsmtConfig.for_speed(1.4, 3.14, min_speed_ratio=2.0)
    cfg = FsmtConfig.for_speed(1.4, 3.14, forward_length=0.9)  # tube fields are accepted too
    assert cfg.tubes.forward_length == 0.9


def _ring(radius: float) -> np.ndarray:
    ang = np.linspace(-math.pi, math.pi, 100, endpoint=False)
    return np.stack([radius * np.cos(ang), radius * np.sin(ang)], axis=1)


def test_recovery_rotates_when_boxed_in_with_room_to_turn():
    p = make_fsmt(1.4, 3.14)
    plan = Path(straight_path(np.zeros(2), np.array([0.0, 8.0])))  # the plan is to the left
    a = p.act(obs(scan_of_circles(_ring(0.45), 0.075), plan=plan))
    assert p.debug["mode"] == "rotate"
    assert a.v == 0.0 and a.w > 0  # toward the plan
    assert p.debug["free_fraction"] == 0.0


def test_recovery_backs_up_when_it_cannot_even_turn():
    p = make_fsmt(1.4, 3.14)
    a = p.act(obs(scan_of_circles(_ring(0.36), 0.075)))
    assert p.debug["mode"] == "backup"
    assert a.v < 0
    # A robot still rolling forward brakes first.
    q = make_fsmt(1.4, 3.14)
    q.act(obs(scan_of_circles(np.zeros((0, 2)), 0.075), v=1.4))
    b = q.act(obs(scan_of_circles(_ring(0.36), 0.075), v=1.4, stamp=0.05))
    assert q.debug["mode"] == "brake" and 0 <= b.v < 1.4


def test_bad_inputs_stop_or_are_cleaned_never_raise(caplog):
    p = make_fsmt(1.4, 3.14)
    free = scan_of_circles(np.zeros((0, 2)), 0.075)
    with caplog.at_level(logging.WARNING, logger="lics.experts.fsmt"):
        assert p.act(obs(free, plan=None)) == STOP
        assert p.act(obs(free, plan=Path(np.zeros((0, 2))))) == STOP
        assert p.act(obs(free, plan=Path(PLAN_X.points, frame_id="map"))) == STOP
        weird = np.asarray(free.ranges).copy()
        weird[::7] = np.nan
        weird[1::7] = 0.0
        weird[2::7] = -1.0
        a = p.act(obs(Scan(weird, BARN_SCAN)))
        assert math.isfinite(a.v) and math.isfinite(a.w) and a.v > 0  # bad readings count as free
        a = p.act(obs(Scan(np.full(700, np.inf), BARN_SCAN)))  # wrong beam count: resampled
        assert math.isfinite(a.v) and a.v > 0
        a = p.act(Observation(free, Pose2D(math.nan, 0.0, 0.0), plan=PLAN_X))
        assert a == STOP
    messages = " ".join(r.getMessage() for r in caplog.records)
    assert "no plan" in messages and "frame" in messages and "resampling" in messages


def test_another_scan_spec_gets_its_own_lut():
    spec = ScanSpec(beams=360, angle_min=-2.0, angle_max=2.0)
    p = make_fsmt(1.4, 3.14)
    a = p.act(obs(scan_of_circles([[0.9, 0.0]], 0.075, spec=spec), v=0.5))
    assert p.tubes.spec == spec and a.v > 0 and abs(a.w) > 0.1  # steers around the obstacle ahead


def test_make_policy_builds_fsmt():
    p = make_policy("fsmt", max_v=1.2, max_w=3.14)
    assert p.name == "fsmt" and p.config.max_speed == 1.2


# ------------------------------------------------------------------------------------------------ closed loop
def test_closed_loop_trial_in_a_generated_world_succeeds():
    # Seed 5: an ordinary generated world (fill and smoothing drawn as BARN does); the expert succeeds on all
    # of seeds 0-9 at this speed, this one is just the test's pick.
    world = generate_world(5)
    result = run_trial(world, make_fsmt(1.4, 3.14), StaticPlanner(), TrialConfig(max_v=1.4, seed=1))
    assert result.success, result.out_line()
    assert result.time < 15.0
    assert not result.collided
