"""The ROS-free logic of the nodes: lics_node's controller (bad input → stop), its config and policy loading,
the BARN trial judge, the noise injector and the world selection shared by barn_sim and barn_trial."""

from __future__ import annotations

import math
from typing import List

import numpy as np
import pytest

from lics.ros.lics_node import LicsController, LicsNodeError, NodeConfig, _Trigger, build_policy
from lics.ros.monitors import DelayEstimator
from lics.ros.noise_node import NoiseConfig, NoiseError, NoiseInjector
from lics.ros.params import ParamError, dict_getter, load_config
from lics.ros.planner_node import PlannerNodeConfig, build_planner
from lics.ros.sim_node import SimNodeConfig
from lics.ros.trial_node import TrialJudge, append_line
from lics.ros.worlds import (
    WorldSelectError,
    goal_in_odom,
    is_dynabarn,
    scene_world,
    select_world,
    world_goal,
    world_start,
)
from lics.types import BARN_SCAN, STOP, Action, Observation, Path, Pose2D, Scan, ScanSpec
from lics.world import BARN_START_WORLD

DRIVE = Action(0.5, 0.1)


class RecordingPolicy:
    """Drives at 0.5 m/s and remembers what it saw; can be told to fail."""

    name = "recording"

    def __init__(self, output=DRIVE) -> None:
        self.seen: List[Observation] = []
        self.output = output
        self.resets = 0

    def reset(self) -> None:
        self.resets += 1

    def act(self, obs: Observation) -> Action:
        self.seen.append(obs)
        if isinstance(self.output, Exception):
            raise self.output
        return self.output


def _ready(policy=None, **cfg) -> LicsController:
    cfg.setdefault("use_safety", False)  # the safety heartbeat has its own tests
    ctl = LicsController(NodeConfig(policy="goal", **cfg).check(), policy or RecordingPolicy())
    ctl.set_scan(Scan(np.full(720, 3.0), BARN_SCAN, 1.0), now=1.0)
    ctl.set_odometry(Pose2D(0.0, 0.0, math.pi / 2), Action(0.2, 0.0), now=1.0)
    ctl.set_plan(Path(np.array([[0.0, 0.0], [0.0, 10.0]])), now=1.0)
    return ctl


def test_good_inputs_reach_the_policy():
    policy = RecordingPolicy()
    ctl = _ready(policy)
    out = ctl.step(1.05)
    assert out.problem == "" and out.action == Action(0.5, 0.1)
    obs = policy.seen[-1]
    assert obs.pose == Pose2D(0.0, 0.0, math.pi / 2) and obs.velocity == Action(0.2, 0.0)
    assert np.allclose(obs.goal, [0.0, 10.0])
    assert out.local_goal.valid and out.local_goal.x == pytest.approx(2.0)  # L = 2 m straight ahead


@pytest.mark.parametrize(
    "spoil, problem",
    [
        (lambda c: setattr(c, "scan", None), "no_scan"),
        (lambda c: setattr(c, "scan_time", -5.0), "scan_stale"),
        (lambda c: setattr(c, "pose", None), "no_odom"),
        (lambda c: setattr(c, "odom_time", -5.0), "odom_stale"),
        (lambda c: setattr(c, "plan", None), "no_plan"),
        (lambda c: c.set_plan(Path(np.zeros((0, 2))), 1.0), "plan_empty"),
        (lambda c: setattr(c, "plan_time", -20.0), "plan_stale"),
        (lambda c: c.set_plan(None, 1.0, "plan_frame", "plan in frame 'map' with no transform"), "plan_frame"),
        (lambda c: c.set_scan(None, 1.0, "scan_tf", "no transform base_link <- laser"), "scan_tf"),
    ],
)
def test_bad_input_stops_with_a_reason(spoil, problem):
    ctl = _ready()
    spoil(ctl)
    out = ctl.step(1.05)
    assert out.action == STOP
    assert out.problem == problem
    assert "zero velocity" in out.message


def test_plan_timeout_zero_never_goes_stale():
    ctl = _ready(plan_timeout=0.0)
    ctl.plan_time = -1e6
    assert ctl.step(1.05).problem == ""


