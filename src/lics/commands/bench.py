"""``lics bench``: benchmark policies over a split of worlds and a sweep of max speeds.

Without ``--worlds`` the split's worlds are generated into ``OUT/worlds`` (world N = ``generate_world(
WORLD_SEED + N)``, as ``lics worlds generate``), so the benchmark runs without the BARN folder.
``--model PATH`` is the LiCS model (``--policy-opt lics:model=PATH``); ``--policy-opt KEY=VALUE`` goes to every
policy, ``--policy-opt POLICY:KEY=VALUE`` to one (the same form as ``lics sim``).
Writes ``OUT/results.json``, ``OUT/out.txt``, ``OUT/summary.md`` and ``OUT/{success,time,score}.png``.
Every finished trial is appended to ``OUT/trials.jsonl`` as it arrives: the same command started again after an
interruption runs only the missing trials (``--fresh`` starts over). ``--executor ray`` runs the trials on a
Ray cluster (docs/cluster.md).
"""

from __future__ import annotations

import argparse
import logging
import os
import shlex
import sys
from typing import List

from lics.commands.common import (
    UserError,
    add_dynamics_arguments,
    check_model,
    check_output_dir,
    dynamics_from_args,
    parse_floats,
    parse_options,
)
from lics.commands.common import parse_policy_options as parse_policy_options

__all__ = ["EXAMPLES", "add_arguments", "command_argv", "parse_policy_options", "run"]

EXAMPLES = """
  lics bench --fast --out build/bench/fast                  # generated worlds, 4 of them, 1 trial (a smoke run)
  lics bench --worlds ../shared/barn --split test50 --policy fsmt,dwa --speeds 1.2,1.4,1.6,1.8,2.0 \\
      --trials 3 --workers 2 --out build/bench/reference
  lics bench --worlds ../shared/barn --policy lics,fsmt --safety on --dynamics stress \\
      --dynamics-opt latency=0.1 --speeds 1.4,2.0 --out build/bench/lagged     # a heavier robot than gazebo
"""


