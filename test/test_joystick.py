"""The gamepad driver (lics.teleop.joystick): js events -> joy_node's Joy values -> the teleop's commands,
autorepeat and coalescing, and a device that vanishes (FIFOs and files stand in for /dev/input/js0)."""

from __future__ import annotations

import logging
import os
import threading
import time
from typing import List

import pytest

from lics.experts.teleop import TeleopConfig, joy_to_action
from lics.teleop.joystick import (
    JS_EVENT_AXIS,
    JS_EVENT_BUTTON,
    JS_EVENT_INIT,
    EvdevTranslator,
    JoystickConfig,
    JoystickDriver,
    JoystickError,
    JoystickState,
    JoyValue,
    JsEvent,
    JsEventDecoder,
    encode_events,
    scale_axis,
)

L1, R1 = 4, 5
LEFT_Y, RIGHT_X = 1, 3


def axis(n: int, value: int, t: int = 0) -> JsEvent:
    return JsEvent(t, value, JS_EVENT_AXIS, n)


def button(n: int, pressed: bool, t: int = 0) -> JsEvent:
    return JsEvent(t, 1 if pressed else 0, JS_EVENT_BUTTON, n)


def test_events_round_trip_through_bytes_split_anywhere():
    events = [axis(LEFT_Y, -32767, 10), button(L1, True, 11), JsEvent(12, 0, JS_EVENT_AXIS | JS_EVENT_INIT, 7)]
    data = encode_events(events)
    assert len(data) == 24
    dec = JsEventDecoder()
    out = dec.feed(data[:5]) + dec.feed(data[5:13]) + dec.feed(data[13:])
    assert out == events


@pytest.mark.parametrize("raw, deadzone, expected", [
    (0, 0.05, 0.0),
    (1000, 0.05, 0.0),  # inside the deadzone (1638)
    (-32767, 0.05, 1.0),  # stick fully up (the kernel reads negative) -> +1, as joy_node
    (32767, 0.05, -1.0),
    (-32768, 0.0, 1.0),  # clipped
    (-16384, 0.0, 16384 / 32767),
    (-(1638 + 15565), 0.05, 15565 / 32767 / 0.95),  # the rest rescaled to start at 0
])  # fmt: skip
def test_axis_scaling_is_joy_nodes(raw, deadzone, expected):
    assert scale_axis(raw, deadzone) == pytest.approx(expected, abs=1e-4)


def test_ps4_events_map_to_the_teleop_commands():
    state = JoystickState(JoystickConfig())
    teleop = TeleopConfig()
    for ev in (axis(LEFT_Y, -32767), axis(RIGHT_X, -16384)):  # full forward, half left
        state.apply(ev)
    v = state.value()
    assert len(v.axes) == 8 and len(v.buttons) == 13
    assert joy_to_action(v.axes, v.buttons, teleop) is None  # no deadman
    assert state.apply(button(L1, True))
    v = state.value()
    cmd = joy_to_action(v.axes, v.buttons, teleop)
    assert cmd.v == pytest.approx(teleop.scale_linear) and 0.3 < cmd.w < 0.7 * teleop.scale_angular
    state.apply(button(R1, True))  # turbo
    v = state.value()
    assert joy_to_action(v.axes, v.buttons, teleop).v == pytest.approx(teleop.scale_linear_turbo)
    assert not state.apply(button(R1, True))  # the same value again changes nothing
    assert not state.apply(JsEvent(0, 5, 0x04, 0))  # an unknown event type is ignored


def test_axis_and_button_maps_reorder_another_pad():
    state = JoystickState(JoystickConfig(axis_map=(0, 2), button_map=(3,)))
    state.apply(axis(2, 32767))
    state.apply(button(3, True))
    assert state.value() == JoyValue((0.0, -1.0), (1,))


