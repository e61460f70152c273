"""A gamepad driver without the ROS ``joy`` package: the Linux joystick interface (or evdev) -> a Joy value.

The Linux joystick interface (``/dev/input/jsN``, ``Documentation/input/joydev``) is a plain file of 8-byte
events ``struct js_event {u32 time_ms; s16 value; u8 type; u8 number;}``; ``type`` is 1 (button) or 2 (axis),
ORed with 0x80 for the synthetic events that report the initial state when the file is opened. The same reader
takes a FIFO or a file of recorded events (``cat /dev/input/js0 > pad.js`` records one; a regular file is
replayed at the pace of its time stamps).

The output follows ROS ``joy_node`` exactly, so ``joy_teleop`` and the bag reader see the same messages from
either driver: an axis reads ``-value / 32767`` (stick up and stick left = +1), with the deadzone cut out and the
rest rescaled to reach ±1; a button reads 0/1; a change is published after ``coalesce_interval`` (events that
arrive together make one message); an unchanged state is republished at ``autorepeat_rate``. The kernel's
``hid-sony`` / ``hid-playstation`` drivers number a PS4 pad's axes and buttons in the order
:mod:`lics.experts.teleop` assumes (axes: left x, left y, L2, right x, right y, R2, d-pad x, d-pad y; buttons:
× ○ △ □ L1 R1 L2 R2 share options PS L3 R3), so the default layout is the identity; ``axis_map`` /
``button_map`` reorder another pad.

When the device disappears (unplugged: ``ENODEV``; the writer of a FIFO closed it; the end of a recorded file)
the driver logs a warning and publishes zero axes and released buttons — the deadman is then released and the
teleop stops the robot — and tries to reopen the device every ``reopen_period``. ``/dev/input/eventN`` is read
with the optional ``evdev`` package (imported only then), translated into the same events.
"""

from __future__ import annotations

import errno
import fcntl
import logging
import math
import os
import select
import stat
import struct
import time
from collections import deque
from dataclasses import dataclass
from typing import Callable, Deque, Dict, Iterable, List, NamedTuple, Optional, Sequence, Tuple

__all__ = [
    "JS_EVENT_AXIS",
    "JS_EVENT_BUTTON",
    "JS_EVENT_INIT",
    "DeviceGone",
    "EvdevTranslator",
    "JoyValue",
    "JoystickConfig",
    "JoystickDriver",
    "JoystickError",
    "JoystickState",
    "JsEvent",
    "JsEventDecoder",
    "encode_events",
    "open_device",
    "scale_axis",
]

log = logging.getLogger(__name__)

JS_EVENT_BUTTON = 0x01
JS_EVENT_AXIS = 0x02
JS_EVENT_INIT = 0x80
_JS = struct.Struct("<IhBB")  # the kernel's struct js_event on little-endian machines (x86, ARM)
EVENT_SIZE = _JS.size
JSIOCGAXES = 0x80016A11  # _IOR('j', 0x11, __u8)
JSIOCGBUTTONS = 0x80016A12  # _IOR('j', 0x12, __u8)


def _jsiocgname(length: int) -> int:
    return (2 << 30) | (length << 16) | (ord("j") << 8) | 0x13  # _IOC(_IOC_READ, 'j', 0x13, len)


class JoystickError(ValueError):
    """An invalid joystick configuration (names the parameter and the expected value)."""


class DeviceGone(Exception):
    """The device vanished or cannot be read; the text says why."""


