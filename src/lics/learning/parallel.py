"""Synchronous data-parallel training on one CPU: one single-threaded process per core, over shared memory.

Why: at this model's sizes (36 tokens of width 32, attention heads of 8) torch's intra-op threads scale badly —
on two cores the fused attention gains 1.3×, the concatenations lose 4×, and every operation ends in a barrier
that a descheduled vCPU stretches. Two single-threaded processes that each take half of the batch do not share
anything inside a step (``tools/train_bounds.py`` measures both ways).

One optimiser step with ``world`` processes (rank 0 is the trainer itself, ranks 1.. are helpers started with
``spawn``):

1. every process takes its rows of the same global batch (``batches(..., shard=(rank, world))``, the same
   permutation from the same seed) and back-propagates its share of the batch's MSE (sum of squared errors over
   ``2 · batch``) into its own gradient slot in shared memory;
2. rank 0 waits for the helpers, adds their slots to its own in rank order, clips and steps the optimiser on
   the parameters, which live in shared memory, so the helpers read the new weights;
3. rank 0 lets the helpers go on.

The gradient is the whole batch's, summed in a fixed order, so a run is reproducible for a given number of
processes (each rank has its own dropout stream, :func:`lics.learning.fused.seed`); it differs from a
single-process run only in the dropout masks and in rounding. A helper that dies is noticed within
:data:`POLL_S` and raises :class:`ParallelError` in the trainer; helpers exit when the trainer does.
"""

from __future__ import annotations

import os
import signal
from typing import Any, Dict, List, Optional, Sequence

import torch
import torch.multiprocessing as tmp
import torch.nn.functional as F

from lics.learning import fused
from lics.learning.dataset import TensorData, batches, shard_bounds

__all__ = ["POLL_S", "DataParallel", "ParallelError", "shard_loss"]

POLL_S = 0.5  # s between liveness checks while waiting for another process
_STOP, _EPOCH = 0, 1


class ParallelError(RuntimeError):
    """A training process died or could not start."""


def shard_loss(model: torch.nn.Module, scan: torch.Tensor, goal: torch.Tensor, target: torch.Tensor,
               total: int) -> Optional[torch.Tensor]:
    """This process's share of the batch's MSE: squared errors of its rows summed, over ``2 · total`` (the MSE
    itself when the shard is the whole batch); None for an empty shard."""
    if target.shape[0] == 0:
        return None
    return F.mse_loss(model(scan, goal), target, reduction="sum") / float(target.shape[1] * total)


def _grad_views(params: Sequence[torch.Tensor], flat: torch.Tensor) -> List[torch.Tensor]:
    views, off = [], 0
    for p in params:
        n = p.numel()
        views.append(flat[off:off + n].view_as(p))
        off += n
    return views


def _backward_into(params: Sequence[torch.nn.Parameter], grads: Sequence[torch.Tensor], slot: torch.Tensor,
                   loss: Optional[torch.Tensor]) -> None:
    # autograd accumulates in place into an existing .grad, so the gradient lands in the shared slot
    slot.zero_()
    for p, g in zip(params, grads):
        p.grad = g
    if loss is not None:
        loss.backward()
        slot[-1] = loss.detach()


def _wait(sem, proc=None, parent: int = 0) -> bool:
    """Acquires ``sem``; False when the peer is gone (a helper ``proc`` died, or the trainer ``parent``)."""
    while not sem.acquire(timeout=POLL_S):
        if proc is not None and not proc.is_alive():
            return False
        if parent and os.getppid() != parent:
            return False
    return True


def _helper(rank: int, world: int, model_config: Dict[str, Any], shared: List[torch.Tensor], data: TensorData,
            slots: torch.Tensor, ctrl: torch.Tensor, go, done, batch: int, parent: int) -> None:
    from lics.learning.models import ModelConfig, build_model

    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the trainer handles Ctrl-C and stops us
    torch.set_num_threads(1)
    fused.set_threads(1)
    model = build_model(ModelConfig.from_dict(model_config)).train()
    params = list(model.parameters())
    for p, s in zip(params, shared):
        p.data = s  # the trainer's parameters, in shared memory
    grads = _grad_views(params, slots[rank])
    fused.warmup()
    n = len(data)
    while _wait(go, parent=parent):
        cmd, gen_seed, fused_seed, torch_seed, drop_last = ctrl.tolist()
        if cmd == _STOP:
            return
        fused.seed(fused_seed, stream=rank)
        torch.manual_seed(torch_seed + 104729 * rank)
        it = batches(data, batch, shuffle=True, generator=torch.Generator().manual_seed(gen_seed),
                     drop_last=bool(drop_last), shard=(rank, world))
        for k, (scan, goal, target) in enumerate(it):
            _backward_into(params, grads, slots[rank], shard_loss(model, scan, goal, target,
                                                                  min(batch, n - k * batch)))
            done.release()
            if not _wait(go, parent=parent) or int(ctrl[0]) == _STOP:
                return


