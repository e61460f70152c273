"""Behaviour-cloning trainer: MSE on normalised actions, AdamW, warm-up + one-cycle/cosine schedule.

Outputs next to ``out`` (e.g. ``models/lics.pt``):

- ``lics.pt``        the best checkpoint so far (lowest validation loss; training loss without a validation set)
- ``lics.last.pt``   the state after the latest epoch (weights, optimiser, schedule position, history, RNG) for
                     ``--resume``
- ``lics.log.json``  per-epoch history (losses, lr, samples/s) and the final summary
- ``lics.loss.png``  the loss curves

Every file is written to ``NAME.tmp`` and renamed, so an interrupted run loses at most the epoch in progress;
``--resume`` continues from ``.last.pt`` and, being seeded per epoch (shuffling, dropout), gives the same result
as an uninterrupted run.

Under ``torchrun`` (``WORLD_SIZE`` > 1) the same function trains with DistributedDataParallel
(:mod:`lics.learning.distributed`): every rank takes its part of each global batch of ``batch`` samples, the
gradient is that of the global batch, the logged losses are summed over the ranks, and rank 0 alone writes the
files. A global batch with fewer samples than ranks (at most one per epoch) is skipped. Without torchrun the
code path is the single-process one, unchanged.
"""

from __future__ import annotations

import hashlib
import json
import logging
import math
import os
import time
from dataclasses import asdict, dataclass
from typing import Any, Dict, List, Optional, Tuple

import numpy as np
import torch
import torch.nn.functional as F

from lics.data.features import InputSpec
from lics.data.reader import DemoDataset
from lics.fileutil import atomic_write_text
from lics.learning import distributed, fused
from lics.learning.checkpoint import CheckpointError, read_resume_state, save_checkpoint
from lics.learning.dataset import TensorData, batches
from lics.learning.models import ModelConfig, build_model, count_parameters

__all__ = [
    "SCHEDULES", "TrainConfig", "TrainError", "evaluate", "lr_at", "make_optimizer", "output_paths", "train",
    "train_step",
]

log = logging.getLogger(__name__)

SCHEDULES = ("onecycle", "cosine", "constant")


class TrainError(ValueError):
    """Invalid training settings, or a resume that does not match the run."""


@dataclass(frozen=True)
class TrainConfig:
    """Optimisation settings.

    Attributes:
        epochs: passes over the training set.
        batch: samples per step.
        lr: peak learning rate (AdamW).
        weight_decay: AdamW decoupled weight decay.
        schedule: ``onecycle`` (linear warm-up to ``lr`` over ``warmup`` of the steps, then cosine to lr/1000),
            ``cosine`` (the same with a linear warm-up of ``warmup``... to lr/100), or ``constant``.
        warmup: fraction of all steps used for warm-up.
        grad_clip: global gradient-norm clip (0 disables).
        val_frac: fraction of the worlds (or bags) held out for validation.
        split_by: ``world`` or ``bag``.
        seed: seeds the initialisation, the split, the shuffling and the dropout masks.
        threads: torch CPU threads (0 = every core).
        device: ``auto`` (CUDA when present), ``cpu`` or ``cuda``.
        val_batch: batch size for validation.
        init: start from this checkpoint's weights instead of a random initialisation (fine-tuning, e.g. a
            DAgger round on a shipped model); its model config and action scale must be the run's. The
            optimiser and the schedule start afresh.
    """

    epochs: int = 30
    batch: int = 256
    lr: float = 1e-3
    weight_decay: float = 0.01
    schedule: str = "onecycle"
    warmup: float = 0.05
    grad_clip: float = 1.0
    val_frac: float = 0.1
    split_by: str = "world"
    seed: int = 0
    threads: int = 0
    device: str = "auto"
    val_batch: int = 4096
    init: str = ""

    def check(self) -> TrainConfig:
        if self.epochs < 1 or self.batch < 1 or self.val_batch < 1:
            raise TrainError("epochs=%d, batch=%d, val_batch=%d must be >= 1" % (self.epochs, self.batch,
                                                                                  self.val_batch))
        if not (self.lr > 0 and math.isfinite(self.lr)) or self.weight_decay < 0:
            raise TrainError("lr=%r must be > 0 and weight_decay=%r >= 0" % (self.lr, self.weight_decay))
        if self.schedule not in SCHEDULES:
            raise TrainError("schedule %r: use one of %s" % (self.schedule, ", ".join(SCHEDULES)))
        if not 0.0 <= self.warmup < 1.0 or not 0.0 <= self.val_frac < 1.0:
            raise TrainError("warmup=%r and val_frac=%r must be in [0, 1)" % (self.warmup, self.val_frac))
        if self.split_by not in ("world", "bag"):
            raise TrainError("split_by %r: use world or bag" % (self.split_by,))
        if self.device not in ("auto", "cpu", "cuda"):
            raise TrainError("device %r: use auto, cpu or cuda" % (self.device,))
        if self.grad_clip < 0 or self.threads < 0:
            raise TrainError("grad_clip and threads must be >= 0")
        return self


