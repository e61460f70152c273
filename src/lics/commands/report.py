"""``lics report``: merge ``lics bench`` result folders into the paper's tables, plots and the model card.

Writes ``OUT/report.json`` (every number of every table), ``OUT/tables.md``, ``OUT/speed_sweep.png`` (success,
time and score against max speed, one line per policy) and ``OUT/trajectories.png`` (example trajectories, re-run
from their recorded seeds and checked against the recorded outcome). With ``--model-card`` the text between
``<!-- BEGIN SECTION -->`` and ``<!-- END SECTION -->`` is replaced by the tables, the plots and the commands that
produced them (the markers are appended when missing; the rest of the file is kept), and report.json, tables.md
and the PNGs are copied next to the card (``--assets``, default ``CARD_DIR/SECTION/``) so its links and numbers
live in the repository rather than in an ignored build folder.
"""

from __future__ import annotations

import argparse
import logging
import shlex
import sys
from typing import List, Optional

from lics.commands.common import UserError, check_output_dir

__all__ = ["EXAMPLES", "add_arguments", "command_line", "run"]

EXAMPLES = """
  lics report --results build/bench/reference build/bench/straight build/bench/astar --out build/bench/report
  lics report --results runs/reference runs/mlp --label runs/mlp=lics_mlp --out runs/report \\
      --model-card models/MODEL_CARD.md --section results
"""


def _csv(s: str) -> List[str]:
    return [x.strip() for x in s.split(",") if x.strip()]


def _ints(text: str, option: str) -> List[int]:
    try:
        return [int(w) for w in _csv(text)]
    except ValueError:
        raise UserError("%s %r: expected comma-separated world indices, e.g. %s 0,5,12"
                        % (option, text, option)) from None


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--results", nargs="+", required=True, metavar="DIR", help="lics bench --out folders (or results.json files)"
    )
    parser.add_argument("--out", required=True, help="output folder (report.json, tables.md, PNGs)")
    parser.add_argument(
        "--label",
        action="append",
        default=[],
        metavar="DIR=NAME",
        help="row name for the trials of DIR (DIR:POLICY=NAME for one policy of DIR), e.g. runs/mlp=lics_mlp",
    )
    parser.add_argument("--model-card", help="markdown file whose section gets the tables (e.g. models/MODEL_CARD.md)")
    parser.add_argument("--section", default="results", help="marker name in the model card (default results)")
    parser.add_argument(
        "--assets",
        help="with --model-card: folder for copies of report.json, tables.md and the PNGs that the card links to "
        "(default: a folder named SECTION next to the model card; '' = link to --out)",
    )
    parser.add_argument(
        "--readme",
        help="with --model-card: also fill this file's SECTION with --readme-tables and the speed plot (README.md)",
    )
    parser.add_argument("--readme-tables", default="table1", help="tables for --readme (default table1)")
    parser.add_argument(
        "--tables",
        default="table1,straight,table2,table3,ablation,safety",
        help="tables that go into the model card section, e.g. table1 for a README headline (default all)",
    )
    parser.add_argument(
        "--policies",
        default="lics,lics_paper,lics_paper_safety,lics_release,fsmt,dwa",
        help="rows of the tables, in order (default lics,lics_paper,lics_paper_safety,lics_release,fsmt,dwa)",
    )
    parser.add_argument(
        "--experts", default="fsmt,dwa", help="labels that rank the hardest worlds (Table III) (default fsmt,dwa)"
    )
    parser.add_argument("--dynamics", help="report only the trials run under this robot dynamics (a report is of "
                        "one; results that mix several need it)")
    parser.add_argument("--astar-speed", type=float, default=1.4, help="max speed of Tables II/III (default 1.4)")
    parser.add_argument("--hard", type=int, default=16, help="number of hardest worlds in Table III (default 16)")
    parser.add_argument(
        "--safety-main",
        choices=["off", "on"],
        default="off",
        help="safety setting shown in Tables I-III and the ablation (default off)",
    )
    parser.add_argument("--worlds", help="world folder for re-running trajectories (default: as the bench recorded)")
    parser.add_argument("--no-grid", action="store_true", help="skip the trajectory grid (no trials are re-run)")
    parser.add_argument("--grid-policies", help="policies of the trajectory grid (default: first 3 of Table I)")
    parser.add_argument("--grid-worlds", help="worlds of the trajectory grid (default: the 2 hardest)")
    parser.add_argument("--grid-speed", type=float, help="max speed of the trajectory grid (default: highest run)")
    parser.add_argument("--grid-planner", help="planner of the trajectory grid (default reference)")
    parser.add_argument(
        "--grid-stored",
        action="store_true",
        help="draw trajectories the bench stored (--store-trajectories) instead of re-running those trials",
    )


def command_line(argv: Optional[List[str]] = None) -> str:
    """This invocation as a shell command (``lics report ...``)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if "report" in argv:
        argv = argv[argv.index("report") + 1 :]
    return "lics report " + " ".join(shlex.quote(a) for a in argv)


def run(args: argparse.Namespace) -> int:
    from lics.report import ReportConfig, ReportError, load_results, parse_labels, write_report

    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    try:
        config = ReportConfig(
            policies=tuple(_csv(args.policies)),
            experts=tuple(_csv(args.experts)),
            astar_speed=args.astar_speed,
            hard_count=args.hard,
            safety_main=args.safety_main == "on",
        ).check()
        if args.readme and not args.model_card:
            raise ReportError("--readme goes with --model-card")
        grid_worlds = _ints(args.grid_worlds, "--grid-worlds") if args.grid_worlds else None
        check_output_dir(args.out, "--out")
        records, sources = load_results(args.results, parse_labels(args.label))
        if args.dynamics:
            kept = [r for r in records if r.dynamics == args.dynamics]
            if not kept:
                raise ReportError("--dynamics %s: no trial ran under it (the results hold %s)"
                                  % (args.dynamics, ", ".join(sorted({r.dynamics for r in records}))))
            records = kept
        grid = None
        if not args.no_grid:
            grid = {
                "policies": _csv(args.grid_policies) if args.grid_policies else None,
                "worlds": grid_worlds,
                "speed": args.grid_speed,
                "planner": args.grid_planner,
                "world_dir": args.worlds,
                "rerun": not args.grid_stored,
            }
        report = write_report(
            records,
            sources,
            args.out,
            config,
            command=command_line(),
            grid=grid,
            model_card=args.model_card,
            section=args.section,
            assets=args.assets,
            card_tables=tuple(_csv(args.tables)),
            readme=args.readme,
            readme_tables=tuple(_csv(args.readme_tables)),
        )
    except UserError:
        raise
    except (ReportError, ValueError, OSError) as exc:
        raise UserError(str(exc)) from None
    with open(report["files"]["tables"]) as f:
        sys.stdout.write(f.read())
    print("\nwrote %s" % ", ".join(sorted(report["files"].values())))
    return 0
