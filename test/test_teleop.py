"""Joystick (PS4) -> velocity mapping and the teleop policy."""

from __future__ import annotations

import math

import pytest

from lics.experts.teleop import TeleopConfig, TeleopError, TeleopPolicy, deadman_held, joy_to_action
from lics.types import STOP, Action, Observation, Pose2D, Scan

L1, R1 = 4, 5


def _joy(lx=0.0, ly=0.0, rx=0.0, ry=0.0, pressed=(L1,)):
    axes = [lx, ly, 0.0, rx, ry, 0.0, 0.0, 0.0]
    buttons = [1 if i in pressed else 0 for i in range(13)]
    return axes, buttons


def test_no_motion_without_the_deadman():
    axes, buttons = _joy(ly=1.0, rx=1.0, pressed=())
    assert joy_to_action(axes, buttons) is None
    assert not deadman_held(buttons)
    axes, buttons = _joy(ly=1.0, pressed=(R1,))  # turbo alone does not enable
    assert joy_to_action(axes, buttons) is None


@pytest.mark.parametrize("stick, expect", [
    (dict(ly=1.0), (0.5, 0.0)),  # left stick up: forward at scale_linear
    (dict(ly=-1.0), (-0.5, 0.0)),  # down: backward
    (dict(rx=1.0), (0.0, 1.4)),  # right stick left (+1 in Joy): turn left (CCW)
    (dict(rx=-1.0), (0.0, -1.4)),
    (dict(lx=1.0, ry=1.0), (0.0, 0.0)),  # the other axes do nothing
    (dict(ly=0.03, rx=-0.04), (0.0, 0.0)),  # inside the deadzone
])
def test_ps4_layout(stick, expect):
    a = joy_to_action(*_joy(**stick))
    assert (a.v, a.w) == pytest.approx(expect)


def test_deadzone_is_continuous_and_turbo_scales():
    cfg = TeleopConfig()
    just_out = joy_to_action(*_joy(ly=cfg.deadzone + 1e-6))
    assert 0.0 < just_out.v < 1e-5
    half = joy_to_action(*_joy(ly=0.5))
    assert half.v == pytest.approx(0.5 * (0.5 - 0.05) / 0.95)
    turbo = joy_to_action(*_joy(ly=1.0, rx=1.0, pressed=(L1, R1)))
    assert (turbo.v, turbo.w) == pytest.approx((2.0, 3.14))


def test_limits_bad_axes_and_short_messages():
    cfg = TeleopConfig(max_v=1.0, max_w=1.0, scale_linear_turbo=3.0)
    a = joy_to_action(*_joy(ly=5.0, rx=-1.0, pressed=(L1, R1)), config=cfg)
    assert (a.v, a.w) == (1.0, -1.0)  # axis clamped to [-1, 1], command clipped to the limits
    axes, buttons = _joy(ly=math.nan)
    assert joy_to_action(axes, buttons).v == 0.0
    assert joy_to_action([0.0, 1.0], [0, 0, 0, 0, 1]) == Action(0.5, 0.0)  # a pad with fewer axes
    assert joy_to_action([], []) is None


@pytest.mark.parametrize("bad, match", [
    (dict(axis_linear=3), "both 3"), (dict(turbo_button=4), "both 4"), (dict(scale_linear=0.0), "scale_linear"),
    (dict(deadzone=1.0), "deadzone"), (dict(deadman_button=-1), "deadman_button"),
])
def test_config_check(bad, match):
    with pytest.raises(TeleopError, match=match):
        TeleopConfig(**bad).check()


def test_teleop_policy_uses_latest_joy_and_times_out():
    p = TeleopPolicy(max_v=1.0, max_w=2.0)
    obs = Observation(scan=Scan([1.0] * 720), pose=Pose2D(), stamp=10.0)
    assert p.act(obs) == STOP  # nothing received yet
    p.set_joy(*_joy(ly=1.0, rx=0.5, pressed=(L1, R1)), stamp=9.9)
    a = p.act(obs)
    assert a.v == 1.0  # turbo 2 m/s clipped to the policy's max_v
    assert a.w == pytest.approx(3.14 * 0.45 / 0.95)
    assert p.act(Observation(scan=obs.scan, pose=Pose2D(), stamp=11.0)) == STOP  # stale joystick
    p.set_joy(*_joy(ly=1.0, pressed=()), stamp=11.0)
    assert p.act(Observation(scan=obs.scan, pose=Pose2D(), stamp=11.0)) == STOP  # deadman released
