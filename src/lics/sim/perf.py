"""Micro-benchmarks of the simulator for ``lics perf``: scan latency and closed-loop real-time factor.

- ``scan_us_p50``: median wall time of one 720-beam :meth:`Simulator.scan` (ray casting + noise + the ``Scan``
  value) from the BARN spawn pose of a BARN-method world, µs.
- ``sim_realtime_factor``: simulated seconds per wall second of complete :func:`lics.barn.run_trial` runs, one
  process, 20 Hz control, a scan every step, the trivial ``goal`` policy and the static plan, summed over
  several worlds (trial set-up included).

- ``dynabarn_realtime_factor``: the same in DynaBARN worlds (moving obstacles, the harness's DynaBARN protocol,
  the ``gazebo`` dynamics), the ``goal`` policy on the reference (straight) plan: the simulator's own cost.
- ``dynabarn_lics_realtime_factor``: the same trials driven by the shipped LiCS policy (``models/lics.pt`` or
  ``model``) at 1.5 m/s, as ``lics bench --split dynabarn --policy lics`` runs them (safety off); the policy's
  cost included (``dynabarn_lics_step_us``: wall time per control step). Left out when the policy cannot be
  built (no model file, no run time).

Worlds come from :func:`lics.world.generate_world` and :func:`lics.world.generate_dynabarn_world` (seeds 0, 1,
…), so the numbers need no BARN folder. numba kernels are compiled (or loaded from the cache) and warmed before
anything is timed.
"""

from __future__ import annotations

import time
from typing import Dict, Optional

import numpy as np

__all__ = ["measure"]


def _dynabarn(quick: bool, model: Optional[str]) -> Dict[str, float]:
    """Closed-loop real-time factors in generated DynaBARN worlds (see the module docstring)."""
    from lics.barn import TrialConfig, run_trial
    from lics.planning.base import make_planner
    from lics.policies import make_policy
    from lics.sim import SimConfig
    from lics.sim.dynamics import resolve_dynamics
    from lics.world import generate_dynabarn_world

    n_worlds = 3 if quick else 8
    worlds = [generate_dynabarn_world(s, index=300 + s) for s in range(n_worlds)]
    cfg = TrialConfig(max_v=1.5, max_w=3.14, sim=SimConfig(dynamics=resolve_dynamics("gazebo")))

    def run(name: str, **opts) -> Dict[str, float]:
        warm = make_policy(name, max_v=1.5, max_w=3.14, **opts)
        run_trial(worlds[0], warm, make_planner("reference", world=worlds[0]), cfg)
        sim_s, steps, wall = 0.0, 0, 0.0
        for k, w in enumerate(worlds):
            policy = make_policy(name, max_v=1.5, max_w=3.14, **opts)
            planner = make_planner("reference", world=w)
            t = time.perf_counter()
            r = run_trial(w, policy, planner, TrialConfig(max_v=1.5, max_w=3.14, seed=k, sim=cfg.sim))
            wall += time.perf_counter() - t
            sim_s += r.steps / cfg.control_rate
            steps += r.steps
        return {"rtf": sim_s / wall, "step_us": wall / max(steps, 1) * 1e6, "sim_s": sim_s}

    out: Dict[str, float] = {}
    goal = run("goal")
    out["dynabarn_realtime_factor"] = round(goal["rtf"], 1)
    out["dynabarn_step_us"] = round(goal["step_us"], 2)
    out["dynabarn_trials"] = len(worlds)
    out["dynabarn_sim_seconds"] = round(goal["sim_s"], 2)
    try:
        lics = run("lics", **({"model": model} if model else {}))
    except Exception:  # noqa: BLE001 - no model or no run time: the simulator's numbers stand alone
        return out
    out["dynabarn_lics_realtime_factor"] = round(lics["rtf"], 1)
    out["dynabarn_lics_step_us"] = round(lics["step_us"], 2)
    out["dynabarn_lics_sim_seconds"] = round(lics["sim_s"], 2)
    return out


def measure(quick: bool = False, model: Optional[str] = None) -> Dict[str, float]:
    """Runs the benchmarks; ``quick`` uses fewer repetitions (about 3 s instead of about 10 s); ``model``: the
    LiCS model of the DynaBARN run (default the shipped one)."""
    from lics.barn import TrialConfig, run_trial
    from lics.planning.base import StaticPlanner
    from lics.policies import GoalSeeker
    from lics.sim import Simulator
    from lics.types import Action
    from lics.world import generate_world

    t0 = time.perf_counter()
    world = generate_world(0)
    sim = Simulator(world, seed=0)
    sim.scan()
    sim.step(Action(0.5, 0.5), 0.05)
    warm_s = time.perf_counter() - t0

    sim.reset(sim.pose_world.__class__(-2.25, 3.0, 1.57))
    reps = 500 if quick else 3000
    times = np.empty(reps)
    for i in range(reps):
        t = time.perf_counter()
        sim.scan()
        times[i] = time.perf_counter() - t
    scan_us = float(np.median(times) * 1e6)
    ray_times = np.empty(reps)
    for i in range(reps):
        t = time.perf_counter()
        sim.ranges()
        ray_times[i] = time.perf_counter() - t

    n_worlds = 4 if quick else 16
    worlds = [generate_world(s) for s in range(n_worlds)]
    cfg = TrialConfig(max_v=1.0, max_w=3.14)
    run_trial(worlds[0], GoalSeeker(max_v=1.0, max_w=3.14), StaticPlanner(), cfg)  # warm the Python paths
    sim_s = 0.0
    steps = 0
    t = time.perf_counter()
    for w in worlds:
        r = run_trial(w, GoalSeeker(max_v=1.0, max_w=3.14), StaticPlanner(), cfg)
        sim_s += r.steps / cfg.control_rate
        steps += r.steps
    wall = time.perf_counter() - t
    res = {
        "scan_us_p50": round(scan_us, 2),
        "scan_raycast_us_p50": round(float(np.median(ray_times) * 1e6), 2),
        "scan_beams": int(sim.config.scan.beams),
        "scan_cylinders": int(world.cylinders.shape[0]),
        "sim_realtime_factor": round(sim_s / wall, 1),
        "sim_step_us": round(wall / max(steps, 1) * 1e6, 2),
        "sim_trials": len(worlds),
        "sim_seconds": round(sim_s, 2),
        "sim_warmup_s": round(warm_s, 3),
    }
    res.update(_dynabarn(quick, model))
    return res