def test_no_return_is_free_but_beams_without_data_never_are():
    ctl = _ready()
    r = np.full(720, 3.0)
    r[:100] = np.nan  # the right rear, outside the front sector
    r[100:110] = 0.0  # below range_min
    r[110:120] = 12.0  # beyond laser_clip: free
    r[120:130] = np.inf  # no return: free
    r[130:135] = -1.0
    ctl.set_scan(Scan(r, BARN_SCAN, 1.0), 1.0)
    assert ctl.step(1.05).problem == ""
    seen = ctl.scan.ranges
    assert np.isinf(seen[110:130]).all() and np.allclose(seen[135:], 3.0)
    assert np.all(seen[:110] <= 1.0) and np.all(seen[130:135] <= 1.0), "no data reads as an obstacle"
    assert "without data" in ctl.notes["no_data"]


@pytest.mark.parametrize("fill, problem", [(np.nan, "scan_blind"), (0.0, "scan_blind"), (-1.0, "scan_blind"),
                                           (np.inf, "scan_blind")])
def test_a_sensor_that_suddenly_sees_nothing_stops(fill, problem):
    ctl = _ready()
    ctl.set_scan(Scan(np.full(720, fill), BARN_SCAN, 1.05), 1.05)
    out = ctl.step(1.1)
    assert out.action == STOP and out.problem == problem and "blind or covered" in out.message
    ctl.set_scan(Scan(np.full(720, 3.0), BARN_SCAN, 1.1), 1.1)
    assert ctl.step(1.15).problem == "", "recovers on a good scan"


def test_no_data_in_the_front_sector_stops_and_names_it():
    ctl = _ready()
    r = np.full(720, 3.0)
    r[198:522] = np.nan  # 45 % of the beams, all straight ahead
    ctl.set_scan(Scan(r, BARN_SCAN, 1.05), 1.05)
    out = ctl.step(1.1)
    assert out.action == STOP and out.problem == "scan_no_data" and "front sector" in out.message
    r = np.full(720, 3.0)
    r[:200] = np.nan  # as many, but behind the front sector (the right rear)
    ctl.set_scan(Scan(r, BARN_SCAN, 1.1), 1.1)
    assert ctl.step(1.15).problem == ""


def test_too_few_beams_are_refused_naming_the_minimum():
    ctl = _ready()
    ctl.set_scan(Scan(np.full(10, 3.0), ScanSpec(beams=10), 1.05), 1.05)
    out = ctl.step(1.1)
    assert out.action == STOP and out.problem == "scan_beams" and "10 beams" in out.message and "720" in out.message


def test_a_scan_described_right_to_left_gives_the_same_command():
    seen = []
    for reverse in (False, True):
        policy = RecordingPolicy()
        ctl = _ready(policy)
        r = np.full(720, 4.0)
        r[400:410] = 0.9  # a post a little to the left
        spec = BARN_SCAN
        if reverse:
            r = r[::-1].copy()
            spec = ScanSpec(720, BARN_SCAN.angle_max, BARN_SCAN.angle_min, 0.1, 30.0, BARN_SCAN.mount)
        ctl.set_scan(Scan(r, spec, 1.05), 1.05)
        assert ctl.step(1.1).problem == ""
        seen.append(policy.seen[-1].scan)
    assert np.array_equal(seen[0].ranges, seen[1].ranges) and seen[0].spec == seen[1].spec == BARN_SCAN


@pytest.mark.parametrize("stamp, word", [(1.05 - 0.9, "past"), (1.05 + 5.0, "future")])
def test_stale_and_future_stamps_are_dropped(stamp, word):
    ctl = _ready()
    ctl.set_scan(Scan(np.full(720, 3.0), BARN_SCAN, stamp), 1.05)
    out = ctl.step(1.1)
    assert out.action == STOP and out.problem == "scan_stamp" and word in out.message
    ctl.set_odometry(Pose2D(0.0, 0.0, math.pi / 2), STOP, 1.1, stamp=stamp)
    ctl.set_scan(Scan(np.full(720, 3.0), BARN_SCAN, 1.1), 1.1)
    out = ctl.step(1.12)
    assert out.problem == "odom_stamp" and word in out.message


