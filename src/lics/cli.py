"""The ``lics`` command line: one argparse subcommand per job.

Each subcommand lives in its own module and is imported only when it runs, so ``lics --help`` is instant and
the core commands work without torch.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from typing import List, Optional

__all__ = ["main"]

# subcommand -> (module with add_arguments(parser) and run(args) -> int, one-line help)
COMMANDS = {
    "worlds": ("lics.commands.worlds", "generate, list and inspect BARN worlds"),
    "sim": ("lics.commands.sim", "run one BARN trial in the simulator and print its result line"),
    "bench": ("lics.commands.bench", "benchmark policies over a split of worlds and speeds"),
    "perf": ("lics.commands.perf", "micro-benchmarks, one JSON object"),
    "record": ("lics.commands.record", "record expert demonstrations (with noise injection) to ROS bags"),
    "dataset": ("lics.commands.dataset", "read demonstration bags into a cached array file"),
    "train": ("lics.commands.train", "train a LiCS model (or an ablation) on demonstration bags"),
    "export": ("lics.commands.export", "export a checkpoint to ONNX / TorchScript"),
    "report": ("lics.commands.report", "merge benchmark results into the paper's tables, plots and model card"),
}


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="lics",
        description="LiCS: learned local planner for cluttered spaces (BARN Challenge).",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, (module, help_text) in COMMANDS.items():
        p = sub.add_parser(name, help=help_text, description=help_text)
        p.set_defaults(_module=module)
        try:
            importlib.import_module(module).add_arguments(p)
        except ImportError as exc:  # a subcommand whose module is not there yet: say so when it is run
            p.set_defaults(_import_error=str(exc))
    return parser


def main(argv: Optional[List[str]] = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    args._argv = list(sys.argv[1:] if argv is None else argv)  # for commands that re-launch themselves (torchrun)
    if not getattr(args, "command", None):
        parser.print_help()
        return 2
    if getattr(args, "_import_error", None):
        print("lics %s: not available: %s" % (args.command, args._import_error), file=sys.stderr)
        return 2
    return int(importlib.import_module(args._module).run(args) or 0)


if __name__ == "__main__":
    sys.exit(main())
