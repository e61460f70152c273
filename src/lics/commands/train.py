"""``lics train``: behaviour cloning of the demonstrations (LiCS Transformer or an ablation).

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
import sys

from lics.commands.common import UserError, check_output_file, parse_options
from lics.commands.dataset import add_reader_arguments, add_strict_argument, reader_config, skipped_summary

__all__ = ["EXAMPLES", "add_arguments", "run"]

EXAMPLES = """
  lics train --data data/demos --arch transformer --epochs 30 --out models/lics.pt
  lics train --data data/demos_astar.npz --data data/demos_static.npz --arch lstm --out models/lstm.pt
  lics train --data data/demos --epochs 30 --out models/lics.pt --resume        # continue an interrupted run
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
    parser.add_argument("--model-opt", action="append", default=[], metavar="KEY=VALUE",
                        help="ModelConfig field (repeatable), e.g. d_model=64 dropout=0.1")
    parser.add_argument("--workers", type=int, default=1, help="bag reader processes")
    parser.add_argument("--no-progress", action="store_true", help="no progress bars")
    add_strict_argument(parser)
    add_reader_arguments(parser)


def run(args: argparse.Namespace) -> int:
    from lics.data.reader import DemoDataset, ReaderError, load_dataset
    from lics.learning.checkpoint import CheckpointError
    from lics.learning.models import ModelConfig, ModelError
    from lics.learning.train import TrainConfig, TrainError, train

    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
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
        try:
            mc = ModelConfig.from_dict({**ModelConfig(arch=args.arch).to_dict(), **opts})
        except TypeError as exc:  # a value of the wrong type, e.g. d_model=abc
            raise UserError("--model-opt %s: %s" % (" ".join(args.model_opt), exc)) from None
        tc = TrainConfig(epochs=args.epochs, batch=args.batch, lr=args.lr, weight_decay=args.weight_decay,
                         schedule=args.schedule, val_frac=args.val_frac, split_by=args.split_by, seed=args.seed,
                         threads=args.threads, device=args.device).check()
        parts = [load_dataset(d, reader_config(args), workers=max(1, args.workers), strict=args.strict,
                              progress=not args.no_progress) for d in args.data]
        names = [os.path.splitext(os.path.basename(os.path.normpath(d)))[0] for d in args.data]
        if len(set(names)) < len(names):
            names = ["%d-%s" % (i, n) for i, n in enumerate(names)]
        ds = DemoDataset.concat(parts, names)
        _warn_without_validation(ds, tc)
    except UserError:
        raise
    except (ReaderError, ModelError, TrainError, CheckpointError, ValueError) as exc:
        raise UserError(str(exc)) from None
    try:
        summary = train(ds, args.out, mc, tc, resume=args.resume, progress=not args.no_progress,
                        lookahead=args.lookahead)
    except (ReaderError, ModelError, TrainError, CheckpointError) as exc:
        raise UserError(str(exc)) from None
    except KeyboardInterrupt:
        print("lics train: interrupted; finished epochs are saved, continue with --resume", file=sys.stderr)
        return 130
    summary.pop("history", None)
    summary.update(skipped_summary(ds))
    print(json.dumps(summary, indent=1, sort_keys=True))
    return 0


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