def test_odometry_jump_stops_drops_the_plan_and_resumes_on_consistent_odometry():
    policy = RecordingPolicy()
    ctl = _ready(policy, max_v=1.4)
    ctl.set_odometry(Pose2D(0.0, 0.02, math.pi / 2), DRIVE, 1.02, stamp=1.02)
    assert ctl.step(1.03).problem == ""
    resets = policy.resets
    ctl.set_odometry(Pose2D(0.0, 5.02, math.pi / 2), DRIVE, 1.04, stamp=1.04)  # 5 m in 20 ms
    out = ctl.step(1.045)
    assert out.action == STOP and out.problem == "odom_jump" and "jumped 5.00 m" in out.message
    assert policy.resets == resets + 1 and ctl.plan is None
    for k in range(1, 40):  # consistent odometry from the new pose; a new plan arrives
        t = 1.04 + 0.02 * k
        ctl.set_odometry(Pose2D(0.0, 5.02 + 0.02 * k, math.pi / 2), DRIVE, t, stamp=t)
        ctl.set_scan(Scan(np.full(720, 3.0), BARN_SCAN, t), t)
        if k == 5:
            ctl.set_plan(Path(np.array([[0.0, 5.0], [0.0, 15.0]])), t)
        if t < 1.04 + 0.5:
            assert ctl.step(t).action == STOP
    assert ctl.step(t).problem == "" and ctl.step(t).action == DRIVE


def test_nan_odometry_stops_at_once():
    ctl = _ready()
    ctl.set_odometry_invalid(1.02, "odometry has non-finite values")
    out = ctl.step(1.03)
    assert out.action == STOP and out.problem == "odom_invalid"
    ctl.set_odometry(Pose2D(0.0, 0.0, math.pi / 2), STOP, 1.04, stamp=1.04)
    assert ctl.step(1.05).problem == ""


def test_clock_jumping_back_drops_inputs_and_recovers():
    ctl = _ready()
    assert ctl.step(1.05).problem == ""
    out = ctl.step(0.05)  # simulated time reset by 1 s
    assert out.action == STOP and out.problem == "clock_jump" and "backwards by 1.00 s" in out.message
    assert ctl.step(0.1).problem == "clock_jump", "no negative ages: the old inputs are gone"
    ctl.set_scan(Scan(np.full(720, 3.0), BARN_SCAN, 0.1), 0.1)
    ctl.set_odometry(Pose2D(0.0, 0.0, math.pi / 2), STOP, 0.1, stamp=0.1)
    assert ctl.step(0.12).problem == ""


def test_stops_at_the_goal_until_a_new_one():
    policy = RecordingPolicy()
    ctl = _ready(policy)
    ctl.set_goal(np.array([0.0, 10.0]))
    ctl.jumps.reset()  # the pose below is a new start, not a jump
    ctl.set_odometry(Pose2D(0.0, 9.6, math.pi / 2), DRIVE, 1.05)
    out = ctl.step(1.06)
    assert out.action == STOP and out.problem == "" and "reached" in ctl.notes["goal"]
    ctl.set_odometry(Pose2D(0.0, 9.45, math.pi / 2), DRIVE, 1.2)  # drifted out of the tolerance: still done
    assert ctl.step(1.21).action == STOP
    ctl.set_goal(np.array([0.0, 20.0]))
    assert ctl.step(1.22).action == DRIVE


def test_safety_heartbeat_gates_raw_commands():
    ctl = _ready(use_safety=True, safety_timeout=0.1)
    out = ctl.step(1.05)
    assert out.problem == "safety_waiting" and not out.raw and out.action == STOP
    ctl.set_safety_heartbeat(1.05)
    out = ctl.step(1.1)
    assert out.problem == "" and out.raw and out.action == DRIVE
    out = ctl.step(1.3)
    assert out.problem == "safety_gone" and not out.raw and "no heartbeat" in out.message
    ctl.set_safety_heartbeat(1.3)
    assert ctl.step(1.32).raw


