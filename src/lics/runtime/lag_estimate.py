"""The robot's response, measured while it drives: actuation latency, velocity lags and turn gain from the
commands sent and the velocities measured.

A profile of :mod:`lics.sim.dynamics` is what the run time assumes before it has seen the robot move; the robot
it drives may respond later, lag more or turn harder (a heavier payload, worn tyres, another surface, a slower
controller). :class:`LagEstimator` fits the simulator's response model -- a command acts ``latency`` after it
is sent, the executed velocities follow it through a first-order lag (``tau_v``, ``tau_w``; the turn rate times
``w_gain``) under the acceleration limits -- to what the robot did: every ``window`` measurements, each
candidate ``(latency, tau, gain)`` of a small grid replays the commands of the window from the measured
velocity at its start (:func:`replay_errors`, one numba kernel), and its squared errors against the measured
velocities are added to a running sum that forgets old windows (``forget``). The estimate is the grid point of
least sum (latency shared by both channels, each channel's error scaled by its own spread); a channel whose
commands barely changed in a window (nothing to learn from) keeps its previous estimate, and the profile's
values stand until the robot has moved.

The grids span the envelope a Jackal-class robot shows (latency 0-0.2 s, lags 0-0.4 s, turn gain 1-2): a robot
outside it is fitted to the nearest edge.
"""

from __future__ import annotations

import math
from collections import deque
from typing import Deque, Optional, Tuple

import numpy as np

from lics.runtime.jit import kernel

__all__ = ["GAINS", "LATENCIES", "TAUS", "LagEstimate", "LagEstimator", "replay_errors"]

LATENCIES = (0.0, 0.02, 0.04, 0.06, 0.08, 0.1, 0.125, 0.15, 0.2)
"""Candidate actuation latencies, s."""
TAUS = (0.0, 0.03, 0.045, 0.06, 0.08, 0.1, 0.15, 0.2, 0.25, 0.3, 0.4)
"""Candidate time constants of the velocity lags, s."""
GAINS = (1.0, 1.25, 1.5, 1.75, 2.0)
"""Candidate turn gains (executed / commanded turn rate)."""


@kernel
def replay_errors(cmd_t, cmd, meas_t, meas, lats, taus, gains, acc, h, out):  # pragma: no cover - compiled
    """Squared errors of replayed velocities against measured ones, for every candidate.

    Args:
        cmd_t, cmd: stamps ``(c,)`` (ascending) and values ``(c,)`` of the commands sent (one channel).
        meas_t, meas: stamps ``(n,)`` (ascending) and values ``(n,)`` of the measured velocity.
        lats, taus, gains: the candidates.
        acc: the acceleration bound of the channel; ``h``: the replay's step, s.
        out: ``(len(lats), len(taus), len(gains))``, receives the sums of squared errors over ``meas[1:]``.

    The replay starts at ``meas[0]`` (lag state and velocity both), and a command acts from ``stamp + latency``.
    """
    n = meas_t.shape[0]
    c = cmd_t.shape[0]
    for a in range(lats.shape[0]):
        lat = lats[a]
        for b in range(taus.shape[0]):
            tau = taus[b]
            for g in range(gains.shape[0]):
                gain = gains[g]
                v = meas[0]
                f = meas[0]
                j = -1  # the newest command acting
                while j + 1 < c and cmd_t[j + 1] + lat <= meas_t[0] + 1e-9:
                    j += 1
                err = 0.0
                for k in range(1, n):
                    t0 = meas_t[k - 1]
                    span = meas_t[k] - t0
                    m = int(span / h + 0.5)
                    if m < 1:
                        m = 1
                    hs = span / m
                    kf = 1.0 if tau <= 0.0 else -math.expm1(-hs / tau)
                    dv = acc * hs
                    for s in range(m):
                        t = t0 + s * hs  # the command in effect over this sub-step: the one acting at its start
                        while j + 1 < c and cmd_t[j + 1] + lat <= t + 1e-9:
                            j += 1
                        if j >= 0:
                            f += (cmd[j] * gain - f) * kf
                        d = f - v
                        if d > dv:
                            d = dv
                        elif d < -dv:
                            d = -dv
                        v += d
                    e = v - meas[k]
                    err += e * e
                out[a, b, g] = err


class LagEstimate:
    """The current estimate: ``latency``, ``tau_v``, ``tau_w``, ``w_gain``, and how many windows it rests on."""

    __slots__ = ("latency", "tau_v", "tau_w", "w_gain", "windows")

    def __init__(self, latency: float, tau_v: float, tau_w: float, w_gain: float, windows: int = 0) -> None:
        self.latency = float(latency)
        self.tau_v = float(tau_v)
        self.tau_w = float(tau_w)
        self.w_gain = float(w_gain)
        self.windows = int(windows)

    def __repr__(self) -> str:
        return "LagEstimate(latency=%.3f, tau_v=%.3f, tau_w=%.3f, w_gain=%.2f, windows=%d)" % (
            self.latency, self.tau_v, self.tau_w, self.w_gain, self.windows)


