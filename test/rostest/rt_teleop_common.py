"""Helpers of the human-demonstration rostests (rt_record_gamepad.py, rt_record_keyboard.py): the commands
joy_teleop makes of a Joy value, closing the recorded bag, reading it with `lics dataset`, one `lics train`."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from typing import List, Sequence, Tuple

import numpy as np
import rosnode
import rospy
from rt_common import wait_for

from lics.data.reader import DemoDataset as Samples
from lics.experts.teleop import TeleopConfig, joy_to_action

__all__ = ["LaunchedTeleop", "close_bag", "commands_of", "label_match", "lics", "lics_dataset", "log_line",
           "remove_stale"]


class LaunchedTeleop:
    """joy_teleop's mapping as record_joystick.launch sets it up (turbo = the limits)."""

    def __init__(self, max_v: float, max_w: float) -> None:
        self.config = TeleopConfig(scale_linear=0.5, scale_angular=1.4, scale_linear_turbo=max_v,
                                   scale_angular_turbo=max_w, max_v=max_v, max_w=max_w).check()

    def command(self, axes: Sequence[float], buttons: Sequence[int]) -> Tuple[float, float]:
        cmd = joy_to_action(axes, buttons, self.config)
        return (0.0, 0.0) if cmd is None else (cmd.v, cmd.w)


def commands_of(teleop: LaunchedTeleop, values: List) -> List[Tuple[float, float]]:
    return [teleop.command(v.axes, v.buttons) for v in values]


def remove_stale(*paths: str) -> None:
    for p in paths:
        if os.path.lexists(p) and os.path.getmtime(p) < time.time() - 30:
            os.remove(p)  # left over from an earlier run


def close_bag(bag: str) -> None:
    """Stops the recorder and waits for the closed bag."""
    rosnode.kill_nodes(["/record"])  # rosbag closes the bag on shutdown
    wait_for(lambda: os.path.exists(bag) and not os.path.exists(bag + ".active"), 15.0, "the closed bag")


def lics(*args: str, timeout: float = 120.0) -> str:
    """Runs the `lics` command line of this interpreter's environment; returns its stdout."""
    exe = os.path.join(os.path.dirname(sys.executable), "lics")
    cmd = [exe] if os.path.exists(exe) else [sys.executable, "-c", "import sys; from lics.cli import main; "
                                                                    "sys.exit(main())"]
    out = subprocess.run(cmd + list(args), capture_output=True, timeout=timeout, text=True)
    if out.returncode != 0:
        raise AssertionError("lics %s failed (%d): %s" % (" ".join(args), out.returncode, out.stderr[-2000:]))
    return out.stdout


def lics_dataset(bag: str, npz: str) -> Tuple[dict, Samples]:
    """`lics dataset --data BAG --out NPZ`: its JSON summary and the samples."""
    summary = json.loads(lics("dataset", "--data", bag, "--out", npz, "--workers", "1", "--no-progress"))
    return summary, Samples.load(npz)[0]


def label_match(labels: np.ndarray, expected: Sequence[Tuple[float, float]], tol: float = 1e-4) -> np.ndarray:
    """(n,) bool: each label (v, ω) equals one of the expected commands."""
    exp = np.asarray(expected, dtype=np.float64).reshape(-1, 1, 2)
    return np.any(np.all(np.abs(labels[None, :, :] - exp) <= tol, axis=2), axis=0)


def log_line(what: str) -> None:
    rospy.loginfo(what)
    print(what)
