#!/usr/bin/env python3
"""Prints the fault suite's JSON report (test/rostest/faults.test, ``report:=PATH``) as a markdown table.

Usage: ``.venv/bin/python tools/fault_table.py build/faults/faults.json``
"""

from __future__ import annotations

import json
import sys


def main(path: str) -> int:
    with open(path, encoding="utf-8") as f:
        report = json.load(f)
    rtf = report["real_time_factor"]
    print("Fault suite at %.1fx real time: %d of %d survived (times in s of ROS time)\n" % (
        rtf, report["survived"], report["faults"]))
    print("| fault | survived | time to zero /cmd_vel | budget | log line (first) |")
    print("|---|---|---|---|---|")
    for r in report["rows"]:
        stop = "%.2f" % r["time_to_stop"] if r.get("time_to_stop") is not None else "-"
        budget = "%.2f" % r["budget"] if r.get("budget") is not None else "-"
        log = (r.get("log") or "").split(": commanding")[0].replace("lics_node: lics_node:", "lics_node:")
        log = log.replace("global_planner: global_planner:", "global_planner:")
        if len(log) > 110:
            log = log[:107] + "..."
        if r["fault"] == "scan_reversed":
            log = "drove on at %.2f m/s mean" % r.get("mean_v", 0.0)
        elif r["fault"] == "goal":
            log = "stopped %.2f m from the goal" % r.get("distance", 0.0)
        print("| %s | %s | %s | %s | %s |" % (r["description"], "yes" if r["survived"] else "NO: " + r["why"],
                                              stop, budget, log.replace("|", "/")))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1] if len(sys.argv) > 1 else "build/faults/faults.json"))
