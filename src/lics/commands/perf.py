"""``lics perf``: micro-benchmarks of every component, merged into one JSON object.

Each of ``lics.sim.perf``, ``lics.planning.perf``, ``lics.experts.perf``, ``lics.learning.perf`` (torch),
``lics.inference.perf`` (the run time, no torch) and ``lics.ros.perf`` that can be imported contributes the dict
its ``measure(quick)`` returns; a module that is
missing (ImportError) is skipped, one whose benchmark fails adds ``"<module>_error"`` instead of aborting.
The machine (CPU model, core count, Python and numpy versions) is recorded with the numbers. The LiCS
inference numbers use ``--model`` (default ``models/lics.pt``; a randomly initialised network of the default
shape when that file is missing).
"""

from __future__ import annotations

import argparse
import importlib
import inspect
import json
import os
import platform
import sys
import time
from typing import Any, Dict, List, Optional

__all__ = ["EXAMPLES", "PERF_MODULES", "add_arguments", "cpu_name", "measure_all", "run"]

EXAMPLES = """
  lics perf --json                                          # about 5 s per component
  lics perf --json --quick --out build/perf.json            # about 1 s per component (smoke test)
  lics perf --only lics.learning.perf --model models/lics_mlp.pt
"""

PERF_MODULES = ["lics.sim.perf", "lics.planning.perf", "lics.experts.perf", "lics.learning.perf", "lics.inference.perf",
                "lics.ros.perf"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--json", action="store_true", help="print one JSON object (default: a table)")
    parser.add_argument("--quick", action="store_true", help="fewer repetitions (smoke test)")
    parser.add_argument("--only", action="append", help="run only this perf module (repeatable), e.g. lics.sim.perf")
    parser.add_argument("--out", help="also write the JSON object to this file")
    parser.add_argument("--model", metavar="PATH",
                        help="LiCS model timed by lics.learning.perf (default models/lics.pt)")


def cpu_name() -> str:
    """The CPU model from ``/proc/cpuinfo`` (Linux), else :func:`platform.processor`."""
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.lower().startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine() or "unknown"


def measure_all(
    quick: bool = False, modules: Optional[List[str]] = None, model: Optional[str] = None
) -> Dict[str, Any]:
    """Runs every importable perf module and merges their results with the machine description.

    ``model`` (a LiCS model path) goes to every module whose ``measure`` takes a ``model`` argument.
    """
    import numpy as np

    out: Dict[str, Any] = {
        "cpu": cpu_name(),
        "cpu_count": os.cpu_count(),
        "python": platform.python_version(),
        "numpy": np.__version__,
        "quick": bool(quick),
    }
    ran: List[str] = []
    for name in modules or PERF_MODULES:
        try:
            mod = importlib.import_module(name)
        except ImportError:
            continue
        if not hasattr(mod, "measure"):
            continue
        t = time.perf_counter()
        try:
            takes_model = "model" in inspect.signature(mod.measure).parameters
            res = mod.measure(quick, model=model) if (model and takes_model) else mod.measure(quick)
        except Exception as exc:  # one broken benchmark must not hide the others
            out["%s_error" % name] = "%s: %s" % (type(exc).__name__, exc)
            continue
        out.update(res)
        out["%s_wall_s" % name.split(".")[1]] = round(time.perf_counter() - t, 2)
        ran.append(name)
    out["modules"] = ran
    return out


def run(args: argparse.Namespace) -> int:
    from lics.commands.common import UserError, check_model, check_output_file

    if args.out:
        check_output_file(args.out, "--out")
    for name in args.only or []:
        if name not in PERF_MODULES:
            raise UserError("--only %s: not a perf module; use one of %s" % (name, ", ".join(PERF_MODULES)))
    path = None
    if getattr(args, "model", None):
        path = check_model(args.model, "--model")
        try:  # lics.learning.perf (torch) reads its checkpoint from a module constant
            import lics.learning.perf as learning_perf

            learning_perf.DEFAULT_CHECKPOINT = path
        except ImportError:  # the torch-free run time: only lics.inference.perf times a model
            pass
    res = measure_all(args.quick, args.only, model=path)
    text = json.dumps(res, sort_keys=False)
    if args.out:
        with open(args.out, "w") as f:
            f.write(text + "\n")
    if args.json:
        print(text)
    else:
        width = max(len(k) for k in res)
        for k, v in res.items():
            print("%-*s  %s" % (width, k, v))
    return 0 if not any(k.endswith("_error") for k in res) else 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(run(argparse.Namespace(json=True, quick=True, only=None, out=None, model=None)))