def test_a_policy_fault_is_an_error_state():
    policy = RecordingPolicy()
    ctl = _ready(policy)
    assert ctl.step(1.05).problem == ""
    policy.fault = "network output is NaN"
    out = ctl.step(1.1)
    assert out.action == STOP and out.problem == "policy_fault" and "NaN" in out.message


def test_wrong_beam_count_is_resampled_to_the_configured_beams():
    policy = RecordingPolicy()
    ctl = _ready(policy)
    ust = ScanSpec(beams=1081, angle_min=-2.35619449, angle_max=2.35619449, range_max=30.0, mount=Pose2D(0.1, 0, 0))
    r = np.full(1081, 4.0)
    r[540] = 0.8  # one thin obstacle straight ahead must survive the resampling
    ctl.set_scan(Scan(r, ust, 1.0), 1.0)
    assert ctl.step(1.05).problem == ""
    scan = policy.seen[-1].scan
    assert scan.ranges.shape == (720,) and scan.spec.beams == 720
    assert scan.ranges.min() == pytest.approx(0.8)
    assert scan.spec.angle_min == BARN_SCAN.angle_min  # snapped to the exact BARN geometry
    assert scan.spec.mount == Pose2D(0.1, 0, 0)
    assert "1081" in ctl.notes["resample"]


@pytest.mark.parametrize("output", [RuntimeError("boom"), Action(float("nan"), 0.0), "not an action"])
def test_policy_errors_stop_and_never_raise(output):
    ctl = _ready(RecordingPolicy(output))
    out = ctl.step(1.05)
    assert out.action == STOP and out.problem in ("policy_error", "policy_output")


def test_commands_are_clipped_to_the_limits():
    ctl = _ready(RecordingPolicy(Action(5.0, -9.0)), max_v=1.0, max_w=2.0)
    assert ctl.step(1.05).action == Action(1.0, -2.0)


def test_new_goal_resets_the_policy():
    policy = RecordingPolicy()
    ctl = _ready(policy)
    ctl.set_goal(np.array([1.0, 2.0]))
    assert policy.resets == 1 and np.allclose(ctl.goal, [1.0, 2.0])


def test_the_policy_gets_the_measured_delay_and_the_actuation_latency():
    policy = RecordingPolicy()
    ctl = _ready(policy, actuation_latency=0.05)
    ctl.step(1.04)
    first = policy.seen[-1]
    assert first.stamp == 1.04 and first.scan.stamp == 1.0
    # before any measurement: the scan's age at the step, a lower bound
    assert first.extras == {"delay": pytest.approx(0.04), "actuation_latency": 0.05}
    for i, d in enumerate([0.03, 0.05, 0.04, 0.30, 0.04]):  # one slow step does not move the median
        assert ctl.record_delay(2.0 + i + d, 2.0 + i)
    ctl.step(1.05)
    assert policy.seen[-1].extras["delay"] == pytest.approx(0.04)
    assert not ctl.record_delay(1.0, 2.0) and not ctl.record_delay(1.0, 0.0)  # negative; a scan without a stamp
    assert not ctl.record_delay(math.nan, 1.0) and ctl.delay.count == 5
    ctl.step(0.5)  # the clock moved backwards: the measurements are from another time base
    assert ctl.delay.count == 5 and len(ctl.delay.values) == 0 and math.isnan(ctl.delay.estimate())


def test_delay_estimator_median_window():
    est = DelayEstimator(window=4)
    assert math.isnan(est.estimate()) and est.estimate(0.1) == 0.1
    for d in (0.01, 0.02, 0.03, 0.04, 0.05, 0.06):
        est.update(10.0 + d, 10.0)
    assert list(est.values) == pytest.approx([0.03, 0.04, 0.05, 0.06]) and est.estimate() == pytest.approx(0.045)
    assert est.last == pytest.approx(0.06) and est.count == 6
    assert not est.update(20.0, 10.0), "a 10 s delay is a bad stamp, not a delay"
    with pytest.raises(ValueError, match="window"):
        DelayEstimator(window=0)
    with pytest.raises(ParamError, match="actuation_latency"):
        load_config(NodeConfig, dict_getter({"actuation_latency": -0.1}))
    assert NodeConfig().actuation_latency == 0.03


