"""The reference safety check: closed-form times to collision against a brute-force sweep, the decision ladder,
and the shared vectors in ``test/safety_vectors.json`` (the gtest of the C++ twin reads the same file).

``python test/test_safety.py --regenerate`` rewrites the ``reference`` cases of the vector file from the Python
implementation (the ``hand`` cases, whose expectations were worked out by hand, are kept as they are), and the
``scan_cases`` (whole scans with beams without data, blind sensors, a mirrored description) from
:data:`SCAN_SCENES`, each checked against the verdict it is meant to show.
"""

from __future__ import annotations

import json
import math
import pathlib
import sys
from dataclasses import replace
from typing import Any, Dict, List

import numpy as np
import pytest

from lics.safety import (
    BlindScanMonitor,
    SafetyCheck,
    SafetyConfig,
    SafetyError,
    Verdict,
    collision_times,
    roi_mask,
    scan_returns,
    time_to_collision,
)
from lics.types import Action, Pose2D, Scan, ScanSpec

VECTORS = pathlib.Path(__file__).resolve().parent / "safety_vectors.json"
BARN_ANGLES = -2.35619 + (4.71238 / 719) * np.arange(720)
CFG = SafetyConfig()
A, B = CFG.half_length, CFG.half_width  # 0.284, 0.245


def _brute_force_ttc(p: np.ndarray, v: float, w: float, cfg: SafetyConfig, t_max: float, dt: float = 2e-4) -> float:
    """First time the footprint, placed along the exact arc every ``dt`` seconds, contains ``p``."""
    ts = np.arange(0.0, t_max + dt, dt)
    yaw = w * ts
    if abs(w) < 1e-9:
        x, y = v * ts, np.zeros_like(ts)
    else:
        x, y = (v / w) * np.sin(yaw), (v / w) * (1.0 - np.cos(yaw))
    dx, dy = p[0] - x, p[1] - y  # the point relative to each pose, in odom, then rotated into the robot frame
    qx = np.cos(yaw) * dx + np.sin(yaw) * dy
    qy = -np.sin(yaw) * dx + np.cos(yaw) * dy
    hit = np.nonzero((np.abs(qx) <= cfg.half_length) & (np.abs(qy) <= cfg.half_width))[0]
    return float(ts[hit[0]]) if hit.size else math.inf


def test_collision_times_match_brute_force_sweep():
    rng = np.random.default_rng(7)
    checked = 0
    while checked < 80:
        p = rng.uniform(-1.2, 1.2, 2)
        if abs(p[0]) <= A and abs(p[1]) <= B:
            continue
        v = float(rng.uniform(-1.0, 1.0))
        w = 0.0 if rng.random() < 0.3 else float(rng.uniform(-3.0, 3.0))
        t = float(collision_times(p[None], v, w, CFG)[0])
        t_max = 2.0
        brute = _brute_force_ttc(p, v, w, CFG, t_max)
        if math.isinf(brute):
            assert t > t_max - 1e-3, (p, v, w, t)
        else:
            assert abs(t - brute) < 1e-3, (p, v, w, t, brute)
        checked += 1


@pytest.mark.parametrize(
    "point, v, w, expected",
    [
        ((1.284, 0.0), 1.0, 0.0, 1.0),  # 1 m ahead of the inflated front edge at 1 m/s
        ((1.284, 0.24), 0.5, 0.0, 2.0),  # inside the corridor, 0.5 m/s
        ((1.284, 0.25), 1.0, 0.0, math.inf),  # just outside the corridor
        ((-0.784, 0.0), -0.5, 0.0, 1.0),  # behind, backing up
        ((-0.784, 0.0), 0.5, 0.0, math.inf),  # behind, driving away
        ((0.3, 0.3), 0.0, 1.0, math.inf),  # outside R_o = hypot(0.284, 0.245) when rotating in place
    ],
)
def test_closed_form_cases(point, v, w, expected):
    t = float(collision_times(np.array([point]), v, w, CFG)[0])
    if math.isinf(expected):
        assert math.isinf(t)
    else:
        assert t == pytest.approx(expected, abs=1e-12)


