"""tools/recovery_bench.py — the cost of one guided stall-recovery decision in its worst case: a robot wedged in
clutter all round (returns 0.35–0.65 m away, eight remembered scans from other headings), so no primitive gets
nearer the way out and the "most room" search runs too. The decision runs once per stall, while the robot
stands still.

    .venv/bin/python tools/recovery_bench.py
"""

from __future__ import annotations

import time

import numpy as np

from lics.experts.escape import StallConfig, StallRecovery
from lics.types import Pose2D, Scan

rng = np.random.default_rng(0)
ranges = 0.35 + 0.3 * rng.random(720)
way_out = np.stack([np.linspace(0.0, -3.0, 31), np.zeros(31)], 1)
times = []
for _ in range(30):
    rec = StallRecovery(StallConfig())
    for k in range(8):
        rec.filter(0.0, 0.0, Scan(ranges), 0.0, 0.05 * k, 0.0, Pose2D(0.0, 0.0, 0.4 * k))
    now = 1.0
    while True:  # the first call that starts a recovery is the decision
        t0 = time.perf_counter()
        recovering = rec.filter(0.0, 0.0, Scan(ranges), 0.0, now, 0.0, Pose2D(0.0, 0.0, 0.0), guide=lambda: way_out)[2]
        dt = time.perf_counter() - t0
        if recovering:
            times.append(dt)
            break
        now += 0.05
print("guided recovery decision, worst case: median %.1f ms, max %.1f ms over %d decisions"
      % (1e3 * np.median(times), 1e3 * max(times), len(times)))
