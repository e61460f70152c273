"""Scaling of the executors for ``lics perf --only lics.executor_perf``: trials per second and per-task overhead.

The same benchmark tasks (FSMT, static plan, 1.6 m/s, generated worlds 0, 1, …; :func:`lics.bench.run_task`)
run on

- ``local1``: this process (:class:`~lics.executor.SerialExecutor`),
- ``local2``: two local worker processes (:class:`~lics.executor.LocalProcessExecutor`),
- ``ray1`` / ``ray2``: a local Ray cluster of 2 CPUs with 1 or 2 tasks in flight
  (:class:`~lics.ray_executor.RayExecutor`).

Every executor first runs one warm-up round (worker start-up, numba kernels, world loading are not timed), then
``rounds`` timed rounds, interleaved across executors so a load change on a shared machine hits them alike; the
reported rate is the median over rounds. The per-task overhead is the wall time per task of a no-op function
through the executor (2 workers), ms. ``ray2_over_local2`` is the target ratio (≥ 0.9: the engine costs next to
nothing).
"""

from __future__ import annotations

import os
import statistics
import tempfile
import time
from typing import Any, Dict, List

__all__ = ["measure"]


def _noop(x: Any) -> Any:
    return x


def _rate(executor: Any, tasks: List[Any]) -> float:
    from lics.bench import run_task

    t0 = time.perf_counter()
    n = sum(1 for _ in executor.run(run_task, tasks))
    return n / (time.perf_counter() - t0)


def _overhead_ms(executor: Any, n: int) -> float:
    list(executor.run(_noop, list(range(8))))  # warm
    t0 = time.perf_counter()
    list(executor.run(_noop, list(range(n))))
    return 1000.0 * (time.perf_counter() - t0) / n


def measure(quick: bool = False) -> Dict[str, Any]:
    """Runs the scaling benchmark (about 1 min; ``quick``: about 20 s). Needs Ray (requirements.txt)."""
    from lics.bench import BenchConfig, expand_tasks, prepare_worlds
    from lics.executor import LocalProcessExecutor, SerialExecutor
    from lics.ray_executor import import_ray

    ray = import_ray()
    worlds, trials, rounds = (4, 1, 1) if quick else (8, 2, 3)
    out: Dict[str, Any] = {}
    with tempfile.TemporaryDirectory(prefix="lics-scaling-") as tmp:
        cfg = BenchConfig(split="0-%d" % (worlds - 1), policies=("fsmt",), speeds=(1.6,), trials=trials,
                          generated_dir=os.path.join(tmp, "worlds"))
        folder, indices = prepare_worlds(cfg)
        tasks = expand_tasks(cfg, folder, indices)
        from lics.ray_executor import RayExecutor

        started_here = not ray.is_initialized()
        t0 = time.perf_counter()
        if started_here:
            ray.init(address="local", num_cpus=2, include_dashboard=False, log_to_driver=False, logging_level="ERROR")
        ray_start_s = time.perf_counter() - t0
        executors = {"local1": SerialExecutor(), "local2": LocalProcessExecutor(2),
                     "ray1": RayExecutor(workers=1), "ray2": RayExecutor(workers=2)}
        try:
            for ex in executors.values():
                _rate(ex, tasks)  # warm-up round
            rates: Dict[str, List[float]] = {k: [] for k in executors}
            for _ in range(rounds):
                for name, ex in executors.items():
                    rates[name].append(_rate(ex, tasks))
            n_noop = 100 if quick else 400
            out["executor_overhead_ms_per_task_local2"] = round(_overhead_ms(executors["local2"], n_noop), 3)
            out["executor_overhead_ms_per_task_ray2"] = round(_overhead_ms(executors["ray2"], n_noop), 3)
        finally:
            for ex in executors.values():
                ex.close()
            if started_here:
                ray.shutdown()
    med = {k: statistics.median(v) for k, v in rates.items()}
    for name, v in med.items():
        out["executor_trials_per_s_%s" % name] = round(v, 3)
    out["executor_ray2_over_local2"] = round(med["ray2"] / med["local2"], 3)
    out["executor_ray2_over_ray1"] = round(med["ray2"] / med["ray1"], 3)
    out["executor_local2_over_local1"] = round(med["local2"] / med["local1"], 3)
    out["executor_rates_by_round"] = {k: [round(x, 3) for x in v] for k, v in rates.items()}
    out["executor_tasks_per_round"] = len(tasks)
    out["executor_rounds"] = rounds
    out["executor_ray_start_s"] = round(ray_start_s, 2)
    out["ray_version"] = ray.__version__
    return out
