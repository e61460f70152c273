"""The compiled network scan (lics.data.features._scan_kernel) against the numpy form it stands in for:
clean_ranges, np.minimum with the clip, float32 -- the same array to the bit (a run-time test: no torch)."""

from __future__ import annotations

import numpy as np
import pytest

from lics.data import features
from lics.data.features import InputSpec, scan_input
from lics.geometry import clean_ranges


def _reference(ranges: np.ndarray, range_min: float, range_max: float, spec: InputSpec) -> np.ndarray:
    return np.minimum(clean_ranges(ranges, range_min, range_max, fill=spec.laser_clip), spec.laser_clip).astype(
        np.float32)


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_the_kernel_gives_the_numpy_scan_to_the_bit(dtype):
    rng = np.random.default_rng(7)
    spec = InputSpec()
    for k in range(300):
        r = (rng.random(720) * rng.choice([4.0, 12.0, 40.0])).astype(dtype)
        bad = rng.random(720) < rng.random() * 0.3
        r[bad] = rng.choice(np.array([np.nan, np.inf, -np.inf, 0.0, -1.0, 0.05, 30.0, 31.0, 5.0], dtype), bad.sum())
        lo, hi = float(rng.choice([0.0, 0.1, 0.45])), float(rng.choice([5.0, 10.0, 30.0]))
        got = scan_input(r, lo, hi, spec)
        want = _reference(r, lo, hi, spec)
        assert got.dtype == np.float32 and got.shape == (720,)
        assert np.array_equal(got.view(np.uint32), want.view(np.uint32)), k


def test_other_beam_counts_take_the_resampling_path():
    spec = InputSpec()
    r = np.linspace(0.2, 8.0, 1081)
    assert np.array_equal(scan_input(r, 0.1, 30.0, spec), _reference(
        np.minimum.reduceat(r, np.floor(np.linspace(0.0, 1081, 721)[:-1]).astype(np.int64)), 0.1, 30.0, spec))
    assert features.numba is None or hasattr(features._scan_kernel, "signatures")