def test_rotation_in_place_enters_through_the_front_edge():
    # Point (0.33, 0.1) at radius rho from base_link; rotating clockwise (w < 0) it moves counter-clockwise
    # in the robot frame and crosses the front edge x = a at angle asin-free atan2(sqrt(rho² - a²), a).
    p = np.array([[0.33, 0.1]])
    rho = math.hypot(0.33, 0.1)
    enter = math.atan2(math.sqrt(rho * rho - A * A), A)
    assert float(collision_times(p, 0.0, -1.0, CFG)[0]) == pytest.approx(enter - math.atan2(0.1, 0.33), abs=1e-12)
    assert float(collision_times(p, 0.0, 2.0, CFG)[0]) == pytest.approx((enter + math.atan2(0.1, 0.33)) / 2.0)


def test_roi_is_the_papers_annulus():
    v, w = 1.0, 0.5  # R = 2
    r_o = math.hypot(2.0 + B, A)
    r_i = 2.0 - B
    pts = np.array([[0.0, 2.0 - r_i - 1e-6], [0.0, 2.0 - r_i + 1e-3], [r_o - 1e-6, 2.0], [r_o + 1e-3, 2.0]])
    assert roi_mask(pts, v, w, CFG).tolist() == [True, False, True, False]
    assert roi_mask(pts, 0.0, 0.0, CFG).tolist() == [False] * 4
    # Points outside the ROI are never hit.
    far = np.random.default_rng(1).uniform(-3, 3, (400, 2))
    outside = ~roi_mask(far, v, w, CFG)
    assert np.isinf(collision_times(far, v, w, CFG)[outside]).all()


def test_point_inside_margin_blocks_approach_but_not_escape():
    p = np.array([[0.27, 0.0]])  # inside the margin in front of the bumper
    assert float(collision_times(p, 0.3, 0.0, CFG)[0]) == 0.0
    assert math.isinf(float(collision_times(p, -0.3, 0.0, CFG)[0]))
    d = SafetyCheck(CFG).check(p, 0.3, 0.0)
    assert d.verdict == Verdict.BACK_UP and d.v == -CFG.backup_speed


def test_decision_ladder():
    check = SafetyCheck(replace(CFG, steer_range=0.0))  # one point ahead: every turn rate within 1 rad/s escapes it
    free = np.array([[3.0, 0.0]])
    assert check.check(free, 1.0, 0.0).verdict == Verdict.PASS
    near = np.array([[A + 0.3, 0.0]])  # ttc 0.3 s at 1 m/s: scaled by 0.6
    d = check.check(near, 1.0, 0.0)
    assert d.verdict == Verdict.SCALED and d.v == pytest.approx(0.6) and d.ttc == pytest.approx(0.3)
    blocked = np.array([[A + 0.1, 0.0]])  # ttc 0.1 s < stop_ttc
    assert check.check(blocked, 1.0, 0.0).verdict == Verdict.STOP
    d = check.check(blocked, 1.0, 0.5)
    assert d.verdict == Verdict.ROTATE and (d.v, d.w) == (0.0, 0.5)
    assert check.check(blocked, 0.0, 0.0).verdict == Verdict.PASS  # standing still is always safe
    d = check.check(free, float("nan"), 0.0)
    assert d.verdict == Verdict.STOP and (d.v, d.w) == (0.0, 0.0)


