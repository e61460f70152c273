"""``lics worlds``: generate BARN-method worlds, list a world folder, inspect one world."""

from __future__ import annotations

import argparse
import json
import sys

from lics.commands.common import UserError, check_output_dir
from lics.world import WorldError, find_world_indices, generate_worlds, load_world, split_indices

__all__ = ["EXAMPLES", "add_arguments", "run"]

EXAMPLES = """
  lics worlds generate --out /tmp/worlds --count 20 --seed 0
  lics worlds list --worlds ../shared/barn --split test50
  lics worlds info --worlds ../shared/barn --world 0 --png world0.png
"""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    sub = parser.add_subparsers(dest="worlds_command", metavar="ACTION")
    lines = EXAMPLES.strip("\n").splitlines()
    g = sub.add_parser("generate", help="generate COUNT worlds (world N = generate_world(SEED + N))",
                       epilog="example:\n" + lines[0], formatter_class=argparse.RawDescriptionHelpFormatter)
    g.add_argument("--out", required=True, help="output folder (world_files/ + path_files/ layout)")
    g.add_argument("--count", type=int, required=True, help="number of worlds")
    g.add_argument("--seed", type=int, default=0, help="seed of world 0 (default 0)")
    g.add_argument("--start-index", type=int, default=0, help="index of the first world written (default 0)")
    g.add_argument("--gz", action="store_true", help="write world_N.world.gz instead of plain .world")
    ls = sub.add_parser("list", help="list the world indices of a folder (optionally of a split)",
                        epilog="example:\n" + lines[1], formatter_class=argparse.RawDescriptionHelpFormatter)
    ls.add_argument("--worlds", required=True, help="world folder")
    ls.add_argument("--split", default="all", help="test50, train, all, '3,5,7' or '0-9' (default all)")
    i = sub.add_parser("info", help="print one world's summary as JSON",
                       epilog="example:\n" + lines[2], formatter_class=argparse.RawDescriptionHelpFormatter)
    i.add_argument("--worlds", required=True, help="world folder")
    i.add_argument("--world", type=int, required=True, help="world index N")
    i.add_argument("--png", help="also draw the world and its reference path to this PNG")


def run(args: argparse.Namespace) -> int:
    cmd = getattr(args, "worlds_command", None)
    try:
        if cmd == "generate":
            check_output_dir(args.out, "--out")
            written = generate_worlds(args.out, args.count, seed=args.seed, start_index=args.start_index, gz=args.gz)
            print("wrote %d worlds to %s" % (len(written), args.out))
            return 0
        if cmd == "list":
            idx = split_indices(args.split, args.worlds)
            print(" ".join(str(i) for i in idx))
            return 0
        if cmd == "info":
            w = load_world(args.worlds, args.world)
            info = {
                "world": w.index,
                "cylinders": int(w.cylinders.shape[0]),
                "field_cylinders": int(w.field_cylinders.shape[0]),
                "fill_rows_1_28": round(float(w.grid[1:29].mean()), 4) if w.grid is not None else None,
                "path_cells": int(w.path_cells.shape[0]) if w.path_cells is not None else 0,
                "path_length_m": round(w.optimal_path_length(), 4),
                "optimal_time_s": round(w.optimal_time(), 4),
                "worlds_in_folder": len(find_world_indices(args.worlds)),
            }
            print(json.dumps(info))
            if args.png:
                from lics.sim.render import render_trial_png

                render_trial_png(w, None, args.png, title="%s: %d cylinders" % (w.name, w.cylinders.shape[0]))
            return 0
    except WorldError as exc:
        raise UserError("%s: %s" % (cmd, exc)) from None
    print("lics worlds: choose an action: generate, list, info", file=sys.stderr)
    return 2
