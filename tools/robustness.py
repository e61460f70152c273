#!/usr/bin/env python3
"""The robustness table and heat map: success per policy over a grid of actuation latency × lag time constant.

Reads ``lics bench --out`` folders whose trials ran under ``--dynamics gazebo --dynamics-opt latency=L
--dynamics-opt tau_v=T --dynamics-opt tau_w=T`` (any number of folders, any cells), groups the trials by
policy, max speed, latency and τ (``tau_v``; ``tau_w`` must be equal), and writes:

- ``OUT/robustness.json``: every cell (success / collision / timeout %, mean score, trials, worlds) and the
  commands of the source folders;
- ``OUT/robustness.md``: one table per max speed (rows: policy, columns: latency × τ);
- ``OUT/robustness.png``: a heat map of success per policy (one panel per policy and speed).

Example (the model card's grid; see docs/reproduce.md for the bench lines)::

    python tools/robustness.py --results build/bench/robust/* --out models/results/robustness
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from collections import defaultdict
from typing import Any, Dict, List, Tuple

ORDER = ("lics", "lics_paper", "lics_release", "fsmt")


def load(folders: List[str]) -> Tuple[Dict[Tuple[str, float, float, float], List[Dict[str, Any]]], List[str]]:
    cells: Dict[Tuple[str, float, float, float], List[Dict[str, Any]]] = defaultdict(list)
    commands: List[str] = []
    for folder in folders:
        path = folder if folder.endswith(".json") else os.path.join(folder, "results.json")
        try:
            with open(path) as f:
                doc = json.load(f)
        except (OSError, ValueError) as exc:
            sys.exit("robustness: cannot read %s (%s); expected a lics bench --out folder" % (path, exc))
        if doc.get("command"):
            commands.append(doc["command"])
        for t in doc.get("trials", []):
            d = t.get("dynamics") or {}
            if not isinstance(d, dict) or "latency" not in d:
                sys.exit("robustness: %s: a trial without recorded dynamics (rerun it with this package's bench)"
                         % path)
            if abs(float(d["tau_v"]) - float(d["tau_w"])) > 1e-12:
                sys.exit("robustness: %s: tau_v %g != tau_w %g; the grid takes them equal"
                         % (path, d["tau_v"], d["tau_w"]))
            key = (str(t.get("label") or t["policy"]), round(float(t["max_v"]), 2), round(float(d["latency"]), 3),
                   round(float(d["tau_v"]), 3))
            cells[key].append(t)
    if not cells:
        sys.exit("robustness: no trials in %s" % ", ".join(folders))
    return cells, commands


def summarise(trials: List[Dict[str, Any]]) -> Dict[str, Any]:
    n = len(trials)
    return {
        "success_pct": round(100.0 * sum(bool(t["success"]) for t in trials) / n, 2),
        "collision_pct": round(100.0 * sum(bool(t.get("collided")) for t in trials) / n, 2),
        "timeout_pct": round(100.0 * sum(bool(t.get("timeout")) and not t.get("success") for t in trials) / n, 2),
        "avg_score": round(sum(float(t.get("nav_metric") or 0.0) for t in trials) / n, 4),
        "n_trials": n,
        "n_worlds": len({t["world_idx"] for t in trials}),
    }


def main(argv: List[str] = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--results", nargs="+", required=True, help="lics bench --out folders")
    ap.add_argument("--out", required=True, help="output folder")
    args = ap.parse_args(argv)
    cells, commands = load(args.results)
    os.makedirs(args.out, exist_ok=True)
    policies = [p for p in ORDER if any(k[0] == p for k in cells)] + sorted({k[0] for k in cells} - set(ORDER))
    speeds = sorted({k[1] for k in cells})
    lats = sorted({k[2] for k in cells})
    taus = sorted({k[3] for k in cells})
    rows = [dict(policy=k[0], max_v=k[1], latency=k[2], tau=k[3], **summarise(v)) for k, v in sorted(cells.items())]
    with open(os.path.join(args.out, "robustness.json"), "w") as f:
        json.dump({"cells": rows, "commands": commands, "tool": "tools/robustness.py"}, f, indent=1)
    by = {(r["policy"], r["max_v"], r["latency"], r["tau"]): r for r in rows}
    md: List[str] = []
    cols = [(la, ta) for la in lats for ta in taus]
    for v in speeds:
        md += ["#### Success %% by actuation latency L (s) × lag τ = tau_v = tau_w (s), %g m/s" % v, ""]
        md += ["| policy | " + " | ".join("L %g, τ %g" % c for c in cols) + " |",
               "|---|" + "---:|" * len(cols)]
        for p in policies:
            vals = []
            for la, ta in cols:
                r = by.get((p, v, la, ta))
                vals.append("–" if r is None else "%.0f" % r["success_pct"])
            md.append("| %s | %s |" % (p, " | ".join(vals)))
        md.append("")
    n = {r["n_worlds"] for r in rows}
    md += ["Other dynamics values as `gazebo`; %s worlds per cell; `robustness.json` has collisions, timeouts and "
           "scores." % "/".join(str(x) for x in sorted(n)), ""]
    with open(os.path.join(args.out, "robustness.md"), "w") as f:
        f.write("\n".join(md))
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        import numpy as np
    except ImportError:
        print("robustness: matplotlib missing, no heat map", file=sys.stderr)
        return 0
    fig, axes = plt.subplots(len(speeds), len(policies), figsize=(2.6 * len(policies), 2.5 * len(speeds)),
                             squeeze=False)
    for i, v in enumerate(speeds):
        for j, p in enumerate(policies):
            ax = axes[i][j]
            grid = np.full((len(lats), len(taus)), np.nan)
            for a, la in enumerate(lats):
                for b, ta in enumerate(taus):
                    r = by.get((p, v, la, ta))
                    if r is not None:
                        grid[a, b] = r["success_pct"]
            ax.imshow(grid, vmin=50, vmax=100, cmap="RdYlGn", origin="lower")
            for a in range(len(lats)):
                for b in range(len(taus)):
                    if np.isfinite(grid[a, b]):
                        ax.text(b, a, "%.0f" % grid[a, b], ha="center", va="center", fontsize=9)
            ax.set_xticks(range(len(taus)))
            ax.set_xticklabels(["%g" % t for t in taus])
            ax.set_yticks(range(len(lats)))
            ax.set_yticklabels(["%g" % la for la in lats])
            ax.set_title("%s, %g m/s" % (p, v), fontsize=9)
            if i == len(speeds) - 1:
                ax.set_xlabel("τ (s)")
            if j == 0:
                ax.set_ylabel("latency (s)")
    fig.suptitle("success % under actuation latency × lag", fontsize=10)
    fig.tight_layout()
    fig.savefig(os.path.join(args.out, "robustness.png"), dpi=110)
    return 0


if __name__ == "__main__":
    sys.exit(main())