def test_steering_picks_the_nearest_free_arc_at_the_same_speed():
    check = SafetyCheck(CFG)
    left = np.array([[0.6, 0.2]])  # ahead, a little left of the centre line: straight on hits it in 0.316 s
    d = check.check(left, 1.0, 0.0)
    assert d.verdict == Verdict.STEER and d.v == 1.0 and d.w == pytest.approx(-0.4)  # turn right, away from it
    assert d.ttc == pytest.approx(0.316)
    assert time_to_collision(left, 1.0, d.w, CFG) >= CFG.horizon
    assert time_to_collision(left, 1.0, -0.3, CFG) < CFG.horizon  # ... and no nearer turn rate is free
    off = SafetyCheck(replace(CFG, steer_range=0.0)).check(left, 1.0, 0.0)
    assert off.verdict == Verdict.SCALED  # steering off: the old ladder
    assert check.check(left, 0.0, 0.5).verdict == Verdict.PASS  # turning in place is never steered
    wall = np.array([[0.45, y] for y in np.linspace(-1.0, 1.0, 41)])  # nothing within 1 rad/s is free: scale
    assert check.check(wall, 1.0, 0.0).verdict == Verdict.SCALED


def test_scaled_command_is_free_for_exactly_the_horizon():
    rng = np.random.default_rng(3)
    check = SafetyCheck(CFG)
    n_scaled = 0
    for _ in range(200):
        pts = rng.uniform(-2.0, 2.0, (30, 2))
        v, w = float(rng.uniform(-1.0, 2.0)), float(rng.uniform(-2.0, 2.0))
        d = check.check(pts, v, w)
        assert d.verdict in tuple(Verdict)
        if d.verdict != Verdict.STOP and (d.v, d.w) != (0.0, 0.0):
            # Whatever the check lets through is collision-free for at least the horizon (up to rounding).
            assert time_to_collision(pts, d.v, d.w, CFG) >= CFG.horizon * (1 - 1e-9)
        if d.verdict == Verdict.SCALED:
            n_scaled += 1
            assert time_to_collision(pts, d.v, d.w, CFG) == pytest.approx(CFG.horizon)
    assert n_scaled > 5


def test_filter_uses_scan_geometry_and_beams_without_data_block():
    spec = ScanSpec(beams=5, angle_min=-0.2, angle_max=0.2, mount=Pose2D(0.055, 0.0, 0.0))
    check = SafetyCheck(CFG)
    free = np.array([np.inf, np.inf, 40.0, np.inf, 5.0])  # no return (inf, beyond range_max), one far return
    assert check.filter(Scan(free, spec), Action(1.0, 0.0)) == Action(1.0, 0.0)
    for bad in (np.nan, 0.0, -1.0, 0.05):  # no data straight ahead: never free
        ranges = free.copy()
        ranges[2] = bad
        out, decision = check.decide(Scan(ranges, spec), Action(1.0, 0.0))
        assert out.v <= 0.0 and decision.verdict in (Verdict.STOP, Verdict.BACK_UP), (bad, decision)
        assert "without data" in decision.reason
    wall = np.full(5, 0.5)  # 0.5 m from the laser, 0.555 m from base_link: ttc 0.271 s at 1 m/s
    out, decision = check.decide(Scan(wall, spec), Action(1.0, 0.0))
    assert decision.verdict == Verdict.SCALED
    assert out.v == pytest.approx((0.055 + 0.5 * math.cos(0.1) - A) / CFG.horizon, rel=0.05)


def test_blind_monitor_tells_a_blind_sensor_from_open_space():
    m = BlindScanMonitor(0.02)
    assert m.update(0, 720), "a first scan that sees nothing is blind"
    assert not m.update(400, 720)
    assert m.update(0, 720), "from 400 returns to none at once: blind"
    assert m.update(12, 720), "stays blind while the returns are few"
    assert not m.update(300, 720)
    # Leaving the obstacles behind: the count falls over many scans, never blind.
    assert not any(m.update(n, 720) for n in [200, 100, 50, 30, 20, 14, 12, 9, 7, 5, 3, 1, 0, 0, 0])
    assert not BlindScanMonitor(0.0).update(0, 720), "min_valid_fraction 0 turns it off"


