"""Recording expert demonstrations with noise injection (paper §II-A), one bag per successful trial.

At every control step the expert's optimal action (v*, ω*) is the label and the robot executes
``v = v* + N(0, σ²)``, ``ω = ω* + N(0, σ²)`` clipped to the limits (``TrialConfig.exec_noise``), so the
demonstrations visit the near-collision states the learner will drift into and show how the expert recovers.
Only successful, collision-free trials are kept: ``trials`` per world, retrying with new seeds up to
``max_attempts``.

Interruption-safe: a bag appears under its final name only once complete (write-then-rename), attempt ``a`` of
world ``i`` always has the same seed and file name (``world_IIII_aAA.bag``), and a re-run skips every bag that
exists, so it continues where it stopped and produces the same set of bags. The same holds for a worker that
dies mid-world on a Ray cluster (``executor=``): Ray runs the world again, finished bags count as existing, a
``.part`` file of the bag in progress is replaced.
"""

from __future__ import annotations

import json
import logging
import math
import multiprocessing as mp
import os
import time
from dataclasses import asdict, dataclass, field
from typing import Any, Dict, List, Optional, Sequence

from lics.data.schema import TOPIC_LABEL, BagMeta
from lics.data.writer import COMPRESSIONS, write_trial_bag

__all__ = ["RecordConfig", "RecordError", "attempt_seed", "bag_name", "record", "record_world"]

log = logging.getLogger(__name__)


class RecordError(ValueError):
    """Invalid recording settings or an unusable world folder."""


@dataclass(frozen=True)
class RecordConfig:
    """Demonstration recording settings (the paper's: FSMT, σ = 0.25, 2 m/s, 3.14 rad/s, L = 2 m, A*).

    Attributes:
        expert: policy name for :func:`lics.policies.make_policy`.
        noise: σ of the execution noise on v (m/s) and ω (rad/s).
        max_v, max_w: the trial limits, m/s and rad/s.
        lookahead: L for the expert's local goal, m.
        planner: global planner name.
        trials: successful trials to keep per world.
        max_attempts: trials run per world at most (new seed each).
        seed: base seed; attempt ``a`` of world ``i`` uses :func:`attempt_seed`.
        timeout: trial timeout, s of simulated time.
        control_rate: Hz.
        compression: ``none`` or ``bz2``.
        expert_options: extra keyword options for the expert factory.
        driver: optional policy name that drives instead of the expert (DAgger-style aggregation: the expert
            still labels every step, on the states the driver -- typically a trained LiCS model -- visits).
        driver_options: keyword options of the driver (e.g. ``model``).
        keep_failed: also keep the bags of trials that collided or timed out (the labels are the expert's
            either way; with a driver, those are exactly the states worth labelling). Each kept bag counts
            towards ``trials``.
        dynamics: the robot's dynamics (:class:`lics.sim.dynamics.Dynamics`; default ``gazebo``).
        dynamics_jitter: each attempt scales the dynamics' latencies and time constants by a factor drawn
            uniformly from ``[1 - j, 1 + j]`` (seeded by the attempt's seed; 0 = the profile as it is): the
            demonstrations cover robots around the profile, not one.
    """

    expert: str = "fsmt"
    noise: float = 0.25
    max_v: float = 2.0
    max_w: float = 3.14
    lookahead: float = 2.0
    planner: str = "astar"
    trials: int = 2
    max_attempts: int = 8
    seed: int = 0
    timeout: float = 100.0
    control_rate: float = 20.0
    compression: str = "none"
    expert_options: Dict[str, Any] = field(default_factory=dict)
    driver: str = ""
    driver_options: Dict[str, Any] = field(default_factory=dict)
    keep_failed: bool = False
    dynamics: Any = None
    dynamics_jitter: float = 0.0

    def __post_init__(self) -> None:
        from lics.sim.dynamics import resolve_dynamics

        object.__setattr__(self, "dynamics", resolve_dynamics(self.dynamics))

    def check(self) -> RecordConfig:
        if not (self.noise >= 0 and math.isfinite(self.noise)):
            raise RecordError("noise σ=%r must be >= 0" % (self.noise,))
        for name in ("max_v", "max_w", "lookahead", "timeout", "control_rate"):
            v = getattr(self, name)
            if not (v > 0 and math.isfinite(v)):
                raise RecordError("%s=%r must be positive and finite" % (name, v))
        if self.trials < 1 or self.max_attempts < self.trials:
            raise RecordError("need 1 <= trials (%d) <= max_attempts (%d)" % (self.trials, self.max_attempts))
        if self.max_attempts > 99:
            raise RecordError("max_attempts=%d: at most 99 attempts per world" % self.max_attempts)
        if not (0.0 <= self.dynamics_jitter < 1.0):
            raise RecordError("dynamics_jitter=%r must be in [0, 1)" % (self.dynamics_jitter,))
        if self.compression not in COMPRESSIONS:
            raise RecordError("compression %r: use one of %s (not LZ4: Debian's rosbag cannot read it)"
                              % (self.compression, ", ".join(COMPRESSIONS)))
        return self


