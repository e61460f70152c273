"""The model input, built the same way by the dataset reader and by the runtime policy.

A LiCS network sees two things: the scan, cleaned (no-return beams -> ``laser_clip``), resampled to the
model's ``H`` beams and clipped to ``laser_clip``; and the unit vector P̂g of the local goal in base_link
(:func:`lics.geometry.local_goal`, the one shared definition). Building both here, once, is what keeps the
training data and the robot's input identical.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional

import numpy as np

try:  # the numpy form below runs without it
    import numba
except ImportError:  # pragma: no cover
    numba = None

from lics.geometry import clean_ranges, local_goal, resample_ranges
from lics.types import Path, Pose2D

__all__ = ["FeatureError", "InputSpec", "ModelInput", "model_input", "scan_input"]


class FeatureError(ValueError):
    """An input that cannot be turned into a model input (bad spec, empty scan)."""


@dataclass(frozen=True)
class InputSpec:
    """What a model expects: ``beams`` ranges clipped to ``laser_clip`` and the goal at ``lookahead``."""

    beams: int = 720  # H
    laser_clip: float = 5.0  # m
    lookahead: float = 2.0  # m, L of the local goal

    def check(self) -> InputSpec:
        if self.beams <= 0:
            raise FeatureError("InputSpec.beams=%r must be positive" % (self.beams,))
        if not (self.laser_clip > 0 and np.isfinite(self.laser_clip)):
            raise FeatureError("InputSpec.laser_clip=%r must be a positive distance in m" % (self.laser_clip,))
        if not (self.lookahead > 0 and np.isfinite(self.lookahead)):
            raise FeatureError("InputSpec.lookahead=%r must be a positive distance in m" % (self.lookahead,))
        return self


@dataclass(frozen=True)
class ModelInput:
    """One sample's input: ``scan`` (H,) float32 m in [0, laser_clip], ``goal`` (2,) float32 unit vector."""

    scan: np.ndarray
    goal: np.ndarray
    valid: bool  # False when there was no usable plan (the goal is then (1, 0) and the policy should stop)
    goal_distance: float  # ‖P_g‖, m (not a network input; kept for diagnostics)


def scan_input(ranges: np.ndarray, range_min: float, range_max: float, spec: InputSpec) -> np.ndarray:
    """Cleans, resamples and clips raw ranges ``(H_in,)`` to the model's ``(H,)`` float32.

    Raises:
        FeatureError: an empty scan.
    """
    r = np.asarray(ranges)
    if r.size == 0:
        raise FeatureError("empty scan (0 ranges); expected %d beams" % spec.beams)
    if r.size == spec.beams and numba is not None:  # one pass, the same numbers as the numpy form below
        return _scan_kernel(np.ascontiguousarray(r.reshape(-1), dtype=np.float64), float(range_min),
                            float(range_max), float(spec.laser_clip))
    clean = clean_ranges(r, range_min, range_max, fill=spec.laser_clip)
    if clean.shape[0] != spec.beams:
        clean = resample_ranges(clean, spec.beams)
    return np.minimum(clean, spec.laser_clip).astype(np.float32)


def _scan_kernel(r: np.ndarray, range_min: float, range_max: float, clip: float) -> np.ndarray:
    """:func:`scan_input` of a scan that already has the model's beams, in one pass: a reading that is not
    finite or lies outside ``[range_min, range_max]`` becomes ``clip``; the rest is clipped to ``clip``
    (float64 arithmetic, then float32, as :func:`clean_ranges` and ``np.minimum`` do)."""
    out = np.empty(r.shape[0], np.float32)
    for i in range(r.shape[0]):
        v = r[i]
        if not math.isfinite(v) or v < range_min or v > range_max:
            v = clip
        out[i] = v if v < clip else clip
    return out


if numba is not None:
    _scan_kernel = numba.njit(cache=True, nogil=True)(_scan_kernel)


def model_input(
    ranges: np.ndarray,
    range_min: float,
    range_max: float,
    plan: Optional[Path],
    pose: Pose2D,
    spec: InputSpec,
) -> ModelInput:
    """The network input for one scan, plan and pose (all plan/pose in the same frame, usually odom)."""
    scan = scan_input(ranges, range_min, range_max, spec)
    lg = local_goal(plan, pose, spec.lookahead)
    goal = np.array(lg.unit, dtype=np.float32)
    return ModelInput(scan, goal, bool(lg.valid), float(lg.distance))