def test_invalid_rays_block_only_the_motions_they_cross():
    """No data on the left (60°-135°): driving straight passes, turning left into it does not."""
    ranges = np.full(720, 3.0)
    ang = BARN_ANGLES
    ranges[(ang > 1.05) & (ang < 2.36)] = np.nan
    ret = scan_returns(ranges, -2.35619, 4.71238 / 719, 0.1, 30.0, Pose2D(0.055, 0.0, 0.0), CFG.max_range)
    check = SafetyCheck(CFG)
    assert check.check_returns(ret, 1.0, 0.0).verdict == Verdict.PASS
    assert check.check_returns(ret, 0.5, 2.5).verdict != Verdict.PASS
    assert check.check_returns(ret, 0.0, 2.0).verdict != Verdict.PASS, "rotating in place sweeps the unseen side"


@pytest.mark.parametrize(
    "field, value",
    [("length", 0.0), ("width", -1.0), ("horizon", math.inf), ("margin", -0.01), ("stop_ttc", 0.6), ("max_range", 0.3)],
)
def test_config_check_rejects(field, value):
    with pytest.raises(SafetyError, match=field):
        replace(CFG, **{field: value}).check()
    with pytest.raises(SafetyError):
        SafetyCheck(replace(CFG, **{field: value}))


def test_points_of_wrong_shape_raise_clearly():
    with pytest.raises(SafetyError, match="expected"):
        SafetyCheck().check(np.zeros((3, 3)), 1.0, 0.0)


def test_safety_filter_in_the_trial_loop_stops_a_policy_that_drives_into_a_wall():
    from lics.barn import TrialConfig, run_trial
    from lics.planning.base import make_planner
    from lics.policies import make_policy
    from lics.ros.worlds import scene_world

    world = scene_world("wall")
    cfg = TrialConfig(max_v=1.0, timeout=8.0)
    unsafe = run_trial(world, make_policy("goal", max_v=1.0), make_planner("static"), cfg)
    assert unsafe.collided, "the scene must make the goal policy crash without the safety layer"
    safe = run_trial(world, make_policy("goal", max_v=1.0), make_planner("static"), cfg, safety=SafetyCheck())
    assert not safe.collided and safe.timeout
    front = safe.trajectory[-1, 1] + CFG.length / 2
    assert 0.0 < (3.0 + 2.5 - world.radius) - front < 0.4  # stopped close to, but short of, the wall


# --- the shared vectors -------------------------------------------------------------------------------------------


def _load_vectors() -> Dict[str, Any]:
    return json.loads(VECTORS.read_text(encoding="utf-8"))


def _config(vectors: Dict[str, Any], case: Dict[str, Any]) -> SafetyConfig:
    values = dict(vectors["config"])
    values.update(case.get("config", {}))
    return SafetyConfig(**values)


def _decision_json(d) -> Dict[str, Any]:
    return {
        "verdict": d.verdict.label,
        "v": float(d.v),
        "w": float(d.w),
        "ttc": float(d.ttc) if math.isfinite(d.ttc) else None,
    }


def test_vectors_file_is_complete():
    vectors = _load_vectors()
    assert SafetyConfig(**vectors["config"]) == SafetyConfig(), "the vectors' base config must be the defaults"
    cases = vectors["cases"]
    sources = {c["source"] for c in cases}
    assert sources == {"hand", "reference"}
    assert {c["expect"]["verdict"] for c in cases} == {v.label for v in Verdict}, "every verdict is covered"
    assert len({c["name"] for c in cases}) == len(cases), "case names are unique"


