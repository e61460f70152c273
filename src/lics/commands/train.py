"""``lics train``: behaviour cloning of the demonstrations (LiCS Transformer or an ablation).

On several processes (DistributedDataParallel; gloo on CPU, nccl on CUDA; docs/cluster.md):
``lics train --nproc-per-node 2 ...`` launches ``torchrun --standalone`` itself, and
``torchrun --standalone --nproc-per-node 2 -m lics.cli train ...`` does the same (multi-node: torchrun's rendezvous).

Writes the best checkpoint to ``--out`` and, next to it, ``NAME.last.pt`` (resume state), ``NAME.log.json``
and ``NAME.loss.png``; prints the JSON summary. The output folder is checked before the data is read; an
unreadable bag is skipped with a warning naming it (``--strict``: an error); data from a single world (or bag,
with ``--split-by bag``) has no validation split, which is said before training starts (the best checkpoint is
then the one of lowest training loss).
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import subprocess
import sys
from typing import Any, List

from lics.commands.common import UserError, check_output_file, parse_options
from lics.commands.dataset import add_reader_arguments, add_strict_argument, reader_config, skipped_summary

__all__ = ["EXAMPLES", "add_arguments", "run"]

EXAMPLES = """
  lics train --data data/demos --arch transformer --epochs 30 --out models/lics.pt
  lics train --data data/demos --epochs 30 --out models/lics.pt --resume        # continue an interrupted run
  lics train --data data/demos.npz --data data/dagger.npz --init models/lics.pt --lr 3e-4 --epochs 3 --out build/ft.pt
