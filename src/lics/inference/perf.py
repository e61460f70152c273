"""Run-time cost of the shipped LiCS policy for ``lics perf``, under the running interpreter (no torch).

- ``lics_features_infer_us_p50`` / ``_p99``: building the network input from a scan, the pose and the plan
  (:func:`lics.data.features.model_input`: cleaning, resampling, local goal) plus one batch-1 onnxruntime call
  on one thread, µs, over the observations of closed-loop trials.
- ``lics_act_us_p50`` / ``_p99``: the whole ``LicsPolicy.act()`` as shipped (input, network, escape memory, stall
  recovery and its blind-side memory), µs, timed inside closed-loop trials of the shipped model on generated
  BARN-method worlds (A* plan, 1.4 m/s), where the robot moves and the memories grow as on a robot.
- ``lics_act_us_p50_nomotion`` / ``lics_motion_cost_ratio``: the same ``act()`` of the chain without the motion
  layer (:mod:`lics.runtime.motion`: prediction through the latency, speed by clearance, braking governor), a
  shadow policy fed the very observations of the shipped one inside the same trials, the two timed one after the
  other at every step in alternating order; the ratio is the median over the steps of (with / without), so a
  host that drifts between steps moves both alike. Target: ≤ 1.1.
- ``lics_network_us_p50_split`` / ``_complete``: the network alone (one runner call) on the same inputs, in the
  split form (:mod:`lics.inference.decoder`, what the shipped artifact runs) and as the complete graph.
- ``..._cpu_us_p50``: the same in CPU time of the calling thread (``time.thread_time``), which a busy machine
  disturbs much less than wall time; ``runtime_loadavg_1min`` says how busy it was.
- ``lics_features_infer_us_p50_fast_host`` / ``lics_act_us_p50_fast_host``: the same p50s over the calls timed
  while the host ran at its fastest. The calls are timed in blocks of :data:`PROBE_EVERY`; after each block a fixed
  workload of the same kind (:class:`HostProbe`: small float32 matrix products and Python-level arithmetic, about
  1 ms) is timed, and these p50s take the blocks whose probe fell in the fastest quartile of that metric's
  blocks. The blocks are chosen by the probe alone, never by the times measured. On a shared virtual machine a
  neighbour on the same physical core can slow both by 1.5x from one second to the next; these say what the run
  time costs on a core it has to itself, as on a robot's computer. ``host_probe_ms_p25`` / ``_p50`` / ``_p75``:
  the probe's spread over the run (one host at one speed gives p75 / p25 near 1).
- ``runtime_python``, ``runtime_numpy``, ``runtime_onnxruntime``: the versions they were measured with (``lics
  perf`` adds the processor, ``cpu`` and ``cpu_count``).

Targets: features + inference ≤ 200 µs, act() ≤ 700 µs (p50, one thread).
"""

from __future__ import annotations

import os
import platform
import time
from typing import Any, Dict, List, Optional, Sequence

import numpy as np

__all__ = ["HostProbe", "PROBE_EVERY", "fast_host_p50", "measure"]

WORLD_SEEDS = (11, 12, 13)
PROBE_EVERY = 25  # timed calls per block, each block followed by one host probe


class HostProbe:
    """A fixed workload timed between blocks of measured calls: how fast the host runs at that moment.

    One call is 100 float32 products (36, 32) x (32, 96), the size of an encoder layer's projection, and 20,000
    Python-level multiply-adds: the two kinds of work the run time does, about 1 ms in all. ``ms`` keeps every
    timing, in order; block ``k`` of a measurement is the calls timed before ``ms[k]``.
    """

    def __init__(self) -> None:
        rng = np.random.default_rng(0)
        self._a = rng.random((36, 32)).astype(np.float32)
        self._b = rng.random((32, 96)).astype(np.float32)
        self._out = np.empty((36, 96), np.float32)
        self.ms: List[float] = []

    def __call__(self) -> float:
        t = time.perf_counter()
        for _ in range(100):
            np.matmul(self._a, self._b, out=self._out)
        acc = 0.0
        for i in range(20000):
            acc = acc * 0.5 + i
        ms = (time.perf_counter() - t) * 1e3
        self.ms.append(ms)
        return ms

    def block(self, n: int) -> int:
        """The block of the ``n``-th timed call (counted from 1); after every :data:`PROBE_EVERY` calls the probe
        runs and closes the block."""
        k = len(self.ms)
        if n % PROBE_EVERY == 0:
            self()
        return k

    def close(self, blocks: Sequence[int]) -> None:
        """Closes the last block of ``blocks`` with a probe, unless one has closed it already."""
        if len(blocks) and blocks[-1] == len(self.ms):
            self()


def fast_host_p50(us: Sequence[float], blocks: Sequence[int], probe_ms: Sequence[float]) -> Optional[float]:
    """The p50 of ``us`` over the samples whose block's probe is in the fastest quartile of those blocks.

    Args:
        us: the timed samples.
        blocks: for each sample, the index into ``probe_ms`` of the probe that closed its block.
        probe_ms: the probe timings.

    Returns:
        The median, or ``None`` without samples.

    Raises:
        ValueError: ``us`` and ``blocks`` of different lengths, or a block without its probe.
    """
    if len(us) != len(blocks):
        raise ValueError("%d samples but %d block indices; expected one block index per sample"
                         % (len(us), len(blocks)))
    if not len(us):
        return None
    b = np.asarray(blocks, dtype=np.int64)
    p = np.asarray(probe_ms, dtype=np.float64)
    if b.min() < 0 or b.max() >= p.size:
        raise ValueError("block indices run %d..%d but there are %d probes; every block must be closed by one"
                         % (b.min(), b.max(), p.size))
    used = np.unique(b)
    cut = np.percentile(p[used], 25)
    keep = p[b] <= cut
    return float(np.median(np.asarray(us, dtype=np.float64)[keep]))


