"""Sorting recorded human demonstrations by their trial's outcome (lics.teleop.sessions)."""

from __future__ import annotations

import json

import pytest

from lics.data.schema import BagMeta
from lics.data.writer import BagWriter
from lics.teleop.sessions import SessionError, bag_outcome, main, sort_bags
from lics.types import STOP, Pose2D


def _bag(path, meta=None) -> str:
    with BagWriter(str(path)) as bag:
        bag.odometry(1.0, Pose2D(), STOP)
        if meta is not None:
            bag.metadata(2.0, meta)
    return str(path)


def test_failed_trials_are_moved_out_of_the_training_folder(tmp_path, capsys):
    data = tmp_path / "human"
    (data / "day2").mkdir(parents=True)
    ok = _bag(data / "w1.bag", BagMeta(expert="joystick", success=True, collided=False, timeout=False))
    crash = _bag(data / "day2" / "w2.bag", BagMeta(expert="keyboard", success=False, collided=True, timeout=False))
    slow = _bag(data / "w3.bag", BagMeta(expert="joystick", success=False, collided=False, timeout=True))
    robot = _bag(data / "robot.bag")  # no metadata: kept
    (data / "broken.bag").write_bytes(b"#ROSBAG V2.0\nnot really")
    assert [bag_outcome(p) for p in (ok, crash, slow, robot)] == ["success", "collided", "timeout", "unknown"]
    assert bag_outcome(str(data / "broken.bag")) == "unreadable"

    with pytest.raises(SessionError, match="inside"):
        sort_bags(str(data), str(data / "failed"))
    assert main([str(data), "--move-failed", str(tmp_path / "failed")]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["counts"] == {"collided": 1, "success": 1, "timeout": 1, "unknown": 1, "unreadable": 1}
    left = sorted(p.relative_to(data).as_posix() for p in data.rglob("*.bag"))
    assert left == ["robot.bag", "w1.bag"]
    assert (tmp_path / "failed" / "day2" / "w2.bag").exists() and (tmp_path / "failed" / "broken.bag").exists()
    assert main([str(tmp_path / "nowhere")]) == 2
