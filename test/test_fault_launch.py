"""The launch files' answer to dead nodes and fast simulated time: lics_node and the safety check respawn, and the
timeouts judged in ROS time scale with the real-time factor (roslaunch's own loader, no master)."""

from __future__ import annotations

import pathlib

import pytest
import roslaunch.config

ROOT = pathlib.Path(__file__).resolve().parents[1]
def test_launch_files_respawn_the_stack_and_scale_the_safety_timeout(monkeypatch):
    monkeypatch.setenv("ROS_PACKAGE_PATH", str(ROOT))  # $(find lics) is this checkout
    cfg = roslaunch.config.load_config_default([(str(ROOT / "launch" / "barn_sim.launch"),
                                                 ["real_time_factor:=3.0"])], None, verbose=False)
    nodes = {n.name: n for n in cfg.nodes}
    params = {k: p.value for k, p in cfg.params.items()}
    assert nodes["lics_node"].respawn and nodes["safety_check"].respawn
    assert nodes["safety_check"].respawn_delay >= 1.0 and not nodes["safety_check"].required
    assert params["/lics_node/safety_timeout"] == pytest.approx(0.3)
    assert params["/lics_node/stamp_tolerance"] == pytest.approx(0.6)