def test_the_node_modules_export_the_old_names():
    import lics.ros.controller as controller
    import lics.ros.lics_node as node
    import lics.ros.monitors as monitors

    for mod in (controller, monitors):
        for name in mod.__all__:
            assert getattr(node, name) is getattr(mod, name), name
    assert node._Trigger is controller.Trigger and node._ScanError is monitors.ScanError
    assert node._canonical_spec is monitors.canonical_spec


def test_trigger_keeps_the_average_rate_phase_locked_to_scans():
    trig = _Trigger(0.05)  # 20 Hz from 50 Hz scans
    scans = np.arange(0.0, 10.0, 0.02)
    steps = [t for t in scans if trig.due(float(t))]
    assert abs(len(steps) / 10.0 - 20.0) <= 0.5
    trig = _Trigger(0.05)  # 20 Hz scans with jitter: one step per scan
    rng = np.random.default_rng(0)
    scans = np.arange(0.0, 5.0, 0.05) + rng.uniform(-0.004, 0.004, 100)
    assert sum(trig.due(float(t)) for t in scans) == 100


def test_node_config_from_params_and_errors():
    cfg = load_config(NodeConfig, dict_getter({"policy": "goal", "max_v": 1, "use_safety": "false", "beams": 720.0}))
    assert cfg.max_v == 1.0 and cfg.use_safety is False and cfg.output_topic == "/cmd_vel"
    assert load_config(NodeConfig, dict_getter({})).output_topic == "/lics/cmd_vel_raw"
    with pytest.raises(ParamError, match="max_v"):
        load_config(NodeConfig, dict_getter({"max_v": -1.0}))
    with pytest.raises(ParamError, match="rate"):
        load_config(NodeConfig, dict_getter({"rate": "fast"}))
    with pytest.raises(ParamError, match="trigger"):
        load_config(NodeConfig, dict_getter({"trigger": "sometimes"}))


def test_missing_model_is_a_clear_error_naming_the_path(tmp_path):
    missing = tmp_path / "nope.pt"
    with pytest.raises(LicsNodeError, match=str(missing)):
        build_policy(NodeConfig(policy="lics", model=str(missing)))
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"not a checkpoint")
    with pytest.raises(LicsNodeError, match="bad.pt"):
        build_policy(NodeConfig(policy="lics", model=str(bad)))
    with pytest.raises(LicsNodeError, match="unknown policy"):
        build_policy(NodeConfig(policy="warp_drive"))


def test_goal_policy_gets_the_nodes_lookahead():
    policy = build_policy(NodeConfig(policy="goal", lookahead=1.0, max_v=0.8))
    assert policy.lookahead == 1.0 and policy.max_v == 0.8


def test_planner_falls_back_when_the_requested_one_cannot_be_built():
    planner, warning = build_planner(PlannerNodeConfig(planner="straight"))
    assert planner.name == "straight" and warning == ""
    planner, warning = build_planner(PlannerNodeConfig(planner="astar", planner_options={"no_such_option": 1}))
    assert planner.name == "straight" and "astar" in warning


def test_judge_applies_the_barn_protocol():
    world = scene_world("empty", 3)
    judge = TrialJudge(world, timeout=100.0)
    x0, y0, yaw = BARN_START_WORLD
    t = 1.0
    for y in np.arange(y0, y0 + 0.05, 0.01):  # stands almost still: the clock has not started
        judge.on_pose(t, Pose2D(x0, y, yaw))
        t += 0.1
    assert judge.t_start is None
    for y in np.arange(y0 + 0.05, y0 + 9.5, 0.1):
        if judge.on_pose(t, Pose2D(x0, y, yaw), Action(1.0, 0.0)):
            break
        t += 0.1
    assert judge.done and judge.success
    res = judge.result()
    assert res.world_idx == 3 and res.success and not res.collided and not res.timeout
    assert res.time == pytest.approx(judge.t_end - judge.t_start)
    assert res.nav_metric == pytest.approx(res.optimal_time / max(res.time, 2 * res.optimal_time))
    assert res.out_line().startswith("3 1 0 0 ")


