"""``lics sim``: one BARN trial in the simulator; prints the harness's ``out.txt`` line.

With no arguments it drives the shipped LiCS model (``models/lics.pt``, safety layer on, as ``lics bench
--safety on``) at 1.4 m/s on generated world 0, and draws the trial to a PNG in the cache folder
(``~/.cache/lics/sim/``; ``--png PATH`` chooses, ``--no-png`` skips). Without ``--worlds`` world N is
``generate_world(SEED + N)``, the same world ``lics worlds generate --seed SEED`` writes as world N; it is
written to ``~/.cache/lics/worlds/seed_SEED/`` (for ``--worlds``). ``--seed`` also seeds the scan noise and
the execution noise.

A DynaBARN world (``--world 300``..``359``: moving obstacles; ``--worlds ../shared/dynabarn`` for the harness's,
else ``generate_dynabarn_world(SEED, N)``) runs the harness's DynaBARN protocol; ``--phase SECONDS`` fixes the
obstacles' animation time at the start (default: drawn from ``--seed``), and the picture shows the robot's and
the obstacles' paths coloured by time.

Exit status: 0 after a trial (whatever its outcome), 1 when the model faulted (non-finite output: the robot was
stopped), 2 for bad input (one line naming the option).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import logging
import sys
from typing import Any, Dict, List

from lics.commands.common import (
    UserError,
    add_dynamics_arguments,
    cache_dir,
    check_model,
    check_output_file,
    dynamics_from_args,
    parse_policy_options,
)
from lics.commands.common import parse_options as _parse_options

__all__ = ["EXAMPLES", "add_arguments", "parse_options", "run"]

EXAMPLES = """
  lics sim                                                  # shipped LiCS, world 0, 1.4 m/s; prints the PNG path
  lics sim --worlds ../shared/barn --world 6 --policy fsmt --max-v 2.0 --dynamics ideal --png w6.png
  lics sim --worlds ../shared/dynabarn --world 300 --dynamics-opt latency=0.1 --png w300.png   # moving obstacles
