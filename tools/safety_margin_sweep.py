"""The paper's safety check (steering off) with several footprint margins, against the network alone.

Usage (from the repository root, with the venv; ~5-10 min on 2 cores)::

    .venv/bin/python tools/safety_margin_sweep.py --variants none,default,margin0,margin0_back30 \\
        --worlds 0-29 --speeds 1.2,2.0 --out models/paper/validation/margin_0-29.json
    .venv/bin/python tools/safety_margin_sweep.py --variants margin0,none --worlds 30-89 --speeds 1.6,2.0 \\
        --out models/paper/validation/margin_30-89.json

Worlds ``generate_world(30000 + N)`` (validation worlds, apart from the measurement set 20000 + N), the reference
path, 40 s timeout, trial seed N. ``none`` is the network alone; ``default`` the check with the shipped 3 cm
margin; ``margin0`` on the footprint itself (what :data:`lics.runtime.safety.PAPER_SAFETY` became);
``margin0_back30`` also backs up when something is within 0.3 m ahead. Writes the outcome of every trial per
variant and speed, and the counts.
"""

from __future__ import annotations

import argparse
import json
import sys
from concurrent.futures import ProcessPoolExecutor

VARIANTS = {
    "none": None,
    "default": {},
    "margin0": {"margin": 0.0},
    "margin0_back30": {"margin": 0.0, "backup_clearance": 0.3},
}


def _one(args):
    from lics.barn import TrialConfig, run_trial
    from lics.planning.base import make_planner
    from lics.policies import make_policy
    from lics.runtime.layers import CheckLayer
    from lics.safety import SafetyConfig
    from lics.world import generate_world

    name, w, v, model = args
    world = generate_world(30000 + w, index=w)
    pol = make_policy("lics_paper", max_v=v, max_w=3.14, model=model)
    if VARIANTS[name] is not None:
        pol.layers.append(CheckLayer(SafetyConfig(steer_range=0.0, **VARIANTS[name])))
    r = run_trial(world, pol, make_planner("reference", world=world),
                  TrialConfig(max_v=v, max_w=3.14, seed=w, timeout=40))
    return name, w, v, r.outcome


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--variants", default="none,margin0")
    ap.add_argument("--worlds", default="0-29", help="A-B")
    ap.add_argument("--speeds", default="1.2,2.0")
    ap.add_argument("--model", default="models/lics.pt")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", required=True)
    args = ap.parse_args(argv)
    a, b = (int(x) for x in args.worlds.split("-"))
    names = args.variants.split(",")
    jobs = [(n, w, float(v), args.model) for n in names for v in args.speeds.split(",") for w in range(a, b + 1)]
    res = {}
    with ProcessPoolExecutor(args.workers) as ex:
        for n, _w, v, o in ex.map(_one, jobs):
            res.setdefault("%s@%.1f" % (n, v), []).append(o)
    doc = {"command": " ".join(["tools/safety_margin_sweep.py"] + list(sys.argv[1:] if argv is None else argv)),
           "outcomes": res,
           "counts": {k: {"success": o.count("success"), "collision": o.count("collision"),
                          "timeout": o.count("timeout"), "trials": len(o)} for k, o in res.items()}}
    with open(args.out, "w") as f:
        f.write(json.dumps(doc, indent=1) + "\n")
    print(json.dumps(doc["counts"], indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