@dataclass(frozen=True)
class JoystickConfig:
    """Parameters of the gamepad driver (``joy_node``'s names where it has them).

    Attributes:
        dev: ``/dev/input/jsN`` (or a FIFO / a file of recorded js events), or ``/dev/input/eventN`` (evdev).
        deadzone: fraction of the stick travel around the centre that reads 0, in [0, 0.9].
        autorepeat_rate: an unchanged state is republished at this rate, Hz (0: only changes are published).
        coalesce_interval: a change waits this long for more events before it is published, s.
        reopen_period: a vanished or absent device is tried again this often, s.
        axes, buttons: the Joy message has at least this many (PS4: 8 and 13).
        axis_map: Joy axis ``j`` reads device axis ``axis_map[j]`` (empty: the identity, right for a PS4 pad).
        button_map: Joy button ``j`` reads device button ``button_map[j]`` (empty: the identity).
    """

    dev: str = "/dev/input/js0"
    deadzone: float = 0.05
    autorepeat_rate: float = 20.0  # Hz
    coalesce_interval: float = 0.001  # s
    reopen_period: float = 1.0  # s
    axes: int = 8
    buttons: int = 13
    axis_map: Tuple[int, ...] = ()
    button_map: Tuple[int, ...] = ()

    def check(self) -> JoystickConfig:
        if not self.dev:
            raise JoystickError("JoystickConfig.dev is empty: name the device, e.g. /dev/input/js0")
        if not (0.0 <= self.deadzone <= 0.9):
            raise JoystickError("JoystickConfig.deadzone=%r must be in [0, 0.9] (a fraction of the stick travel)"
                                % (self.deadzone,))
        for name in ("autorepeat_rate", "coalesce_interval"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise JoystickError("JoystickConfig.%s=%r must be a finite number >= 0" % (name, v))
        if not (math.isfinite(self.reopen_period) and self.reopen_period > 0):
            raise JoystickError("JoystickConfig.reopen_period=%r must be a positive number of seconds"
                                % (self.reopen_period,))
        for name in ("axes", "buttons"):
            if not 0 <= getattr(self, name) <= 255:
                raise JoystickError("JoystickConfig.%s=%r must be in [0, 255]" % (name, getattr(self, name)))
        for name in ("axis_map", "button_map"):
            bad = [i for i in getattr(self, name) if not (isinstance(i, int) and 0 <= i <= 255)]
            if bad:
                raise JoystickError("JoystickConfig.%s has %r; every entry must be a device index in [0, 255]"
                                    % (name, bad))
        return self


class JsEvent(NamedTuple):
    """One ``struct js_event``: time (ms, the kernel's clock), value (axis -32767..32767, button 0/1), type, number."""

    time_ms: int
    value: int
    type: int
    number: int

    def encode(self) -> bytes:
        return _JS.pack(self.time_ms & 0xFFFFFFFF, self.value, self.type, self.number)


def encode_events(events: Iterable[JsEvent]) -> bytes:
    """The bytes a js device would deliver for ``events``."""
    return b"".join(e.encode() for e in events)


class JsEventDecoder:
    """Bytes -> events; keeps the tail of a read that ended inside an event (a FIFO may split one)."""

    def __init__(self) -> None:
        self._rest = b""

    def feed(self, data: bytes) -> List[JsEvent]:
        buf = self._rest + data
        n = len(buf) // EVENT_SIZE
        self._rest = buf[n * EVENT_SIZE:]
        return [JsEvent(*_JS.unpack_from(buf, i * EVENT_SIZE)) for i in range(n)]


class JoyValue(NamedTuple):
    """The content of one ``sensor_msgs/Joy``: axes in [-1, 1], buttons 0/1."""

    axes: Tuple[float, ...]
    buttons: Tuple[int, ...]


def scale_axis(raw: int, deadzone: float) -> float:
    """``joy_node``'s axis value: ``-raw / 32767`` with ``|raw| <= 32767·deadzone`` cut out and rescaled, in [-1, 1]."""
    dz = 32767.0 * deadzone
    val = float(raw)
    if val > dz:
        val -= dz
    elif val < -dz:
        val += dz
    else:
        return 0.0
    out = -val / (1.0 - deadzone) / 32767.0
    return max(-1.0, min(1.0, out))


class JoystickState:
    """The pad's current state, built from events (initial-state events included)."""

    def __init__(self, config: JoystickConfig) -> None:
        self.config = config
        self._axes: Dict[int, int] = {}
        self._buttons: Dict[int, int] = {}
        self.axis_count = config.axes
        self.button_count = config.buttons

    def reset(self) -> None:
        """Every axis centred (0), every button released."""
        self._axes.clear()
        self._buttons.clear()

    def apply(self, event: JsEvent) -> bool:
        """Applies one event; True when the published value changes."""
        kind = event.type & ~JS_EVENT_INIT
        before = self.value()
        if kind == JS_EVENT_AXIS:
            self._axes[event.number] = int(event.value)
            self.axis_count = max(self.axis_count, event.number + 1)
        elif kind == JS_EVENT_BUTTON:
            self._buttons[event.number] = 1 if event.value else 0
            self.button_count = max(self.button_count, event.number + 1)
        else:
            return False
        return self.value() != before

    def value(self) -> JoyValue:
        cfg = self.config
        amap: Sequence[int] = cfg.axis_map or range(self.axis_count)
        bmap: Sequence[int] = cfg.button_map or range(self.button_count)
        axes = tuple(scale_axis(self._axes.get(i, 0), cfg.deadzone) for i in amap)
        buttons = tuple(self._buttons.get(i, 0) for i in bmap)
        return JoyValue(axes, buttons)


# ------------------------------------------------------------------------------------------------- devices --
class _Device:
    """An open input device: ``poll(timeout)`` -> events, raising :class:`DeviceGone`."""

    name = ""

    def poll(self, timeout: float) -> List[JsEvent]:
        raise NotImplementedError

    def close(self) -> None:
        pass


class _JsStream(_Device):
    """A js character device or a FIFO (non-blocking reads after ``select``)."""

    def __init__(self, path: str, fd: int, is_char: bool) -> None:
        self.path = path
        self.fd = fd
        self.decoder = JsEventDecoder()
        self.name = "FIFO"
        if is_char:
            self.name = "js device"
            try:
                buf = bytearray(128)
                fcntl.ioctl(fd, _jsiocgname(len(buf)), buf, True)
                n_axes, n_buttons = bytearray(1), bytearray(1)
                fcntl.ioctl(fd, JSIOCGAXES, n_axes, True)
                fcntl.ioctl(fd, JSIOCGBUTTONS, n_buttons, True)
                self.name = "%s, %d axes, %d buttons" % (bytes(buf).split(b"\0")[0].decode("utf-8", "replace"),
                                                         n_axes[0], n_buttons[0])
            except OSError:
                pass  # not a joystick device (a test's character device): read it anyway

    def poll(self, timeout: float) -> List[JsEvent]:
        try:
            ready, _, _ = select.select([self.fd], [], [], max(0.0, timeout))
        except (OSError, ValueError) as exc:
            raise DeviceGone("cannot wait on %s: %s" % (self.path, exc)) from None
        if not ready:
            return []
        try:
            data = os.read(self.fd, 64 * EVENT_SIZE)
        except BlockingIOError:
            return []
        except OSError as exc:  # ENODEV: unplugged
            raise DeviceGone("%s: %s" % (self.path, os.strerror(exc.errno or errno.EIO))) from None
        if not data:
            raise DeviceGone("%s: end of stream (the writer closed it)" % self.path)
        return self.decoder.feed(data)

    def close(self) -> None:
        try:
            os.close(self.fd)
        except OSError:
            pass


class _JsReplay(_Device):
    """A regular file of recorded js events, replayed at the pace of their time stamps."""

    def __init__(self, path: str, clock: Callable[[], float]) -> None:
        with open(path, "rb") as f:
            data = f.read()
        self.path = path
        self.clock = clock
        self.events: Deque[JsEvent] = deque(JsEventDecoder().feed(data))
        self.name = "recording of %d events" % len(self.events)
        self.t0 = clock()
        self.first_ms = self.events[0].time_ms if self.events else 0

    def _due(self, ev: JsEvent) -> float:
        return self.t0 + ((ev.time_ms - self.first_ms) & 0xFFFFFFFF) / 1000.0

    def poll(self, timeout: float) -> List[JsEvent]:
        if not self.events:
            raise DeviceGone("%s: end of the recording" % self.path)
        wait = self._due(self.events[0]) - self.clock()
        if wait > 0:
            time.sleep(min(wait, max(0.0, timeout)))
        now = self.clock()
        out = []
        while self.events and self._due(self.events[0]) <= now:
            out.append(self.events.popleft())
        return out


# Linux input-event codes (linux/input-event-codes.h) of a PS4 pad, in the js driver's order.
EV_KEY, EV_ABS = 1, 3
_PS4_ABS = (0x00, 0x01, 0x02, 0x03, 0x04, 0x05, 0x10, 0x11)  # X Y Z RX RY RZ HAT0X HAT0Y
_PS4_KEYS = (0x130, 0x131, 0x133, 0x134, 0x136, 0x137, 0x138, 0x139, 0x13A, 0x13B, 0x13C, 0x13D, 0x13E)
# SOUTH(×) EAST(○) NORTH(△) WEST(□) TL TR TL2 TR2 SELECT(share) START(options) MODE(PS) THUMBL THUMBR


class EvdevTranslator:
    """evdev events of a PS4 pad -> js events (axes scaled from the device's range to ±32767, as the kernel's
    js driver does; codes in the js driver's order).

    Args:
        abs_ranges: ``{code: (minimum, maximum)}`` of the device's absolute axes.
    """

    def __init__(self, abs_ranges: Dict[int, Tuple[int, int]]) -> None:
        self.abs_ranges = dict(abs_ranges)
        self.axis_number = {code: i for i, code in enumerate(_PS4_ABS)}
        self.button_number = {code: i for i, code in enumerate(_PS4_KEYS)}

    def translate(self, ev_type: int, code: int, value: int, time_ms: int = 0) -> Optional[JsEvent]:
        if ev_type == EV_KEY and code in self.button_number:
            return JsEvent(time_ms, 1 if value else 0, JS_EVENT_BUTTON, self.button_number[code])
        if ev_type == EV_ABS and code in self.axis_number:
            lo, hi = self.abs_ranges.get(code, (-32767, 32767))
            half = (hi - lo) / 2.0
            scaled = 0.0 if half <= 0 else (value - (lo + hi) / 2.0) / half * 32767.0
            return JsEvent(time_ms, int(round(max(-32767.0, min(32767.0, scaled)))), JS_EVENT_AXIS,
                           self.axis_number[code])
        return None


class _Evdev(_Device):  # pragma: no cover - needs the evdev package and a device
    def __init__(self, path: str) -> None:
        try:
            import evdev
        except ImportError:
            raise DeviceGone("%s is an evdev device and needs the python package evdev (pip install evdev); "
                             "or give the joystick interface /dev/input/jsN, which needs nothing" % path) from None
        self.evdev = evdev
        self.path = path
        try:
            self.dev = evdev.InputDevice(path)
            caps = self.dev.capabilities(absinfo=True)
        except OSError as exc:
            raise DeviceGone("%s: %s" % (path, exc)) from None
        ranges = {code: (info.min, info.max) for code, info in caps.get(EV_ABS, [])}
        self.translator = EvdevTranslator(ranges)
        self.name = "evdev %s" % self.dev.name
        self.initial = [e for e in (self.translator.translate(EV_ABS, code, info.value)
                                    for code, info in caps.get(EV_ABS, [])) if e is not None]
        self.initial += [e for e in (self.translator.translate(EV_KEY, code, 1) for code in self.dev.active_keys())
                         if e is not None]

    def poll(self, timeout: float) -> List[JsEvent]:
        out, self.initial = self.initial, []
        try:
            ready, _, _ = select.select([self.dev.fd], [], [], max(0.0, timeout))
            if ready:
                for ev in self.dev.read():
                    js = self.translator.translate(ev.type, ev.code, ev.value, int(ev.timestamp() * 1000))
                    if js is not None:
                        out.append(js)
        except BlockingIOError:
            pass
        except OSError as exc:
            raise DeviceGone("%s: %s" % (self.path, exc)) from None
        return out

    def close(self) -> None:
        try:
            self.dev.close()
        except OSError:
            pass


def open_device(path: str, clock: Callable[[], float] = time.monotonic) -> _Device:
    """Opens ``path`` as the right kind of device.

    Raises:
        DeviceGone: it does not exist or cannot be opened; the text says what to do.
    """
    if os.path.basename(path).startswith("event"):
        return _Evdev(path)
    try:
        st = os.stat(path)
    except OSError as exc:
        raise DeviceGone("no device %s (%s): plug the pad in (ls /dev/input/js*)" % (path, exc.strerror)) from None
    if stat.S_ISREG(st.st_mode):
        return _JsReplay(path, clock)
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK)
    except PermissionError:
        raise DeviceGone("no permission to read %s: add yourself to its group (ls -l %s; sudo usermod -aG input "
                         "$USER, then log in again)" % (path, path)) from None
    except OSError as exc:
        raise DeviceGone("cannot open %s: %s" % (path, exc.strerror)) from None
    return _JsStream(path, fd, stat.S_ISCHR(st.st_mode))


