"""The keyboard teleop (lics.teleop.keyboard): key decoding, hold-by-autorepeat as the deadman, speed steps,
the terminal mode and its restoration, and a terminal that vanishes (a pseudo-terminal stands in for the user's)."""

from __future__ import annotations

import logging
import os
import select
import termios
import threading
import time
from typing import List

import pytest

from lics.experts.teleop import TeleopConfig, joy_to_action
from lics.teleop.joystick import DeviceGone, JoyValue
from lics.teleop.keyboard import KeyboardConfig, KeyboardDriver, KeyboardError, KeyboardTeleop, KeyDecoder, Terminal

L1 = 4


def test_keys_and_escape_sequences_decode_even_when_split():
    dec = KeyDecoder()
    assert dec.feed(b"W\x1b[A\x1bOB\x1b[1;5C") == ["w", "up", "down", "right"]
    assert dec.feed(b"a\x1b[") == ["a"]  # half an arrow: kept for the next read
    assert dec.feed(b"D+\x04") == ["left", "+", "ctrl-d"]
    assert dec.feed(b"\x1b") == [] and dec.feed(b"x") == ["esc", "x"]


def test_a_held_key_is_the_deadman_and_a_released_one_stops():
    cfg = KeyboardConfig(first_hold=0.6, repeat_hold=0.15)
    kb = KeyboardTeleop(cfg)
    assert kb.value(0.0).buttons[L1] == 0  # nothing pressed
    kb.on_key("w", 0.0)
    v = kb.value(0.59)
    assert v.buttons[L1] == 1 and v.axes[1] == pytest.approx(0.05 + 0.95 * 0.5) and v.axes[3] == 0.0
    assert kb.value(0.61).buttons[L1] == 0  # a single press moves first_hold s
    for t in (1.0, 1.5, 1.53, 1.56):  # held: the first repeat after the terminal's delay, then every 30 ms
        kb.on_key("up", t)
    assert kb.value(1.70).buttons[L1] == 1
    assert kb.value(1.72).buttons[L1] == 0  # released: repeat_hold after the last repeat
    kb.on_key("q", 2.0)
    v = kb.value(2.1)
    assert v.axes[1] > 0 and v.axes[3] > 0  # forward and left
    kb.on_key(" ", 2.2)
    assert kb.value(2.2).buttons[L1] == 0  # space: stop at once


def test_speed_steps():
    kb = KeyboardTeleop(KeyboardConfig(speed=0.5, turn=0.5, step=0.1))
    assert kb.on_key("+", 0.0) and kb.speed == pytest.approx(0.6)
    kb.on_key("0", 0.0)
    assert kb.speed == 1.0 and not kb.on_key("+", 0.0)  # capped at 100 %
    kb.on_key("1", 0.0)
    kb.on_key("-", 0.0)
    assert kb.speed == pytest.approx(0.1)  # never below one step
    kb.on_key("[", 0.0)
    assert kb.turn == pytest.approx(0.4)
    kb.on_key("d", 1.0)
    assert kb.value(1.0).axes[3] == pytest.approx(-(0.05 + 0.95 * 0.4))  # right = negative turn


def test_keyboard_joy_drives_joy_teleop_up_to_its_limits():
    teleop = TeleopConfig(scale_linear_turbo=2.0, scale_angular_turbo=3.14, max_v=2.0, max_w=3.14)  # as joy_teleop
    kb = KeyboardTeleop(KeyboardConfig(speed=1.0, turn=1.0))
    kb.on_key("e", 0.0)
    v = kb.value(0.1)
    cmd = joy_to_action(v.axes, v.buttons, teleop)
    assert cmd.v == pytest.approx(2.0) and cmd.w == pytest.approx(-3.14)
    assert joy_to_action(kb.value(5.0).axes, kb.value(5.0).buttons, teleop) is None  # released
    half = KeyboardTeleop(KeyboardConfig(speed=0.5, turn=0.3))  # the teleop's deadzone is compensated
    half.on_key("a", 0.0)
    half.on_key("w", 0.1)
    v = half.value(0.2)
    assert joy_to_action(v.axes, v.buttons, teleop).v == pytest.approx(1.0)
    half.on_key("a", 0.3)
    v = half.value(0.3)
    assert joy_to_action(v.axes, v.buttons, teleop).w == pytest.approx(0.3 * 3.14)


@pytest.mark.parametrize("bad", [dict(rate=0.0), dict(first_hold=0.1, repeat_hold=0.2), dict(speed=1.5),
                                 dict(step=float("inf")), dict(deadzone=1.0), dict(view_rate=-1.0)])
def test_bad_configs_name_the_parameter(bad):
    with pytest.raises(KeyboardError, match=next(iter(bad))):
        KeyboardConfig(**bad).check()


def test_terminal_mode_is_set_and_restored():
    master, slave = os.openpty()
    try:
        path = os.ttyname(slave)
        before = termios.tcgetattr(slave)
        term = Terminal(path)
        mode = termios.tcgetattr(slave)
        assert not mode[3] & termios.ICANON and not mode[3] & termios.ECHO and mode[3] & termios.ISIG
        os.write(master, b"w")
        assert term.read(1.0) == b"w"  # one key, no Enter needed
        term.restore()
        term.restore()  # idempotent
        assert termios.tcgetattr(slave) == before
    finally:
        os.close(master)
        os.close(slave)


