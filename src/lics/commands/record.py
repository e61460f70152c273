"""``lics record``: expert demonstrations with noise injection, one ROS 1 bag per successful trial.

Re-running the same command continues an interrupted recording (existing bags are skipped). With ``--driver
lics`` (or ``--model PATH``, which implies it) the LiCS model drives while the expert labels every step
(DAgger-style). The expert, the driver and the output folder are checked before the first trial. Prints a
JSON summary (attempts by outcome, bags written, trials per minute).
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import sys

from lics.commands.common import (
    UserError,
    add_dynamics_arguments,
    check_model,
    check_output_dir,
    dynamics_from_args,
    parse_options,
)

__all__ = ["EXAMPLES", "add_arguments", "run"]

EXAMPLES = """
  lics worlds generate --out data/worlds --count 100 && lics record --worlds data/worlds --split all --out data/demos
  lics record --expert fsmt --noise 0.25 --worlds ../shared/barn --split train --planner reference --out data/demos
  lics record --worlds data/worlds --split 0-9 --model models/lics.pt --keep-failed --out data/dagger
"""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--worlds", required=True, help="world folder (BARN layout: world_files/, path_files/)")
    parser.add_argument("--split", default="train",
                        help="worlds to record: train, test50, all, '3,5,7', '0-9' (default train)")
    parser.add_argument("--out", required=True, help="output folder for the bags")
    parser.add_argument("--expert", default="fsmt", help="expert policy (default fsmt)")
    parser.add_argument("--noise", type=float, default=0.25, help="σ of the execution noise on v and ω (default 0.25)")
    parser.add_argument("--trials", type=int, default=2, help="successful trials kept per world (default 2)")
    parser.add_argument("--max-attempts", type=int, default=8, help="trials tried per world at most (default 8)")
    parser.add_argument("--workers", type=int, default=max(1, os.cpu_count() or 1),
                        help="parallel processes (default: all cores)")
    parser.add_argument("--max-v", type=float, default=2.0, help="max forward speed, m/s (default 2.0)")
    parser.add_argument("--max-w", type=float, default=3.14, help="max turn rate, rad/s (default 3.14)")
    parser.add_argument("--lookahead", type=float, default=2.0, help="local goal distance L, m (default 2.0)")
    parser.add_argument("--planner", default="astar",
                        help="global planner: astar, reference (the world's path), straight (default astar)")
    parser.add_argument("--seed", type=int, default=0, help="base seed (default 0)")
    parser.add_argument("--timeout", type=float, default=100.0, help="trial timeout, s (default 100)")
    parser.add_argument("--compression", default="none", choices=["none", "bz2"], help="bag compression")
    parser.add_argument("--opt", action="append", default=[], metavar="KEY=VALUE",
                        help="expert option (repeatable)")
    parser.add_argument("--driver", default="",
                        help="policy that drives while the expert labels (DAgger-style), e.g. lics")
    parser.add_argument("--driver-opt", action="append", default=[], metavar="KEY=VALUE",
                        help="driver option (repeatable), e.g. recovery=false")
    parser.add_argument("--model", metavar="PATH",
                        help="the driver's LiCS model (implies --driver lics); same as --driver-opt model=PATH")
    parser.add_argument("--keep-failed", action="store_true",
                        help="keep the bags of collided / timed-out trials too (useful with --driver)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    add_dynamics_arguments(parser)
    parser.add_argument("--dynamics-jitter", type=float, default=0.0, metavar="J",
                        help="scale each attempt's latencies and time constants by a factor drawn from [1-J, 1+J] "
                             "(default 0: the profile as it is)")
    from lics.executor import add_executor_arguments

    add_executor_arguments(parser)


def run(args: argparse.Namespace) -> int:
    from lics.data.record import RecordConfig, RecordError, _make_driver, _make_expert, record
    from lics.executor import ExecutorError, executor_from_args
    from lics.planning.base import canonical_planner, make_planner
    from lics.world import WorldError, split_indices

    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    try:
        driver, driver_options = args.driver, parse_options(args.driver_opt, "--driver-opt")
        if args.model:
            if driver and driver != "lics":
                raise UserError("--model %s: a LiCS model, but --driver is %r" % (args.model, driver))
            driver = "lics"
            driver_options["model"] = args.model
        if driver == "lics" and "model" in driver_options:
            check_model(str(driver_options["model"]), "--model" if args.model else "--driver-opt model=")
        config = RecordConfig(
            expert=args.expert, noise=args.noise, max_v=args.max_v, max_w=args.max_w, lookahead=args.lookahead,
            planner=canonical_planner(args.planner), trials=args.trials, max_attempts=args.max_attempts, seed=args.seed,
            timeout=args.timeout, compression=args.compression, expert_options=parse_options(args.opt),
            driver=driver, driver_options=driver_options, keep_failed=args.keep_failed,
            dynamics=dynamics_from_args(args), dynamics_jitter=args.dynamics_jitter,
        ).check()
        indices = split_indices(args.split, args.worlds)
        _check_policy(lambda: _make_expert(config), "--expert", args.expert)
        if driver:
            _check_policy(lambda: _make_driver(config), "--driver", driver)
        _check_policy(lambda: make_planner(args.planner), "--planner", args.planner)
        check_output_dir(args.out, "--out")
        executor = executor_from_args(args) if args.executor == "ray" else None
    except UserError:
        raise
    except (RecordError, WorldError, ExecutorError, ValueError) as exc:
        raise UserError(str(exc)) from None
    try:
        summary = record(args.worlds, indices, args.out, config, workers=max(1, args.workers),
                         progress=not args.no_progress, executor=executor)
    except (RecordError, ExecutorError) as exc:
        raise UserError(str(exc)) from None
    except KeyboardInterrupt:
        print("lics record: interrupted; finished bags are kept, re-run to continue", file=sys.stderr)
        return 130
    finally:
        if executor is not None:
            executor.close()
    print(json.dumps(summary, indent=1, sort_keys=True))
    return 0 if not summary["world_errors"] else 1


def _check_policy(build, option: str, value: str) -> None:
    """Builds the expert / driver / planner once, so a bad name or option fails before the first world."""
    try:
        build()
    except (ValueError, TypeError, RuntimeError, ImportError) as exc:
        raise UserError("%s %s: %s; nothing was recorded" % (option, value, exc)) from None