def lr_at(step: int, total: int, config: TrainConfig) -> float:
    """Learning rate of optimiser step ``step`` (0-based) out of ``total``."""
    if config.schedule == "constant" or total <= 1:
        return config.lr
    warm = int(round(config.warmup * total))
    if step < warm:
        return config.lr * (step + 1) / warm
    floor = config.lr / (1000.0 if config.schedule == "onecycle" else 100.0)
    frac = (step - warm) / max(1, total - warm - 1)
    return floor + 0.5 * (config.lr - floor) * (1.0 + math.cos(math.pi * min(1.0, frac)))


def output_paths(out: str) -> Dict[str, str]:
    """The files a run writes next to ``out``."""
    stem = out[:-3] if out.endswith(".pt") else out
    return {"best": out, "last": stem + ".last.pt", "log": stem + ".log.json", "png": stem + ".loss.png"}


def _plot(history: List[Dict[str, Any]], path: str, title: str) -> None:
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:  # pragma: no cover
        log.warning("matplotlib missing: no loss plot")
        return
    ep = [h["epoch"] for h in history]
    fig, ax = plt.subplots(figsize=(6, 4), dpi=100)
    ax.plot(ep, [h["train_loss"] for h in history], "o-", label="train")
    if any(h.get("val_loss") is not None for h in history):
        ax.plot(ep, [h.get("val_loss") for h in history], "s-", label="validation")
    ax.set_xlabel("epoch")
    ax.set_ylabel("MSE (normalised v, ω)")
    ax.set_yscale("log")
    ax.grid(True, which="both", alpha=0.3)
    ax.set_title(title)
    ax.legend()
    fig.tight_layout()
    tmp = path + ".tmp.png"
    fig.savefig(tmp)
    plt.close(fig)
    os.replace(tmp, path)


def _device(name: str, local_rank: int = 0, ranks: int = 1) -> torch.device:
    if name == "auto":
        name = "cuda" if torch.cuda.is_available() else "cpu"
    if name == "cuda" and not torch.cuda.is_available():
        raise TrainError("device cuda requested but torch sees no CUDA device")
    if name == "cuda" and ranks > 1:
        return torch.device("cuda", local_rank)
    return torch.device(name)


@torch.no_grad()
def evaluate(model: torch.nn.Module, data: TensorData, batch: int = 4096) -> Tuple[float, float, float]:
    """Mean squared error on normalised actions: (both, v only, ω only)."""
    if len(data) == 0:
        return float("nan"), float("nan"), float("nan")
    was = model.training
    model.eval()
    se = torch.zeros(2, dtype=torch.float64)
    for scan, goal, target in batches(data, batch, shuffle=False):
        out = model(scan, goal).float()
        se += ((out - target) ** 2).sum(dim=0).double().cpu()
    model.train(was)
    mse = (se / len(data)).tolist()
    return float(sum(mse) / 2.0), float(mse[0]), float(mse[1])


def make_optimizer(model: torch.nn.Module, config: TrainConfig) -> torch.optim.Optimizer:
    """AdamW (the fused single-kernel implementation where torch has one for the device)."""
    try:
        return torch.optim.AdamW(model.parameters(), lr=config.lr, weight_decay=config.weight_decay, fused=True)
    except (RuntimeError, TypeError, ValueError):
        return torch.optim.AdamW(model.parameters(), lr=config.lr, weight_decay=config.weight_decay)


def train_step(model: torch.nn.Module, opt: torch.optim.Optimizer, scan: torch.Tensor, goal: torch.Tensor,
               target: torch.Tensor, lr: float, grad_clip: float) -> torch.Tensor:
    """One optimiser step on a batch (``scan`` (B, H), ``goal`` (B, 2), ``target`` (B, 2)); returns the loss."""
    loss = F.mse_loss(model(scan, goal), target)
    _descend(model, opt, loss, lr, grad_clip)
    return loss.detach()


