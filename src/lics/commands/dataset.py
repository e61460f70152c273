"""``lics dataset``: read demonstration bags into one cached array file (``.npz``).

An unreadable bag (truncated, corrupt, a topic missing) is skipped with a warning that names it, and the JSON
summary counts it (``bags_skipped``, ``skipped_bags``); ``--strict`` makes it an error, and no readable bag at
all is always one. Prints a JSON summary (samples, bags, worlds, skipped scans by reason). ``lics train --data``
accepts the ``.npz`` as well as the bag folder (which it caches itself).
"""

from __future__ import annotations

import argparse
import json
import logging
import os

from lics.commands.common import UserError, check_output_file

__all__ = ["EXAMPLES", "add_arguments", "add_reader_arguments", "reader_config", "run"]

EXAMPLES = """
  lics dataset --data data/demos --out data/demos.npz
  lics dataset --data robot_bags/ --out data/robot.npz --beams 720 --lookahead 1.0 --workers 2
  lics dataset --data data/demos --out data/demos.npz --strict        # fail on the first unreadable bag
"""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--data", required=True, help="folder of .bag files (searched recursively) or one bag")
    parser.add_argument("--out", required=True, help="output .npz")
    add_reader_arguments(parser)
    parser.add_argument("--workers", type=int, default=max(1, os.cpu_count() or 1), help="reader processes")
    add_strict_argument(parser)
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    from lics.executor import add_executor_arguments

    add_executor_arguments(parser)


def add_strict_argument(parser: argparse.ArgumentParser) -> None:
    """``--strict`` (and the older ``--skip-bad``, now the default), shared with ``lics train``."""
    parser.add_argument("--strict", action="store_true",
                        help="fail on an unreadable bag (default: skip it with a warning naming it)")
    parser.add_argument("--skip-bad", action="store_true", help=argparse.SUPPRESS)


def skipped_summary(ds) -> dict:
    """``bags_skipped`` and ``skipped_bags`` (path and reason) of a dataset, for the JSON summaries."""
    return {"bags_skipped": len(ds.skipped_bags), "skipped_bags": list(ds.skipped_bags)}


def add_reader_arguments(parser: argparse.ArgumentParser) -> None:
    """Reader options shared with ``lics train``."""
    parser.add_argument("--beams", type=int, default=720, help="H, beams the model takes (default 720)")
    parser.add_argument("--laser-clip", type=float, default=5.0, help="range clip, m (default 5)")
    parser.add_argument("--lookahead", type=float, default=2.0, help="local goal distance L, m (default 2)")
    parser.add_argument("--label-topic", default=None,
                        help="label topic (default /lics/expert_cmd when present, else /cmd_vel)")
    parser.add_argument("--label-delay", type=float, default=0.0,
                        help="pair a scan at t with the label at or before t + DELAY s (default 0)")


def reader_config(args: argparse.Namespace):
    from lics.data.features import InputSpec
    from lics.data.reader import ReaderConfig

    return ReaderConfig(spec=InputSpec(args.beams, args.laser_clip, args.lookahead), label_topic=args.label_topic,
                        label_delay=args.label_delay).check()


def run(args: argparse.Namespace) -> int:
    from lics.data.features import FeatureError
    from lics.data.reader import ReaderError, cache_key, find_bags, read_bags
    from lics.executor import ExecutorError, executor_from_args

    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    try:
        config = reader_config(args)
        check_output_file(args.out, "--out")
        paths = find_bags(args.data)
        if not paths:
            raise UserError("--data %s: holds no .bag files" % args.data)
        root = args.data if os.path.isdir(args.data) else os.path.dirname(args.data)
        executor = executor_from_args(args) if args.executor == "ray" else None
        try:
            ds = read_bags(paths, config, root=root, workers=max(1, args.workers), strict=args.strict,
                           progress=not args.no_progress, executor=executor)
        finally:
            if executor is not None:
                executor.close()
        ds.save(args.out, key=cache_key(paths, config))
    except (ReaderError, FeatureError, ExecutorError, ValueError) as exc:
        raise UserError(str(exc)) from None
    skipped = {}
    for b in ds.bags:
        for k, n in (b.get("skipped") or {}).items():
            skipped[k] = skipped.get(k, 0) + n
    out = {k: v for k, v in ds.summary().items() if k != "bag_names"}
    out.update({"out": os.path.abspath(args.out), "bags_found": len(paths), "skipped_scans": skipped,
                "file_mb": round(os.path.getsize(args.out) / 1e6, 2)})
    out.update(skipped_summary(ds))
    print(json.dumps(out, indent=1, sort_keys=True))
    return 0
