"""Every launch file parses (roslaunch's own loader, no master) and wires what it promises: the nodes, the
topics and the parameters the launch arguments set."""

from __future__ import annotations

import pathlib
from typing import Dict, List, Tuple

import pytest
import roslaunch.config

ROOT = pathlib.Path(__file__).resolve().parents[1]
LAUNCH = ROOT / "launch"


def _load(name: str, *args: str) -> Tuple[Dict[str, object], Dict[str, object]]:
    """(nodes by name, params by key) of ``launch/name`` with ``args`` (``key:=value``)."""
    cfg = roslaunch.config.load_config_default([(str(LAUNCH / name), list(args))], None, verbose=False)
    nodes = {n.name: n for n in cfg.nodes}
    params = {k: p.value for k, p in cfg.params.items()}
    return nodes, params


@pytest.fixture(autouse=True)
def _package_path(monkeypatch):
    # $(find lics) must resolve to this checkout, whether or not a workspace is sourced.
    monkeypatch.setenv("ROS_PACKAGE_PATH", str(ROOT))


def test_every_launch_file_parses():
    names: List[str] = sorted(p.name for p in LAUNCH.glob("*.launch"))
    assert names == ["barn_sim.launch", "barn_submission.launch", "jackal.launch", "lics.launch", "record_fsmt.launch",
                     "record_joystick.launch"]
    for name in names:
        nodes, _ = _load(name)
        assert nodes, name


def test_lics_launch_is_the_submission():
    nodes, params = _load("lics.launch")
    assert set(nodes) == {"global_planner", "lics_node", "safety_check"}
    assert nodes["safety_check"].type == "safety_check_node"
    assert params["/lics_node/use_safety"] is True and params["/lics_node/policy"] == "lics"
    assert params["/lics_node/model"].endswith("models/lics.pt")
    assert params["/safety_check/cmd_timeout"] == pytest.approx(0.15)
    nodes, params = _load("lics.launch", "use_safety:=false", "use_move_base:=true", "nodelet_manager:=mgr")
    assert set(nodes) == {"lics_node"} and params["/lics_node/use_safety"] is False
    nodes, _ = _load("lics.launch", "nodelet_manager:=mgr")
    assert nodes["safety_check"].type == "nodelet" and nodes["safety_check"].args.split() == [
        "load", "lics/SafetyCheckNodelet", "mgr"]


def test_barn_sim_launch_runs_a_trial_in_sim_time():
    nodes, params = _load("barn_sim.launch", "world_idx:=4", "real_time_factor:=3.0", "policy:=fsmt")
    assert set(nodes) == {"barn_sim", "barn_trial", "global_planner", "lics_node", "safety_check"}
    assert params["/use_sim_time"] is True
    assert params["/barn_sim/world_idx"] == 4 and params["/barn_trial/world_idx"] == 4
    assert params["/barn_sim/real_time_factor"] == 3.0
    assert nodes["barn_trial"].required and nodes["barn_sim"].required
    # The watchdog budget stays 0.15 s of wall time when simulated time runs 3x faster.
    assert params["/safety_check/cmd_timeout"] == pytest.approx(0.45)
    # The robot's dynamics: the Gazebo-fitted profile unless told otherwise.
    assert params["/barn_sim/dynamics"] == "gazebo" and params["/barn_sim/dynamics_opt"] == ""
    _, params = _load("barn_sim.launch", "dynamics:=stress", "dynamics_opt:=latency=0.1,tau_v=0.25")
    assert params["/barn_sim/dynamics"] == "stress" and params["/barn_sim/dynamics_opt"] == "latency=0.1,tau_v=0.25"
    _, params = _load("record_fsmt.launch", "dynamics:=ideal")
    assert params["/barn_sim/dynamics"] == "ideal"
    _, params = _load("record_joystick.launch", "sim:=true", "dynamics_opt:=latency=0.05")
    assert params["/barn_sim/dynamics"] == "gazebo" and params["/barn_sim/dynamics_opt"] == "latency=0.05"


def test_jackal_launch_uses_move_base_resampling_and_one_metre_lookahead():
    nodes, params = _load("jackal.launch")
    assert set(nodes) == {"lics_node", "safety_check"}  # move_base comes from the robot
    assert params["/lics_node/lookahead"] == 1.0 and params["/lics_node/beams"] == 720
    assert params["/lics_node/use_safety"] is True and params["/lics_node/plan_timeout"] == 0.0


