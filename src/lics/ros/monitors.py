"""The input monitors of ``lics_node`` (no rospy): what makes a scan unusable, and whether the safety check is
still there.

- :func:`prepare_scan`: refuses scans with too few beams, a sensor that suddenly went blind
  (:class:`lics.safety.BlindScanMonitor`) or too many beams without data in the front sector; cleans and
  resamples the rest (no data reads as an obstacle, never as free space).
- :func:`safety_problem`: the safety check's heartbeat is missing (never seen, or older than ``safety_timeout``).
- :class:`DelayEstimator`: the node's own scan-to-command delay, measured from stamps (the time a command is
  published minus the header stamp of the scan it was computed from), as the median of the recent ones.

The controller (:mod:`lics.ros.controller`) calls them every scan / every step; stamps (:func:`lics.input_checks
.stamp_problem`) and odometry jumps (:class:`lics.input_checks.OdometryJumpDetector`) have their own modules.
"""

from __future__ import annotations

import math
from collections import deque
from typing import TYPE_CHECKING, Deque, Dict, Optional, Tuple

import numpy as np

from lics.geometry import classify_ranges, fill_invalid, resample_ranges
from lics.safety import BlindScanMonitor
from lics.types import BARN_SCAN, Scan, ScanSpec

if TYPE_CHECKING:  # pragma: no cover
    from lics.ros.controller import NodeConfig

__all__ = ["DelayEstimator", "ScanError", "canonical_spec", "prepare_scan", "safety_problem"]


class ScanError(ValueError):
    """A scan refused by :func:`prepare_scan`; ``kind`` is the problem key."""

    def __init__(self, kind: str, message: str) -> None:
        super().__init__(message)
        self.kind = kind


def canonical_spec(spec: ScanSpec) -> ScanSpec:
    """The exact BARN geometry for a scan whose float32 message fields only approximate it.

    Policies cache per-geometry tables (FSMT's LUT): a spec that differs from ``BARN_SCAN`` by float32 rounding
    would make them rebuild the table on the first scan, a pause of seconds.
    """
    ref = BARN_SCAN
    if spec.beams == ref.beams and all(
        abs(getattr(spec, f) - getattr(ref, f)) < 1e-5 for f in ("angle_min", "angle_max", "range_min", "range_max")
    ):
        return ScanSpec(ref.beams, ref.angle_min, ref.angle_max, ref.range_min, ref.range_max, spec.mount)
    return spec


def prepare_scan(cfg: NodeConfig, scan: Scan, blind: BlindScanMonitor, notes: Dict[str, str]) -> Scan:
    """The scan the policy sees: left-to-right order, no-return and clipped beams ``inf``, beams without data as
    near obstacles, resampled to ``cfg.beams``. One-off informational messages go to ``notes`` (kind -> text).

    Raises:
        ScanError: the scan is refused (``kind`` ``scan_beams``, ``scan_blind`` or ``scan_no_data``).
    """
    spec = scan.spec
    r = np.array(scan.ranges, dtype=np.float64).reshape(-1)
    n = r.shape[0]
    if spec.angle_max < spec.angle_min:  # described right to left: the canonical order is left to right
        r = r[::-1].copy()
        spec = ScanSpec(n, spec.angle_max, spec.angle_min, spec.range_min, spec.range_max, spec.mount)
    if n < cfg.min_beams:
        raise ScanError("scan_beams", "scan has %d beams; at least %d are needed (the model's input: fewer "
                        "cannot be resampled without inventing returns)" % (n, cfg.min_beams))
    cls = classify_ranges(r, spec.range_min, spec.range_max)
    if blind.update(int(np.count_nonzero(cls.valid)), n):
        raise ScanError("scan_blind", "implausible scan: %d of %d beams return (%d without data, the rest no "
                        "return; fewer than min_valid_fraction %.3f right after a scan with many): sensor blind "
                        "or covered" % (np.count_nonzero(cls.valid), n, np.count_nonzero(cls.invalid),
                                        cfg.min_valid_fraction))
    if cls.invalid.any():
        ang = spec.angles() + spec.mount.yaw
        sector = np.abs(ang) <= cfg.sector_half_angle
        bad = int(np.count_nonzero(cls.invalid & sector))
        total = int(np.count_nonzero(sector))
        if total and bad > cfg.max_nan_fraction * total:
            raise ScanError("scan_no_data", "%d of %d beams in the front sector (+-%.0f deg) have no data (NaN, "
                            "zero, negative or below range_min; more than max_nan_fraction %.0f%%)"
                            % (bad, total, math.degrees(cfg.sector_half_angle), 100 * cfg.max_nan_fraction))
    # No return (inf, beyond range_max) is free; beyond the clip distance likewise.
    free = cls.no_return.copy()
    if cfg.laser_clip > 0:
        free |= cls.valid & (r > cfg.laser_clip)
    r[free] = np.inf
    if cls.invalid.any():  # no data is never free: an obstacle as near as its neighbours, or unknown_range
        unknown = min(cfg.unknown_range, cfg.laser_clip) if cfg.laser_clip > 0 else cfg.unknown_range
        r = fill_invalid(np.where(np.isinf(r), unknown * 1e3, r), cls.invalid, unknown)
        r[free] = np.inf
        if "no_data" not in notes:
            notes["no_data"] = ("%d beams without data (NaN, zero, negative or below range_min) read as "
                                "obstacles at <= %.2f m" % (np.count_nonzero(cls.invalid), unknown))
    if cfg.beams and n != cfg.beams:
        if "resample" not in notes:
            notes["resample"] = "resampling %d-beam scans to %d beams (min-pooling)" % (n, cfg.beams)
        r = resample_ranges(r, cfg.beams)
        spec = ScanSpec(cfg.beams, spec.angle_min, spec.angle_max, spec.range_min, spec.range_max, spec.mount)
    return Scan(r, canonical_spec(spec), scan.stamp)


