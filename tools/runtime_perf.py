#!/usr/bin/env python3
"""The run-time costs under two interpreters, several runs each, interleaved: one JSON document.

Runs ``lics perf --json --only lics.inference.perf`` alternately under the development interpreter (this one) and
a Python 3.8 interpreter with the run-time floor set (the venv of ``make test``'s 3.8 job, no torch), and writes
every run plus, per interpreter, the median and range of each ``*_us_p50*`` metric. A single run on a shared
machine can be 1.5x off; compare medians. Before each run the tool times a fixed pure-Python loop (``host_loop_ms``,
the same work every time): how far that moves between runs is how much the host itself drifted. Within a run,
``lics perf`` pairs every block of timed calls with a host probe and reports the costs at the host's fastest too
(``*_us_p50_fast_host``, :mod:`lics.inference.perf`).

Example::

    .venv/bin/python tools/runtime_perf.py --py38 build/py38/bin/python --runs 5 \\
        --out models/reproduce/runtime_perf.json
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import subprocess
import sys
import time
from typing import Any, Dict, List

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
PERF = ["-m", "lics.cli", "perf", "--json", "--only", "lics.inference.perf"]


def _run(python: str, src_path: bool) -> Dict[str, Any]:
    env = dict(os.environ)
    if src_path:  # the 3.8 venv has lics installed from a wheel; run this checkout's code
        env["PYTHONPATH"] = os.path.join(ROOT, "src")
    out = subprocess.run([python] + PERF, cwd=ROOT, env=env, check=True, capture_output=True, text=True)
    return json.loads(out.stdout)


def _host_loop_ms() -> float:
    """A fixed pure-Python workload (one million multiply-adds), ms: the host's speed at this moment."""
    t = time.perf_counter()
    acc = 0
    for i in range(1000000):
        acc += i * i
    return round((time.perf_counter() - t) * 1e3, 1)


def _summary(runs: List[Dict[str, Any]]) -> Dict[str, Any]:
    keys = sorted(k for k in runs[0] if "_us_p50" in k or k == "host_loop_ms" or k.startswith("host_probe_ms"))
    out: Dict[str, Any] = {}
    for k in keys:
        v = sorted(float(r[k]) for r in runs if k in r)
        out[k] = {"median": v[len(v) // 2] if len(v) % 2 else round((v[len(v) // 2 - 1] + v[len(v) // 2]) / 2, 1),
                  "min": v[0], "max": v[-1]}
    return out


def main(argv: List[str] = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--py38", required=True, help="the Python 3.8 interpreter of the run-time venv")
    parser.add_argument("--runs", type=int, default=5, help="runs per interpreter (default 5)")
    parser.add_argument("--out", required=True, help="the JSON file to write")
    args = parser.parse_args(argv)
    if args.runs < 1:
        parser.error("--runs=%d must be at least 1" % args.runs)
    runs: Dict[str, List[Dict[str, Any]]] = {"py311": [], "py38": []}
    for i in range(args.runs):
        for name, python, src in (("py311", sys.executable, False), ("py38", args.py38, True)):
            host = _host_loop_ms()
            r = _run(python, src)
            r["host_loop_ms"] = host
            runs[name].append(r)
            print("run %d %s: features+infer %.1f us (fast host %s), act %.1f us (fast host %s), network %s us "
                  "(load %.2f, host loop %.1f ms, probe p25-p75 %s-%s ms)"
                  % (i + 1, name, r["lics_features_infer_us_p50"], r.get("lics_features_infer_us_p50_fast_host"),
                     r["lics_act_us_p50"], r.get("lics_act_us_p50_fast_host"),
                     r.get("lics_network_us_p50_split", r.get("lics_network_us_p50_complete")),
                     r["runtime_loadavg_1min"], host, r.get("host_probe_ms_p25"), r.get("host_probe_ms_p75")),
                  flush=True)
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True, text=True)
    doc = {
        "command": "tools/runtime_perf.py --py38 %s --runs %d" % (args.py38, args.runs),
        "command_py311": " ".join([os.path.relpath(sys.executable, ROOT)] + PERF),
        "command_py38": "PYTHONPATH=src %s %s" % (args.py38, " ".join(PERF)),
        "commit": commit.stdout.strip() or None,
        "cpu": runs["py311"][0].get("cpu"),
        "cpu_count": runs["py311"][0].get("cpu_count"),
        "date": datetime.date.today().isoformat(),
        "summary": {k: _summary(v) for k, v in runs.items()},
        "runs": runs,
    }
    os.makedirs(os.path.dirname(os.path.abspath(args.out)), exist_ok=True)
    with open(args.out, "w") as f:
        json.dump(doc, f, indent=1, sort_keys=True)
        f.write("\n")
    print("wrote %s" % args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