class _Timed:
    """A policy wrapper that times every ``act()`` and keeps the observations.

    With a ``shadow`` policy, every observation is also given to it and its ``act()`` timed right before or right
    after (alternating) the policy's own; its commands are dropped.
    """

    def __init__(self, policy: Any, probe: HostProbe, shadow: Any = None) -> None:
        self.policy = policy
        self.shadow = shadow
        self.shadow_us: List[float] = []
        self.name = policy.name
        self.probe = probe
        self.us: List[float] = []
        self.cpu_us: List[float] = []
        self.blocks: List[int] = []
        self.obs: List[Any] = []

    def reset(self) -> None:
        self.policy.reset()
        if self.shadow is not None:
            self.shadow.reset()

    def _shadow(self, obs: Any) -> None:
        t = time.perf_counter()
        self.shadow.act(obs)
        self.shadow_us.append((time.perf_counter() - t) * 1e6)

    def act(self, obs: Any) -> Any:
        first = self.shadow is not None and len(self.us) % 2 == 0
        if first:
            self._shadow(obs)
        c, t = time.thread_time(), time.perf_counter()
        a = self.policy.act(obs)
        self.us.append((time.perf_counter() - t) * 1e6)
        if self.shadow is not None and not first:
            self._shadow(obs)
        self.cpu_us.append((time.thread_time() - c) * 1e6)
        self.obs.append(obs)
        self.blocks.append(self.probe.block(len(self.us)))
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
    act_blocks: List[int] = []
    paired_with: List[float] = []
    paired_without: List[float] = []
    observations: List[Any] = []
    policy = None
    probe = HostProbe()
    for seed in seeds:
        policy = _Timed(make_policy("lics", max_v=1.4, max_w=3.14, model=model), probe,
                        shadow=make_policy("lics", max_v=1.4, max_w=3.14, model=model, chain="nomotion"))
        run_trial(generate_world(seed), policy, make_planner("astar"), TrialConfig(max_v=1.4, seed=seed))
        probe.close(policy.blocks)
        act_us += policy.us[5:]  # the first steps pay one-off allocations
        act_cpu += policy.cpu_us[5:]
        act_blocks += policy.blocks[5:]
        paired_with += policy.us[5:]
        paired_without += policy.shadow_us[5:]
        observations += policy.obs
    inner = policy.policy
    runner, spec = inner.runner, inner.spec
    feat_us: List[float] = []
    feat_cpu: List[float] = []
    feat_blocks: List[int] = []
    for _ in range(1 if quick else 3):
        for obs in observations:
            c, t = time.thread_time(), time.perf_counter()
            x = model_input(obs.scan.ranges, obs.scan.spec.range_min, obs.scan.spec.range_max, obs.plan, obs.pose,
                            spec)
            if x.valid:
                runner.run(x.scan.reshape(1, -1), x.goal.reshape(1, 2))
            feat_us.append((time.perf_counter() - t) * 1e6)
            feat_cpu.append((time.thread_time() - c) * 1e6)
            feat_blocks.append(probe.block(len(feat_us)))
    probe.close(feat_blocks)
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
    fast_f = fast_host_p50(feat_us, feat_blocks, probe.ms)
    fast_a = fast_host_p50(act_us, act_blocks, probe.ms)
    pr = np.asarray(probe.ms)
    pw, po = np.asarray(paired_with), np.asarray(paired_without)
    return {
        "lics_features_infer_us_p50": round(float(np.median(f)), 1),
        "lics_features_infer_us_p99": round(float(np.percentile(f, 99)), 1),
        "lics_act_us_p50": round(float(np.median(a)), 1),
        "lics_act_us_p99": round(float(np.percentile(a, 99)), 1),
        "lics_features_infer_cpu_us_p50": round(float(np.median(feat_cpu)), 1),
        "lics_act_cpu_us_p50": round(float(np.median(act_cpu)), 1),
        "lics_act_steps": int(a.size),
        "lics_act_us_p50_nomotion": round(float(np.median(po)), 1),
        "lics_motion_cost_ratio": round(float(np.median(pw / po)), 3),
        "lics_motion_cost_ratio_of_p50s": round(float(np.median(pw) / np.median(po)), 3),
        "lics_features_infer_us_p50_fast_host": None if fast_f is None else round(fast_f, 1),
        "lics_act_us_p50_fast_host": None if fast_a is None else round(fast_a, 1),
        "host_probe_ms_p25": round(float(np.percentile(pr, 25)), 3),
        "host_probe_ms_p50": round(float(np.percentile(pr, 50)), 3),
        "host_probe_ms_p75": round(float(np.percentile(pr, 75)), 3),
        "host_probe_count": int(pr.size),
        **{"lics_network_us_p50_%s" % k: round(float(np.median(v)), 1) for k, v in net_us.items()},
        "runtime_loadavg_1min": round(os.getloadavg()[0], 2),
        "lics_runtime_backend": inner.backend,
        "runtime_python": platform.python_version(),
        "runtime_numpy": np.__version__,
        "runtime_onnxruntime": onnxruntime.__version__,
    }