@pytest.mark.parametrize("case", _load_vectors()["cases"], ids=lambda c: c["name"])
def test_vector(case):
    vectors = _load_vectors()
    points = np.array(case["points"], dtype=float).reshape(-1, 2)
    d = SafetyCheck(_config(vectors, case)).check(points, case["v"], case["w"])
    expect = case["expect"]
    assert d.verdict.label == expect["verdict"], d.reason
    assert d.v == pytest.approx(expect["v"], abs=1e-9)
    assert d.w == pytest.approx(expect["w"], abs=1e-9)
    if expect["ttc"] is None:
        assert math.isinf(d.ttc)
    else:
        assert d.ttc == pytest.approx(expect["ttc"], abs=1e-9)


# --- the shared scan vectors ----------------------------------------------------------------------------------------
# Each scene: name, note, the verdict it must show, the monitor's state before it (previous valid count, blind),
# the command, and the ranges as runs [value, count] over the BARN geometry (values "nan", "inf", "-inf" or metres).
_FRONT45 = [[3.0, 198], ["nan", 324], [3.0, 198]]  # 45 % of the beams, centred straight ahead
SCAN_SCENES: List[Dict[str, Any]] = [
    {"name": "scan_all_inf_after_returns", "note": "every beam inf right after 400 returns: blind",
     "intent": "stop", "monitor": [400, False], "v": 1.0, "w": 0.0, "ranges": [["inf", 720]]},
    {"name": "scan_all_inf_first", "note": "the first scan sees nothing: blind", "intent": "stop",
     "monitor": [-1, False], "v": 1.0, "w": 0.0, "ranges": [["inf", 720]]},
    {"name": "scan_all_inf_open_space", "note": "returns faded out over earlier scans (leaving the field): free",
     "intent": "pass", "monitor": [3, False], "v": 1.0, "w": 0.0, "ranges": [["inf", 720]]},
    {"name": "scan_all_zero_covered", "note": "a covered sensor reads 0 everywhere", "intent": "stop",
     "monitor": [400, False], "v": 1.0, "w": 0.0, "ranges": [[0.0, 720]]},
    {"name": "scan_all_negative", "note": "every range negative", "intent": "stop", "monitor": [400, False],
     "v": 1.0, "w": 0.3, "ranges": [[-1.0, 720]]},
    {"name": "scan_all_nan", "note": "every range NaN", "intent": "stop", "monitor": [400, False], "v": 1.0,
     "w": 0.0, "ranges": [["nan", 720]]},
    {"name": "scan_blind_latched", "note": "still few returns after a blind scan: stays blind", "intent": "stop",
     "monitor": [0, True], "v": 0.5, "w": 0.0, "ranges": [[2.0, 5], ["inf", 715]]},
    {"name": "scan_blind_clears", "note": "enough returns again: blind clears", "intent": "pass",
     "monitor": [0, True], "v": 1.0, "w": 0.0, "ranges": [[3.0, 720]]},
    {"name": "scan_nan_front45", "note": "45 % NaN straight ahead, wall at 3 m elsewhere: blocked, backs up",
     "intent": "back_up", "monitor": [720, False], "v": 1.0, "w": 0.0, "ranges": _FRONT45},
    {"name": "scan_nan_front45_turning", "note": "45 % NaN ahead, turning: the corners could hit what it hides: "
     "backs up", "intent": "back_up", "monitor": [720, False], "v": 1.0, "w": 1.0, "ranges": _FRONT45},
    {"name": "scan_nan_left_straight", "note": "NaN over 60-135 deg left: straight ahead is free",
     "intent": "pass", "monitor": [720, False], "v": 1.0, "w": 0.0,
     "ranges": [[3.0, 512], ["nan", 208]]},
    {"name": "scan_nan_left_turning", "note": "NaN over 60-135 deg left, turning hard left into it: stopped",
     "intent": "stop", "monitor": [720, False], "v": 0.5, "w": 2.5, "ranges": [[3.0, 512], ["nan", 208]]},
    {"name": "scan_below_range_min_ahead", "note": "20 beams ahead read 0.05 m (< range_min): blocked",
     "intent": "back_up", "monitor": [720, False], "v": 0.8, "w": 0.0,
     "ranges": [[3.0, 350], [0.05, 20], [3.0, 350]]},
    {"name": "scan_beyond_range_max_free", "note": "finite readings beyond range_max are no return",
     "intent": "pass", "monitor": [0, False], "v": 1.0, "w": 0.0, "ranges": [[35.0, 720]]},
    {"name": "scan_post_ahead", "note": "a post 0.6 m ahead, a little left", "intent": "scaled",
     "monitor": [720, False], "v": 1.0, "w": 0.0, "ranges": [[3.0, 350], [0.6, 12], [3.0, 358]]},
    {"name": "scan_post_ahead_mirrored", "note": "the same scan described right to left (negative increment)",
     "intent": "scaled", "monitor": [720, False], "v": 1.0, "w": 0.0, "mirrored": True,
     "ranges": [[3.0, 358], [0.6, 12], [3.0, 350]]},
]