class LagEstimator:
    """Fits latency, lags and turn gain to the commands sent and the velocities measured (module docstring).

    Args:
        prior: the :class:`lics.sim.dynamics.Dynamics` assumed until the robot has moved.
        acc_v, acc_w: the acceleration bounds the replay applies, m/s², rad/s².
        window: measurements per fit (20 Hz: 1 s).
        forget: weight of the past windows' errors at each new window (0: only the last window counts).
        min_excitation: a channel is fitted in a window only when its commands span at least this much (m/s,
            rad/s) over it.
    """

    def __init__(self, prior, acc_v: float, acc_w: float, window: int = 20, forget: float = 0.85,
                 min_excitation: Tuple[float, float] = (0.15, 0.3)) -> None:
        self.prior = prior
        self.acc_v = float(acc_v)
        self.acc_w = float(acc_w)
        self.window = max(4, int(window))
        self.forget = min(1.0, max(0.0, float(forget)))
        self.min_excitation = (float(min_excitation[0]), float(min_excitation[1]))
        self._lats = np.array(LATENCIES)
        self._taus = np.array(TAUS)
        self._gains = np.array(GAINS)
        self._one = np.ones(1)
        self._meas: Deque[Tuple[float, float, float]] = deque(maxlen=self.window + 1)
        self._since = 0
        self._sse_v = np.zeros((len(LATENCIES), len(TAUS), 1))
        self._sse_w = np.zeros((len(LATENCIES), len(TAUS), len(GAINS)))
        self._buf_v = np.zeros_like(self._sse_v)
        self._buf_w = np.zeros_like(self._sse_w)
        self._seen_v = False
        self._seen_w = False
        self.estimate = LagEstimate(prior.latency, prior.tau_v, prior.tau_w, prior.w_gain)

    def reset(self) -> None:
        self._meas.clear()
        self._since = 0
        self._sse_v[:] = 0.0
        self._sse_w[:] = 0.0
        self._seen_v = self._seen_w = False
        p = self.prior
        self.estimate = LagEstimate(p.latency, p.tau_v, p.tau_w, p.w_gain)

    def observe(self, stamp: float, v: float, w: float, sent) -> Optional[LagEstimate]:
        """Adds the velocity ``(v, w)`` measured at ``stamp``; ``sent``: the commands ``(stamp, v, w)`` sent so
        far (ascending). Returns the new estimate after a window's fit, else None."""
        if not (math.isfinite(stamp) and math.isfinite(v) and math.isfinite(w)):
            return None
        if self._meas and stamp <= self._meas[-1][0]:
            if stamp < self._meas[-1][0]:  # time went backwards (a reset): start over
                self.reset()
            return None
        self._meas.append((float(stamp), float(v), float(w)))
        self._since += 1
        if self._since < self.window or len(self._meas) < self.window + 1 or not sent:
            return None
        self._since = 0
        return self._fit(sent)

    def _fit(self, sent) -> Optional[LagEstimate]:
        meas = np.array(self._meas)
        t0 = meas[0, 0] - self._lats[-1] - 0.2
        cmds = np.array([c for c in sent if c[0] >= t0 and c[0] <= meas[-1, 0]])
        if cmds.shape[0] < 2:
            return None
        ct = np.ascontiguousarray(cmds[:, 0])
        inside = cmds[ct >= meas[0, 0] - self._lats[-1]]
        fitted = False
        keep = self.forget
        if inside.shape[0] and np.ptp(inside[:, 1]) >= self.min_excitation[0]:
            replay_errors(ct, np.ascontiguousarray(cmds[:, 1]), np.ascontiguousarray(meas[:, 0]),
                          np.ascontiguousarray(meas[:, 1]), self._lats, self._taus, self._one, self.acc_v, 0.01,
                          self._buf_v)
            self._sse_v *= keep
            self._sse_v += self._buf_v / max(1e-4, float(np.var(meas[:, 1])) * meas.shape[0])
            self._seen_v = fitted = True
        if inside.shape[0] and np.ptp(inside[:, 2]) >= self.min_excitation[1]:
            replay_errors(ct, np.ascontiguousarray(cmds[:, 2]), np.ascontiguousarray(meas[:, 0]),
                          np.ascontiguousarray(meas[:, 2]), self._lats, self._taus, self._gains, self.acc_w, 0.01,
                          self._buf_w)
            self._sse_w *= keep
            self._sse_w += self._buf_w / max(1e-4, float(np.var(meas[:, 2])) * meas.shape[0])
            self._seen_w = fitted = True
        if not fitted:
            return None
        e = self.estimate
        best_v = self._sse_v[:, :, 0].min(axis=1) if self._seen_v else np.zeros(len(LATENCIES))
        best_w = self._sse_w.reshape(len(LATENCIES), -1).min(axis=1) if self._seen_w else np.zeros(len(LATENCIES))
        a = int(np.argmin(best_v + best_w))
        lat = float(self._lats[a])
        tau_v = float(self._taus[int(np.argmin(self._sse_v[a, :, 0]))]) if self._seen_v else e.tau_v
        if self._seen_w:
            b, g = np.unravel_index(int(np.argmin(self._sse_w[a])), self._sse_w[a].shape)
            tau_w, gain = float(self._taus[b]), float(self._gains[g])
        else:
            tau_w, gain = e.tau_w, e.w_gain
        self.estimate = LagEstimate(lat, tau_v, tau_w, gain, e.windows + 1)
        return self.estimate
