#!/usr/bin/env python3
"""Runs every test suite of the package and prints one closing line ``N passed, N failed``.

Suites: ruff (lint), catkin_lint, pytest (ROS-free core), gtest (C++ core) and rostest (launch-level), the last
two through ``catkin_make run_tests``. Counts come from the suites' JUnit XML; a suite that cannot run at all
counts as one failure. Exit status is non-zero on any failure.
"""

from __future__ import annotations

import argparse
import glob
import os
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET
from typing import List, Tuple

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _run(cmd: List[str], cwd: str = ROOT, env: dict = None, log: str = None) -> int:
    print("$ " + " ".join(cmd) + ("  > " + log if log else ""), flush=True)
    if log is None:
        return subprocess.call(cmd, cwd=cwd, env=env)
    with open(log, "w") as out:
        return subprocess.call(cmd, cwd=cwd, env=env, stdout=out, stderr=subprocess.STDOUT)


def _failures(paths: List[str]) -> List[str]:
    names = []
    for path in paths:
        try:
            root = ET.parse(path).getroot()
        except ET.ParseError:
            continue
        for case in root.iter("testcase"):
            bad = case.find("failure") if case.find("failure") is not None else case.find("error")
            if bad is not None:
                msg = (bad.get("message") or bad.text or "").strip().splitlines()
                names.append("%s.%s: %s" % (case.get("classname"), case.get("name"), msg[0] if msg else ""))
    return names


def _junit_counts(paths: List[str]) -> Tuple[int, int]:
    passed = failed = 0
    for path in paths:
        try:
            root = ET.parse(path).getroot()
        except ET.ParseError:
            failed += 1
            print("unreadable test result %s" % path)
            continue
        suites = [root] if root.tag == "testsuite" else root.findall("testsuite")
        for suite in suites:
            for case in suite.iter("testcase"):
                if case.find("skipped") is not None:
                    continue
                if case.find("failure") is not None or case.find("error") is not None:
                    failed += 1
                else:
                    passed += 1
            if not list(suite.iter("testcase")):
                # A suite with no test cases (e.g. a rostest whose test node never started) is a failure.
                failed += int(suite.get("errors", "0") or 0) + int(suite.get("failures", "0") or 0) or 1
    return passed, failed


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--workspace", required=True, help="catkin workspace holding src/lics")
    parser.add_argument("--skip-ros", action="store_true", help="run only ruff and pytest")
    parser.add_argument("pytest_args", nargs="*", help="extra pytest arguments")
    args = parser.parse_args()
    args.workspace = os.path.abspath(args.workspace)

    results = []  # (suite, passed, failed)
    env = dict(os.environ)

    ruff = os.path.join(os.path.dirname(sys.executable), "ruff")
    rc = _run([ruff, "check", "."])
    results.append(("ruff", int(rc == 0), int(rc != 0)))

    if not args.skip_ros:
        lint = shutil.which("catkin_lint") or "catkin_lint"
        rc = _run([lint, "-W2", "--strict", "--offline", os.path.join(args.workspace, "src", "lics")])
        results.append(("catkin_lint", int(rc == 0), int(rc != 0)))

    junit = os.path.join(ROOT, "build", "pytest.xml")
    rc = _run([sys.executable, "-m", "pytest", "-p", "no:cacheprovider", "--junitxml", junit] + args.pytest_args)
    if rc == 5:
        results.append(("pytest", 0, 1))
        print("pytest collected no tests: that is a failure")
    elif os.path.exists(junit):
        p, f = _junit_counts([junit])
        if rc != 0 and f == 0:
            f = 1  # pytest failed outside any test case (collection / internal error)
        results.append(("pytest", p, f))
    else:
        results.append(("pytest", 0, 1))

    if not args.skip_ros:
        results_dir = os.path.join(args.workspace, "build", "test_results")
        shutil.rmtree(results_dir, ignore_errors=True)
        env["PWD"] = args.workspace  # catkin_make takes its base path from $PWD
        log = os.path.join(ROOT, "build", "run_tests.log")
        rc = _run(["catkin_make", "run_tests", "-j1"], cwd=args.workspace, env=env, log=log)
        gtest = glob.glob(os.path.join(results_dir, "lics", "gtest-*.xml"))
        rtest = glob.glob(os.path.join(results_dir, "lics", "rostest-*.xml"))
        for name, files in (("gtest", gtest), ("rostest", rtest)):
            if not files:
                results.append((name, 0, 1))
                print("%s produced no result files under %s" % (name, results_dir))
                continue
            p, f = _junit_counts(files)
            results.append((name, p, f))
            for line in _failures(files):
                print("FAILED %s %s" % (name, line))
        if rc != 0 and not any(f for _, _, f in results):
            results.append(("catkin_make run_tests", 0, 1))
        if rc != 0 or any(f for n, _, f in results if n in ("gtest", "rostest")):
            with open(log) as fh:
                print("".join(fh.readlines()[-60:]))
            print("full log: %s" % log)

    print("")
    for name, p, f in results:
        print("  %-12s %4d passed, %d failed" % (name, p, f))
    total_p = sum(p for _, p, _ in results)
    total_f = sum(f for _, _, f in results)
    print("%d passed, %d failed" % (total_p, total_f))
    return 1 if total_f else 0


if __name__ == "__main__":
    sys.exit(main())
