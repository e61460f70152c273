"""The blind-side memory's cell store (sorted key and stamp arrays, two numba kernels) and the one-pass
Scan.points_base against the numpy and dict forms they replaced: the same cells, stamps, recalled points and scan
points to the bit (a run-time test: no torch)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from lics.runtime import blind
from lics.runtime.blind import BlindSideMemory
from lics.runtime.recovery import StallConfig
from lics.sim.simulator import Simulator
from lics.types import Action, Pose2D, Scan, ScanSpec, wrap_angle
from lics.world import generate_world


class _DictMemory(BlindSideMemory):
    """remember as it was: a dict of cell key -> stamp (np.unique + dict.update), recalled from in its order."""

    def reset(self) -> None:
        super().reset()
        self._cells = {}

    def remember(self, scan, pose, now):
        cfg = self.config
        spec = scan.spec
        self._fov = (float(spec.mount.x), float(spec.mount.y), float(spec.angle_min + spec.mount.yaw),
                     float(spec.angle_max + spec.mount.yaw))
        reach = cfg.memory_radius + math.hypot(spec.mount.x, spec.mount.y)
        pts = _points_base_numpy(scan, max_range=reach)
        self._near = pts[np.hypot(pts[:, 0], pts[:, 1]) <= cfg.memory_radius]
        xy = (float(pose.x), float(pose.y))
        yaw = float(pose.yaw)
        if self._stored is not None:
            sx, sy, syaw = self._stored
            turned = abs(wrap_angle(yaw - syaw))
            if math.hypot(xy[0] - sx, xy[1] - sy) < cfg.memory_step and turned < cfg.memory_turn:
                return
        self._stored = (xy[0], xy[1], yaw)
        cells = np.floor(pose.to_parent(self._with_hidden(self._near)) / cfg.memory_cell).astype(np.int64)
        self._cells.update(dict.fromkeys(np.unique(blind._cell_codes(cells)).tolist(), now))
        self._stores += 1
        if self._stores % 20 == 0:
            codes, stamps = self._arrays()
            c = blind._cell_decode(codes)
            far = (2.0 * cfg.memory_radius / cfg.memory_cell) ** 2
            cx, cy = xy[0] / cfg.memory_cell, xy[1] / cfg.memory_cell
            keep = (now - stamps <= cfg.memory_time) & ((c[:, 0] - cx) ** 2 + (c[:, 1] - cy) ** 2 <= far)
            self._cells = dict(zip(codes[keep].tolist(), stamps[keep].tolist()))
        self._recall = None

    def _arrays(self):
        codes = np.fromiter(self._cells.keys(), dtype=np.int64, count=len(self._cells))
        stamps = np.fromiter(self._cells.values(), dtype=np.float64, count=len(self._cells))
        return codes, stamps

    def recalled(self, pose):
        """The recall as it was reads the cells of the dict, in its order (the rest of it is unchanged)."""
        self._codes, self._stamps = self._arrays()
        return super().recalled(pose)


def _points_base_numpy(scan: Scan, max_range=None) -> np.ndarray:
    """Scan.points_base as it was."""
    r = np.asarray(scan.ranges, dtype=np.float64)
    hi = scan.spec.range_max if max_range is None else min(max_range, scan.spec.range_max)
    ok = np.isfinite(r) & (r >= scan.spec.range_min) & (r <= hi)
    ang = scan.spec.angles()[ok]
    pts = np.stack([r[ok] * np.cos(ang), r[ok] * np.sin(ang)], axis=1)
    return scan.spec.mount.to_parent(pts)


def _rows(a: np.ndarray) -> np.ndarray:
    """The rows of ``a`` (n, 2) in one order (the recalled points are a set: their order is free)."""
    a = np.asarray(a, dtype=np.float64).reshape(-1, 2)
    return a[np.lexsort((a[:, 1], a[:, 0]))]


def _drive(seed: int, steps: int):
    """(scan, pose, now) of a robot wandering with random commands through a generated world (turning in place,
    backing up; back to the start after a collision), some beams without data."""
    rng = np.random.default_rng(seed)
    sim = Simulator(generate_world(seed), seed=seed)
    start = sim.pose_world
    t = 0.0
    cmd = Action(0.5, 0.0)
    for k in range(steps):
        if k % 15 == 0:
            cmd = Action(float(rng.choice([0.0, -0.3, 0.4, 1.0])), float(rng.uniform(-2.0, 2.0)))
        scan = sim.scan()
        r = np.array(scan.ranges, dtype=np.float64)
        r[rng.random(r.size) < 0.02] = rng.choice([np.nan, np.inf, 0.0, 0.05])
        pose, _ = sim.odometry()
        yield Scan(r, scan.spec, scan.stamp), pose, t
        if sim.collided:
            sim.reset(Pose2D(start.x, start.y, float(rng.uniform(-math.pi, math.pi))))
        sim.step(cmd, 0.05)
        t += 0.05


@pytest.mark.parametrize("seed", [3, 8])
def test_cells_stamps_and_recalled_points_are_the_dict_memorys(seed):
    cfg = StallConfig(memory_time=6.0)  # short: cells age out and get pruned within the run
    new, old = BlindSideMemory(cfg), _DictMemory(cfg)
    stores = 0
    for k, (scan, pose, now) in enumerate(_drive(seed, 700)):
        new.last_now = old.last_now = now
        new.remember(scan, pose, now)
        old.remember(scan, pose, now)
        codes, stamps = new._codes, new._stamps
        assert np.all(np.diff(codes) > 0), "the keys are sorted and unique"
        if k % 7 == 0 or new._stores != stores:
            assert dict(zip(codes.tolist(), stamps.tolist())) == old._cells
            np.testing.assert_array_equal(new._near, old._near)
        stores = new._stores
        if k % 3 == 0:
            for p in (pose, Pose2D(pose.x, pose.y, wrap_angle(pose.yaw + math.pi)),
                      Pose2D(pose.x - 0.3, pose.y + 0.2, pose.yaw + 1.0)):
                got, want = new.recalled(p), old.recalled(p)
                assert got.shape == want.shape
                assert _rows(got).tobytes() == _rows(want).tobytes()
    assert new._stores > 60 and len(old._cells) > 300
    new.reset()
    assert new._codes.size == 0 and new.recalled(Pose2D()).shape == (0, 2)


def test_plain_python_kernels_match_the_compiled_ones():
    if not hasattr(blind._mark_kernel, "py_func"):
        pytest.skip("numba is not installed: the plain-Python kernels are the ones tested above")
    rng = np.random.default_rng(5)
    codes, stamps = np.zeros(0, dtype=np.int64), np.zeros(0)
    for k in range(30):
        near = rng.normal(0, 1.0, (int(rng.integers(0, 60)), 2))
        near[:2] = (0.055, 0.0)  # at the laser: a zero ray
        args = (near, 0.055, 0.0, 0.15, float(rng.normal()), float(rng.normal()), math.cos(k), math.sin(k), 0.03)
        marked = blind._mark_kernel(*args)
        np.testing.assert_array_equal(blind._mark_kernel.py_func(*args), marked)
        merged = blind._merge_kernel(marked, codes, stamps, float(k))
        ref = blind._merge_kernel.py_func(marked, codes, stamps, float(k))
        np.testing.assert_array_equal(merged[0], ref[0])
        np.testing.assert_array_equal(merged[1], ref[1])
        codes, stamps = merged


def test_points_base_is_the_numpy_form():
    rng = np.random.default_rng(9)
    specs = [ScanSpec(), ScanSpec(1081, -2.35619, 2.35619, 0.05, 25.0, Pose2D(0.1, -0.02, 0.3)),
             ScanSpec(360, -math.pi, math.pi, 0.2, 8.0, Pose2D(0.0, 0.0, math.pi)), ScanSpec(2, -0.5, 0.5)]
    for k in range(400):
        spec = specs[k % len(specs)]
        r = rng.uniform(0.0, spec.range_max * 1.2, spec.beams)
        bad = rng.random(spec.beams) < 0.1
        r[bad] = rng.choice([np.nan, np.inf, -np.inf, 0.0, spec.range_min, spec.range_max], int(bad.sum()))
        ranges = r.astype(np.float32) if k % 5 == 0 else r
        scan = Scan(ranges, spec)
        for max_range in (None, 2.055, 3.0, spec.range_min, 100.0):
            got = scan.points_base(max_range=max_range)
            want = _points_base_numpy(scan, max_range=max_range)
            assert got.shape == want.shape and got.dtype == want.dtype
            assert got.tobytes() == want.tobytes()
    assert Scan(np.full(720, np.inf)).points_base().shape == (0, 2)
    with pytest.raises(IndexError):  # a scan of another length than its spec: as before
        Scan(np.ones(10)).points_base()


def test_within_radius_is_numpys_hypot_filter():
    """_within decides by the square away from the circle and by np.hypot near it: the same rows as the filter
    it replaced, points on the circle to the last bit and extreme values included."""
    rng = np.random.default_rng(13)
    for radius in (2.0, 0.3, 1e-120, 1e120, 7.123456789):
        ang = rng.uniform(-math.pi, math.pi, 3000)
        d = radius * np.where(rng.random(3000) < 0.5, rng.uniform(0.0, 2.0, 3000), 1.0)
        pts = np.stack([d * np.cos(ang), d * np.sin(ang)], 1)
        on = np.hypot(pts[:, 0], pts[:, 1])
        # exactly on the circle by hypot, and one step in and out of it
        scale = radius / np.where(on > 0, on, 1.0)
        ring = pts * scale[:, None]
        pts = np.concatenate([pts, ring, np.nextafter(ring, 0.0), np.nextafter(ring, np.sign(ring) * np.inf),
                              [[np.inf, 0.0], [np.nan, 1.0], [1e300, 1e300], [-0.0, 0.0], [5e-324, 0.0]]])
        want = pts[np.hypot(pts[:, 0], pts[:, 1]) <= radius]
        got = blind._within_kernel(np.ascontiguousarray(pts), radius)
        assert got.tobytes() == want.tobytes()
        if hasattr(blind._within_kernel, "py_func"):
            assert blind._within_kernel.py_func(pts[::7].copy(), radius).tobytes() == \
                pts[::7][np.hypot(pts[::7, 0], pts[::7, 1]) <= radius].tobytes()


def test_warm_kernels_load_every_specialisation_a_control_step_calls():
    """After lics.runtime.warm.warm_kernels (LicsPolicy and lics_node call it when built), closed-loop steps of
    the shipped policy compile or load no further kernel specialisation (a strided array or another dtype would,
    at a control step's cost of seconds)."""
    from lics import geometry, types
    from lics.barn import TrialConfig, run_trial
    from lics.planning.base import make_planner
    from lics.policies import make_policy
    from lics.runtime.warm import warm_kernels

    kernels = [geometry._lookahead_kernel, types._points_kernel, blind._within_kernel, blind._mark_kernel,
               blind._merge_kernel]
    if not all(hasattr(k, "signatures") for k in kernels):
        pytest.skip("numba is not installed")
    warm_kernels()
    warmed = [list(k.signatures) for k in kernels]
    assert all(warmed)
    policy = make_policy("lics", max_v=1.4, max_w=3.14)
    run_trial(generate_world(12), policy, make_planner("astar"), TrialConfig(max_v=1.4, seed=12, timeout=5.0))
    assert [list(k.signatures) for k in kernels] == warmed
