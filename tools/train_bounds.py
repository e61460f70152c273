"""tools/train_bounds.py — how fast the default model can train on the host it runs on (target: 3,000 samples/s).

Times the training step of ``lics perf`` (``lics.learning.perf.measure_training``: default Transformer, AdamW,
dropout, gradient clipping, synthetic data) in fresh processes, the set repeated in interleaved rounds so a busy
host penalises every variant alike:

- ``shipped``: what ``lics train`` does, one process, every core, batch 256;
- ``independent``: one single-threaded process per core (two here) started together, batch 128 each, that
  never exchange a gradient: an upper bound for any data-parallel trainer on these cores (a real one must
  also synchronise every step, and then waits for the slower process); their rates are added;
- ``bf32``: the shipped step with ``torch.set_float32_matmul_precision("medium")`` (float32 matmuls on the CPU's
  AMX bf16 units through oneDNN);
- ``batch1024``: the shipped step with four times the batch (fewer, larger operations).

A real synchronous data-parallel trainer (one single-threaded process per core over shared memory, gradients
summed in rank order, one optimiser step) was built and measured here at commit 774cee3 and then removed, because
it gained only 5–10 % (``models/reproduce/train_bounds_774cee3.json``, variant ``data_parallel``).

    .venv/bin/python tools/train_bounds.py --rounds 3 --out build/bench/train_bounds.json
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import os
import sys
from typing import Any, Dict, List

import numpy as np

VARIANTS = ("shipped", "independent", "bf32", "batch1024")


def _worker(queue, barrier, batch: int, threads: int, precision: str) -> None:
    import torch

    from lics.learning.perf import measure_training

    torch.set_float32_matmul_precision(precision)
    res = measure_training(batch=batch, threads=threads, on_ready=barrier.wait)
    queue.put(res)


def _run(ctx, n: int, batch: int, threads: int, precision: str = "highest") -> List[Dict[str, Any]]:
    queue = ctx.Queue()
    barrier = ctx.Barrier(n)
    procs = [ctx.Process(target=_worker, args=(queue, barrier, batch, threads, precision)) for _ in range(n)]
    for p in procs:
        p.start()
    out = [queue.get(timeout=600) for _ in procs]
    for p in procs:
        p.join()
        if p.exitcode:
            raise RuntimeError("a measuring process exited with %d" % p.exitcode)
    return out


def measure(rounds: int) -> Dict[str, Any]:
    ctx = mp.get_context("spawn")
    cores = os.cpu_count() or 1
    rates: Dict[str, List[float]] = {v: [] for v in VARIANTS}
    loads: List[float] = []
    for _ in range(rounds):
        rates["shipped"].append(_run(ctx, 1, 256, cores)[0]["train_samples_per_s"])
        rates["independent"].append(sum(r["train_samples_per_s"] for r in _run(ctx, cores, 128, 1)))
        rates["bf32"].append(_run(ctx, 1, 256, cores, "medium")[0]["train_samples_per_s"])
        rates["batch1024"].append(_run(ctx, 1, 1024, cores)[0]["train_samples_per_s"])
        loads.append(round(os.getloadavg()[0], 2))
    out: Dict[str, Any] = {"target_samples_per_s": 3000, "rounds": rounds, "cores": cores, "loadavg_1min": loads}
    for v, xs in rates.items():
        out[v] = {"samples_per_s": [round(x, 1) for x in xs], "median": round(float(np.median(xs)), 1)}
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=3, help="interleaved rounds of all variants (default 3)")
    ap.add_argument("--out", default="", help="also write the JSON here")
    args = ap.parse_args(argv)
    if args.rounds < 1:
        ap.error("--rounds %d: need at least 1" % args.rounds)
    text = json.dumps(measure(args.rounds), indent=1)
    if args.out:
        os.makedirs(os.path.dirname(os.path.abspath(args.out)), exist_ok=True)
        with open(args.out + ".tmp", "w") as f:
            f.write(text + "\n")
        os.replace(args.out + ".tmp", args.out)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