def safety_problem(cfg: NodeConfig, now: float, heartbeat_time: float) -> Tuple[str, str]:
    """``(problem, message)`` when the node watches the safety check and its heartbeat is missing at ``now``
    (``safety_gone``: it was seen and stopped; ``safety_waiting``: never seen yet); ``("", "")`` otherwise."""
    if not cfg.watches_safety or now - heartbeat_time <= cfg.safety_timeout:
        return "", ""
    if math.isfinite(heartbeat_time):
        return "safety_gone", ("safety check gone: no heartbeat on %s for %.2f s (> %.2f s): raw commands stopped, "
                               "zero on /cmd_vel" % (cfg.safety_heartbeat_topic, now - heartbeat_time,
                                                     cfg.safety_timeout))
    return "safety_waiting", ("safety check not running: no heartbeat on %s yet: raw commands held back, zero on "
                              "/cmd_vel" % cfg.safety_heartbeat_topic)


class DelayEstimator:
    """A running estimate of the scan-to-command delay: the median of the last ``window`` measurements.

    A measurement is ``published - scan_stamp`` (s, ROS time): how old the scan's data was when the command made
    from it left the node (the scan's age on arrival, the wait for the step, the policy's compute). The median
    keeps one slow step (a garbage collection, a replan) from moving the estimate. Measurements that cannot be
    delays (negative, non-finite, or above ``max_delay``: a clock that jumped, a bad stamp) are not counted.

    Args:
        window: how many recent measurements the median is taken over.
        max_delay: larger values are refused, s.
    """

    def __init__(self, window: int = 20, max_delay: float = 5.0) -> None:
        if window < 1:
            raise ValueError("DelayEstimator window=%r must be >= 1" % (window,))
        self.window = int(window)
        self.max_delay = float(max_delay)
        self.values: Deque[float] = deque(maxlen=self.window)
        self.last = math.nan
        self.count = 0
        self._estimate: Optional[float] = None

    def update(self, published: float, scan_stamp: float) -> bool:
        """Adds one measurement; returns False when it was refused."""
        d = float(published) - float(scan_stamp)
        if not (math.isfinite(d) and 0.0 <= d <= self.max_delay):
            return False
        self.values.append(d)
        self.last = d
        self.count += 1
        self._estimate = None
        return True

    def estimate(self, default: float = math.nan) -> float:
        """The median of the recent measurements, s (``default`` before the first one)."""
        if not self.values:
            return default
        if self._estimate is None:
            v = sorted(self.values)
            n = len(v)
            self._estimate = v[n // 2] if n % 2 else 0.5 * (v[n // 2 - 1] + v[n // 2])
        return self._estimate

    def reset(self) -> None:
        """Forgets every measurement (the clock jumped: the old ones are from another time base)."""
        self.values.clear()
        self.last = math.nan
        self._estimate = None