class DataParallel:
    """``world`` training processes on one CPU (see the module docstring); rank 0 is the calling process.

    Usage: ``start_epoch`` before each pass over the data, then one ``step`` per batch of
    ``batches(data, batch, shuffle=True, generator=<seeded like start_epoch's gen_seed>, shard=self.shard)``;
    ``close`` (or the context manager) at the end.
    """

    def __init__(self, model: torch.nn.Module, data: TensorData, world: int, batch: int) -> None:
        if world < 2:
            raise ValueError("DataParallel needs world >= 2 processes (got %d)" % world)
        self.world, self.batch, self.data = int(world), int(batch), data
        self.params = list(model.parameters())
        model.share_memory()
        for t in (data.scans, data.goals, data.targets):
            t.share_memory_()
        n = sum(p.numel() for p in self.params)
        self.slots = torch.zeros(self.world, n + 1).share_memory_()  # gradients, then the shard's loss
        self.ctrl = torch.zeros(5, dtype=torch.int64).share_memory_()
        self.grads = _grad_views(self.params, self.slots[0])
        self.shard = (0, self.world)
        ctx = tmp.get_context("spawn")
        self.go = [ctx.Semaphore(0) for _ in range(self.world - 1)]
        self.done = [ctx.Semaphore(0) for _ in range(self.world - 1)]
        shared = [p.detach() for p in self.params]
        cfg = model.cfg.to_dict()
        self.procs = []
        try:
            for r in range(1, self.world):
                p = ctx.Process(target=_helper, name="lics-train-%d" % r, daemon=True,
                                args=(r, self.world, cfg, shared, data, self.slots, self.ctrl, self.go[r - 1],
                                      self.done[r - 1], self.batch, os.getpid()))
                p.start()
                self.procs.append(p)
        except Exception as exc:
            self.close()
            raise ParallelError("could not start %d training processes: %s" % (self.world, exc)) from exc

    def start_epoch(self, gen_seed: int, fused_seed: int, torch_seed: int, drop_last: bool = False) -> None:
        """Starts the helpers on a pass over the data (the seeds of the trainer's own epoch)."""
        self._check()
        self.ctrl.copy_(torch.tensor([_EPOCH, gen_seed, fused_seed, torch_seed, int(drop_last)]))
        for s in self.go:
            s.release()

    def step(self, model: torch.nn.Module, opt: torch.optim.Optimizer, scan: torch.Tensor, goal: torch.Tensor,
             target: torch.Tensor, total: int, lr: float, grad_clip: float) -> torch.Tensor:
        """One optimiser step on the global batch of ``total`` samples whose rank-0 rows are given; returns the
        batch's loss."""
        for g in opt.param_groups:
            g["lr"] = lr
        _backward_into(self.params, self.grads, self.slots[0], shard_loss(model, scan, goal, target, total))
        mine = self.slots[0]
        for r in range(1, self.world):
            if not _wait(self.done[r - 1], self.procs[r - 1]):
                self._check()
            mine.add_(self.slots[r])
        loss = mine[-1].clone()
        if grad_clip > 0:
            torch.nn.utils.clip_grad_norm_(self.params, grad_clip)
        opt.step()
        for s in self.go:
            s.release()
        return loss

    def _check(self) -> None:
        dead = [(r + 1, p.exitcode) for r, p in enumerate(self.procs) if not p.is_alive()]
        if dead:
            self.close()
            raise ParallelError("training process(es) %s died (exit code %s); their traceback is above"
                                % (", ".join(str(r) for r, _ in dead), ", ".join(str(c) for _, c in dead)))

    def close(self) -> None:
        """Stops and joins the helpers (idempotent)."""
        self.ctrl[0] = _STOP
        for s in self.go:
            s.release()
        for p in self.procs:
            p.join(timeout=10.0)
            if p.is_alive():
                p.terminate()
                p.join(timeout=5.0)
        self.procs = [p for p in self.procs if p.exitcode is None]
        for p in self.params:
            p.grad = None

    def __enter__(self) -> DataParallel:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
