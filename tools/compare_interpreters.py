#!/usr/bin/env python3
"""The same BARN trials under two interpreters: the run time on Python 3.8 (its floor dependencies, no torch)
and the development venv (Python 3.11, today's pins). Writes one JSON document.

Each interpreter runs ``lics bench`` with identical arguments (generated BARN-method worlds, the same trial
seeds), then the result lines are compared trial by trial; the network's outputs on the manifest's probe
inputs are compared too (onnxruntime 1.19 vs 1.32, numpy 1.24 vs 2.4), which is where any divergence starts.
The 3.8 interpreter runs the ``lics`` installed in its environment (reinstall it after changing the code:
``build/py38/bin/pip install --no-deps --no-build-isolation .``).

Example::

    .venv/bin/python tools/compare_interpreters.py --py38 build/py38/bin/python --out models/reproduce/interpreters.json
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
from typing import Dict, List

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

PROBE = (
    "import json, numpy as np, onnxruntime, platform\n"
    "from lics.inference.artifact import load_runtime_model, probe_inputs\n"
    "d, r = load_runtime_model('models/lics.pt')\n"
    "s, g = probe_inputs(720, 16)\n"
    "out = np.concatenate([r.run(s[i:i + 1], g[i:i + 1]) for i in range(16)])\n"
    "print(json.dumps({'python': platform.python_version(), 'numpy': np.__version__,\n"
    "                  'onnxruntime': onnxruntime.__version__, 'outputs': out.astype(float).tolist()}))\n"
)


def _bench(python: str, out: str, args: List[str]) -> List[Dict[str, object]]:
    shutil.rmtree(out, ignore_errors=True)  # lics bench resumes from an earlier trials.jsonl: start afresh
    cmd = [python, "-m", "lics.cli", "bench", "--out", out, "--no-progress"] + args
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    subprocess.run(cmd, cwd=ROOT, env=env, check=True)
    with open(os.path.join(out, "results.json")) as f:
        return json.load(f)["trials"]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--py38", default=os.path.join(ROOT, "build", "py38", "bin", "python"))
    parser.add_argument("--py311", default=sys.executable)
    parser.add_argument("--split", default="0-11", help="generated worlds (default 0-11)")
    parser.add_argument("--out", default=os.path.join(ROOT, "build", "interpreters.json"))
    args = parser.parse_args()
    bench = ["--split", args.split, "--policy", "lics,fsmt", "--planner", "astar", "--speeds", "1.4", "--trials",
             "1", "--workers", "1"]
    doc: Dict[str, object] = {"command": "tools/compare_interpreters.py --split %s" % args.split,
                              "bench_args": bench}
    runs = {}
    for name, python in (("py38", args.py38), ("py311", args.py311)):
        env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
        probe = subprocess.run([python, "-c", PROBE], cwd=ROOT, env=env, capture_output=True, text=True, check=True)
        info = json.loads(probe.stdout)
        trials = []
        for safety in ("on", "off"):
            trials += _bench(python, os.path.join(ROOT, "build", "interpreters", name + "_safety_" + safety),
                             bench + ["--safety", safety])
        runs[name] = {"versions": {k: info[k] for k in ("python", "numpy", "onnxruntime")},
                      "probe_outputs": info["outputs"], "trials": trials}
    import numpy as np

    a, b = runs["py38"], runs["py311"]
    doc["versions"] = {k: v["versions"] for k, v in runs.items()}
    doc["probe_max_abs_diff"] = float(np.max(np.abs(np.asarray(a["probe_outputs"]) - np.asarray(b["probe_outputs"]))))
    key = lambda t: (t["policy"], bool(t["safety"]), t["world_idx"], t["trial"])  # noqa: E731
    lines_a = {key(t): t["out_line"] for t in a["trials"]}
    lines_b = {key(t): t["out_line"] for t in b["trials"]}
    rows = []
    for k in sorted(lines_a):
        rows.append({"policy": k[0], "safety": k[1], "world_idx": k[2], "trial": k[3], "py38": lines_a[k],
                     "py311": lines_b.get(k), "identical": lines_a[k] == lines_b.get(k)})
    doc["trials"] = rows
    for policy in sorted({r["policy"] for r in rows}):
        for safety in (True, False):
            mine = [r for r in rows if r["policy"] == policy and r["safety"] == safety]
            tag = "%s_safety_%s" % (policy, "on" if safety else "off")
            doc["%s_identical" % tag] = "%d of %d" % (sum(r["identical"] for r in mine), len(mine))
            doc["%s_success" % tag] = {
                name: sum(int(t["out_line"].split()[1]) for t in runs[name]["trials"]
                          if t["policy"] == policy and bool(t["safety"]) == safety) for name in runs}
            doc["%s_differing" % tag] = [[r["world_idx"], r["py38"], r["py311"]] for r in mine if not r["identical"]]
    with open(args.out, "w") as f:
        json.dump(doc, f, indent=1)
    print(json.dumps({k: v for k, v in doc.items() if k != "trials"}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
