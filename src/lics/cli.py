"""The ``lics`` command line: one argparse subcommand per job.

Each subcommand lives in its own module (``add_arguments(parser)``, ``run(args) -> int`` and ``EXAMPLES``, the
end of its ``--help``); torch is imported only by the commands that run a network, so the core commands work
without it. A user error is one line naming the option and the value, exit status 2 (never a traceback); an
unexpected error is one line too, exit status 1, with the traceback when ``LICS_DEBUG=1``.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys
import traceback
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
    "calibrate": ("lics.commands.calibrate", "compare the simulator with a Gazebo harness log, per world"),
}


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="lics",
        description="LiCS: learned local planner for cluttered spaces (BARN Challenge).",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, (module, help_text) in COMMANDS.items():
        try:
            mod = importlib.import_module(module)
        except ImportError as exc:  # a subcommand whose module cannot be imported: say so when it is run
            p = sub.add_parser(name, help=help_text, description=help_text)
            p.set_defaults(_module=module, _import_error=str(exc))
            continue
        examples = getattr(mod, "EXAMPLES", "")
        p = sub.add_parser(
            name,
            help=help_text,
            description=help_text,
            epilog="examples:\n" + examples.strip("\n") if examples else None,
            formatter_class=argparse.RawDescriptionHelpFormatter,
        )
        p.set_defaults(_module=module)
        mod.add_arguments(p)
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
    from lics.commands.common import UserError

    name = "lics %s" % args.command
    try:
        return int(importlib.import_module(args._module).run(args) or 0)
    except UserError as exc:
        print("%s: %s" % (name, exc), file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("%s: interrupted" % name, file=sys.stderr)
        return 130
    except OSError as exc:  # a file the user named that cannot be read or written
        if os.environ.get("LICS_DEBUG"):
            traceback.print_exc()
        print("%s: %s" % (name, exc), file=sys.stderr)
        return 2
    except Exception as exc:  # noqa: BLE001 - one line, not a traceback; LICS_DEBUG=1 shows it
        if os.environ.get("LICS_DEBUG"):
            traceback.print_exc()
        print("%s: unexpected error (%s: %s); LICS_DEBUG=1 shows the traceback" % (name, type(exc).__name__, exc),
              file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