def test_a_pad_with_more_axes_than_configured_grows_the_message():
    state = JoystickState(JoystickConfig())
    state.apply(axis(9, 32767))
    assert len(state.value().axes) == 10


@pytest.mark.parametrize("bad", [
    dict(dev=""), dict(deadzone=0.95), dict(deadzone=-0.1), dict(autorepeat_rate=-1.0),
    dict(coalesce_interval=float("nan")), dict(reopen_period=0.0), dict(axes=300), dict(axis_map=(1, -2)),
])  # fmt: skip
def test_bad_configs_name_the_parameter(bad):
    with pytest.raises(JoystickError, match=next(iter(bad))):
        JoystickConfig(**bad).check()


def test_evdev_events_become_the_js_drivers_events():
    tr = EvdevTranslator({0x01: (0, 255), 0x10: (-1, 1)})
    assert tr.translate(3, 0x01, 0) == JsEvent(0, -32767, JS_EVENT_AXIS, 1)  # left stick up (evdev: 0)
    assert tr.translate(3, 0x01, 255).value == 32767
    assert tr.translate(3, 0x10, -1) == JsEvent(0, -32767, JS_EVENT_AXIS, 6)  # d-pad x
    assert tr.translate(1, 0x136, 1) == JsEvent(0, 1, JS_EVENT_BUTTON, 4)  # BTN_TL = L1
    assert tr.translate(1, 0x130, 0) == JsEvent(0, 0, JS_EVENT_BUTTON, 0)  # BTN_SOUTH = cross
    assert tr.translate(1, 0x120, 1) is None and tr.translate(0, 0, 0) is None  # unknown key, EV_SYN


class _Collector:
    def __init__(self) -> None:
        self.items: List[tuple] = []
        self.lock = threading.Lock()

    def __call__(self, value: JoyValue) -> None:
        with self.lock:
            self.items.append((time.monotonic(), value))

    def values(self) -> List[JoyValue]:
        with self.lock:
            return [v for _, v in self.items]


def _run(driver: JoystickDriver) -> threading.Event:
    stop = threading.Event()
    t = threading.Thread(target=driver.run, args=(stop.is_set,), daemon=True)
    t.start()
    stop.thread = t  # type: ignore[attr-defined]
    return stop


def _stop(stop: threading.Event) -> None:
    stop.set()
    stop.thread.join(2.0)  # type: ignore[attr-defined]
    assert not stop.thread.is_alive()  # type: ignore[attr-defined]


def _wait(cond, timeout: float = 2.0) -> None:
    deadline = time.monotonic() + timeout
    while not cond():
        assert time.monotonic() < deadline, "timed out"
        time.sleep(0.005)


def test_fifo_pad_coalesces_repeats_and_vanishes_to_zero(tmp_path, caplog):
    fifo = str(tmp_path / "js0")
    os.mkfifo(fifo)
    got = _Collector()
    driver = JoystickDriver(JoystickConfig(dev=fifo, autorepeat_rate=50.0, coalesce_interval=0.01,
                                           reopen_period=0.05), got)
    caplog.set_level(logging.INFO, logger="lics.teleop.joystick")
    stop = _run(driver)
    try:
        _wait(lambda: len(got.values()) >= 3)  # no writer yet: zeros at the autorepeat rate
        assert all(not any(v.buttons) and not any(v.axes) for v in got.values())
        w = os.open(fifo, os.O_WRONLY)
        n0 = len(got.values())
        os.write(w, encode_events([button(L1, True), axis(LEFT_Y, -32767)]))  # one message for both
        _wait(lambda: any(v.buttons[L1] for v in got.values()))
        first = next(v for v in got.values()[n0:] if v.buttons[L1])
        assert first.axes[LEFT_Y] == 1.0, "the two events were not coalesced into one message"
        time.sleep(0.2)  # unchanged: republished at ~50 Hz
        held = [v for v in got.values()[n0:] if v.buttons[L1]]
        assert 4 <= len(held) <= 16 and all(v == first for v in held)
        os.close(w)  # the device vanishes while the deadman is held
        _wait(lambda: not got.values()[-1].buttons[L1])
        assert got.values()[-1] == JoyValue((0.0,) * 8, (0,) * 13)
        assert any("vanished" in r.getMessage() and r.levelno == logging.WARNING for r in caplog.records)
        w = os.open(fifo, os.O_WRONLY)  # plugged in again: reopened
        os.write(w, encode_events([button(L1, True)]))
        _wait(lambda: got.values()[-1].buttons[L1] == 1)
        os.close(w)
    finally:
        _stop(stop)