def _descend(net: torch.nn.Module, opt: torch.optim.Optimizer, loss: torch.Tensor, lr: float,
             grad_clip: float) -> None:
    """Back-propagates ``loss`` and takes one optimiser step at ``lr`` (gradient-norm clip when > 0)."""
    for g in opt.param_groups:
        g["lr"] = lr
    opt.zero_grad(set_to_none=True)
    loss.backward()
    if grad_clip > 0:
        torch.nn.utils.clip_grad_norm_(net.parameters(), grad_clip)
    opt.step()


def _sharded_step(net: torch.nn.Module, opt: torch.optim.Optimizer, scan: torch.Tensor, goal: torch.Tensor,
                  target: torch.Tensor, lr: float, grad_clip: float, ctx: distributed.DistContext) -> torch.Tensor:
    """:func:`train_step` of one rank on its part of a global batch; returns its summed squared error.

    The loss is ``ranks / (2 B)`` times the rank's summed squared error, so DDP's average over ranks is the
    gradient of the mean over the global batch of ``B`` samples (as one process would compute it).
    """
    part = distributed.shard(int(target.shape[0]), ctx)
    sq = F.mse_loss(net(scan[part], goal[part]), target[part], reduction="sum")
    _descend(net, opt, sq * (ctx.world_size / (2.0 * int(target.shape[0]))), lr, grad_clip)
    return sq.detach()


def _fingerprint(ds: DemoDataset) -> str:
    h = hashlib.sha1()
    h.update(str(len(ds)).encode())
    for b in ds.bags:
        h.update(("%s|%s\n" % (b.get("name"), b.get("samples"))).encode())
    return h.hexdigest()


def _warm_start(model: torch.nn.Module, path: str, mc: ModelConfig, scale: Tuple[float, float]) -> None:
    """Loads the weights of checkpoint ``path`` into ``model`` (TrainConfig.init).

    Raises:
        TrainError: a checkpoint of another model config or action scale (named), or one that does not load.
    """
    from lics.learning.checkpoint import load_checkpoint

    try:
        ck = load_checkpoint(path)
    except CheckpointError as exc:
        raise TrainError("--init %s" % exc) from None
    ours, theirs = mc.to_dict(), ck.config.to_dict()
    if theirs != ours:
        diff = ", ".join("%s=%r (the run: %r)" % (k, theirs.get(k), ours.get(k)) for k in sorted(ours)
                         if ours.get(k) != theirs.get(k))
        raise TrainError("--init %s has another model config: %s; train with the same --arch / --model-opt"
                         % (path, diff))
    if (ck.max_v, ck.max_w) != (float(scale[0]), float(scale[1])):
        raise TrainError("--init %s scales actions by (%g, %g), the data by (%g, %g); its outputs would mean "
                         "other speeds" % (path, ck.max_v, ck.max_w, scale[0], scale[1]))
    model.load_state_dict(ck.model.state_dict())


