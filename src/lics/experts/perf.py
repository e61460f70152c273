"""Micro-benchmarks of the expert and baseline local planners for ``lics perf``.

- ``fsmt_step_us_p50`` / ``fsmt_step_us_p90``: wall time of one :meth:`FsmtPlanner.act` (scan cleaning, LUT
  check of the 378 tubes, ranking, speed), µs.
- ``dwa_step_us_p50`` / ``dwa_step_us_p90``: wall time of one :meth:`DwaPlanner.act` (local costmap from the
  scan, wavefronts, 120 rollouts) at 1.4 m/s, µs.
- ``fsmt_lut_build_s``: building the tube set and its sensor-space LUT once (cached per process), s.

The observations are those of an FSMT trial (static plan, 1.4 m/s) in BARN-method worlds from
:func:`lics.world.generate_world`, replayed to fresh planners; numba kernels are warmed first.
"""

from __future__ import annotations

import time
from typing import Dict, List

import numpy as np

__all__ = ["measure"]


def _time_policy(policy, observations: List, repeats: int) -> np.ndarray:
    policy.reset()
    for obs in observations[:5]:
        policy.act(obs)  # warm-up (compiled kernels, caches)
    times = []
    for _ in range(repeats):
        policy.reset()
        for obs in observations:
            t = time.perf_counter()
            policy.act(obs)
            times.append(time.perf_counter() - t)
    return np.asarray(times) * 1e6


def measure(quick: bool = False) -> Dict[str, float]:
    """Runs the benchmarks; ``quick`` replays fewer observations."""
    from lics.barn import TrialConfig, run_trial
    from lics.experts.dwa import make_dwa
    from lics.experts.fsmt import make_fsmt
    from lics.experts.tubes import TubeSetConfig, build_tubes
    from lics.planning.base import StaticPlanner
    from lics.types import Observation
    from lics.world import generate_world

    build_tubes.cache_clear()
    t = time.perf_counter()
    build_tubes(TubeSetConfig())
    build_s = time.perf_counter() - t

    observations: List[Observation] = []
    for seed in range(1 if quick else 2):

        def on_step(rec) -> None:
            observations.append(
                Observation(scan=rec.scan, pose=rec.pose, velocity=rec.velocity, plan=rec.plan, stamp=rec.t)
            )

        run_trial(generate_world(200 + seed), make_fsmt(1.4, 3.14), StaticPlanner(), TrialConfig(max_v=1.4, seed=seed),
                  on_step=on_step)
    if quick:
        observations = observations[:: max(1, len(observations) // 60)]
    fsmt = _time_policy(make_fsmt(1.4, 3.14), observations, 1 if quick else 3)
    dwa = _time_policy(make_dwa(1.4, 3.14), observations, 1)
    return {
        "fsmt_step_us_p50": round(float(np.median(fsmt)), 1),
        "fsmt_step_us_p90": round(float(np.percentile(fsmt, 90)), 1),
        "dwa_step_us_p50": round(float(np.median(dwa)), 1),
        "dwa_step_us_p90": round(float(np.percentile(dwa, 90)), 1),
        "fsmt_lut_build_s": round(build_s, 3),
    }