def test_missing_device_publishes_zeros_and_says_what_to_do(tmp_path, caplog):
    got = _Collector()
    driver = JoystickDriver(JoystickConfig(dev=str(tmp_path / "js9"), autorepeat_rate=100.0), got)
    stop = _run(driver)
    try:
        _wait(lambda: len(got.values()) >= 3)
    finally:
        _stop(stop)
    assert not any(any(v.buttons) for v in got.values())
    assert any("no device" in r.getMessage() and "plug" in r.getMessage() for r in caplog.records)


def test_recorded_file_is_replayed_at_its_pace_then_stops(tmp_path):
    path = tmp_path / "pad.js"
    path.write_bytes(encode_events([button(L1, True, 1000), axis(LEFT_Y, -32767, 1000), axis(LEFT_Y, 0, 1150)]))
    got = _Collector()
    driver = JoystickDriver(JoystickConfig(dev=str(path), autorepeat_rate=0.0, reopen_period=10.0), got)
    stop = _run(driver)
    try:
        _wait(lambda: len(got.items) >= 3)
    finally:
        _stop(stop)
    (t1, fwd), (t2, centred), (_, gone) = got.items[-3:]
    assert fwd.axes[LEFT_Y] == 1.0 and fwd.buttons[L1] == 1
    assert centred.axes[LEFT_Y] == 0.0 and centred.buttons[L1] == 1
    assert 0.12 <= t2 - t1 <= 0.5  # 150 ms apart in the recording
    assert gone == JoyValue((0.0,) * 8, (0,) * 13)  # the end of the recording releases everything


def test_auto_driver_runs_the_ros_joy_node_when_the_joy_package_is_installed(tmp_path, monkeypatch):
    import subprocess
    import sys

    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    pkg = tmp_path / "joy"
    pkg.mkdir()
    (pkg / "package.xml").write_text(
        '<?xml version="1.0"?><package format="2"><name>joy</name><version>0.0.0</version><description>stand-in'
        '</description><maintainer email="a@b.c">x</maintainer><license>BSD</license>'
        '<buildtool_depend>catkin</buildtool_depend></package>')
    node = pkg / "joy_node"
    node.write_text('#!/bin/sh\necho "stand-in joy_node $@"\n')
    node.chmod(0o755)
    env = dict(os.environ, ROS_PACKAGE_PATH=str(tmp_path), CMAKE_PREFIX_PATH="")
    out = subprocess.run([sys.executable, os.path.join(root, "nodes", "joy_driver"), "--prefer-joy-node",
                          "__name:=joy_node", "_dev:=/dev/input/js3"], capture_output=True, text=True, env=env,
                         timeout=30)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip().splitlines()[-1] == "stand-in joy_node __name:=joy_node _dev:=/dev/input/js3"
    from lics.ros.joy_driver_node import find_joy_node

    monkeypatch.setenv("CMAKE_PREFIX_PATH", "")
    monkeypatch.setenv("ROS_PACKAGE_PATH", str(tmp_path))
    assert find_joy_node() == str(node)
    (tmp_path / "empty").mkdir()
    monkeypatch.setenv("ROS_PACKAGE_PATH", str(tmp_path / "empty"))
    assert find_joy_node() is None  # without the joy package: the package's own driver runs