def test_record_fsmt_launch_injects_noise_and_records_the_design_topics():
    nodes, params = _load("record_fsmt.launch", "sigma:=0.3", "bag:=/tmp/x.bag")
    assert "safety_check" not in nodes and {"noise_injector", "record", "barn_trial"} <= set(nodes)
    assert params["/lics_node/cmd_topic"] == "/lics/expert_cmd"
    assert params["/noise_injector/sigma"] == 0.3 and params["/barn_trial/noise_sigma"] == 0.3
    assert params["/barn_trial/metadata"] is True
    topics = nodes["record"].args.split()
    assert topics[:2] == ["-O", "/tmp/x.bag"]
    assert {"/front/scan", "/odometry/filtered", "/move_base/GlobalPlanner/plan", "/lics/expert_cmd", "/cmd_vel",
            "/lics/metadata"} <= set(topics)


def test_record_joystick_launch_records_joy_and_the_executed_command():
    nodes, params = _load("record_joystick.launch", "start_joy:=false")
    assert set(nodes) == {"joy_teleop", "noise_injector", "record"}
    assert params["/noise_injector/sigma"] == 0.0
    assert {"/joy", "/cmd_vel", "/front/scan"} <= set(nodes["record"].args.split())
    nodes, _ = _load("record_joystick.launch", "sim:=true", "start_joy:=false")
    assert {"barn_sim", "global_planner", "barn_trial"} <= set(nodes)


@pytest.mark.parametrize("driver, package, node_type, args", [
    ("auto", "lics", "joy_driver", "--prefer-joy-node"),  # the package's driver, joy_node when installed
    ("lics", "lics", "joy_driver", ""),
    ("joy_node", "joy", "joy_node", ""),
])  # fmt: skip
def test_record_joystick_launch_starts_a_gamepad_driver_without_the_joy_package(driver, package, node_type, args):
    nodes, params = _load("record_joystick.launch", "driver:=" + driver, "joy_dev:=/dev/input/js1")
    assert (nodes["joy_node"].package, nodes["joy_node"].type, nodes["joy_node"].args) == (package, node_type, args)
    assert params["/joy_node/dev"] == "/dev/input/js1" and params["/joy_node/autorepeat_rate"] == 20.0
    assert "keyboard_teleop" not in nodes and nodes["joy_teleop"].output == "screen"


def test_record_joystick_launch_with_the_keyboard_in_the_simulator():
    nodes, params = _load("record_joystick.launch", "sim:=true", "driver:=keyboard", "tty:=/dev/pts/7")
    assert "joy_node" not in nodes and {"keyboard_teleop", "joy_teleop", "barn_sim", "barn_trial"} <= set(nodes)
    assert params["/keyboard_teleop/tty"] == "/dev/pts/7" and params["/keyboard_teleop/view"] is True
    assert params["/barn_trial/expert"] == "keyboard" and params["/barn_trial/label_topic"] == "/cmd_vel"
    # The terminal shows the driver's view; the other nodes log to files.
    assert nodes["keyboard_teleop"].output == "screen" and nodes["barn_sim"].output == "log"


def test_barn_sim_launch_runs_dynabarn_worlds_with_their_goal():
    nodes, params = _load("barn_sim.launch", "world_idx:=300", "worlds_dir:=/data/dynabarn", "dynabarn_phase:=3.5")
    assert set(nodes) == {"barn_sim", "barn_trial", "global_planner", "lics_node", "safety_check"}
    assert params["/barn_sim/worlds_dir"] == "/data/dynabarn" and params["/barn_trial/world_idx"] == 300
    assert params["/barn_sim/dynabarn_phase"] == 3.5
    assert (params["/lics_node/goal_x"], params["/lics_node/goal_y"]) == (-20.0, 0.0)  # (-9, 0) from the spawn (11, 0)
    _, params = _load("barn_sim.launch", "world_idx:=359")
    assert (params["/lics_node/goal_x"], params["/lics_node/goal_y"]) == (-20.0, 0.0)
    for idx in ("0", "299", "360"):
        _, params = _load("barn_sim.launch", "world_idx:=" + idx)
        assert (params["/lics_node/goal_x"], params["/lics_node/goal_y"]) == (0.0, 10.0), idx
    assert params["/barn_sim/obstacles_topic"] == "/lics/obstacles" and params["/barn_sim/obstacles_rate"] == 10.0
    nodes, _ = _load("barn_sim.launch", "world_idx:=300", "stack:=false", "trial:=false")
    assert set(nodes) == {"barn_sim"}


def test_rviz_shows_the_moving_obstacles_and_every_rostest_is_registered():
    import yaml

    from lics.ros.sim_node import SimNodeConfig

    rviz = yaml.safe_load((ROOT / "config" / "lics.rviz").read_text())
    displays = {d["Class"]: d for d in rviz["Visualization Manager"]["Displays"]}
    assert displays["rviz/MarkerArray"]["Marker Topic"] == SimNodeConfig().obstacles_topic
    assert displays["rviz/MarkerArray"]["Enabled"] is True
    cmake = (ROOT / "CMakeLists.txt").read_text()
    for test in sorted((ROOT / "test" / "rostest").glob("*.test")):
        assert "add_rostest(test/rostest/%s)" % test.name in cmake, test.name
