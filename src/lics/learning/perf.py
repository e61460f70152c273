"""Micro-benchmarks of the learned policy for ``lics perf``.

- ``lics_infer_us_p50`` / ``lics_infer_us_p99``: latency of one batch-1 network evaluation (cleaned scan +
  goal -> normalised action) on one thread with the fastest back-end, µs; ``lics_infer_backend`` names it,
  ``lics_infer_eager_ratio`` is eager torch's p50 divided by it, ``lics_infer_us_p50_<backend>`` gives each.
  Back-ends are timed in interleaved rounds so a busy machine penalises them alike.
  These are the torch-side back-ends, the ONNX one with the complete graph.
- (the whole ``LicsPolicy.act()``, features + inference and the network in the split form the run time runs,
  torch-free: :mod:`lics.inference.perf`, ``lics_network_us_p50_split``.)
- ``train_samples_per_s``: training throughput of the default Transformer (batch 256, AdamW, dropout, grad
  clipping, all cores), samples/s of wall time, on synthetic data: the median of a few rounds
  (``train_samples_per_s_best`` the fastest round; ``train_loadavg_1min`` the machine's load, because on a
  shared 2-core machine other processes halve it easily).

The network is ``models/lics.pt`` when it exists (``lics_infer_model``), else a randomly initialised default
model (same cost).
"""

from __future__ import annotations

import os
import time
from typing import Any, Callable, Dict, Optional

import numpy as np
import torch

__all__ = ["measure", "measure_inference", "measure_training"]

DEFAULT_CHECKPOINT = "models/lics.pt"


def _model():
    from lics.learning.checkpoint import load_checkpoint
    from lics.learning.models import ModelConfig, build_model

    if os.path.exists(DEFAULT_CHECKPOINT):
        ck = load_checkpoint(DEFAULT_CHECKPOINT)
        return ck.model, DEFAULT_CHECKPOINT
    torch.manual_seed(0)
    cfg = ModelConfig()
    model = build_model(cfg).eval()
    return model, "random-init"


def measure_inference(quick: bool = False) -> Dict[str, Any]:
    from lics.learning.export import AUTO_ORDER, available_backends, make_runner, time_runner

    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        model, name = _model()
        beams = model.cfg.beams
        runners = {b: make_runner(model, beams, backend=b) for b in available_backends()}
        rounds, calls = (2, 200) if quick else (4, 500)
        lat: Dict[str, list] = {b: [] for b in runners}
        for _ in range(rounds):
            for b, r in runners.items():
                lat[b].append(time_runner(r, beams, calls=calls, warmup=50))
        p50 = {b: float(np.median(np.concatenate(v))) for b, v in lat.items()}
        best = min(p50, key=p50.get)
        us = np.concatenate(lat[best])
        out: Dict[str, Any] = {
            "lics_infer_us_p50": round(p50[best], 1),
            "lics_infer_us_p99": round(float(np.percentile(us, 99)), 1),
            "lics_infer_backend": best,
            "lics_infer_eager_ratio": round(p50["torch"] / p50[best], 2),
            "lics_infer_model": name,
            "lics_infer_auto_order": ",".join(AUTO_ORDER),
        }
        for b, v in p50.items():
            out["lics_infer_us_p50_%s" % b] = round(v, 1)
        return out
    finally:
        torch.set_num_threads(threads)


def measure_training(quick: bool = False, batch: int = 256, threads: Optional[int] = None,
                     on_ready: Optional[Callable[[], None]] = None) -> Dict[str, Any]:
    """Training throughput (see the module docstring) on ``threads`` threads (default every core);
    ``on_ready`` is called after the warm-up steps, just before the timed rounds (``tools/train_bounds.py``
    starts concurrent measurements together with it)."""
    from lics.learning import fused
    from lics.learning.dataset import TensorData, batches, synthetic_dataset
    from lics.learning.models import ModelConfig, build_model
    from lics.learning.train import TrainConfig, make_optimizer, train_step

    saved_threads = torch.get_num_threads()
    torch.set_num_threads(threads or os.cpu_count() or 1)
    try:
        rounds, per_round = (2, 3) if quick else (3, 6)
        ds = synthetic_dataset(batch * (rounds * per_round + 2))
        data = TensorData.from_dataset(ds, ds.action_scale())
        torch.manual_seed(0)
        model = build_model(ModelConfig()).train()
        opt = make_optimizer(model, TrainConfig())
        fused.set_threads(torch.get_num_threads())
        fused.warmup()
        fused.seed(0)
        it = batches(data, batch, shuffle=True, generator=torch.Generator().manual_seed(0), drop_last=True)
        for _ in range(2):  # warm-up steps
            train_step(model, opt, *next(it), 1e-3, 1.0)
        if on_ready is not None:
            on_ready()
        rates = []
        for _ in range(rounds):
            t0 = time.perf_counter()
            for _ in range(per_round):
                train_step(model, opt, *next(it), 1e-3, 1.0)
            rates.append(per_round * batch / (time.perf_counter() - t0))
        return {"train_samples_per_s": round(float(np.median(rates)), 1),
                "train_samples_per_s_best": round(float(max(rates)), 1), "train_batch": batch,
                "train_threads": torch.get_num_threads(), "train_loadavg_1min": round(os.getloadavg()[0], 2)}
    finally:
        torch.set_num_threads(saved_threads)


def measure(quick: bool = False) -> Dict[str, Any]:
    """All learning benchmarks (about 8 s quick, 15 s full on 2 cores)."""
    out = measure_inference(quick)
    out.update(measure_training(quick))
    return out