"""

DEFAULT_MAX_V = 1.4


def parse_options(items: List[str]) -> Dict[str, Any]:
    """``["a=1", "b=x"]`` → ``{"a": 1, "b": "x"}`` (ints, floats, true/false recognised)."""
    return _parse_options(items)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--worlds", help="BARN world folder (default: a generated world, written to the cache)")
    parser.add_argument("--world", type=int, default=0, help="world index N (default 0)")
    parser.add_argument("--policy", default=None,
                        help="policy: lics, fsmt, dwa, goal (default lics)")
    parser.add_argument("--model", default=None, metavar="PATH",
                        help="LiCS model (default models/lics.pt); same as --policy-opt lics:model=PATH")
    parser.add_argument("--planner", default="reference",
                        help="global planner: reference (the world's path), straight, astar (default reference)")
    parser.add_argument("--max-v", type=float, default=DEFAULT_MAX_V,
                        help="max forward speed, m/s (default %.1f)" % DEFAULT_MAX_V)
    parser.add_argument("--max-w", type=float, default=3.14, help="max turn rate, rad/s (default 3.14)")
    parser.add_argument("--seed", type=int, default=0, help="noise seed (and generated-world seed) (default 0)")
    parser.add_argument("--exec-noise", type=float, default=0.0, help="σ of the execution noise on v, ω (default 0)")
    parser.add_argument("--timeout", type=float, default=100.0, help="trial timeout, s of simulated time")
    parser.add_argument("--safety", nargs="?", const="on", default="auto", choices=("on", "off", "auto"),
                        help="lics.safety.SafetyCheck filter, as lics bench --safety (default auto: on for lics)")
    parser.add_argument("--policy-opt", action="append", default=[], metavar="[POLICY:]KEY=VALUE",
                        help="policy option (repeatable), as in lics bench, e.g. lics:recovery=false")
    parser.add_argument("--opt", action="append", default=[], metavar="KEY=VALUE",
                        help="deprecated spelling of --policy-opt KEY=VALUE")
    add_dynamics_arguments(parser)
    parser.add_argument("--phase", type=float, default=None, metavar="SECONDS",
                        help="DynaBARN: the moving obstacles' animation time at the start (default: drawn from --seed)")
    parser.add_argument("--png", help="draw the world, reference path and trajectory here (default: the cache)")
    parser.add_argument("--no-png", action="store_true", help="do not draw the trial")
    parser.add_argument("--out", help="append the result line to this out.txt")
    parser.add_argument("--json", action="store_true", help="print a JSON summary instead of the result line")


def _policy_and_options(args: argparse.Namespace) -> Dict[str, Any]:
    policy = args.policy or "lics"
    if args.opt:
        print("lics sim: --opt KEY=VALUE is deprecated; use --policy-opt %s:KEY=VALUE" % policy, file=sys.stderr)
    opts = parse_policy_options(list(args.opt), [policy], "--opt").get(policy, {})
    opts.update(parse_policy_options(args.policy_opt, [policy]).get(policy, {}))
    given = "--policy-opt %s:model=" % policy if "model" in opts else ""
    if args.model is not None:
        if policy != "lics":
            raise UserError("--model %s: a LiCS model, but --policy is %r; use --policy lics" % (args.model, policy))
        opts["model"] = args.model
        given = "--model"
    if policy == "lics" and "model" in opts:
        check_model(str(opts["model"]), given or "--model")
    return {"policy": policy, "options": opts}


def _generated_world(seed: int, index: int):
    """World ``index`` of ``lics worlds generate --seed SEED``, (re)written to the cache folder.

    Written on every call (0.1 s): a folder left by an older world generator never stands in for the current one.
    """
    from lics.world import generate_world, generate_worlds, load_world

    folder = cache_dir("worlds", "seed_%d" % seed)
    try:
        generate_worlds(folder, 1, seed=seed + index, start_index=index)
        return load_world(folder, index), folder
    except OSError:  # a read-only cache: the same world, in memory only
        return generate_world(seed + index, index=index), None


def _trajectory_sha1(result: Any) -> str:
    import numpy as np

    traj = np.ascontiguousarray(np.asarray(result.trajectory, dtype=np.float64))
    return hashlib.sha1(traj.tobytes()).hexdigest()


def run(args: argparse.Namespace) -> int:
    from lics.barn import BarnError, TrialConfig, run_trial
    from lics.planning.base import PlannerError, make_planner
    from lics.policies import PolicyError, make_policy
    from lics.world import WorldError, load_world

    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    policy_name = args.policy or "lics"
    if args.world < 0:
        raise UserError("--world %d: a world index is >= 0" % args.world)
    try:
        chosen = _policy_and_options(args)
        safety_on = args.safety == "on" or (args.safety == "auto" and policy_name == "lics")
        if args.out:
            check_output_file(args.out, "--out")
        png = None
        if not args.no_png:
            png = args.png or cache_dir(
                "sim", "%s_world%d_%s_%s_%.1f.png" % ("barn" if args.worlds else "gen%d" % args.seed, args.world,
                                                     policy_name, args.planner, args.max_v))
            check_output_file(png, "--png")
        from lics.world.dynabarn import DYNABARN_FIRST_INDEX, generate_dynabarn_world

        if args.worlds:
            world = load_world(args.worlds, args.world)
        elif args.world >= DYNABARN_FIRST_INDEX:
            world = generate_dynabarn_world(args.seed, index=args.world)
        else:
            world, _ = _generated_world(args.seed, args.world)
        policy = make_policy(policy_name, max_v=args.max_v, max_w=args.max_w, **chosen["options"])
        planner = make_planner(args.planner, world=world)
        safety = None
        if safety_on:
            from lics.safety import SafetyCheck

            safety = SafetyCheck()
        from lics.sim import SimConfig

        dynamics = dynamics_from_args(args)
        cfg = TrialConfig(
            max_v=args.max_v, max_w=args.max_w, seed=args.seed, exec_noise=args.exec_noise, timeout=args.timeout,
            sim=SimConfig(dynamics=dynamics, dynabarn_phase=args.phase),
        )
        cfg.check()
    except (WorldError, PolicyError, PlannerError, BarnError, ValueError) as exc:
        raise UserError(str(exc)) from None
    except ImportError as exc:
        raise UserError("policy %r needs a module that is not installed: %s" % (policy_name, exc)) from None
    except RuntimeError as exc:  # CheckpointError: a corrupt, tampered or non-finite model
        raise UserError(str(exc)) from None
    result = run_trial(world, policy, planner, cfg, safety=safety)
    line = result.out_line()
    fault = getattr(policy, "fault", None)
    if args.json:
        print(
            json.dumps(
                {
                    "world": world.name,
                    "world_idx": result.world_idx,
                    "policy": policy_name,
                    "planner": args.planner,
                    "max_v": args.max_v,
                    "safety": safety is not None,
                    "dynamics": dynamics.to_dict(),
                    "outcome": result.outcome,
                    "success": result.success,
                    "collided": result.collided,
                    "timeout": result.timeout,
                    "time": round(result.time, 4),
                    "optimal_time": round(result.optimal_time, 4),
                    "nav_metric": round(result.nav_metric, 4),
                    "steps": result.steps,
                    "collision_point": None if result.collision_point is None else result.collision_point.tolist(),
                    "line": line,
                    "trajectory_sha1": _trajectory_sha1(result),
                    "fault": fault,
                    **({"protocol": "dynabarn", "harness_nav_metric": round(result.harness_nav_metric, 4),
                        "phase": round(result.phase, 6), "collision_kind": result.collision_kind}
                       if result.dynabarn else {}),
                }
            )
        )
    else:
        print(line)
    if args.out:
        with open(args.out, "a") as f:
            f.write(line + "\n")
    if png:
        from lics.sim.render import render_trial_png

        title = "%s · %s · %s plan · max_v %.2f m/s · %s" % (world.name, policy_name, args.planner, args.max_v,
                                                              dynamics.name)
        render_trial_png(world, result, png, title=title)
        print("picture: %s" % png, file=sys.stderr)
    if fault:
        print("lics sim: the model faulted (%s); the robot was stopped" % fault, file=sys.stderr)
        return 1
    return 0