# -------------------------------------------------------------------------------------------------- driver --
class JoystickDriver:
    """Reads the device and calls ``publish(JoyValue)`` as ``joy_node`` publishes ``/joy``.

    Args:
        config: the driver's parameters.
        publish: called with each message to send.
        clock: monotonic seconds (wall clock: the pad's timing does not follow simulated time).
    """

    def __init__(self, config: JoystickConfig, publish: Callable[[JoyValue], None],
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.config = config.check()
        self.publish = publish
        self.clock = clock
        self.state = JoystickState(self.config)
        self.device: Optional[_Device] = None
        self.next_open = -math.inf
        self.last_publish = -math.inf
        self.dirty_since: Optional[float] = None
        self.absent_reason = ""
        self.published = 0

    @property
    def connected(self) -> bool:
        return self.device is not None

    def close(self) -> None:
        if self.device is not None:
            self.device.close()
            self.device = None

    def _try_open(self, now: float) -> None:
        try:
            self.device = open_device(self.config.dev, self.clock)
        except DeviceGone as exc:
            self.next_open = now + self.config.reopen_period
            if str(exc) != self.absent_reason:
                log.warning("%s; publishing zero axes and released buttons, trying again every %.1f s",
                            exc, self.config.reopen_period)
                self.absent_reason = str(exc)
            return
        self.absent_reason = ""
        log.info("joystick %s open (%s)", self.config.dev, self.device.name)

    def _lost(self, reason: str, now: float) -> None:
        self.close()
        self.state.reset()
        self.dirty_since = now
        self.next_open = now + self.config.reopen_period
        self.absent_reason = reason
        log.warning("joystick vanished (%s): publishing zero axes and released buttons (the teleop stops the "
                    "robot); trying to reopen %s every %.1f s", reason, self.config.dev, self.config.reopen_period)

    def _deadline(self) -> float:
        """When the next message is due (inf: none)."""
        due = math.inf
        if self.dirty_since is not None:
            due = self.dirty_since + self.config.coalesce_interval
        if self.config.autorepeat_rate > 0:
            due = min(due, self.last_publish + 1.0 / self.config.autorepeat_rate)
        elif self.published == 0:
            due = -math.inf
        return due

    def step(self, max_wait: float = 0.1) -> None:
        """One iteration: (re)open, wait for events up to the next due message, publish what is due."""
        now = self.clock()
        if self.device is None and now >= self.next_open:
            self._try_open(now)
            now = self.clock()
        wait = min(max_wait, self._deadline() - now)
        if self.device is None:
            wait = min(wait, self.next_open - now)
            if wait > 0:
                time.sleep(wait)
        else:
            try:
                events = self.device.poll(max(0.0, wait))
            except DeviceGone as exc:
                if self.dirty_since is not None:
                    self._publish(self.clock())  # the last change before the device went
                self._lost(str(exc), self.clock())
                events = []
            for ev in events:
                if self.state.apply(ev) and self.dirty_since is None:
                    self.dirty_since = self.clock()
        now = self.clock()
        if now >= self._deadline():
            self._publish(now)

    def _publish(self, now: float) -> None:
        self.publish(self.state.value())
        self.published += 1
        self.last_publish = now
        self.dirty_since = None

    def run(self, should_stop: Callable[[], bool]) -> None:
        """Steps until ``should_stop()``; closes the device."""
        try:
            while not should_stop():
                self.step()
        finally:
            self.close()
