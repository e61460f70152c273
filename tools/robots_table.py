"""The README's summary across robots: the shipped chain's and the released weights' success per robot dynamics,
from the report.json files of `lics report` (tools/dynamics_bench.sh writes them).

    python tools/robots_table.py --report gazebo=models/results/gazebo/report.json \
        --report stress=models/results/stress/report.json ... --readme README.md --section robots
"""

from __future__ import annotations

import argparse
import json
import sys
from typing import Dict, List, Tuple

POLICIES = ("lics", "lics_release", "fsmt")


def _cells(report: dict, label: str) -> Dict[float, float]:
    for row in (report.get("table1") or {}).get("rows", []):
        if row.get("label") == label:
            return {float(k): c["success_pct"] for k, c in row["cells"].items() if c and c.get("n_trials")}
    return {}


def table(reports: List[Tuple[str, dict]]) -> str:
    speeds = sorted({s for _, r in reports for s in (r.get("table1") or {}).get("speeds", [])})
    head = "| robot (`--dynamics`) | policy | " + " | ".join("%g m/s" % s for s in speeds) + " |"
    lines = [head, "|---|---|" + "---:|" * len(speeds)]
    for name, rep in reports:
        for label in POLICIES:
            cells = _cells(rep, label)
            if not cells:
                continue
            shown = ("**%s**" % label) if label == "lics" else label
            vals = ["%.1f" % cells[s] if s in cells else "–" for s in speeds]
            lines.append("| %s | %s | %s |" % (name, shown, " | ".join(vals)))
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--report", action="append", required=True, metavar="NAME=PATH",
                    help="a robot's name and its report.json (repeatable, in table order)")
    ap.add_argument("--readme", help="markdown file whose SECTION markers get the table")
    ap.add_argument("--section", default="robots")
    ap.add_argument("--note", default="", help="a line under the table")
    a = ap.parse_args(argv)
    reports = []
    for item in a.report:
        name, sep, path = item.partition("=")
        if not sep:
            ap.error("--report %r: expected NAME=PATH" % item)
        with open(path, encoding="utf-8") as f:
            reports.append((name, json.load(f)))
    body = table(reports) + ("\n\n" + a.note if a.note else "")
    if not a.readme:
        print(body)
        return 0
    from lics.fileutil import atomic_write_text
    from lics.report.card import MARKER_BEGIN, replace_section

    with open(a.readme, encoding="utf-8") as f:
        text = f.read()
    if MARKER_BEGIN % a.section not in text:
        print("%s has no <!-- BEGIN %s --> ... <!-- END %s --> markers; nothing written" % (a.readme, a.section,
              a.section), file=sys.stderr)
        return 1
    atomic_write_text(a.readme, replace_section(text, a.section, body))
    print("wrote %s (section %s)" % (a.readme, a.section))
    return 0


if __name__ == "__main__":
    sys.exit(main())
