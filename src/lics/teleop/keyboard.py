"""Keyboard teleop in a plain terminal (no X): keys -> the same PS4 Joy value a pad gives.

A terminal reports key presses, not releases: a key counts as held while its autorepeat keeps arriving. The
first press of a drive key moves for ``first_hold`` s (longer than the terminal's autorepeat delay, ~0.5 s);
once the key repeats, ``repeat_hold`` s after the last repeat (longer than the repeat interval, ~0.03 s). The
drive keys are the deadman: while one is held the Joy value has L1 pressed, so ``joy_teleop`` moves the robot
and the bag reader counts the samples (the same labelling as a pad's); when none is held the deadman is
released and the robot stops. A terminal repeats only the last key pressed, so the combined motions have keys
of their own.

Keys (arrows or WASD)::

    w / Up     forward              q  forward + left      e  forward + right
    s / Down   backward             z  backward + left     c  backward + right
    a / Left   turn left in place   d / Right  turn right in place
    space, x   stop at once (deadman released)
    + / -      speed step up / down (10 % of max_v each)     ] / [   turn-rate step up / down
    1 ... 9, 0 speed 10 ... 90 %, 100 %

The Joy value holds R1 (turbo) so ``joy_teleop`` scales full stick to its limits (``max_v``, ``max_w``): the
left stick's vertical axis carries the speed fraction (signed), the right stick's horizontal axis the turn
fraction, each past the teleop's deadzone so that 50 % is half the limit.

:class:`Terminal` puts the terminal into non-canonical, no-echo mode (Ctrl-C still sends SIGINT) and restores
its settings on exit, whatever the exit.
"""

from __future__ import annotations

import atexit
import logging
import math
import os
import select
import termios
import time
from dataclasses import dataclass
from typing import Callable, Dict, List, Optional, Tuple

from lics.teleop.joystick import DeviceGone, JoyValue

__all__ = [
    "DRIVE_KEYS",
    "KeyDecoder",
    "KeyboardConfig",
    "KeyboardDriver",
    "KeyboardError",
    "KeyboardTeleop",
    "Terminal",
]

log = logging.getLogger(__name__)

# key -> (forward sign, turn sign); turn +1 = left (counter-clockwise), as Joy's right-x axis.
DRIVE_KEYS: Dict[str, Tuple[int, int]] = {
    "w": (1, 0), "up": (1, 0), "s": (-1, 0), "down": (-1, 0),
    "a": (0, 1), "left": (0, 1), "d": (0, -1), "right": (0, -1),
    "q": (1, 1), "e": (1, -1), "z": (-1, 1), "c": (-1, -1),
}  # fmt: skip
STOP_KEYS = (" ", "x")
QUIT_KEYS = ("ctrl-c", "ctrl-d")
_ARROWS = {"A": "up", "B": "down", "C": "right", "D": "left"}

# PS4 Joy layout (lics.experts.teleop): axes 1 left-y, 3 right-x; buttons 4 L1 (deadman), 5 R1 (turbo).
_AXES, _BUTTONS = 8, 13
_AXIS_V, _AXIS_W, _DEADMAN, _TURBO = 1, 3, 4, 5


class KeyboardError(ValueError):
    """An invalid keyboard-teleop configuration, or no terminal to read."""


