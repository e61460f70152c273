"""Micro-benchmarks of the global planner for ``lics perf``.

- ``astar_replan_ms_p50``: median wall time of one A* replan (inflation of the costmap + search + smoothing)
  on the BARN-sized rolling costmap (12 m × 16 m, 0.05 m cells), ms. The scans of an FSMT run with the
  ``astar`` planner in BARN-method worlds are replayed into a fresh planner, which is made to replan every
  second (quick: fourth) scan, so every stage of a trial (open pen, clutter, past the field) counts.
- ``astar_replan_ms_p90``: the 90th percentile of the same.
- ``costmap_update_us_p50``: median wall time of integrating one 720-beam scan into the costmap, µs.

Worlds come from :func:`lics.world.generate_world`, so no BARN folder is needed. The numba kernel is
compiled (or loaded from its cache) before anything is timed.
"""

from __future__ import annotations

import time
from typing import Dict, List

import numpy as np

__all__ = ["measure"]


def measure(quick: bool = False) -> Dict[str, float]:
    """Runs the benchmarks; ``quick`` uses one world instead of three."""
    from lics.barn import TrialConfig, run_trial
    from lics.experts.fsmt import make_fsmt
    from lics.planning.astar import make_astar
    from lics.world import generate_world

    n_worlds = 1 if quick else 3
    replan_ms: List[float] = []
    update_us: List[float] = []
    for seed in range(n_worlds):
        world = generate_world(100 + seed)
        planner = make_astar()
        snapshots = []

        def on_step(rec, snapshots=snapshots) -> None:
            if len(snapshots) < 400 and rec.t > 0:
                snapshots.append((rec.scan, rec.pose))

        run_trial(world, make_fsmt(1.4, 3.14), planner, TrialConfig(max_v=1.4, seed=seed), on_step=on_step)
        # Re-play the scans into a fresh planner; time each scan update and a forced replan after it.
        replay = make_astar()
        replay.reset(snapshots[0][1], planner.goal)
        for k, (scan, pose) in enumerate(snapshots):
            t = time.perf_counter()
            replay.costmap.follow(replay.costmap.wanted_center(np.array([pose.x, pose.y]), replay.goal))
            replay.costmap.update(scan, pose)
            update_us.append(1e6 * (time.perf_counter() - t))
            if k % (4 if quick else 2) == 0:
                t = time.perf_counter()
                replay.replan(pose, float(k))
                replan_ms.append(1e3 * (time.perf_counter() - t))
    ms = np.asarray(replan_ms[1:])  # the first call may load the compiled kernel
    return {
        "astar_replan_ms_p50": round(float(np.median(ms)), 3),
        "astar_replan_ms_p90": round(float(np.percentile(ms, 90)), 3),
        "costmap_update_us_p50": round(float(np.median(update_us)), 1),
    }