def _csv(s: str) -> List[str]:
    return [x.strip() for x in s.split(",") if x.strip()]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--worlds", help="BARN world folder (default: generate the split's worlds into OUT/worlds)")
    parser.add_argument("--split", default="test50", help="split: test50, train, all, 0-9, 3,5,7")
    parser.add_argument("--policy", default="fsmt", help="comma-separated policies, e.g. fsmt,dwa,lics (default fsmt)")
    parser.add_argument("--planner", default="reference",
                        help="comma-separated planners: reference (the world's path, the paper's static plan), "
                             "straight (straight segment, harder), astar (default reference)")
    parser.add_argument("--speeds", default="1.2,1.4,1.6,1.8,2.0", help="comma-separated max speeds, m/s")
    parser.add_argument("--model", metavar="PATH",
                        help="LiCS model (default models/lics.pt); same as --policy-opt lics:model=PATH")
    parser.add_argument("--trials", type=int, default=3, help="trials per world and setting (default 3)")
    parser.add_argument("--workers", type=int, default=1, help="worker processes (default 1: in this process)")
    parser.add_argument("--out", default="build/bench", help="output folder (default build/bench)")
    parser.add_argument("--seed", type=int, default=0, help="base seed of the trial seeds (default 0)")
    parser.add_argument("--world-seed", type=int, default=0, help="seed of generated worlds (default 0)")
    parser.add_argument("--max-w", type=float, default=3.14, help="max turn rate, rad/s (default 3.14)")
    parser.add_argument("--exec-noise", type=float, default=0.0, help="σ of the execution noise (default 0)")
    parser.add_argument("--timeout", type=float, default=100.0, help="trial timeout, s of simulated time")
    parser.add_argument("--safety", choices=("on", "off"), default="off", help="lics.safety.SafetyCheck filter")
    add_dynamics_arguments(parser)
    parser.add_argument(
        "--policy-opt",
        action="append",
        default=[],
        metavar="[POLICY:]KEY=VALUE",
        help="policy option (repeatable), e.g. model=PATH or lics:model=PATH",
    )
    parser.add_argument("--planner-opt", action="append", default=[], metavar="KEY=VALUE", help="planner option")
    parser.add_argument("--limit", type=int, help="run only the first N worlds of the split")
    parser.add_argument("--fast", action="store_true", help="a handful of worlds (4), 1 trial: a smoke benchmark")
    parser.add_argument("--store-trajectories", action="store_true", help="keep trajectories in results.json")
    parser.add_argument("--phase", type=float, default=None, metavar="SECONDS",
                        help="DynaBARN: the moving obstacles' animation time at every trial's start (default: drawn "
                             "from each trial's seed)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.add_argument("--fresh", action="store_true", help="ignore OUT/trials.jsonl: run every trial again")
    from lics.executor import add_executor_arguments

    add_executor_arguments(parser)


def command_argv(args: argparse.Namespace) -> List[str]:
    """The ``lics bench`` command line equivalent to ``args`` (every option spelled out), for results.json."""
    argv = ["lics", "bench"]
    if args.worlds:
        argv += ["--worlds", args.worlds]
    argv += ["--split", args.split, "--policy", args.policy, "--planner", args.planner, "--speeds", args.speeds]
    argv += ["--trials", str(args.trials), "--workers", str(args.workers), "--out", args.out]
    argv += ["--seed", str(args.seed), "--max-w", repr(args.max_w), "--exec-noise", repr(args.exec_noise)]
    argv += ["--timeout", repr(args.timeout), "--safety", args.safety, "--dynamics", args.dynamics]
    for item in args.dynamics_opt:
        argv += ["--dynamics-opt", item]
    if not args.worlds:
        argv += ["--world-seed", str(args.world_seed)]
    if getattr(args, "model", None):
        argv += ["--model", args.model]
    for item in args.policy_opt:
        argv += ["--policy-opt", item]
    for item in args.planner_opt:
        argv += ["--planner-opt", item]
    if args.limit:
        argv += ["--limit", str(args.limit)]
    if args.fast:
        argv.append("--fast")
    if args.store_trajectories:
        argv.append("--store-trajectories")
    if getattr(args, "phase", None) is not None:
        argv += ["--phase", repr(args.phase)]
    return argv


def run(args: argparse.Namespace) -> int:
    from lics.bench import FAST_WORLDS, BenchConfig, BenchError, run_bench, write_outputs
    from lics.executor import ExecutorError, executor_from_args

    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    try:
        policies = tuple(_csv(args.policy))
        from lics.planning.base import canonical_planner

        planners = tuple(canonical_planner(p) for p in _csv(args.planner))  # static (old name) -> straight
        speeds = tuple(parse_floats(args.speeds, "--speeds", "m/s"))
        policy_options = parse_policy_options(args.policy_opt, policies)
        if args.model:
            if "lics" not in policies:
                raise UserError("--model %s: a LiCS model, but --policy %s does not run lics"
                                % (args.model, args.policy))
            policy_options.setdefault("lics", {})["model"] = args.model
        if "model" in policy_options.get("lics", {}):
            check_model(str(policy_options["lics"]["model"]), "--model" if args.model else "--policy-opt lics:model=")
        check_output_dir(args.out, "--out")
        limit = args.limit
        trials = args.trials
        if args.fast:
            limit = min(limit or FAST_WORLDS, FAST_WORLDS)
            trials = 1
        config = BenchConfig(
            worlds=args.worlds,
            split=args.split,
            policies=policies,
            planners=planners,
            speeds=speeds,
            trials=trials,
            seed=args.seed,
            max_w=args.max_w,
            exec_noise=args.exec_noise,
            trial_timeout=args.timeout,
            safety=args.safety == "on",
            policy_options=policy_options,
            planner_options=parse_options(args.planner_opt, "--planner-opt"),
            max_worlds=limit,
            world_seed=args.world_seed,
            generated_dir=None if args.worlds else os.path.join(args.out, "worlds"),
            store_trajectories=args.store_trajectories,
            dynamics=dynamics_from_args(args),
            phase=args.phase,
        )
        journal = os.path.join(args.out, "trials.jsonl")
        if args.fresh and os.path.exists(journal):
            os.remove(journal)
        executor = executor_from_args(args)
        try:
            result = run_bench(config, executor=executor, progress=not args.no_progress, journal=journal)
        finally:
            executor.close()
    except UserError:
        raise
    except (BenchError, ExecutorError, ValueError) as exc:
        raise UserError(str(exc)) from None
    except KeyboardInterrupt:
        print("lics bench: interrupted; finished trials are kept in %s, re-run the same command to continue"
              % os.path.join(args.out, "trials.jsonl"), file=sys.stderr)
        return 130
    argv = command_argv(args)
    paths = write_outputs(result, args.out, command=" ".join(shlex.quote(a) for a in argv), argv=argv)
    for a in result.aggregates:
        print(
            "%-6s %-6s %.1f m/s  success %5.1f %%  collision %5.1f %%  timeout %5.1f %%  avg_time %s  avg_score %.4f"
            % (
                a["policy"],
                a["planner"],
                a["max_v"],
                100 * a["success"],
                100 * a["collision"],
                100 * a["timeout"],
                "%.2f s" % a["avg_time"] if a["avg_time"] is not None else "–",
                a["avg_score"],
            )
        )
    print("wrote %s (%d trials, %d of them from trials.jsonl, %.0f s)"
          % (paths["results"], len(result.trials), result.resumed, result.wall_time))
    return 0
