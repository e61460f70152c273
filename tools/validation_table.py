#!/usr/bin/env python3
"""Collects closed-loop validation runs (``lics bench`` folders) of several networks into one JSON file.

Each ``--run TAG=DIR[=DESCRIPTION]`` names a folder whose sub-folders are bench outputs (``train_ref``,
``gen_ref``, ...; any that hold a ``results.json``). The JSON has, per network and per ``SET@SPEED``, the
success / collision / timeout rates (%), the mean time of successes and the trial count, and the command of
each bench run, so every number can be produced again::

    .venv/bin/python tools/validation_table.py --run ship=build/val/ship="models/lics.pt" \
        --run d2=build/val/d2="DAgger round" --out models/paper/validation/networks.json

``--markdown`` prints the table as well (one row per network, one column per SET@SPEED).
"""

from __future__ import annotations

import argparse
import datetime
import json
import math
import os
import sys
from typing import Any, Dict, List


def collect(folder: str) -> Dict[str, Any]:
    """``{"SET@SPEED": {...}, "commands": [...]}`` of every bench output under ``folder``."""
    out: Dict[str, Any] = {}
    commands: List[str] = []
    for name in sorted(os.listdir(folder)):
        path = os.path.join(folder, name, "results.json")
        if not os.path.isfile(path):
            continue
        with open(path) as f:
            res = json.load(f)
        commands.append(res.get("command", ""))
        aggregates = res.get("aggregates", [])
        several = len({a["policy"] for a in aggregates}) > 1  # then the policy is part of the key
        for agg in aggregates:
            key = "%s@%g" % (name, agg["max_v"])
            if several:
                key = "%s:%s" % (agg["policy"], key)
            time_s = agg.get("avg_time")
            out[key] = {"policy": agg["policy"], "success_pct": round(100 * agg["success"], 1),
                        "collision_pct": round(100 * agg["collision"], 1),
                        "timeout_pct": round(100 * agg["timeout"], 1),
                        "avg_time_s": None if time_s is None or math.isnan(time_s) else round(time_s, 2),
                        "trials": agg["n_trials"]}
    if not out:
        raise SystemExit("validation_table: %s holds no bench output (no */results.json)" % folder)
    out["commands"] = commands
    return out


def main(argv: List[str]) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--run", action="append", required=True, metavar="TAG=DIR[=DESCRIPTION]")
    parser.add_argument("--out", required=True, help="the JSON file to write")
    parser.add_argument("--note", default="", help="a sentence on what was compared")
    parser.add_argument("--markdown", action="store_true", help="print a Markdown table too")
    args = parser.parse_args(argv)
    runs: Dict[str, Any] = {}
    for spec in args.run:
        parts = spec.split("=", 2)
        if len(parts) < 2 or not os.path.isdir(parts[1]):
            raise SystemExit("validation_table: --run %r: expected TAG=DIR with an existing DIR" % spec)
        runs[parts[0]] = {"description": parts[2] if len(parts) > 2 else "", "results": collect(parts[1])}
    doc = {"date": datetime.date.today().isoformat(), "note": args.note, "runs": runs}
    os.makedirs(os.path.dirname(os.path.abspath(args.out)), exist_ok=True)
    with open(args.out, "w") as f:
        json.dump(doc, f, indent=1, sort_keys=True)
        f.write("\n")
    if args.markdown:
        keys = sorted({k for r in runs.values() for k in r["results"] if k != "commands"})
        print("| run | " + " | ".join(keys) + " |")
        print("|---|" + "---:|" * len(keys))
        for tag, r in runs.items():
            cells = [("%.1f" % r["results"][k]["success_pct"]) if k in r["results"] else "–" for k in keys]
            print("| %s | %s |" % (tag, " | ".join(cells)))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
