#!/usr/bin/env python3
"""The package's DWA against move_base's DWA in the BARN harness (Gazebo): per-world times and success.

Reads one or more ``lics bench`` result folders (``trials.jsonl``; policy ``dwa``) and the Gazebo harness log
(``world_idx success collided timeout time nav_metric``, ``../shared/peer/gazebo_out_dwa.txt``), and for each
run prints and records:

- success / collision / timeout rates of the run and of Gazebo (over the worlds both have);
- the per-world median time of successes, and over the worlds where both succeeded at least once: the median
  of the per-world ratios sim / Gazebo, the ratio of the means, and the Pearson and Spearman correlations;
- the worlds where the run and Gazebo disagree most.

Usage::

    .venv/bin/python tools/dwa_peer.py --run old_ideal=build/dwa/old_ideal --run harness_ideal=build/dwa/mb_ideal \
        --json models/calibration/dwa/dwa_peer.json

Only numpy and the standard library; Python 3.8.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
from collections import defaultdict
from typing import Any, Dict, List, Tuple

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
DEFAULT_LOG = os.path.normpath(os.path.join(HERE, "..", "..", "shared", "peer", "gazebo_out_dwa.txt"))


def read_gazebo(path: str) -> Dict[int, List[Tuple[bool, bool, bool, float]]]:
    """world -> [(success, collided, timeout, time)] from a harness ``out.txt``."""
    out: Dict[int, List[Tuple[bool, bool, bool, float]]] = defaultdict(list)
    with open(path) as f:
        for line in f:
            parts = line.split()
            if len(parts) < 5 or not parts[0].lstrip("-").isdigit():
                continue
            out[int(parts[0])].append((parts[1] == "1", parts[2] == "1", parts[3] == "1", float(parts[4])))
    return dict(out)


def read_run(folder: str, policy: str = "dwa") -> Tuple[Dict[int, list], Dict[str, Any]]:
    """world -> [(success, collided, timeout, time)] from a bench folder's ``trials.jsonl``; + the run's settings."""
    path = os.path.join(folder, "trials.jsonl")
    out: Dict[int, List[Tuple[bool, bool, bool, float]]] = defaultdict(list)
    meta: Dict[str, Any] = {}
    with open(path) as f:
        for line in f:
            line = line.strip()
            if not line:
                continue
            t = json.loads(line)
            if t.get("policy") != policy:
                continue
            out[int(t["world_idx"])].append(
                (bool(t["success"]), bool(t["collided"]), bool(t["timeout"]), float(t["time"]))
            )
            if not meta:
                meta = {k: t.get(k) for k in ("planner", "max_v", "options", "dynamics", "trial_timeout")}
    return dict(out), meta


def _rates(trials: List[Tuple[bool, bool, bool, float]]) -> Dict[str, float]:
    n = max(1, len(trials))
    return {
        "trials": len(trials),
        "success": 100.0 * sum(t[0] for t in trials) / n,
        "collision": 100.0 * sum(t[1] for t in trials) / n,
        "timeout": 100.0 * sum(t[2] for t in trials) / n,
    }


def _median_success_time(trials: List[Tuple[bool, bool, bool, float]]) -> float:
    ts = [t[3] for t in trials if t[0]]
    return float(np.median(ts)) if ts else float("nan")


def _spearman(a: np.ndarray, b: np.ndarray) -> float:
    ra = np.argsort(np.argsort(a)).astype(float)
    rb = np.argsort(np.argsort(b)).astype(float)
    return float(np.corrcoef(ra, rb)[0, 1])


def compare(run: Dict[int, list], gazebo: Dict[int, list]) -> Dict[str, Any]:
    worlds = sorted(set(run) & set(gazebo))
    sim_all = [t for w in worlds for t in run[w]]
    gz_all = [t for w in worlds for t in gazebo[w]]
    pairs = []
    for w in worlds:
        ts, tg = _median_success_time(run[w]), _median_success_time(gazebo[w])
        if math.isfinite(ts) and math.isfinite(tg):
            pairs.append((w, ts, tg))
    res: Dict[str, Any] = {
        "worlds": len(worlds),
        "sim": _rates(sim_all),
        "gazebo": _rates(gz_all),
        "paired_worlds": len(pairs),
    }
    if len(pairs) >= 3:
        s = np.array([p[1] for p in pairs])
        g = np.array([p[2] for p in pairs])
        ratio = s / g
        res.update(
            median_time_ratio=float(np.median(ratio)),
            mean_time_ratio=float(s.mean() / g.mean()),
            pearson=float(np.corrcoef(s, g)[0, 1]),
            spearman=_spearman(s, g),
            sim_mean_time=float(s.mean()),
            gazebo_mean_time=float(g.mean()),
            mean_abs_log_ratio=float(np.mean(np.abs(np.log(ratio)))),
        )
        order = np.argsort(-np.abs(np.log(ratio)))[:5]
        res["largest_time_gaps"] = [
            {"world": int(pairs[i][0]), "sim": round(float(s[i]), 2), "gazebo": round(float(g[i]), 2)} for i in order
        ]
    # Worlds where one side fails (per-world success rate differs by at least one half).
    disagree = []
    for w in worlds:
        ps = np.mean([t[0] for t in run[w]])
        pg = np.mean([t[0] for t in gazebo[w]])
        if abs(ps - pg) >= 0.5:
            disagree.append({"world": w, "sim_success": float(ps), "gazebo_success": float(pg)})
    res["success_disagreements"] = disagree
    return res


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--run", action="append", default=[], metavar="NAME=FOLDER", help="a lics bench folder")
    ap.add_argument("--gazebo", default=DEFAULT_LOG, help="the harness log (default %(default)s)")
    ap.add_argument("--json", default=None, help="write the comparison here")
    ap.add_argument("--command", action="append", default=[], metavar="NAME=CMD", help="the bench command of NAME")
    args = ap.parse_args(argv)
    if not args.run:
        ap.error("give at least one --run NAME=FOLDER")
    gazebo = read_gazebo(args.gazebo)
    commands = dict(c.split("=", 1) for c in args.command)
    out: Dict[str, Any] = {
        "gazebo_log": os.path.relpath(args.gazebo),
        "gazebo_trials": sum(len(v) for v in gazebo.values()),
        "metric_notes": "per-world median time of successes; ratio = sim / gazebo over worlds both succeed in",
        "runs": {},
    }
    print("%-16s %6s %6s %6s | %6s %6s %6s | %5s %7s %7s %7s" % (
        "run", "succ%", "coll%", "tout%", "gz_s%", "gz_c%", "gz_t%", "pairs", "med_rat", "pearson", "spearm"))
    for spec in args.run:
        name, _, folder = spec.partition("=")
        if not folder:
            ap.error("--run wants NAME=FOLDER, got %r" % spec)
        run, meta = read_run(folder)
        if not run:
            print("%s: no dwa trials in %s" % (name, folder), file=sys.stderr)
            return 1
        res = compare(run, gazebo)
        res["folder"] = folder
        res["settings"] = meta
        if name in commands:
            res["command"] = commands[name]
        out["runs"][name] = res
        print("%-16s %6.1f %6.1f %6.1f | %6.1f %6.1f %6.1f | %5d %7.3f %7.3f %7.3f" % (
            name, res["sim"]["success"], res["sim"]["collision"], res["sim"]["timeout"],
            res["gazebo"]["success"], res["gazebo"]["collision"], res["gazebo"]["timeout"],
            res["paired_worlds"], res.get("median_time_ratio", float("nan")),
            res.get("pearson", float("nan")), res.get("spearman", float("nan"))))
    if args.json:
        os.makedirs(os.path.dirname(os.path.abspath(args.json)), exist_ok=True)
        with open(args.json, "w") as f:
            json.dump(out, f, indent=1, sort_keys=True)
            f.write("\n")
        print("wrote %s" % args.json)
    return 0


if __name__ == "__main__":
    sys.exit(main())