"""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--data", required=True, action="append",
                        help="bag folder, one bag, or a .npz from `lics dataset`; repeat to train on several "
                             "(e.g. A*-plan and static-plan demonstrations)")
    parser.add_argument("--out", required=True, help="best checkpoint, e.g. models/lics.pt")
    parser.add_argument("--arch", default="transformer", choices=["transformer", "mlp", "rnn", "lstm"])
    parser.add_argument("--epochs", type=int, default=30)
    parser.add_argument("--batch", type=int, default=256)
    parser.add_argument("--lr", type=float, default=1e-3, help="peak learning rate (default 1e-3)")
    parser.add_argument("--weight-decay", type=float, default=0.01)
    parser.add_argument("--schedule", default="onecycle", choices=["onecycle", "cosine", "constant"])
    parser.add_argument("--val-frac", type=float, default=0.1, help="fraction of worlds held out (default 0.1)")
    parser.add_argument("--split-by", default="world", choices=["world", "bag"])
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--threads", type=int, default=0, help="torch CPU threads (default: all cores)")
    parser.add_argument("--device", default="auto", choices=["auto", "cpu", "cuda"])
    parser.add_argument("--resume", action="store_true", help="continue from NAME.last.pt")
    parser.add_argument("--init", default="", metavar="CHECKPOINT",
                        help="start from this checkpoint's weights (fine-tuning, e.g. a DAgger round); its "
                             "architecture is the run's unless --arch / --model-opt say otherwise")
    parser.add_argument("--model-opt", action="append", default=[], metavar="KEY=VALUE",
                        help="ModelConfig field (repeatable), e.g. d_model=64 dropout=0.1")
    parser.add_argument("--workers", type=int, default=1, help="bag reader processes")
    parser.add_argument("--no-progress", action="store_true", help="no progress bars")
    parser.add_argument("--nproc-per-node", type=int, default=1,
                        help="train on N local processes (launches torchrun --standalone; default 1)")
    add_strict_argument(parser)
    add_reader_arguments(parser)


def _without_nproc(argv: List[str]) -> List[str]:
    out: List[str] = []
    skip = False
    for a in argv:
        if skip:
            skip = False
        elif a == "--nproc-per-node":
            skip = True
        elif not a.startswith("--nproc-per-node="):
            out.append(a)
    return out


def _launch_torchrun(args: argparse.Namespace) -> int:
    """Runs this command again under ``torchrun --standalone --nproc-per-node N``; its exit status."""
    from lics.learning.distributed import torchrun_argv

    argv = _without_nproc(list(getattr(args, "_argv", None) or sys.argv[1:]))
    cmd = torchrun_argv(args.nproc_per_node, argv)
    logging.getLogger(__name__).info("launching %s", " ".join(cmd))
    return subprocess.call(cmd)


def run(args: argparse.Namespace) -> int:
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    if args.nproc_per_node < 1:
        raise UserError("--nproc-per-node %d: expected 1 or more processes" % args.nproc_per_node)
    if args.nproc_per_node > 1 and "LOCAL_RANK" not in os.environ:
        return _launch_torchrun(args)
    from lics.learning import distributed

    created = False
    try:
        dctx = distributed.from_env()
        if dctx.enabled:
            import torch

            cuda = args.device == "cuda" or (args.device == "auto" and torch.cuda.is_available())
            created = distributed.init(dctx, "cuda" if cuda else "cpu")
            if not dctx.is_main:
                logging.getLogger().setLevel(logging.WARNING)
        return _run(args, dctx)
    except distributed.DistError as exc:
        raise UserError(str(exc)) from None
    finally:
        distributed.shutdown(created)


def _run(args: argparse.Namespace, dctx: Any) -> int:
    from lics.data.reader import DemoDataset, ReaderError, load_dataset
    from lics.learning import distributed
    from lics.learning.checkpoint import CheckpointError
    from lics.learning.models import ModelConfig, ModelError
    from lics.learning.train import TrainConfig, TrainError, train

    progress = not args.no_progress and dctx.is_main
    try:
        stem = os.path.splitext(args.out)[0]
        for path in (args.out, stem + ".last.pt", stem + ".log.json", stem + ".loss.png"):
            check_output_file(path, "--out")
        for d in args.data:
            if not os.path.exists(d):
                raise UserError("--data %s: no such file or folder" % d)
        opts = parse_options(args.model_opt, "--model-opt")
        if "mlp_hidden" in opts and isinstance(opts["mlp_hidden"], str):
            try:
                opts["mlp_hidden"] = tuple(int(x) for x in opts["mlp_hidden"].split("x"))
            except ValueError:
                raise UserError("--model-opt mlp_hidden=%s: expected sizes like 256x128" % opts["mlp_hidden"]) from None
        base = _init_config(args.init, args.arch) if args.init else ModelConfig(arch=args.arch).to_dict()
        try:
            mc = ModelConfig.from_dict({**base, **opts})
        except TypeError as exc:  # a value of the wrong type, e.g. d_model=abc
            raise UserError("--model-opt %s: %s" % (" ".join(args.model_opt), exc)) from None
        tc = TrainConfig(epochs=args.epochs, batch=args.batch, lr=args.lr, weight_decay=args.weight_decay,
                         schedule=args.schedule, val_frac=args.val_frac, split_by=args.split_by, seed=args.seed,
                         threads=args.threads, device=args.device, init=args.init).check()
        with distributed.main_rank_first(dctx):  # rank 0 reads the bags and writes the cache, the others read it
            parts = [load_dataset(d, reader_config(args), workers=max(1, args.workers), strict=args.strict,
                                  progress=progress) for d in args.data]
        names = [os.path.splitext(os.path.basename(os.path.normpath(d)))[0] for d in args.data]
        if len(set(names)) < len(names):
            names = ["%d-%s" % (i, n) for i, n in enumerate(names)]
        ds = DemoDataset.concat(parts, names)
        if dctx.is_main:
            _warn_without_validation(ds, tc)
    except UserError:
        raise
    except (ReaderError, ModelError, TrainError, CheckpointError, ValueError) as exc:
        raise UserError(str(exc)) from None
    try:
        summary = train(ds, args.out, mc, tc, resume=args.resume, progress=progress,
                        lookahead=args.lookahead)
    except (ReaderError, ModelError, TrainError, CheckpointError) as exc:
        raise UserError(str(exc)) from None
    except KeyboardInterrupt:
        print("lics train: interrupted; finished epochs are saved, continue with --resume", file=sys.stderr)
        return 130
    summary.pop("history", None)
    summary.update(skipped_summary(ds))
    if dctx.is_main:
        print(json.dumps(summary, indent=1, sort_keys=True))
    return 0


def _init_config(path: str, arch: str) -> dict:
    """The model config of the ``--init`` checkpoint; an error when ``--arch`` names another architecture
    (``transformer``, the default, cannot be told from an unset ``--arch`` and is not checked)."""
    from lics.learning.checkpoint import CheckpointError, load_checkpoint

    if not os.path.isfile(path):
        raise UserError("--init %s: no such checkpoint" % path)
    try:
        ck = load_checkpoint(path)
    except CheckpointError as exc:
        raise UserError("--init %s" % exc) from None
    if ck.config.arch != arch and arch != "transformer":
        raise UserError("--init %s is a %r network, --arch says %r" % (path, ck.config.arch, arch))
    return ck.config.to_dict()


def _warn_without_validation(ds, tc) -> None:
    """One warning when the split leaves no validation samples (one world, or ``--val-frac 0``)."""
    if tc.val_frac <= 0:
        print("lics train: warning: --val-frac 0: no validation split; the best checkpoint is the one of lowest "
              "training loss", file=sys.stderr)
        return
    _, val = ds.split(tc.val_frac, by=tc.split_by, seed=tc.seed)
    if len(val) == 0:
        key = "world" if tc.split_by == "world" else "bag"
        groups = {str(b.get("world") or b["name"]) if key == "world" else b["name"] for b in ds.bags}
        print("lics train: warning: the data holds %d %s%s (--split-by %s), so there is no validation split; the "
              "best checkpoint is the one of lowest training loss. Record more worlds for a held-out check."
              % (len(groups), key, "" if len(groups) == 1 else "s", tc.split_by), file=sys.stderr)
