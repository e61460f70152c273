"""``lics sim``: one BARN trial in the simulator; prints the harness's ``out.txt`` line.

Examples::

    lics sim --worlds ../shared/barn --world 0 --policy goal --max-v 1.4 --png world0.png
    lics sim --world 3 --seed 7 --policy fsmt --planner astar      # generated world (no BARN folder needed)
    lics sim --worlds BARN --world 6 --policy lics --opt model=models/lics.pt --out out.txt

Without ``--worlds`` the world is ``generate_world(SEED + N)``, the same world ``lics worlds generate --seed
SEED`` writes as world N. ``--seed`` also seeds the scan noise and the execution noise.
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
from typing import Any, Dict, List

__all__ = ["add_arguments", "parse_options", "run"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--worlds", help="BARN world folder (default: a generated world)")
    parser.add_argument("--world", type=int, default=0, help="world index N (default 0)")
    parser.add_argument("--policy", default="goal", help="policy name: goal, fsmt, dwa, lics (default goal)")
    parser.add_argument("--planner", default="reference",
                        help="global planner: reference (the world's path), straight, astar (default reference)")
    parser.add_argument("--max-v", type=float, default=0.5, help="max forward speed, m/s (default 0.5)")
    parser.add_argument("--max-w", type=float, default=3.14, help="max turn rate, rad/s (default 3.14)")
    parser.add_argument("--seed", type=int, default=0, help="noise seed (and generated-world seed) (default 0)")
    parser.add_argument("--exec-noise", type=float, default=0.0, help="σ of the execution noise on v, ω (default 0)")
    parser.add_argument("--timeout", type=float, default=100.0, help="trial timeout, s of simulated time")
    parser.add_argument("--safety", action="store_true", help="filter commands through lics.safety.SafetyCheck")
    parser.add_argument(
        "--opt", action="append", default=[], metavar="KEY=VALUE", help="policy option (repeatable), e.g. model=PATH"
    )
    parser.add_argument("--png", help="draw the world, reference path and trajectory to this PNG")
    parser.add_argument("--out", help="append the result line to this out.txt")
    parser.add_argument("--json", action="store_true", help="print a JSON summary instead of the result line")


def parse_options(items: List[str]) -> Dict[str, Any]:
    """``["a=1", "b=x"]`` → ``{"a": 1, "b": "x"}`` (ints, floats, true/false recognised)."""
    out: Dict[str, Any] = {}
    for item in items:
        key, sep, val = item.partition("=")
        if not sep or not key:
            raise ValueError("option %r is not KEY=VALUE" % item)
        v: Any = val
        low = val.lower()
        if low in ("true", "false"):
            v = low == "true"
        else:
            for cast in (int, float):
                try:
                    v = cast(val)
                    break
                except ValueError:
                    pass
        out[key.replace("-", "_")] = v
    return out


def run(args: argparse.Namespace) -> int:
    from lics.barn import BarnError, TrialConfig, run_trial
    from lics.planning.base import PlannerError, make_planner
    from lics.policies import PolicyError, make_policy
    from lics.world import WorldError, generate_world, load_world

    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    try:
        if args.worlds:
            world = load_world(args.worlds, args.world)
        else:
            world = generate_world(args.seed + args.world, index=args.world)
        options = parse_options(args.opt)
        policy = make_policy(args.policy, max_v=args.max_v, max_w=args.max_w, **options)
        planner = make_planner(args.planner, world=world)
        safety = None
        if args.safety:
            from lics.safety import SafetyCheck

            safety = SafetyCheck()
        cfg = TrialConfig(
            max_v=args.max_v, max_w=args.max_w, seed=args.seed, exec_noise=args.exec_noise, timeout=args.timeout
        )
        result = run_trial(world, policy, planner, cfg, safety=safety)
    except (WorldError, PolicyError, PlannerError, BarnError, ValueError, ImportError) as exc:
        print("lics sim: %s" % exc, file=sys.stderr)
        return 1
    line = result.out_line()
    if args.json:
        print(
            json.dumps(
                {
                    "world": world.name,
                    "world_idx": result.world_idx,
                    "policy": args.policy,
                    "planner": args.planner,
                    "max_v": args.max_v,
                    "outcome": result.outcome,
                    "success": result.success,
                    "collided": result.collided,
                    "timeout": result.timeout,
                    "time": round(result.time, 4),
                    "optimal_time": round(result.optimal_time, 4),
                    "nav_metric": round(result.nav_metric, 4),
                    "steps": result.steps,
                    "collision_point": None if result.collision_point is None else result.collision_point.tolist(),
                }
            )
        )
    else:
        print(line)
    if args.out:
        with open(args.out, "a") as f:
            f.write(line + "\n")
    if args.png:
        from lics.sim.render import render_trial_png

        title = "%s · %s · %s plan · max_v %.2f m/s" % (world.name, args.policy, args.planner, args.max_v)
        render_trial_png(world, result, args.png, title=title)
    return 0
