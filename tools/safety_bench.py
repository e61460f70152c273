"""tools/safety_bench.py — the Python twin of tools/safety_bench.cpp: one lics.safety check with and without
steering in the worst case for steering (a wall 0.45 m ahead plus 500 random points, no free candidate arc).

    .venv/bin/python tools/safety_bench.py
"""

from __future__ import annotations

import time

import numpy as np

from lics.safety import SafetyCheck, SafetyConfig

rng = np.random.default_rng(0)
wall = np.stack([np.full(200, 0.45), np.linspace(-1.5, 1.5, 200)], 1)
pts = np.concatenate([wall, rng.uniform(-3.0, 3.0, (500, 2))])
checks = (("steer_range 1.0", SafetyCheck()), ("steer_range 0.0", SafetyCheck(SafetyConfig(steer_range=0.0))))
for name, check in checks:
    d = check.check(pts, 1.0, 0.0)
    t0 = time.perf_counter()
    for _ in range(300):
        d = check.check(pts, 1.0, 0.0)
    print("%s verdict %s: %.0f us" % (name, d.verdict.label, (time.perf_counter() - t0) / 300 * 1e6))