def attempt_seed(base: int, world_index: int, attempt: int) -> int:
    """The trial seed of ``attempt`` on world ``world_index`` (stable across runs)."""
    return int(base) * 1_000_003 + int(world_index) * 100 + int(attempt)


def attempt_dynamics(config: RecordConfig, seed: int) -> Any:
    """The dynamics of one attempt: the configuration's, its latencies and time constants scaled by one factor
    drawn from ``[1 - dynamics_jitter, 1 + dynamics_jitter]`` with ``seed`` (the same attempt, the same robot)."""
    from dataclasses import replace

    import numpy as np

    dyn = config.dynamics
    if config.dynamics_jitter <= 0:
        return dyn
    k = float(np.random.default_rng([int(seed) & 0xFFFFFFFF, 0x4459]).uniform(1 - config.dynamics_jitter,
                                                                            1 + config.dynamics_jitter))
    return replace(dyn, name="%s*%.3f" % (dyn.name, k), latency=dyn.latency * k, tau_v=dyn.tau_v * k,
                   tau_w=dyn.tau_w * k, scan_latency=dyn.scan_latency * k).check()


def bag_name(world_index: int, attempt: int) -> str:
    return "world_%04d_a%02d.bag" % (world_index, attempt)


def _expert_options(config: RecordConfig) -> Dict[str, Any]:
    """The expert's options (``lookahead`` aside). Labelling the states another policy drives, FSMT's limits
    start from what the robot does (``follow_odometry``), unless the options say otherwise."""
    opts = dict(config.expert_options)
    if config.driver and config.expert == "fsmt":
        opts.setdefault("follow_odometry", True)
    return opts


def _make_expert(config: RecordConfig):
    from lics.policies import make_policy

    opts = _expert_options(config)
    opts.setdefault("lookahead", config.lookahead)
    try:
        return make_policy(config.expert, config.max_v, config.max_w, **opts)
    except TypeError:
        if "lookahead" in config.expert_options:
            raise
        opts.pop("lookahead")  # an expert without a lookahead option
        return make_policy(config.expert, config.max_v, config.max_w, **opts)


def _make_driver(config: RecordConfig):
    from lics.policies import make_policy

    if not config.driver:
        return None
    return make_policy(config.driver, config.max_v, config.max_w, **dict(config.driver_options))


def record_world(worlds_dir: str, index: int, out_dir: str, config: RecordConfig) -> Dict[str, Any]:
    """Records up to ``config.trials`` successful demonstrations on one world.

    Returns:
        ``{"world": index, "attempts": [...], "written": n, "existing": n, "wall_s": s}``; each attempt has its
        seed, outcome, steps, time and bag (or None).
    """
    from lics.barn import TrialConfig, run_trial
    from lics.planning.base import make_planner
    from lics.sim import SimConfig
    from lics.world import load_world

    t0 = time.perf_counter()
    world = load_world(worlds_dir, index)
    attempts: List[Dict[str, Any]] = []
    successes = written = existing = 0
    driver = _make_driver(config)
    for a in range(config.max_attempts):
        if successes >= config.trials:
            break
        path = os.path.join(out_dir, bag_name(index, a))
        if os.path.exists(path):
            successes += 1
            existing += 1
            attempts.append({"attempt": a, "outcome": "existing", "bag": os.path.basename(path)})
            continue
        seed = attempt_seed(config.seed, index, a)
        dynamics = attempt_dynamics(config, seed)
        trial = TrialConfig(max_v=config.max_v, max_w=config.max_w, control_rate=config.control_rate,
                            timeout=config.timeout, lookahead=config.lookahead, seed=seed, exec_noise=config.noise,
                            sim=SimConfig(dynamics=dynamics))
        steps: List[Any] = []
        ta = time.perf_counter()
        result = run_trial(world, _make_expert(config), make_planner(config.planner, world=world), trial, safety=None,
                           on_step=steps.append, driver=driver)
        rec = {"attempt": a, "seed": seed, "outcome": result.outcome, "time": round(result.time, 3),
               "steps": result.steps, "sim_wall_s": round(time.perf_counter() - ta, 3), "bag": None}
        if (result.success and not result.collided) or (config.keep_failed and steps):
            meta = BagMeta(
                source="sim", expert=config.expert, label_topic=TOPIC_LABEL, world=world.name,
                world_index=world.index, noise_sigma=config.noise, max_v=config.max_v, max_w=config.max_w,
                lookahead=config.lookahead, planner=config.planner, seed=seed, success=bool(result.success),
                collided=bool(result.collided), timeout=result.outcome == "timeout", time=float(result.time),
                nav_metric=float(result.nav_metric), steps=len(steps),
                extra={"control_rate": config.control_rate, "attempt": a, "worlds_dir": os.path.abspath(worlds_dir),
                       "optimal_time": float(result.optimal_time), "driver": config.driver or config.expert,
                       "driver_options": {k: str(v) for k, v in config.driver_options.items()},
                       "expert_options": {k: str(v) for k, v in _expert_options(config).items()},
                       "dynamics": dynamics.to_dict()},
            )
            write_trial_bag(path, steps, meta, compression=config.compression)
            rec["bag"] = os.path.basename(path)
            successes += 1
            written += 1
        attempts.append(rec)
    return {"world": index, "attempts": attempts, "written": written, "existing": existing,
            "successes": successes, "wall_s": round(time.perf_counter() - t0, 3)}