def test_judge_collision_and_timeout(tmp_path):
    world = scene_world("wall")
    judge = TrialJudge(world, timeout=5.0)
    judge.on_pose(1.0, Pose2D(*BARN_START_WORLD))
    judge.on_collision(2.0, np.array([-2.25, 5.5]))
    res = judge.result()
    assert res.collided and not res.success and res.nav_metric == 0.0 and res.world_idx == -1
    judge = TrialJudge(world, timeout=5.0)
    for k in range(100):
        if judge.on_pose(1.0 + 0.1 * k, Pose2D(*BARN_START_WORLD)):
            break
    res = judge.result()
    assert res.timeout and res.time == pytest.approx(5.0)
    out = tmp_path / "sub" / "out.txt"
    append_line(str(out), res.out_line())
    append_line(str(out), res.out_line())
    assert out.read_text().splitlines() == [res.out_line()] * 2


def test_judge_applies_the_dynabarn_protocol(tmp_path):
    from lics.world import generate_dynabarn_world, write_dynabarn_folder
    from lics.world.dynabarn import GOAL_WORLD, HARNESS_SUCCESS_SCORE, START_WORLD

    write_dynabarn_folder(tmp_path, [generate_dynabarn_world(5, 304)])
    world = select_world(str(tmp_path), 304, seed=0)
    assert world.index == 304 and len(world.moving) >= 5
    assert world_start(world) == START_WORLD and world_goal(world) == GOAL_WORLD
    assert goal_in_odom(world) == (-20.0, 0.0)
    judge = TrialJudge(world, timeout=100.0)
    x0, y0, yaw = START_WORLD
    t = 1.0
    judge.on_pose(t, Pose2D(x0 - 0.05, y0, yaw))  # less than 0.1 m: the clock has not started
    assert judge.t_start is None
    x = x0
    while not judge.on_pose(t, Pose2D(x, y0, yaw), Action(1.0, 0.0)):
        x -= 0.1
        t += 0.1
    res = judge.result()
    assert res.success and not res.collided and not res.timeout and res.world_idx == 304
    assert math.hypot(x - GOAL_WORLD[0], y0 - GOAL_WORLD[1]) < 1.0 <= math.hypot(x + 0.1 - GOAL_WORLD[0], 0.0)
    assert res.nav_metric == HARNESS_SUCCESS_SCORE == 0.125  # run.py's score for every DynaBARN success
    assert res.optimal_time == 10.0
    assert res.out_line().startswith("304 1 0 0 ") and res.out_line().endswith(" 0.1250")
    # a BARN-frame goal means nothing here: passing (-2.25, 13) is not a success
    judge = TrialJudge(world, timeout=5.0)
    for k in range(80):
        if judge.on_pose(1.0 + 0.1 * k, Pose2D(*BARN_START_WORLD)):
            break
    res = judge.result()
    assert res.timeout and res.nav_metric == 0.0


def test_generated_dynabarn_worlds_for_300_to_359_without_a_folder():
    a = select_world("", 300, seed=2)
    b = select_world("", 300, seed=2)
    assert is_dynabarn(a) and a.index == 300 and len(a.moving) == len(b.moving) >= 5
    assert np.array_equal(a.obstacle_positions(3.0), b.obstacle_positions(3.0))
    assert not is_dynabarn(select_world("", 299, seed=2)) and not is_dynabarn(select_world("", 360, seed=2))
    assert world_start(select_world("", 7, seed=2)) == tuple(BARN_START_WORLD)
    assert goal_in_odom(select_world("", 7, seed=2)) == pytest.approx((0.0, 10.0))


def test_sim_node_moving_obstacle_parameters():
    cfg = load_config(SimNodeConfig, dict_getter({}))
    assert (cfg.obstacles_topic, cfg.obstacles_rate, cfg.dynabarn_phase) == ("/lics/obstacles", 10.0, -1.0)
    with pytest.raises(ParamError, match="obstacles_rate"):
        load_config(SimNodeConfig, dict_getter({"obstacles_rate": 0.0}))
    with pytest.raises(ParamError, match="dynabarn_phase"):
        load_config(SimNodeConfig, dict_getter({"dynabarn_phase": float("nan")}))


