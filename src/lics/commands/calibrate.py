"""``lics calibrate``: the simulator against a Gazebo harness log, per world.

Writes ``OUT/calibration.json`` (success / collision rates on both sides, the sim/Gazebo time-ratio median and
10th-90th percentiles, the per-world time correlation, every world, the worlds that disagree and every
simulator trial), ``OUT/calibration.png`` (the per-world scatter) and ``OUT/calibration.md`` (a markdown block
of both for a model card), and prints the headline numbers.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import logging
import os
import shlex
import sys

__all__ = ["EXAMPLES", "add_arguments", "run"]

EXAMPLES = """
  lics calibrate --log ../shared/peer/gazebo_out_lics_release.txt --worlds ../shared/barn \\
      --policy lics_release --planner astar --max-v 1.5 --trials 3 --workers 2 --out models/calibration
  lics calibrate --log my_gazebo_out.txt --worlds BARN --policy lics --policy-opt model=models/lics.pt \\
      --max-v 1.4 --count 8 --trials 1 --out build/calibration      # a quick check on 8 worlds
  lics calibrate --log ../shared/peer/gazebo_out_lics_release.txt --worlds ../shared/barn --dynamics gazebo \\
      --fit latency=0,0.03,0.06,0.1 --fit tau=0,0.1,0.2 --trials 2 --workers 2 --out models/calibration/dynamics
"""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--log", required=True, help="harness log: world_idx success collided timeout time nav_metric")
    parser.add_argument("--worlds", required=True, help="the BARN world folder the log's indices refer to")
    parser.add_argument("--policy", default="lics_release", help="policy name (default lics_release)")
    parser.add_argument("--policy-opt", action="append", default=[], metavar="KEY=VALUE", help="policy option")
    parser.add_argument("--planner", default="astar", help="astar (the harness's move_base plan), reference, straight")
    parser.add_argument("--max-v", type=float, default=1.5, help="the log's max speed, m/s (default 1.5)")
    parser.add_argument("--trials", type=int, default=3, help="simulator trials per world (default 3)")
    parser.add_argument("--count", type=int, default=0, help="0: every world of the log; N: N worlds spread over it")
    parser.add_argument("--seed", type=int, default=0, help="base seed of the trial seeds (default 0)")
    parser.add_argument("--safety", choices=("on", "off"), default="off", help="the package's safety filter")
    parser.add_argument("--workers", type=int, default=1, help="worker processes (default 1)")
    parser.add_argument("--out", default="build/calibration", help="output folder (default build/calibration)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    from lics.commands.common import add_dynamics_arguments

    add_dynamics_arguments(parser)
    parser.add_argument("--fit", action="append", default=[], metavar="KEY=V1,V2,...",
                        help="fit the dynamics: calibrate at every combination of these values (repeatable; tau sets "
                             "tau_v and tau_w together) on top of --dynamics and write OUT/fit.json and fit.md")


def _dyn(d):
    from lics.sim.dynamics import resolve_dynamics

    return resolve_dynamics(d)


def run(args: argparse.Namespace) -> int:
    from lics.calibrate import (
        CalibrationConfig,
        CalibrationError,
        calibrate,
        fit_dynamics,
        parse_fit_grid,
        plot_calibration,
        render_fit_markdown,
        render_markdown,
    )
    from lics.commands.common import dynamics_from_args
    from lics.commands.sim import parse_options
    from lics.executor import make_executor
    from lics.fileutil import atomic_write_text

    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    try:
        cfg = CalibrationConfig(log=args.log, worlds=args.worlds, policy=args.policy,
                                policy_options=parse_options(args.policy_opt), planner=args.planner,
                                max_v=args.max_v, trials=args.trials, count=args.count, seed=args.seed,
                                safety=args.safety == "on", dynamics=dynamics_from_args(args))
        grid = parse_fit_grid(args.fit)
        executor = make_executor(args.workers)
        try:
            if grid:
                fit = fit_dynamics(cfg, grid, executor=executor, progress=not args.no_progress)
            rep = calibrate(cfg if not grid else dataclasses.replace(cfg, dynamics=_dyn(fit["best"]["dynamics"])),
                            executor=executor, progress=not args.no_progress)
        finally:
            executor.close()
    except (CalibrationError, ValueError) as exc:
        print("lics calibrate: %s" % exc, file=sys.stderr)
        return 2
    rep["command"] = " ".join(shlex.quote(a) for a in ["lics", "calibrate"] + sys.argv[2:]) if sys.argv[1:2] == [
        "calibrate"] else "lics calibrate"
    os.makedirs(args.out, exist_ok=True)
    if grid:
        fit["command"] = rep["command"]
        atomic_write_text(os.path.join(args.out, "fit.json"), json.dumps(fit, indent=1) + "\n")
        atomic_write_text(os.path.join(args.out, "fit.md"), render_fit_markdown(fit))
        print("fit: best %s (objective %s); calibration.json is at the best point"
              % (fit["best"]["grid"], fit["best"]["fit"]["objective"]))
    path = os.path.join(args.out, "calibration.json")
    atomic_write_text(path, json.dumps(rep, indent=1) + "\n")
    png = plot_calibration(rep, os.path.join(args.out, "calibration.png"),
                           title="%s · %s plan · %.1f m/s · %d worlds" % (args.policy, args.planner, args.max_v,
                                                                         len(rep["worlds"])))
    atomic_write_text(os.path.join(args.out, "calibration.md"), render_markdown(rep))
    tr = rep["time_ratio"]
    print("worlds %d  success sim %s %% / Gazebo %s %%  collision sim %s %% / Gazebo %s %%"
          % (len(rep["worlds"]), rep["sim"]["success_pct"], rep["gazebo"]["success_pct"],
             rep["sim"]["collision_pct"], rep["gazebo"]["collision_pct"]))
    print("time ratio sim/Gazebo median %s (p10-p90 %s-%s)  correlation %s  disagree: %s"
          % (tr["median"], tr["p10"], tr["p90"], rep["time_correlation"],
             ", ".join(str(d["world_idx"]) for d in rep["disagree"]) or "none"))
    print("wrote %s, %s and calibration.md" % (path, png))
    return 0
