"""Training on several processes: ``torchrun`` and DistributedDataParallel (gloo on CPU, nccl on CUDA).

``torchrun`` starts one process per rank and sets ``RANK``, ``WORLD_SIZE``, ``LOCAL_RANK`` and
``LOCAL_WORLD_SIZE``; :func:`from_env` reads them (one process, rank 0 of 1, without them). The trainer then

- gives every rank the same shuffled order of the training set (the same seeded generator) and each rank its
  contiguous part of every global batch (:func:`shard`), so the global batch is the single-process one;
- scales each rank's summed loss so that DDP's gradient average is the gradient of the global batch mean;
- writes checkpoints, the log and the plot on rank 0 only.

Multi-node runs use torchrun's own rendezvous, e.g. on each of two nodes::

    torchrun --nnodes 2 --nproc-per-node 8 --rdzv-backend c10d --rdzv-endpoint HEAD:29400 \\
        -m lics.cli train --data data/demos.npz --out models/lics.pt
"""

from __future__ import annotations

import contextlib
import os
import sys
from dataclasses import dataclass
from typing import Iterator, List, Sequence

__all__ = ["DistContext", "DistError", "barrier", "from_env", "init", "main_rank_first", "shard", "shutdown",
           "sum_across", "torchrun_argv"]

ENV = ("RANK", "WORLD_SIZE", "LOCAL_RANK", "LOCAL_WORLD_SIZE")


class DistError(ValueError):
    """Inconsistent torchrun environment or launcher settings."""


@dataclass(frozen=True)
class DistContext:
    """Where this process stands among the ranks of a run."""

    rank: int = 0
    world_size: int = 1
    local_rank: int = 0
    local_world_size: int = 1

    @property
    def enabled(self) -> bool:
        return self.world_size > 1

    @property
    def is_main(self) -> bool:
        return self.rank == 0

    def check(self) -> DistContext:
        if self.world_size < 1 or not 0 <= self.rank < self.world_size:
            raise DistError("RANK=%d, WORLD_SIZE=%d: need 0 <= RANK < WORLD_SIZE" % (self.rank, self.world_size))
        if self.local_world_size < 1 or not 0 <= self.local_rank < self.local_world_size:
            raise DistError("LOCAL_RANK=%d, LOCAL_WORLD_SIZE=%d: need 0 <= LOCAL_RANK < LOCAL_WORLD_SIZE"
                            % (self.local_rank, self.local_world_size))
        return self


def from_env() -> DistContext:
    """The torchrun variables of this process; rank 0 of 1 when ``WORLD_SIZE`` is not set."""
    if "WORLD_SIZE" not in os.environ:
        return DistContext()
    values = {}
    for name in ENV:
        raw = os.environ.get(name, "0" if name.endswith("RANK") else os.environ.get("WORLD_SIZE", "1"))
        try:
            values[name] = int(raw)
        except ValueError:
            raise DistError("%s=%r is not an integer (set by torchrun)" % (name, raw)) from None
    return DistContext(values["RANK"], values["WORLD_SIZE"], values["LOCAL_RANK"],
                       values["LOCAL_WORLD_SIZE"]).check()


def init(ctx: DistContext, device_type: str) -> bool:
    """Joins the process group (nccl for ``cuda``, else gloo); True when this call created it."""
    if not ctx.enabled:
        return False
    import torch
    import torch.distributed as dist

    if dist.is_initialized():
        return False
    if device_type == "cuda":
        torch.cuda.set_device(ctx.local_rank)
    dist.init_process_group(backend="nccl" if device_type == "cuda" else "gloo")
    return True


def shutdown(created: bool) -> None:
    """Leaves the process group when :func:`init` created it."""
    if created:
        import torch.distributed as dist

        if dist.is_initialized():
            dist.destroy_process_group()


def barrier(ctx: DistContext) -> None:
    if ctx.enabled:
        import torch.distributed as dist

        dist.barrier()


@contextlib.contextmanager
def main_rank_first(ctx: DistContext) -> Iterator[None]:
    """Rank 0 runs the block first (e.g. reads the bags and writes the cache), the others after it."""
    if ctx.enabled and not ctx.is_main:
        barrier(ctx)
    try:
        yield
    finally:
        if ctx.enabled and ctx.is_main:
            barrier(ctx)


def shard(n: int, ctx: DistContext) -> slice:
    """This rank's contiguous part of a batch of ``n`` samples (sizes differ by at most one)."""
    return slice(n * ctx.rank // ctx.world_size, n * (ctx.rank + 1) // ctx.world_size)


def sum_across(values: Sequence[float], ctx: DistContext, device: str = "cpu") -> List[float]:
    """The element-wise sum of ``values`` over all ranks (the values themselves on one process)."""
    if not ctx.enabled:
        return [float(v) for v in values]
    import torch
    import torch.distributed as dist

    t = torch.tensor([float(v) for v in values], dtype=torch.float64, device=device)
    dist.all_reduce(t)
    return [float(v) for v in t.cpu().tolist()]


def torchrun_argv(nproc: int, argv: Sequence[str]) -> List[str]:
    """``python -m torch.distributed.run --standalone --nproc-per-node N -m lics.cli ARGV`` (one node)."""
    if nproc < 1:
        raise DistError("--nproc-per-node %d must be >= 1" % nproc)
    return [sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc-per-node", str(int(nproc)),
            "-m", "lics.cli"] + list(argv)