def test_noise_injector_is_seeded_clipped_and_statistically_right():
    a = NoiseInjector(NoiseConfig(sigma=0.25, seed=4))
    b = NoiseInjector(NoiseConfig(sigma=0.25, seed=4))
    cmds = [a.apply(Action(1.0, 0.0)) for _ in range(4000)]
    assert cmds[:5] == [b.apply(Action(1.0, 0.0)) for _ in range(5)]
    v = np.array([c.v for c in cmds])
    w = np.array([c.w for c in cmds])
    assert abs(v.mean() - 1.0) < 0.02 and abs(v.std() - 0.25) < 0.02
    assert abs(w.mean()) < 0.02 and abs(w.std() - 0.25) < 0.02
    edge = NoiseInjector(NoiseConfig(sigma=1.0, max_v=2.0, max_w=3.14))
    out = [edge.apply(Action(2.0, 3.14)) for _ in range(200)]
    assert max(c.v for c in out) <= 2.0 and max(c.w for c in out) <= 3.14
    assert NoiseInjector(NoiseConfig(sigma=0.0)).apply(Action(0.4, 0.2)) == Action(0.4, 0.2)
    with pytest.raises(NoiseError):
        NoiseConfig(sigma=-1.0).check()


def test_world_selection_matches_between_sim_and_trial(tmp_path):
    a = select_world("", 7, seed=11)
    b = select_world("", 7, seed=11)
    assert a.index == 7 and np.array_equal(a.cylinders, b.cylinders)
    assert a.optimal_time() == b.optimal_time()
    wall = scene_world("wall")
    ahead = wall.cylinders[np.abs(wall.cylinders[:, 1] - (BARN_START_WORLD[1] + 2.5)) < 1e-9]
    assert np.all(np.diff(np.sort(ahead[:, 0])) < 2 * wall.radius)  # no gap in the wall
    with pytest.raises(WorldSelectError, match="unknown scene"):
        select_world("", 0, 0, scene="moon")
    with pytest.raises(ValueError, match=str(tmp_path)):
        select_world(str(tmp_path), 0, 0)


def test_sim_node_config_validation():
    assert load_config(SimNodeConfig, dict_getter({"real_time_factor": 10})).real_time_factor == 10.0
    with pytest.raises(ParamError, match="real_time_factor"):
        load_config(SimNodeConfig, dict_getter({"real_time_factor": 0.0}))
    with pytest.raises(ParamError, match="physics_rate"):
        load_config(SimNodeConfig, dict_getter({"scan_rate": 500.0}))


def test_sim_node_dynamics_default_gazebo_with_overrides():
    from lics.sim.dynamics import PROFILES

    assert load_config(SimNodeConfig, dict_getter({})).resolved_dynamics() == PROFILES["gazebo"]
    assert load_config(SimNodeConfig, dict_getter({"dynamics": "ideal"})).resolved_dynamics().is_ideal
    d = load_config(SimNodeConfig, dict_getter({"dynamics_opt": "latency=0.1,tau_v=0.25"})).resolved_dynamics()
    assert (d.name, d.latency, d.tau_v) == ("gazebo+latency=0.1,tau_v=0.25", 0.1, 0.25)
    assert d.tau_w == PROFILES["gazebo"].tau_w  # what is not overridden stays the profile's
    for opt in ("latency=0.1 tau_v=0.25", ["latency=0.1", "tau_v=0.25"], {"latency": 0.1, "tau_v": "0.25"}):
        assert load_config(SimNodeConfig, dict_getter({"dynamics_opt": opt})).resolved_dynamics() == d, opt
    assert load_config(SimNodeConfig, dict_getter({"dynamics": "stress", "dynamics_opt": {}})).resolved_dynamics() \
        == PROFILES["stress"]


