"""Time of a policy against a reference policy on the worlds both solved: the paper's "faster than its expert" claim.

Usage (from the repository root, with the venv)::

    .venv/bin/python tools/paired_times.py --results build/paper/gen/ref_experts build/paper/gen/ref_paper \\
        --reference fsmt --planner reference --speeds 1.8,2.0 --out build/paper/paired_times.json

For every other label and each speed: the worlds where both it and the reference succeeded in every trial,
the mean time of each there, their ratio (label / reference; < 1 = faster than the reference), and how many
of those worlds the label was faster on. Writes one JSON object and prints it.
"""

from __future__ import annotations

import argparse
import json
import sys
from typing import Dict, List

import numpy as np

from lics.report import load_results, parse_labels


def paired(records, reference: str, planner: str, speeds: List[float]) -> Dict[str, Dict[str, object]]:
    by: Dict[tuple, Dict[int, List[object]]] = {}
    for r in records:
        if r.planner == planner:
            by.setdefault((r.label, round(r.max_v, 3)), {}).setdefault(r.world_idx, []).append(r)
    out: Dict[str, Dict[str, object]] = {}
    labels = sorted({lab for lab, _ in by if lab != reference})
    for lab in labels:
        for sp in speeds:
            ref, mine = by.get((reference, round(sp, 3)), {}), by.get((lab, round(sp, 3)), {})
            worlds = sorted(w for w in set(ref) & set(mine)
                            if all(t.success for t in ref[w]) and all(t.success for t in mine[w]))
            if not worlds:
                continue
            tr = np.array([np.mean([t.time for t in ref[w]]) for w in worlds])
            tm = np.array([np.mean([t.time for t in mine[w]]) for w in worlds])
            out.setdefault(lab, {})["%.1f" % sp] = {
                "worlds": len(worlds),
                "mean_time_s": round(float(tm.mean()), 3),
                "reference_mean_time_s": round(float(tr.mean()), 3),
                "time_ratio": round(float(tm.mean() / tr.mean()), 4),
                "faster_worlds": int(np.sum(tm < tr - 1e-9)),
                "slower_worlds": int(np.sum(tm > tr + 1e-9)),
            }
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--results", nargs="+", required=True)
    ap.add_argument("--label", action="append", default=[], metavar="DIR[:POLICY]=NAME")
    ap.add_argument("--reference", default="fsmt")
    ap.add_argument("--planner", default="reference")
    ap.add_argument("--speeds", default="1.8,2.0")
    ap.add_argument("--out")
    args = ap.parse_args(argv)
    records, _ = load_results(args.results, parse_labels(args.label))
    speeds = [float(s) for s in args.speeds.split(",")]
    doc = {"command": " ".join(["tools/paired_times.py"] + list(sys.argv[1:] if argv is None else argv)),
           "reference": args.reference, "planner": args.planner,
           "paired": paired(records, args.reference, args.planner, speeds)}
    text = json.dumps(doc, indent=1)
    if args.out:
        with open(args.out, "w") as f:
            f.write(text + "\n")
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
