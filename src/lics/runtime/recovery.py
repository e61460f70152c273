"""The stall recovery: FSMT's kind of recovery for a learned policy that has none.

A network whose labels average "turn left" and "turn right" in front of an obstacle can command (0, 0), or
dither, for ever. :class:`StallRecovery` watches what the robot does (not only what the policy says); after
``stall_time`` without getting anywhere it drives one recovery (a motion primitive toward the guide's way out,
or an unguided rotation / reversal), chains them in a trap the policy keeps driving back into or when the robot
circles at speed, and checks every primitive against the scan and the blind-side memory
(:mod:`lics.runtime.blind`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Callable, Iterator, List, Optional, Tuple

import numpy as np

from lics.runtime.blind import BlindSideMemory
from lics.safety import SafetyConfig, time_to_collision
from lics.types import Scan, wrap_angle

__all__ = ["StallConfig", "StallRecovery"]


@dataclass(frozen=True)
class StallConfig:
    """When a learned policy stalls in front of an obstacle, and how it gets out.

    Attributes:
        stall_time: the measured speed below ``stall_speed`` and the measured turn rate below ``stall_turn``
            this long counts as a stall (whether the policy commands nothing or its command is held back), s.
            With the pose: moving less than ``stall_speed × stall_time`` and turning less than half
            ``stall_turn × stall_time`` in that time (a dithering policy goes nowhere too).
        stall_speed: m/s.  stall_turn: rad/s.
        recover_time: how long one recovery lasts, s.
        rotate_speed: in-place rotation rate of a recovery, rad/s.
        backup_speed: backing-up speed when the footprint can turn neither way, m/s.
        memory_time, memory_radius, memory_cell: returns within ``memory_radius`` of the robot seen during the
            last ``memory_time`` (cells of ``memory_cell`` in odom) are checked too, so a turn or a reversal does
            not sweep into what the laser's blind rear sector hides now, however long the robot has wriggled
            there (needs the pose), s / m / m.
        blind_margin, hidden_depth, edge_angle: only the faces the laser saw are known, not what lies behind
            them: each remembered return stands with two more points ``hidden_depth`` / 2 and ``hidden_depth``
            farther along its ray, and they are kept ``blind_margin`` farther from the footprint than the scan's
            (for the grid's rounding too) — as are the scan's own returns within ``edge_angle`` of the blind
            sector's edges, seen at a grazing angle (m, m, rad).
        memory_step, memory_turn: a scan is remembered only once the robot has moved this far or turned this
            much since the last remembered one (standing still adds nothing), m / rad.
        guided: when the caller gives a way out (the escape memory's A* path), a recovery is the motion
            primitive (a constant ``(v, w)`` for ``recover_time`` or as long as it is free, at least
            ``guided_min_time``; ``v`` in ``guided_speeds`` — in place or backing up —, else in
            ``guided_forward``; ``w`` on a grid of ``guided_turns`` rates within ±``rotate_speed``) whose swept
            footprint is free and that ends nearest the path's point ``carrot_distance`` ahead (plus
            ``heading_weight`` × the bearing error, m/rad) — backing out of a pocket the way it came in, for
            instance; when none gets nearer (wedged), the free primitive that ends with the most room around the
            footprint; without a path, or when nothing is free, the unguided rotation above.
        repeat_radius, repeat_window, chain_time: a guided recovery that starts within ``repeat_radius`` of
            where the previous one started, less than ``repeat_window`` after it ended, means the policy drove
            back into the same trap (it undid the primitive): this recovery chains primitives toward the same
            path — a new one each time one ends, while one still gets nearer — for up to ``chain_time`` (m, s, s).
        loop_radius, loop_travel, loop_window: back within ``loop_radius`` of where it was, after driving more
            than ``loop_travel`` since — twice within ``loop_window`` (once is a detour) — the robot is circling
            (at speed, so no stall fires: the network keeps turning away from the gap the way out leads
            through): a chained recovery starts there as if the policy had stalled twice (m, m, s).
    """

    stall_time: float = 1.0  # s
    stall_speed: float = 0.05  # m/s
    stall_turn: float = 0.3  # rad/s
    recover_time: float = 1.2  # s
    rotate_speed: float = 1.2  # rad/s
    backup_speed: float = 0.2  # m/s
    memory_time: float = 120.0  # s
    memory_radius: float = 2.0  # m
    memory_cell: float = 0.03  # m
    blind_margin: float = 0.03  # m
    hidden_depth: float = 0.15  # m
    edge_angle: float = 0.26  # rad
    memory_step: float = 0.05  # m
    memory_turn: float = 0.2  # rad
    guided: bool = True
    guided_speeds: Tuple[float, ...] = (-0.25, -0.1, 0.0)  # m/s
    guided_forward: Tuple[float, ...] = (0.1, 0.25)  # m/s
    guided_turns: int = 9
    guided_min_time: float = 0.4  # s
    carrot_distance: float = 1.0  # m
    heading_weight: float = 0.3  # m/rad
    repeat_radius: float = 0.3  # m
    repeat_window: float = 10.0  # s
    chain_time: float = 4.0  # s
    loop_radius: float = 0.4  # m
    loop_travel: float = 6.0  # m
    loop_window: float = 30.0  # s



class StallRecovery:
    """FSMT's kind of recovery for a policy that has none: a network whose labels average "turn left" and "turn
    right" in front of an obstacle can command (0, 0), or dither, for ever. After ``stall_time`` without getting
    anywhere it drives one recovery of up to ``recover_time``, then hands back to the policy. Given a way out
    (``guide``: the escape memory's A* path), the recovery is the free motion primitive that gets nearest it (see
    :class:`StallConfig`), and a second stall in the same trap chains such primitives; otherwise it rotates in
    place toward the more open side (the other way when the footprint cannot turn that way, checked with the
    safety layer's exact swept rectangle ``footprint``; backs up when it can turn neither way). Every check also
    covers what the laser saw behind the robot (``memory_*``).

    A stall is judged on what the robot does, not only on what the policy says: a command that is not executed
    (a safety layer downstream holds the robot in front of a gap the network keeps driving at) leaves the
    measured speed and turn rate at zero for ``stall_time`` too, and gets the same recovery."""

    def __init__(self, config: Optional[StallConfig] = None, footprint: Optional[SafetyConfig] = None) -> None:
        self.config = config or StallConfig()
        self.footprint = (footprint or SafetyConfig()).check()
        self.blind = BlindSideMemory(self.config, self.footprint)  # what the laser saw behind the robot
        self.blind_footprint = self.blind.blind_footprint
        self.reset()

    def reset(self) -> None:
        self._still_since: Optional[float] = None
        self._anchor: Optional[Tuple[float, float, float, float]] = None  # x, y, yaw, t where stillness began
        self._until = -math.inf
        self._cmd = (0.0, 0.0)
        self.recoveries = 0
        self.guided_recoveries = 0
        self.chained_recoveries = 0
        self._last_start: Optional[Tuple[float, float]] = None  # where the latest recovery started (odom)
        self._chain: Optional[Tuple[np.ndarray, float]] = None  # (way out, deadline) of a chained recovery
        self.loops = 0
        self._track: List[Tuple[float, float, float, float]] = []  # (t, x, y, distance driven) every 0.25 s
        self._closures: List[float] = []  # when the track came back on itself
        self.blind.reset()

    def _recalled(self, pose: Any) -> np.ndarray:
        """The blind-side memory's recalled returns (:meth:`BlindSideMemory.recalled`)."""
        return self.blind.recalled(pose)

    def reverse_blocked(self, v: float, w: float, pose: Any) -> bool:
        """:meth:`BlindSideMemory.reverse_blocked`."""
        return self.blind.reverse_blocked(v, w, pose)

    def blind_safe(self, v: float, w: float, pose: Any) -> Tuple[float, float]:
        """:meth:`BlindSideMemory.blind_safe`: a reversal into a remembered return taken out."""
        return self.blind.blind_safe(v, w, pose)

    def _free_for(self, seen: np.ndarray, recalled: np.ndarray, v: float, w: float) -> float:
        """How long ``(v, w)`` keeps the footprint off the scan's returns ``seen`` and (with ``blind_margin``
        more) off the ``recalled`` ones, s."""
        return min(time_to_collision(seen, v, w, self.footprint),
                   time_to_collision(recalled, v, w, self.blind_footprint))

    def _free(self, seen: np.ndarray, recalled: np.ndarray, v: float, w: float, duration: float) -> bool:
        """Whether ``(v, w)`` is free (see :meth:`_free_for`) for ``duration`` seconds."""
        return self._free_for(seen, recalled, v, w) >= duration

    def _primitives(self, speeds: Tuple[float, ...]) -> Iterator[Tuple[float, float]]:
        """The recovery's motion primitives ``(v, w)``: each speed with ``guided_turns`` rates within
        ±``rotate_speed``, standing still left out."""
        cfg = self.config
        for v in speeds:
            for w in np.linspace(-cfg.rotate_speed, cfg.rotate_speed, max(2, int(cfg.guided_turns))):
                if not (v == 0.0 and abs(float(w)) < 1e-9):
                    yield v, float(w)

    def filter(self, v: float, w: float, scan: Scan, measured_v: float, now: float,
               measured_w: float = 0.0, pose: Any = None,
               guide: Optional[Callable[[], Optional[np.ndarray]]] = None) -> Tuple[float, float, bool]:
        """``(v, w)`` the policy wants, the measured ``measured_v`` / ``measured_w`` (odometry) and the robot's
        ``pose`` in odom (optional: without it nothing is remembered) -> ``(v, w, recovering)`` to execute.

        ``guide``: called only when a recovery starts; returns the way out as ``(n, 2)`` odom points (or None),
        which makes the recovery a guided one (see :class:`StallConfig`)."""
        cfg = self.config
        self.blind.last_now = now
        if pose is not None:
            self.blind.remember(scan, pose, now)
        if now < self._until:
            return self._cmd[0], self._cmd[1], True
        if self._chain is not None:
            if self._next_link(scan, pose, now):
                return self._cmd[0], self._cmd[1], True
            self._anchor = None  # the policy's turn again: a fresh second before the next stall
        looped = pose is not None and self._looped(float(pose.x), float(pose.y), now)
        # standing still: the robot does not move (whatever was commanded) and does not turn; with a pose, judged
        # on where it got to (a policy that dithers, nudging forward and back, goes nowhere either)
        if looped:
            self.loops += 1
        elif pose is not None:
            x, y, yaw = float(pose.x), float(pose.y), float(pose.yaw)
            a = self._anchor
            if a is None or math.hypot(x - a[0], y - a[1]) >= cfg.stall_speed * cfg.stall_time \
                    or abs(wrap_angle(yaw - a[2])) >= 0.5 * cfg.stall_turn * cfg.stall_time:
                self._anchor = (x, y, yaw, now)
                return v, w, False
            if now - a[3] < cfg.stall_time:
                return v, w, False
        else:
            still = abs(measured_v) < cfg.stall_speed and abs(measured_w) < cfg.stall_turn
            if not still:
                self._still_since = None
                return v, w, False
            if self._still_since is None:
                self._still_since = now
            if now - self._still_since < cfg.stall_time:
                return v, w, False
        self._anchor = None
        # turn toward the side whose nearest returns (closest tenth) are farther away (no return = open), if the
        # footprint can turn that way for the safety horizon (the exact swept rectangle of lics.safety, which
        # would stop a blocked turn anyway); else the other way; else back up, if that is free
        pts = scan.points_base(max_range=3.0)  # (n, 2) returns in base_link
        d = np.hypot(pts[:, 0], pts[:, 1])
        left, right = _clearance(d[pts[:, 1] > 0]), _clearance(d[pts[:, 1] < 0])
        # what the laser saw around here lately and cannot see now, too
        mem = self._recalled(pose) if pose is not None else np.zeros((0, 2))
        first = cfg.rotate_speed if left >= right else -cfg.rotate_speed
        horizon = self.footprint.horizon
        self._cmd = (0.0, 0.0)  # boxed in: wait (the policy, or the escape guide, may find a way)
        path = guide() if (guide is not None and cfg.guided and pose is not None) else None
        chosen = self._guided(pts, mem, pose, path) if path is not None else None
        until = now + cfg.recover_time
        repeat = looped or (self._last_start is not None and pose is not None
                            and now - self._until < cfg.repeat_window
                            and math.hypot(float(pose.x) - self._last_start[0], float(pose.y) - self._last_start[1])
                            < cfg.repeat_radius)
        if pose is not None:
            self._last_start = (float(pose.x), float(pose.y))
        if chosen is not None:
            self._cmd = chosen[:2]
            until = now + chosen[2]
            self.guided_recoveries += 1
            if repeat:
                self._chain = (np.asarray(path, dtype=np.float64).reshape(-1, 2), now + cfg.chain_time)
                self.chained_recoveries += 1
        else:
            for turn in (first, -first):
                if self._free(pts, mem, 0.0, turn, horizon):
                    self._cmd = (0.0, turn)
                    break
            else:
                if self._free(pts, mem, -cfg.backup_speed, 0.0, max(horizon, cfg.recover_time)):
                    self._cmd = (-cfg.backup_speed, 0.0)
        self._until = until
        self._still_since = None
        self.recoveries += 1
        return self._cmd[0], self._cmd[1], True


    def _looped(self, x: float, y: float, now: float) -> bool:
        """Tracks the robot's path (a point every 0.25 s over ``loop_window``); True when, for the second time
        within ``loop_window``, it is back near a point it left more than ``loop_travel`` of driving ago (the track
        starts afresh at each such return)."""
        cfg = self.config
        tr = self._track
        if tr and now - tr[-1][0] < 0.25:
            return False
        run = tr[-1][3] + math.hypot(x - tr[-1][1], y - tr[-1][2]) if tr else 0.0
        while tr and now - tr[0][0] > cfg.loop_window:
            tr.pop(0)
        tr.append((now, x, y, run))
        for _t0, x0, y0, run0 in tr[:-1]:
            if run - run0 <= cfg.loop_travel:
                break  # the rest were left more recently still
            if math.hypot(x - x0, y - y0) < cfg.loop_radius:
                self._track = [tr[-1]]
                # once is a detour (out of a dead end and back to try elsewhere); twice in the window is a cycle
                self._closures = [t for t in self._closures if now - t <= cfg.loop_window] + [now]
                if len(self._closures) >= 2:
                    self._closures = []
                    return True
                return False
        return False

    def _next_link(self, scan: Scan, pose: Any, now: float) -> bool:
        """Starts the next primitive of a chained recovery (False, and the chain ends, when its time is up or no
        primitive gets nearer the way out)."""
        path, deadline = self._chain
        chosen = None
        if pose is not None and now < deadline - self.config.guided_min_time:
            chosen = self._guided(scan.points_base(max_range=3.0), self._recalled(pose), pose, path, unwedge=False)
        if chosen is None:
            self._chain = None
            return False
        self._cmd = chosen[:2]
        self._until = now + min(chosen[2], deadline - now)
        return True

    def _guided(self, pts: np.ndarray, mem: np.ndarray, pose: Any, path: np.ndarray,
                unwedge: bool = True) -> Optional[Tuple[float, float, float]]:
        """The free primitive that ends nearest the path's carrot, ``(v, w, duration)``; when none gets nearer,
        the one with the most room (``unwedge``) or None."""
        cfg = self.config
        path = np.asarray(path, dtype=np.float64).reshape(-1, 2)
        if len(path) < 2 or not np.all(np.isfinite(path)):
            return None
        carrot = pose.to_local(_carrot(path, np.array([pose.x, pose.y]), cfg.carrot_distance)[None, :])[0]
        duration = cfg.recover_time

        def cost(x: float, y: float, th: float) -> float:
            bearing = wrap_angle(math.atan2(carrot[1] - y, carrot[0] - x) - th)
            return math.hypot(carrot[0] - x, carrot[1] - y) + cfg.heading_weight * abs(bearing)

        best, best_cost = None, cost(0.0, 0.0, 0.0) - 0.05  # must get at least 5 cm (or 1/6 rad) nearer
        # turning in place or backing up first (driving on is the network's part); forward only when neither helps
        for speeds in (cfg.guided_speeds, cfg.guided_forward):
            for v, w in self._primitives(speeds):
                if cost(*_arc_end(v, w, duration)) >= best_cost:  # cannot win even at full length
                    continue
                # as far as it is free (stopping 0.1 s short), at least guided_min_time
                t = min(duration, self._free_for(pts, mem, v, w) - 0.1)
                if t < cfg.guided_min_time:
                    continue
                c = cost(*_arc_end(v, w, t))
                if c < best_cost:
                    best, best_cost = (float(v), w, float(t)), c
            if best is not None:
                break
        if best is None and unwedge:  # wedged (nothing gets nearer): the free primitive with the most room
            best = self._unwedge(pts, mem, duration)
        return best

    def _unwedge(self, seen: np.ndarray, mem: np.ndarray, duration: float) -> Optional[Tuple[float, float, float]]:
        """The free primitive whose end pose has the most clearance (distance from the footprint rectangle to the
        nearest return), if that beats the clearance here by a centimetre; ``(v, w, duration)`` or None."""
        cfg = self.config
        pts = np.concatenate([seen, mem])
        if len(pts) == 0:
            return None
        a, b = self.footprint.half_length, self.footprint.half_width

        def clearance(x: float, y: float, th: float) -> float:
            c, s_ = math.cos(th), math.sin(th)
            dx, dy = pts[:, 0] - x, pts[:, 1] - y
            lx, ly = np.abs(c * dx + s_ * dy) - a, np.abs(-s_ * dx + c * dy) - b
            return float(np.min(np.hypot(np.maximum(lx, 0.0), np.maximum(ly, 0.0))))

        best, best_clear = None, clearance(0.0, 0.0, 0.0) + 0.01
        for v, w in self._primitives(cfg.guided_speeds + cfg.guided_forward):
            t = min(duration, self._free_for(seen, mem, v, w) - 0.1)
            if t < cfg.guided_min_time:
                continue
            c = clearance(*_arc_end(v, w, t))
            if c > best_clear:
                best, best_clear = (float(v), w, float(t)), c
        return best


def _arc_end(v: float, w: float, t: float) -> Tuple[float, float, float]:
    """Pose ``(x, y, yaw)`` in the start frame after driving ``(v, w)`` for ``t`` seconds."""
    th = w * t
    if abs(w) < 1e-9:
        return v * t, 0.0, 0.0
    r = v / w
    return r * math.sin(th), r * (1.0 - math.cos(th)), th


def _carrot(path: np.ndarray, xy: np.ndarray, ahead: float) -> np.ndarray:
    """The point ``ahead`` metres along ``path`` (n, 2) from its point nearest ``xy`` (its end if shorter)."""
    i = int(np.argmin(np.hypot(path[:, 0] - xy[0], path[:, 1] - xy[1])))
    seg = np.hypot(*np.diff(path[i:], axis=0).T)
    if seg.size == 0:
        return path[-1].copy()
    run = np.cumsum(seg)
    j = int(np.searchsorted(run, ahead))
    if j >= len(seg):
        return path[-1].copy()
    before = run[j] - seg[j]
    f = (ahead - before) / seg[j] if seg[j] > 0 else 0.0
    return path[i + j] + f * (path[i + j + 1] - path[i + j])


def _clearance(d: np.ndarray) -> float:
    """Mean of the closest tenth of the distances ``d`` (m); 9 m when there are none."""
    return float(np.sort(d)[: max(1, len(d) // 10)].mean()) if len(d) else 9.0