class _WorldJob:
    def __init__(self, worlds_dir: str, out_dir: str, config: RecordConfig) -> None:
        self.worlds_dir, self.out_dir, self.config = worlds_dir, out_dir, config

    def __call__(self, index: int) -> Dict[str, Any]:
        try:
            return record_world(self.worlds_dir, index, self.out_dir, self.config)
        except Exception as exc:  # one broken world must not stop a 250-world recording
            log.exception("world %d failed", index)
            return {"world": index, "attempts": [], "written": 0, "existing": 0, "successes": 0,
                    "error": "%s: %s" % (type(exc).__name__, exc), "wall_s": 0.0}


def record(worlds_dir: str, indices: Sequence[int], out_dir: str, config: RecordConfig, workers: int = 1,
           progress: bool = False, executor: Optional[Any] = None) -> Dict[str, Any]:
    """Records demonstrations on every world of ``indices`` into ``out_dir``; returns a summary.

    ``executor`` (an :class:`lics.executor.Executor`, e.g. a Ray cluster) runs one task per world instead of the
    local ``workers`` processes; ``out_dir`` and ``worlds_dir`` must then be paths every node can reach.

    The summary (also appended to ``out_dir/record_log.jsonl`` one line per world) counts attempts by outcome,
    bags written / already present, worlds short of ``trials``, and throughput (trials per minute of wall time).
    """
    config.check()
    if not indices:
        raise RecordError("no worlds to record (empty split)")
    os.makedirs(out_dir, exist_ok=True)
    job = _WorldJob(worlds_dir, out_dir, config)
    t0 = time.perf_counter()
    per_world: List[Dict[str, Any]] = []
    log_path = os.path.join(out_dir, "record_log.jsonl")
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(indices), desc="record", unit="world", dynamic_ncols=True)

    def consume(results):
        with open(log_path, "a") as logf:
            for r in results:
                per_world.append(r)
                logf.write(json.dumps(r) + "\n")
                logf.flush()
                if bar is not None:
                    bar.update(1)
                    bar.set_postfix(bags=sum(w["written"] + w["existing"] for w in per_world),
                                    tried=sum(len(w["attempts"]) for w in per_world))

    try:
        if executor is not None:
            consume(r for _, r in executor.run(job, list(indices)))
        elif workers > 1 and len(indices) > 1:
            ctx = mp.get_context("fork")
            with ctx.Pool(workers) as pool:
                consume(pool.imap_unordered(job, list(indices)))
        else:
            consume(map(job, indices))
    finally:
        if bar is not None:
            bar.close()
    wall = time.perf_counter() - t0
    outcomes: Dict[str, int] = {}
    for w in per_world:
        for a in w["attempts"]:
            outcomes[a["outcome"]] = outcomes.get(a["outcome"], 0) + 1
    run = sum(n for k, n in outcomes.items() if k != "existing")
    written = sum(w["written"] for w in per_world)
    summary = {
        "out": os.path.abspath(out_dir),
        "worlds": len(per_world),
        "bags_written": written,
        "bags_existing": sum(w["existing"] for w in per_world),
        "trials_run": run,
        "outcomes": outcomes,
        "worlds_short": sorted(w["world"] for w in per_world if w["successes"] < config.trials),
        "world_errors": {str(w["world"]): w["error"] for w in per_world if w.get("error")},
        "wall_s": round(wall, 2),
        "trials_per_min": round(60.0 * run / wall, 1) if wall > 0 else 0.0,
        "bags_per_min": round(60.0 * written / wall, 1) if wall > 0 else 0.0,
        "workers": getattr(executor, "workers", workers) if executor is not None else workers,
        "config": asdict(config),
    }
    return summary