def _expand(runs: List[List[Any]]) -> np.ndarray:
    out: List[float] = []
    for value, count in runs:
        out.extend([float(value)] * int(count))
    return np.array(out, dtype=np.float64)


def _scan_geometry(case: Dict[str, Any]) -> Dict[str, Any]:
    inc = 4.71238 / 719
    if case.get("mirrored"):
        return {"angle_min": 2.35619, "angle_increment": -inc, "range_min": 0.1, "range_max": 30.0,
                "mount": [0.055, 0.0, 0.0]}
    return {"angle_min": -2.35619, "angle_increment": inc, "range_min": 0.1, "range_max": 30.0,
            "mount": [0.055, 0.0, 0.0]}


def _run_scan_case(case: Dict[str, Any], cfg: SafetyConfig):
    scan = case["scan"]
    ranges = _expand(scan["ranges"])
    ret = scan_returns(ranges, scan["angle_min"], scan["angle_increment"], scan["range_min"], scan["range_max"],
                       Pose2D(*scan["mount"]), cfg.max_range)
    previous, blind = case["monitor"]
    monitor = BlindScanMonitor(cfg.min_valid_fraction, previous, blind)
    blind_now = monitor.update(ret.valid, ret.beams)
    return ret, blind_now, SafetyCheck(cfg).check_returns(ret, case["v"], case["w"], blind_now)


def _scan_cases() -> List[Dict[str, Any]]:
    cases = []
    for scene in SCAN_SCENES:
        case: Dict[str, Any] = {"name": scene["name"], "note": scene["note"], "v": scene["v"], "w": scene["w"],
                                "monitor": scene["monitor"]}
        case["scan"] = dict(_scan_geometry(scene), ranges=scene["ranges"])
        ret, blind, d = _run_scan_case(case, CFG)
        assert d.verdict.label == scene["intent"], (scene["name"], d.reason)
        expect = _decision_json(d)
        expect.update({"blind": blind, "valid": ret.valid, "invalid": ret.invalid})
        case["expect"] = expect
        cases.append(case)
    return cases


def test_scan_vectors_match_their_intent_and_the_file():
    vectors = _load_vectors()
    assert [c["name"] for c in vectors["scan_cases"]] == [s["name"] for s in SCAN_SCENES]
    for stored, scene in zip(vectors["scan_cases"], SCAN_SCENES):
        assert stored["expect"]["verdict"] == scene["intent"], stored["name"]


@pytest.mark.parametrize("case", _load_vectors().get("scan_cases", []), ids=lambda c: c["name"])
def test_scan_vector(case):
    ret, blind, d = _run_scan_case(case, SafetyConfig(**_load_vectors()["config"]))
    expect = case["expect"]
    assert (blind, ret.valid, ret.invalid) == (expect["blind"], expect["valid"], expect["invalid"])
    assert d.verdict.label == expect["verdict"], d.reason
    assert d.v == pytest.approx(expect["v"], abs=1e-9)
    assert d.w == pytest.approx(expect["w"], abs=1e-9)
    if expect["ttc"] is None:
        assert math.isinf(d.ttc)
    else:
        assert d.ttc == pytest.approx(expect["ttc"], abs=1e-9)