def train(ds: DemoDataset, out: str, model_config: Optional[ModelConfig] = None,
          config: Optional[TrainConfig] = None, resume: bool = False, progress: bool = True,
          lookahead: Optional[float] = None, stop_after: Optional[int] = None) -> Dict[str, Any]:
    """Trains a network on ``ds`` and writes the checkpoint files (see the module docstring).

    Args:
        ds: the demonstrations.
        out: best-checkpoint path (``models/NAME.pt``).
        model_config: architecture; ``beams`` and ``laser_clip`` are taken from the data set's spec.
        config: optimisation settings.
        resume: continue from ``out``'s ``.last.pt`` (an error when it does not match this run).
        progress: tqdm bars on stderr.
        lookahead: L recorded in the checkpoint (default: the data set's).
        stop_after: run at most this many epochs in this call (the schedule still spans ``config.epochs``);
            ``resume=True`` continues later, e.g. to train in time slices.

    Returns:
        The summary (also in the JSON log): best epoch and losses, samples/s, parameter count, files.
    """
    config = (config or TrainConfig()).check()
    spec = ds.spec
    mc = model_config or ModelConfig()
    mc = ModelConfig.from_dict({**mc.to_dict(), "beams": spec.beams, "laser_clip": spec.laser_clip})
    spec = InputSpec(spec.beams, spec.laser_clip, float(lookahead) if lookahead else spec.lookahead).check()
    if len(ds) == 0:
        raise TrainError("the data set is empty")
    paths = output_paths(out)
    dctx = distributed.from_env()
    device = _device(config.device, dctx.local_rank, dctx.world_size)
    torch.set_num_threads(config.threads or max(1, (os.cpu_count() or 1) // dctx.local_world_size))
    fused.set_threads(torch.get_num_threads())
    created_group = distributed.init(dctx, device.type)
    try:
        return _train(ds, paths, mc, spec, config, dctx, device, resume, progress, stop_after)
    finally:
        distributed.shutdown(created_group)


def _train(ds: DemoDataset, paths: Dict[str, str], mc: ModelConfig, spec: InputSpec, config: TrainConfig,
           dctx: distributed.DistContext, device: torch.device, resume: bool, progress: bool,
           stop_after: Optional[int]) -> Dict[str, Any]:
    main = dctx.is_main

    scale = ds.action_scale()
    train_idx, val_idx = ds.split(config.val_frac, by=config.split_by, seed=config.seed)
    if len(train_idx) == 0:
        raise TrainError("no training samples left after holding out val_frac=%g" % config.val_frac)
    tr = TensorData.from_dataset(ds, scale, train_idx, device=str(device))
    va = TensorData.from_dataset(ds, scale, val_idx, device=str(device))
    steps_per_epoch = max(1, math.ceil(len(tr) / config.batch))
    total_steps = steps_per_epoch * config.epochs

    torch.manual_seed(config.seed)
    model = build_model(mc).to(device)
    opt = make_optimizer(model, config)
    history: List[Dict[str, Any]] = []
    best = {"val": math.inf, "epoch": 0}
    start_epoch = 1
    step = 0
    fingerprint = _fingerprint(ds)
    if resume and os.path.exists(paths["last"]):
        state = read_resume_state(paths["last"])
        r = state["resume"]
        if r.get("fingerprint") != fingerprint:
            raise TrainError("%s was trained on other data (%s); remove it or drop --resume" % (paths["last"],
                                                                                               r.get("data_desc")))
        if state["model_config"] != mc.to_dict():
            raise TrainError("%s has another model config; remove it or drop --resume" % paths["last"])
        keep = ("epochs", "batch", "lr", "schedule", "warmup", "seed", "val_frac", "split_by")
        diff = [k for k in keep if r["train_config"].get(k) != asdict(config)[k]]
        if diff:
            raise TrainError("%s was run with other %s; use the same settings to resume" % (paths["last"],
                                                                                           ", ".join(diff)))
        model.load_state_dict(state["state_dict"])
        opt.load_state_dict(r["optimizer"])
        history = list(r["history"])
        best = dict(r["best"])
        start_epoch = int(r["epoch"]) + 1
        step = int(r["step"])
        torch.set_rng_state(r["torch_rng"])
        if main:
            log.info("resuming %s at epoch %d/%d", paths["last"], start_epoch, config.epochs)
    elif resume and main:
        log.info("--resume: no %s yet, starting from scratch", paths["last"])
    if config.init and start_epoch == 1:
        _warm_start(model, config.init, mc, scale)
        if main:
            log.info("--init: starting from the weights of %s", config.init)

    data_summary = ds.summary()
    val_bags = sorted(set(ds.bag_index[val_idx].tolist())) if len(val_idx) else []
    val_worlds = sorted({str(ds.bags[i].get("world")) for i in val_bags if ds.bags[i].get("world")})
    data_summary.update({"train_samples": len(tr), "val_samples": len(va), "split_by": config.split_by,
                         "val_worlds": val_worlds})
    n_params = count_parameters(model)
    summary: Dict[str, Any] = {"arch": mc.arch, "parameters": n_params, "device": str(device),
                               "threads": torch.get_num_threads(), "files": paths}
    net: torch.nn.Module = model
    if dctx.enabled:
        from torch.nn.parallel import DistributedDataParallel

        net = DistributedDataParallel(model, device_ids=[device.index] if device.type == "cuda" else None)
        summary["ranks"] = dctx.world_size
    if device.type == "cpu":
        fused.warmup()
    bar_cls = None
    if progress and main:
        from tqdm import tqdm

        bar_cls = tqdm
    last_epoch = config.epochs if stop_after is None else min(config.epochs, start_epoch - 1 + int(stop_after))
    for epoch in range(start_epoch, last_epoch + 1):
        net.train()
        rank_offset = 7_000_003 * dctx.rank  # each rank its own dropout masks; rank 0 = one process
        fused.seed(config.seed * 100003 + epoch + rank_offset)
        torch.manual_seed(config.seed * 7919 + epoch + rank_offset)  # other randomness: reproducible per epoch
        gen = torch.Generator().manual_seed(config.seed * 1000 + epoch)
        it = batches(tr, config.batch, shuffle=True, generator=gen)
        bar = bar_cls(it, total=steps_per_epoch, desc="epoch %d/%d" % (epoch, config.epochs), unit="batch",
                      dynamic_ncols=True, leave=False) if bar_cls else it
        t0 = time.perf_counter()
        loss_sum, seen = 0.0, 0
        for scan, goal, target in bar:
            lr = lr_at(step, total_steps, config)
            b = int(target.shape[0])
            if dctx.enabled:
                if b >= dctx.world_size:
                    sq = _sharded_step(net, opt, scan, goal, target, lr, config.grad_clip, dctx)
                    loss_sum += float(sq) / 2.0
                    seen += len(range(b)[distributed.shard(b, dctx)])
                step += 1
            else:
                loss = train_step(model, opt, scan, goal, target, lr, config.grad_clip)
                step += 1
                loss_sum += float(loss) * b
                seen += b
            if bar_cls and step % 10 == 0:
                bar.set_postfix(loss="%.4f" % (loss_sum / max(1, seen)), lr="%.1e" % lr)
        if dctx.enabled:
            loss_sum, seen_all = distributed.sum_across([loss_sum, seen], dctx, device=_collective_device(device))
            seen = int(round(seen_all))
        train_time = time.perf_counter() - t0
        if bar_cls:
            bar.close()
        train_loss = loss_sum / max(1, seen)
        if not math.isfinite(train_loss):
            raise TrainError("epoch %d: the training loss is %r (diverged); lower --lr" % (epoch, train_loss))
        val, val_v, val_w = evaluate(model, va, config.val_batch)
        rec = {"epoch": epoch, "train_loss": train_loss, "val_loss": val if len(va) else None,
               "val_mse_v": val_v if len(va) else None, "val_mse_w": val_w if len(va) else None,
               "lr": lr_at(max(0, step - 1), total_steps, config), "train_s": round(train_time, 3),
               "samples_per_s": round(seen / train_time, 1) if train_time > 0 else None}
        history.append(rec)
        crit = val if len(va) else train_loss
        training_info = {"epochs": config.epochs, "epoch": epoch, "best_epoch": best["epoch"],
                         "config": asdict(config), "history": history, "parameters": n_params}
        if crit < best["val"]:
            best = {"val": crit, "epoch": epoch}
            training_info["best_epoch"] = epoch
            if main:
                save_checkpoint(paths["best"], model, mc, spec, scale[0], scale[1], data=data_summary,
                                training=training_info)
        resume_state = {"epoch": epoch, "step": step, "optimizer": opt.state_dict(), "history": history,
                        "best": best, "torch_rng": torch.get_rng_state(), "train_config": asdict(config),
                        "fingerprint": fingerprint, "data_desc": "%d samples, %d bags" % (len(ds), len(ds.bags))}
        summary.update({"epochs_done": epoch, "best_epoch": best["epoch"], "best_loss": best["val"],
                        "history": history, "data": {k: v for k, v in data_summary.items() if k != "bag_names"},
                        "train_samples_per_s": _median([h["samples_per_s"] for h in history])})
        if main:
            save_checkpoint(paths["last"], model, mc, spec, scale[0], scale[1], data=data_summary,
                            training=training_info, resume=resume_state)
            atomic_write_text(paths["log"], json.dumps(summary, indent=1, sort_keys=True))
            _plot(history, paths["png"], "%s (%d params)" % (mc.arch, n_params))
            log.info("epoch %d: train %.5f val %s (%.0f samples/s)", epoch, train_loss,
                     "%.5f" % val if len(va) else "-", rec["samples_per_s"] or 0)
    if start_epoch > config.epochs:  # resumed a finished run
        summary.update({"epochs_done": config.epochs, "best_epoch": best["epoch"], "best_loss": best["val"],
                        "history": history,
                        "train_samples_per_s": _median([h["samples_per_s"] for h in history])})
    distributed.barrier(dctx)
    if main and not os.path.exists(paths["best"]):
        raise CheckpointError("%s was not written" % paths["best"])
    # the run time (robot, node, benchmarks) loads NAME.onnx + NAME.runtime.json (+ NAME.runtime.npz): keep them
    # in step with NAME.pt
    if main:  # rank 0 alone writes files
        from lics.learning.export import ExportError, export_runtime

        try:
            summary["runtime"] = export_runtime(paths["best"])
        except ExportError as exc:
            raise CheckpointError("%s: the run-time export failed: %s" % (paths["best"], exc)) from None
    return summary


def _collective_device(device: torch.device) -> str:
    """Where the tensors of a collective live: the GPU for nccl, the CPU for gloo."""
    return str(device) if device.type == "cuda" else "cpu"


def _median(xs: List[Optional[float]]) -> Optional[float]:
    v = [x for x in xs if x is not None]
    return float(np.median(v)) if v else None
