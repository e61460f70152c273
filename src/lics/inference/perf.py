"""Run-time cost of the shipped LiCS policy for ``lics perf``, under the running interpreter (no torch).

- ``lics_features_infer_us_p50`` / ``_p99``: building the network input from a scan, the pose and the plan
  (:func:`lics.data.features.model_input`: cleaning, resampling, local goal) plus one batch-1 onnxruntime call
  on one thread, µs, over the observations of closed-loop trials.
- ``lics_act_us_p50`` / ``_p99``: the whole ``LicsPolicy.act()`` as shipped (input, network, escape memory, stall
  recovery and its blind-side memory), µs, timed inside closed-loop trials of the shipped model on generated
  BARN-method worlds (A* plan, 1.4 m/s), where the robot moves and the memories grow as on a robot.
- ``lics_network_us_p50_split`` / ``_complete``: the network alone (one runner call) on the same inputs, in the
  split form (:mod:`lics.inference.decoder`, what the shipped artifact runs) and as the complete graph.
- ``..._cpu_us_p50``: the same in CPU time of the calling thread (``time.thread_time``), which a busy machine
  disturbs much less than wall time; ``runtime_loadavg_1min`` says how busy it was.
- ``runtime_python``, ``runtime_numpy``, ``runtime_onnxruntime``: the versions they were measured with (``lics
  perf`` adds the processor, ``cpu`` and ``cpu_count``).

Targets: features + inference ≤ 200 µs, act() ≤ 700 µs (p50, one thread).
"""

from __future__ import annotations

import os
import platform
import time
from typing import Any, Dict, List

import numpy as np

__all__ = ["measure"]

WORLD_SEEDS = (11, 12, 13)


class _Timed:
    """A policy wrapper that times every ``act()`` and keeps the observations."""

    def __init__(self, policy: Any) -> None:
        self.policy = policy
        self.name = policy.name
        self.us: List[float] = []
        self.cpu_us: List[float] = []
        self.obs: List[Any] = []

    def reset(self) -> None:
        self.policy.reset()

    def act(self, obs: Any) -> Any:
        c, t = time.thread_time(), time.perf_counter()
        a = self.policy.act(obs)
        self.us.append((time.perf_counter() - t) * 1e6)
        self.cpu_us.append((time.thread_time() - c) * 1e6)
        self.obs.append(obs)
        return a

    def __getattr__(self, name: str) -> Any:  # guide_plan etc., read by the trial loop
        return getattr(self.policy, name)


def measure(quick: bool = False, model: str = "models/lics.pt") -> Dict[str, Any]:
    """The two run-time costs (about 10 s quick, 25 s full on 2 cores)."""
    import onnxruntime

    from lics.barn import TrialConfig, run_trial
    from lics.data.features import model_input
    from lics.planning.base import make_planner
    from lics.policies import make_policy
    from lics.world import generate_world

    seeds = WORLD_SEEDS[:1] if quick else WORLD_SEEDS
    act_us: List[float] = []
    act_cpu: List[float] = []
    observations: List[Any] = []
    policy = None
    for seed in seeds:
        policy = _Timed(make_policy("lics", max_v=1.4, max_w=3.14, model=model))
        run_trial(generate_world(seed), policy, make_planner("astar"), TrialConfig(max_v=1.4, seed=seed))
        act_us += policy.us[5:]  # the first steps pay one-off allocations
        act_cpu += policy.cpu_us[5:]
        observations += policy.obs
    inner = policy.policy
    runner, spec = inner.runner, inner.spec
    feat_us: List[float] = []
    feat_cpu: List[float] = []
    for _ in range(1 if quick else 3):
        for obs in observations:
            c, t = time.thread_time(), time.perf_counter()
            x = model_input(obs.scan.ranges, obs.scan.spec.range_min, obs.scan.spec.range_max, obs.plan, obs.pose,
                            spec)
            if x.valid:
                runner.run(x.scan.reshape(1, -1), x.goal.reshape(1, 2))
            feat_us.append((time.perf_counter() - t) * 1e6)
            feat_cpu.append((time.thread_time() - c) * 1e6)
    # the network alone on the same inputs: the shipped runner (the split form when the artifact has one) and
    # the complete graph, in interleaved rounds
    from lics.inference.artifact import load_runtime_model

    inputs = [x for x in (model_input(o.scan.ranges, o.scan.spec.range_min, o.scan.spec.range_max, o.plan, o.pose,
                                      spec) for o in observations) if x.valid]
    runners = {"split" if runner.name == "onnx+numba" else "complete": runner}
    runners.setdefault("complete", load_runtime_model(model, split=False)[1])
    net_us: Dict[str, List[float]] = {k: [] for k in runners}
    for _ in range(1 if quick else 3):
        for name, r in runners.items():
            for x in inputs:
                s, g = x.scan.reshape(1, -1), x.goal.reshape(1, 2)
                t = time.perf_counter()
                r.run(s, g)
                net_us[name].append((time.perf_counter() - t) * 1e6)
    f = np.asarray(feat_us)
    a = np.asarray(act_us)
    return {
        "lics_features_infer_us_p50": round(float(np.median(f)), 1),
        "lics_features_infer_us_p99": round(float(np.percentile(f, 99)), 1),
        "lics_act_us_p50": round(float(np.median(a)), 1),
        "lics_act_us_p99": round(float(np.percentile(a, 99)), 1),
        "lics_features_infer_cpu_us_p50": round(float(np.median(feat_cpu)), 1),
        "lics_act_cpu_us_p50": round(float(np.median(act_cpu)), 1),
        "lics_act_steps": int(a.size),
        **{"lics_network_us_p50_%s" % k: round(float(np.median(v)), 1) for k, v in net_us.items()},
        "runtime_loadavg_1min": round(os.getloadavg()[0], 2),
        "lics_runtime_backend": inner.backend,
        "runtime_python": platform.python_version(),
        "runtime_numpy": np.__version__,
        "runtime_onnxruntime": onnxruntime.__version__,
    }