def test_a_mirrored_scan_gives_the_same_decision():
    cases = {c["name"]: c for c in _load_vectors()["scan_cases"]}
    assert cases["scan_post_ahead"]["expect"] == cases["scan_post_ahead_mirrored"]["expect"]


def _reference_cases(seed: int = 2024) -> List[Dict[str, Any]]:
    """Random scenes (clusters of points around the robot) with the Python implementation's decisions."""
    rng = np.random.default_rng(seed)
    cases: List[Dict[str, Any]] = []
    overrides = [{}, {"margin": 0.0}, {"backup_speed": 0.0}, {"horizon": 1.0, "stop_ttc": 0.3}, {"steer_range": 0.0}]
    for i in range(48):
        n = int(rng.integers(1, 25))
        centre = rng.uniform([-0.6, -0.6], [1.0, 0.6])
        pts = np.round(centre + rng.normal(0.0, 0.2, (n, 2)), 4)
        v = round(float(rng.choice([rng.uniform(-0.8, 2.0), 0.0, 1.0])), 4)
        w = round(float(rng.choice([0.0, rng.uniform(-3.0, 3.0), rng.uniform(-0.3, 0.3)])), 4)
        if v == 0.0 and w == 0.0:
            w = 0.7
        override = overrides[i % len(overrides)]
        cfg = replace(CFG, **override)
        d = SafetyCheck(cfg).check(pts, v, w)
        # Keep only scenes away from a threshold, where rounding could flip the verdict between languages.
        near = [cfg.horizon, cfg.stop_ttc]
        if math.isfinite(d.ttc) and min(abs(d.ttc - t) for t in near) < 1e-6:
            continue
        steer = [time_to_collision(pts, v, w + k * cfg.steer_step, cfg) for k in range(-10, 11)] if v else []
        if any(math.isfinite(t) and abs(t - cfg.horizon) < 1e-6 for t in steer):
            continue  # a candidate arc on the threshold: steering could pick another one in C++
        case: Dict[str, Any] = {"name": "reference_%02d" % i, "source": "reference", "v": v, "w": w}
        if override:
            case["config"] = override
        case["points"] = pts.tolist()
        case["expect"] = _decision_json(d)
        cases.append(case)
    return cases


def _write_vectors(vectors: Dict[str, Any]) -> None:
    """One case per line: readable diffs, still plain JSON."""
    lines = ["{", '  "format": %s,' % json.dumps(vectors["format"]), '  "config": %s,' % json.dumps(vectors["config"])]
    lines.append('  "cases": [')
    body = ["    " + json.dumps(c, separators=(", ", ": ")) for c in vectors["cases"]]
    lines.append(",\n".join(body))
    lines.append("  ],")
    lines.append('  "scan_cases": [')
    body = ["    " + json.dumps(c, separators=(", ", ": ")) for c in vectors.get("scan_cases", [])]
    lines.append(",\n".join(body))
    lines.append("  ]")
    lines.append("}")
    VECTORS.write_text("\n".join(lines) + "\n", encoding="utf-8")


def _regenerate() -> None:
    vectors = _load_vectors()
    hand = [c for c in vectors["cases"] if c["source"] == "hand"]
    vectors["cases"] = hand + _reference_cases()
    vectors["config"] = {f: getattr(CFG, f) for f in CFG.__dataclass_fields__}
    vectors["scan_cases"] = _scan_cases()
    _write_vectors(vectors)
    print("wrote %d hand + %d reference cases to %s" % (len(hand), len(vectors["cases"]) - len(hand), VECTORS))


if __name__ == "__main__":
    if "--regenerate" in sys.argv[1:]:
        _regenerate()
    else:
        sys.exit(pytest.main([__file__, "-q"]))