def test_not_a_terminal_says_so(tmp_path):
    f = tmp_path / "file"
    f.write_text("")
    with pytest.raises(DeviceGone, match="not a terminal"):
        Terminal(str(f))


class _Collector:
    def __init__(self) -> None:
        self.values: List[JoyValue] = []
        self.lock = threading.Lock()

    def __call__(self, v: JoyValue) -> None:
        with self.lock:
            self.values.append(v)

    def last(self) -> JoyValue:
        with self.lock:
            return self.values[-1]


def _wait(cond, timeout: float = 2.0) -> None:
    deadline = time.monotonic() + timeout
    while not cond():
        assert time.monotonic() < deadline, "timed out"
        time.sleep(0.005)


def test_driver_through_a_pty_held_released_quit_and_vanished(caplog):
    master, slave = os.openpty()
    path = os.ttyname(slave)
    got = _Collector()
    driver = KeyboardDriver(KeyboardConfig(tty=path, rate=100.0, first_hold=0.3, repeat_hold=0.1,
                                           reopen_period=0.05), got)
    stop = threading.Event()
    thread = threading.Thread(target=driver.run, args=(stop.is_set,), daemon=True)
    thread.start()
    try:
        _wait(lambda: driver.terminal is not None and got.values)
        for _ in range(10):  # a held key: autorepeat at ~30 Hz
            os.write(master, b"\x1b[A")
            time.sleep(0.03)
        assert got.last().buttons[L1] == 1 and got.last().axes[1] == pytest.approx(0.525)
        _wait(lambda: got.last().buttons[L1] == 0, 0.5)  # released
        os.write(master, b"w")
        _wait(lambda: got.last().buttons[L1] == 1)
        os.close(master)  # the terminal goes away while the key is held
        master = -1
        _wait(lambda: got.last().buttons[L1] == 0, 0.25)  # sooner than first_hold: the deadman is released
        assert any("vanished" in r.getMessage() for r in caplog.records if r.levelno == logging.WARNING)
    finally:
        stop.set()
        thread.join(2.0)
        if master >= 0:
            os.close(master)
        os.close(slave)
    assert not thread.is_alive()


def test_quit_key_stops_and_restores_the_terminal():
    master, slave = os.openpty()
    try:
        before = termios.tcgetattr(slave)
        got = _Collector()
        driver = KeyboardDriver(KeyboardConfig(tty=os.ttyname(slave), rate=100.0), got)
        thread = threading.Thread(target=driver.run, args=(lambda: False,), daemon=True)
        thread.start()
        _wait(lambda: driver.terminal is not None)
        os.write(master, b"w")
        _wait(lambda: got.values and got.last().buttons[L1] == 1)
        os.write(master, b"\x04")  # Ctrl-D (Ctrl-C is a signal: the node shuts down and restores the same way)
        thread.join(2.0)
        assert not thread.is_alive() and driver.quit
        assert got.last().buttons[L1] == 0
        assert termios.tcgetattr(slave) == before
    finally:
        os.close(master)
        os.close(slave)


def test_driver_view_shows_the_scan_robot_and_goal():
    from lics.teleop.view import render_view

    ranges = [1.0] * 181  # a circle of returns 1 m around base_link, over ±90° (forward is up)
    lines = render_view(ranges, -1.5708, 1.5708 / 90, mount_x=0.0, goal=(10.0, 10.0), width=41, height=21,
                        cell=0.1, behind=5)
    assert len(lines) == 21 and {len(line) for line in lines} == {41}
    r0, c0 = 21 - 1 - 5, 20
    assert lines[r0 - 5][c0] == "#"  # 1 m ahead: 5 rows of 0.2 m
    assert lines[r0][c0 - 10] == "#" and lines[r0][c0 + 10] == "#"  # 1 m left and right: 10 columns of 0.1 m
    assert lines[r0][c0] == "o" and lines[r0 - 1][c0] == "^"  # the footprint, its front up
    stars = [(i, line.index("*")) for i, line in enumerate(lines) if "*" in line]
    assert stars == [(5, 0)]  # 10 m ahead, 10 m left: on the left border, in its direction (rows are 2 cells tall)
    assert not any("#" in line for line in lines[r0 + 2:])  # nothing behind the ±90° scan


def test_driver_draws_the_view_in_its_terminal():
    master, slave = os.openpty()
    try:
        driver = KeyboardDriver(KeyboardConfig(tty=os.ttyname(slave), rate=50.0, view_rate=20.0), lambda v: None,
                                view=lambda: ["VIEW LINE"])
        for _ in range(10):
            driver.step()
        out = b""
        while True:
            if not select.select([master], [], [], 0.05)[0]:
                break
            out += os.read(master, 65536)
        assert b"\x1b[H" in out and b"VIEW LINE" in out and b"speed" in out
        driver.close()
    finally:
        os.close(master)
        os.close(slave)