@pytest.mark.parametrize("params, match", [
    ({"dynamics": "gazbo"}, r"~dynamics='gazbo': unknown dynamics profile 'gazbo'; known: gazebo, ideal, stress"),
    ({"dynamics": ""}, r"~dynamics='' must name a dynamics profile \(gazebo, ideal, stress\)"),
    ({"dynamics_opt": "latncy=0.1"}, r"~dynamics_opt='latncy=0.1': unknown dynamics key\(s\) latncy; known: latency"),
    ({"dynamics_opt": "latency=fast"}, r"~dynamics_opt='latency=fast': dynamics latency='fast' is not a number"),
    ({"dynamics_opt": "latency=5"}, r"~dynamics_opt='latency=5': dynamics latency=5.0 must be a number in \[0, 1\]"),
    ({"dynamics_opt": "latency"}, r"~dynamics_opt='latency': item 'latency' must be KEY=VALUE"),
    ({"dynamics_opt": 3}, r"~dynamics_opt=3 must be a string \"KEY=VALUE,KEY=VALUE\""),
])
def test_sim_node_bad_dynamics_names_the_value_and_what_was_expected(params, match):
    with pytest.raises(ParamError, match=match):
        load_config(SimNodeConfig, dict_getter(params))


# --- fault injection (the fault relay's core) and the launch files' answer to dead nodes ------------------------


def test_fault_injection_transforms():
    from lics.fault_injection import FaultError, check_fault, odometry_fault, scan_fault, stamp_offset

    r = np.full(720, 3.0)
    inc = BARN_SCAN.angle_increment
    assert np.isinf(scan_fault("scan_inf", r, BARN_SCAN.angle_min, inc)[0]).all()
    assert (scan_fault("scan_zero", r, BARN_SCAN.angle_min, inc)[0] == 0.0).all()
    assert (scan_fault("scan_negative", r, BARN_SCAN.angle_min, inc)[0] < 0.0).all()
    front = scan_fault("scan_nan_front", r, BARN_SCAN.angle_min, inc)[0]
    ang = BARN_SCAN.angles()
    assert np.isnan(front).sum() == 324 and np.all(np.abs(ang[np.isnan(front)]) < 1.07)
    ten, a0, inc10 = scan_fault("scan_10_beams", np.linspace(1.0, 8.0, 720), BARN_SCAN.angle_min, inc)
    assert ten.shape == (10,) and a0 + 9 * inc10 == pytest.approx(-a0, abs=1e-6)
    rev, a0, inc_r = scan_fault("scan_reversed", np.arange(720.0), BARN_SCAN.angle_min, inc)
    assert inc_r < 0 and a0 == pytest.approx(BARN_SCAN.angle_max, abs=1e-6) and rev[0] == 719.0
    assert stamp_offset("scan_stale") == -5.0 and stamp_offset("scan_future") == 5.0 and stamp_offset("x") == 0.0
    start = Pose2D(1.0, 2.0, math.pi / 2)
    fwd = odometry_fault("odom_jump_forward", Pose2D(1.0, 3.0, math.pi / 2), start)
    assert (fwd.x, fwd.y) == pytest.approx((1.0, 8.0))
    side = odometry_fault("odom_jump_side", Pose2D(1.0, 3.0, math.pi / 2), start)
    assert (side.x, side.y) == pytest.approx((-4.0, 3.0))
    assert math.isnan(odometry_fault("odom_nan", start, start).x)
    assert check_fault("none") == "" and check_fault("clock_back") == "clock_back"
    with pytest.raises(FaultError, match="scan_inf"):
        check_fault("scan_infinite")


def test_a_reversed_scan_from_the_relay_reads_as_the_original():
    from lics.fault_injection import scan_fault

    policy = RecordingPolicy()
    ctl = _ready(policy)
    r = np.full(720, 4.0)
    r[100:120] = 0.7
    rev, a0, inc = scan_fault("scan_reversed", r, BARN_SCAN.angle_min, BARN_SCAN.angle_increment)
    spec = ScanSpec(720, a0, a0 + inc * 719, 0.1, 30.0, BARN_SCAN.mount)
    ctl.set_scan(Scan(rev, spec, 1.05), 1.05)
    assert ctl.step(1.1).problem == ""
    assert np.array_equal(policy.seen[-1].scan.ranges, r)