@dataclass(frozen=True)
class KeyboardConfig:
    """Parameters of the keyboard teleop.

    Attributes:
        tty: terminal to read (empty: standard input), e.g. ``/dev/pts/3`` of another window.
        rate: the Joy value is published at this rate, Hz.
        first_hold: a single press of a drive key moves this long, s (> the terminal's autorepeat delay).
        repeat_hold: once the key repeats, it moves this long after the last repeat, s (> the repeat interval).
        speed: initial speed, a fraction of max_v.
        turn: initial turn rate, a fraction of max_w.
        step: what ``+``/``-`` and ``]``/``[`` add or take away.
        reopen_period: a vanished terminal (``tty`` set) is tried again this often, s.
        deadzone: the teleop's stick deadzone (``TeleopConfig.deadzone``), added to the axes so that a speed of
            x % gives x % of the teleop's limit.
        view: draw the driver's view (:mod:`lics.teleop.view`) in the terminal (the node feeds it the scan).
        view_rate: how often the view is redrawn, Hz.
        plan_topic: the node's view shows the local goal of this plan ...
        lookahead: ... at this distance, m.
    """

    tty: str = ""
    rate: float = 20.0  # Hz
    first_hold: float = 0.6  # s
    repeat_hold: float = 0.15  # s
    speed: float = 0.5
    turn: float = 0.5
    step: float = 0.1
    reopen_period: float = 1.0  # s
    deadzone: float = 0.05
    view: bool = True
    view_rate: float = 5.0  # Hz
    plan_topic: str = "/move_base/GlobalPlanner/plan"
    lookahead: float = 2.0  # m

    def check(self) -> KeyboardConfig:
        for name in ("rate", "first_hold", "repeat_hold", "step", "reopen_period", "view_rate", "lookahead"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise KeyboardError("KeyboardConfig.%s=%r must be a positive finite number" % (name, v))
        if self.repeat_hold > self.first_hold:
            raise KeyboardError("KeyboardConfig.repeat_hold=%r must not exceed first_hold=%r"
                                % (self.repeat_hold, self.first_hold))
        if not 0.0 <= self.deadzone < 1.0:
            raise KeyboardError("KeyboardConfig.deadzone=%r must be in [0, 1)" % (self.deadzone,))
        for name in ("speed", "turn"):
            v = getattr(self, name)
            if not 0.0 < v <= 1.0:
                raise KeyboardError("KeyboardConfig.%s=%r must be a fraction in (0, 1]" % (name, v))
        return self


class KeyDecoder:
    """Terminal bytes -> key names: single characters (lower case), ``up``/``down``/``left``/``right`` (``ESC [ A``
    and ``ESC O A``, with or without modifiers), ``ctrl-c``, ``ctrl-d``. An escape sequence split across reads is
    completed by the next read."""

    def __init__(self) -> None:
        self._rest = ""

    def feed(self, data: bytes) -> List[str]:
        s = self._rest + data.decode("utf-8", "replace")
        self._rest = ""
        keys: List[str] = []
        i = 0
        while i < len(s):
            ch = s[i]
            if ch == "\x1b":
                if i + 1 >= len(s):
                    self._rest = s[i:]
                    break
                if s[i + 1] in "[O":
                    j = i + 2
                    while j < len(s) and not ("@" <= s[j] <= "~"):
                        j += 1  # parameters, e.g. ESC [ 1 ; 5 A (Ctrl+Up)
                    if j >= len(s):
                        self._rest = s[i:]
                        break
                    if s[j] in _ARROWS:
                        keys.append(_ARROWS[s[j]])
                    i = j + 1
                    continue
                keys.append("esc")
                i += 1
                continue
            if ch == "\x03":
                keys.append("ctrl-c")
            elif ch == "\x04":
                keys.append("ctrl-d")
            else:
                keys.append(ch.lower())
            i += 1
        return keys


class KeyboardTeleop:
    """Key presses -> the Joy value (the deadman, the held drive key, the speed steps)."""

    def __init__(self, config: KeyboardConfig = KeyboardConfig()) -> None:
        self.config = config.check()
        self.speed = config.speed
        self.turn = config.turn
        self.key: Optional[str] = None
        self.pressed_at = -math.inf
        self.repeating = False

    def _hold(self) -> float:
        return self.config.repeat_hold if self.repeating else self.config.first_hold

    def stop(self) -> None:
        """Releases the deadman now."""
        self.key = None
        self.repeating = False

    def on_key(self, key: str, now: float) -> bool:
        """Handles one key at ``now`` (s, monotonic); True when the speed settings changed."""
        if key in DRIVE_KEYS:
            direction = DRIVE_KEYS[key]
            same = self.key is not None and DRIVE_KEYS[self.key] == direction and now - self.pressed_at <= self._hold()
            self.repeating = same
            self.key = key
            self.pressed_at = now
            return False
        if key in STOP_KEYS:
            self.stop()
            return False
        step = self.config.step
        before = (self.speed, self.turn)
        if key in ("+", "="):
            self.speed = min(1.0, round(self.speed + step, 6))
        elif key in ("-", "_"):
            self.speed = max(step, round(self.speed - step, 6))
        elif key == "]":
            self.turn = min(1.0, round(self.turn + step, 6))
        elif key == "[":
            self.turn = max(step, round(self.turn - step, 6))
        elif key.isdigit() and len(key) == 1:
            self.speed = 1.0 if key == "0" else int(key) / 10.0
        return (self.speed, self.turn) != before

    def direction(self, now: float) -> Optional[Tuple[int, int]]:
        """(forward sign, turn sign) of the held drive key, or None (deadman released)."""
        if self.key is None:
            return None
        if now - self.pressed_at > self._hold():
            self.stop()
            return None
        return DRIVE_KEYS[self.key]

    def value(self, now: float) -> JoyValue:
        """The Joy value at ``now``: PS4 layout, R1 held (full stick = the teleop's limits)."""
        axes = [0.0] * _AXES
        buttons = [0] * _BUTTONS
        buttons[_TURBO] = 1
        d = self.direction(now)
        if d is not None:
            buttons[_DEADMAN] = 1
            dz = self.config.deadzone
            axes[_AXIS_V] = d[0] * (dz + (1.0 - dz) * self.speed)
            axes[_AXIS_W] = d[1] * (dz + (1.0 - dz) * self.turn)
        return JoyValue(tuple(axes), tuple(buttons))

    def status(self) -> str:
        return "speed %3.0f %%  turn %3.0f %%  (w/a/s/d or arrows drive while held; q e z c combine; space stops; " \
               "+/- and ]/[ step)" % (100 * self.speed, 100 * self.turn)


class Terminal:
    """A terminal in non-canonical, no-echo mode; ``restore()`` (also at exit) puts its settings back.

    Args:
        path: the terminal device (empty: standard input).

    Raises:
        DeviceGone: no such terminal, or not a terminal.
    """

    def __init__(self, path: str = "") -> None:
        self.path = path or "standard input"
        self.own_fd = bool(path)
        try:
            self.fd = os.open(path, os.O_RDWR | os.O_NOCTTY | os.O_NONBLOCK) if path else 0
        except OSError as exc:
            raise DeviceGone("cannot open the terminal %s: %s" % (path, exc.strerror)) from None
        if not os.isatty(self.fd):
            self._close()
            raise DeviceGone("%s is not a terminal: run keyboard_teleop in a terminal (roslaunch in the "
                             "foreground, or rosrun), or name one with ~tty" % self.path)
        try:
            self.saved: Optional[list] = termios.tcgetattr(self.fd)
            mode = termios.tcgetattr(self.fd)
            mode[3] &= ~(termios.ICANON | termios.ECHO)  # lflag: key by key, no echo; ISIG kept (Ctrl-C works)
            mode[6][termios.VMIN] = 1
            mode[6][termios.VTIME] = 0
            termios.tcsetattr(self.fd, termios.TCSANOW, mode)
        except termios.error as exc:
            self._close()
            raise DeviceGone("cannot set up the terminal %s: %s" % (self.path, exc)) from None
        atexit.register(self.restore)

    def _close(self) -> None:
        if self.own_fd:
            try:
                os.close(self.fd)
            except OSError:
                pass
            self.own_fd = False

    def read(self, timeout: float) -> bytes:
        """Bytes typed within ``timeout`` s (b"" if none).

        Raises:
            DeviceGone: the terminal closed (end of file, or EIO from a pseudo-terminal whose master closed).
        """
        try:
            ready, _, _ = select.select([self.fd], [], [], max(0.0, timeout))
        except (OSError, ValueError) as exc:
            raise DeviceGone("%s: %s" % (self.path, exc)) from None
        if not ready:
            return b""
        try:
            data = os.read(self.fd, 256)
        except BlockingIOError:
            return b""
        except OSError as exc:
            raise DeviceGone("%s: %s" % (self.path, exc.strerror)) from None
        if not data:
            raise DeviceGone("%s: end of file" % self.path)
        return data

    def write(self, text: str) -> None:
        try:
            os.write(self.fd, text.encode("utf-8"))
        except OSError:
            pass

    def restore(self) -> None:
        """Puts the saved settings back (idempotent) and closes a terminal this object opened."""
        if self.saved is not None:
            try:
                termios.tcsetattr(self.fd, termios.TCSADRAIN, self.saved)
            except (termios.error, OSError):
                pass  # the terminal is gone: nothing to restore
            self.saved = None
        self._close()
        try:
            atexit.unregister(self.restore)
        except Exception:  # pragma: no cover - interpreter shutdown
            pass


class KeyboardDriver:
    """Reads the terminal and calls ``publish(JoyValue)`` at ``rate``; ``quit`` keys end :meth:`run`.

    A terminal that vanishes (end of file, a closed pseudo-terminal) releases the deadman (the robot stops) with
    a warning; a named ``tty`` is then tried again every ``reopen_period``.
    """

    def __init__(self, config: KeyboardConfig, publish: Callable[[JoyValue], None],
                 clock: Callable[[], float] = time.monotonic,
                 view: Optional[Callable[[], List[str]]] = None) -> None:
        self.config = config.check()
        self.publish = publish
        self.view = view if config.view else None
        self.next_view = -math.inf
        self.clock = clock
        self.teleop = KeyboardTeleop(config)
        self.decoder = KeyDecoder()
        self.terminal: Optional[Terminal] = None
        self.next_open = -math.inf
        self.next_publish = -math.inf
        self.absent_reason = ""
        self.quit = False

    def _try_open(self, now: float) -> None:
        try:
            self.terminal = Terminal(self.config.tty)
        except DeviceGone as exc:
            self.next_open = now + self.config.reopen_period
            if str(exc) != self.absent_reason:
                log.warning("%s; the robot stays stopped", exc)
                self.absent_reason = str(exc)
            return
        self.absent_reason = ""
        self.decoder = KeyDecoder()
        log.info("keyboard teleop reading %s", self.terminal.path)
        self.terminal.write(("\x1b[2J" if self.view else "\r\n") + self.teleop.status() + "\r\n")

    def _draw(self, now: float) -> None:
        self.next_view = now + 1.0 / self.config.view_rate
        try:
            lines = list(self.view()) if self.view else []
        except Exception as exc:  # a broken picture must not stop the teleop
            lines = ["(no view: %s: %s)" % (type(exc).__name__, exc)]
        lines.append(self.teleop.status())
        if self.terminal is not None:
            self.terminal.write("\x1b[H" + "".join(line + "\x1b[K\r\n" for line in lines) + "\x1b[J")

    def close(self) -> None:
        if self.terminal is not None:
            self.terminal.restore()
            self.terminal = None

    def step(self) -> None:
        now = self.clock()
        if self.terminal is None and now >= self.next_open and (self.config.tty or not self.absent_reason):
            self._try_open(now)
        wait = max(0.0, min(self.next_publish, self.next_view if self.view else math.inf) - self.clock())
        if self.terminal is None:
            time.sleep(min(wait, 0.1))
        else:
            try:
                data = self.terminal.read(wait)
            except DeviceGone as exc:
                self.close()
                self.teleop.stop()
                self.absent_reason = str(exc)
                self.next_open = self.clock() + self.config.reopen_period
                log.warning("keyboard terminal vanished (%s): deadman released, the robot stops%s", exc,
                            "; trying %s again every %.1f s" % (self.config.tty, self.config.reopen_period)
                            if self.config.tty else "")
                data = b""
            for key in self.decoder.feed(data):
                if key in QUIT_KEYS:
                    self.quit = True
                    self.teleop.stop()
                elif self.teleop.on_key(key, self.clock()) and self.terminal is not None and not self.view:
                    self.terminal.write("\r" + self.teleop.status() + "\r\n")
        now = self.clock()
        if self.view is not None and self.terminal is not None and now >= self.next_view:
            self._draw(now)
        if now >= self.next_publish:
            self.publish(self.teleop.value(now))
            period = 1.0 / self.config.rate
            self.next_publish = self.next_publish + period if self.next_publish + period > now else now + period

    def run(self, should_stop: Callable[[], bool]) -> None:
        """Steps until ``should_stop()`` or a quit key; restores the terminal whatever happens."""
        try:
            while not should_stop() and not self.quit:
                self.step()
            if self.quit:
                self.publish(self.teleop.value(self.clock()))  # released: the robot stops
        finally:
            self.close()
