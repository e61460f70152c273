#!/usr/bin/env python3
"""Runs every test suite of the package and prints one closing line ``N passed, N failed``.

Suites: ruff (lint), catkin_lint, pytest (ROS-free core), the Python 3.8 run-time job (the tests of the run time
in a venv of a Python 3.8 interpreter with only the run-time dependencies at their floor versions, no torch),
gtest (C++ core) and rostest (launch-level), the last two through ``catkin_make run_tests``. Counts come from the
suites' JUnit XML; a suite that cannot run at all counts as one failure. A missing Python 3.8 interpreter is one
loud line and counts as skipped, never as passed. Exit status is non-zero on any failure.
"""

from __future__ import annotations

import argparse
import glob
import hashlib
import os
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET
from typing import List, Tuple

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

# The tests of the run time (node controller, policy on the shipped model, safety, planners, simulator): none of
# them may import torch, rosbags or matplotlib. test_ros_convert needs rospy and the message packages: Debian's
# pure-Python ones are put on the 3.8 venv's path when present (tf2_ros is not: its core is a compiled module).
RUNTIME_TESTS = [
    "test/test_runtime.py", "test/test_shipped_model.py", "test/test_ros_nodes.py", "test/test_geometry.py",
    "test/test_safety.py", "test/test_sim.py", "test/test_barn.py", "test/test_world.py", "test/test_astar.py",
    "test/test_fsmt.py", "test/test_dwa.py", "test/test_teleop.py", "test/test_local_goal_kernel.py",
    "test/test_blind_memory_cells.py", "test/test_scan_input_kernel.py", "test/test_motion.py",
    "test/test_dynamics.py", "test/test_lag_estimate.py", "test/test_dynabarn_sim.py", "test/test_dynabarn_plugins.py",
    "test/test_tracker.py", "test/test_spacetime.py",
]
ROS_RUNTIME_TESTS = ["test/test_ros_convert.py"]
ROS_PURE_PYTHON = [
    "rospy", "rosgraph", "roslib", "rospkg", "catkin", "catkin_pkg", "genpy", "genmsg", "roscpp", "std_msgs",
    "geometry_msgs", "nav_msgs", "sensor_msgs", "rosgraph_msgs", "actionlib_msgs", "move_base_msgs",
    "visualization_msgs", "yaml", "dateutil", "pyparsing", "docutils", "defusedxml",
]
WHEEL = "wheel==0.45.1"  # builds `pip install .` without build isolation (no download per run)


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


def find_python38() -> str:
    """A Python 3.8 interpreter: ``$PYTHON38``, else pyenv's newest 3.8, else ``python3.8`` on PATH; "" if none."""
    if os.environ.get("PYTHON38"):
        return os.environ["PYTHON38"]
    roots = []
    try:
        roots.append(subprocess.run(["pyenv", "root"], capture_output=True, text=True, timeout=10).stdout.strip())
    except (OSError, subprocess.SubprocessError):
        pass
    roots.append(os.path.expanduser("~/.pyenv"))
    for root in roots:
        found = sorted(glob.glob(os.path.join(root, "versions", "3.8*", "bin", "python")))
        if root and found:
            return found[-1]
    return shutil.which("python3.8") or ""


def _ros_path(folder: str) -> bool:
    """Links Debian's pure-Python ROS packages into ``folder``; True when rospy is among them."""
    dist = "/usr/lib/python3/dist-packages"
    shutil.rmtree(folder, ignore_errors=True)
    os.makedirs(folder)
    for name in ROS_PURE_PYTHON:
        if os.path.isdir(os.path.join(dist, name)):
            os.symlink(os.path.join(dist, name), os.path.join(folder, name))
    return os.path.isdir(os.path.join(folder, "rospy"))


def py38_job(interp: str) -> Tuple[int, int]:
    """The run-time tests under ``interp`` in ``build/py38`` (made once per change of the requirement files)."""
    venv = os.path.join(ROOT, "build", "py38")
    py = os.path.join(venv, "bin", "python")
    h = hashlib.sha256(interp.encode())
    for name in ("requirements-runtime.txt", "requirements-runtime-floor.txt", "setup.py"):
        with open(os.path.join(ROOT, name), "rb") as f:
            h.update(f.read())
    stamp = os.path.join(venv, ".stamp-" + h.hexdigest()[:16])
    pip = [py, "-m", "pip", "install", "-q", "--disable-pip-version-check"]
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME")}
    env["PYTHONNOUSERSITE"] = "1"
    log = os.path.join(ROOT, "build", "py38-setup.log")
    if not os.path.exists(stamp):
        shutil.rmtree(venv, ignore_errors=True)
        steps = [[interp, "-m", "venv", venv], pip + [WHEEL],
                 pip + ["-c", "requirements-runtime-floor.txt", "pytest", "."]]
    else:  # the same dependencies: reinstall only the package itself (what `pip install .` installs)
        steps = [pip + ["--no-deps", "--force-reinstall", "--no-build-isolation", "."]]
    for cmd in steps:
        if _run(cmd, env=env, log=log) != 0:
            with open(log) as fh:
                print("".join(fh.readlines()[-30:]))
            print("the Python 3.8 venv could not be set up (%s): full log %s" % (" ".join(cmd[:4]), log))
            return 0, 1
    open(stamp, "w").close()
    if subprocess.call([py, "-c", "import torch"], env=env, stderr=subprocess.DEVNULL) == 0:
        print("the Python 3.8 run-time venv has torch installed: it must not")
        return 0, 1
    site = subprocess.run([py, "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"], env=env,
                          capture_output=True, text=True).stdout.strip()
    tests = list(RUNTIME_TESTS)
    ros = os.path.join(venv, "ros-pure-python")
    if _ros_path(ros):
        with open(os.path.join(site, "debian-ros-pure-python.pth"), "w") as f:
            f.write(ros + "\n")
        tests += ROS_RUNTIME_TESTS
    else:
        print("Python 3.8 job: Debian's rospy is not installed; %s not run under 3.8" % " ".join(ROS_RUNTIME_TESTS))
    junit = os.path.join(ROOT, "build", "pytest-py38.xml")
    if os.path.exists(junit):
        os.unlink(junit)
    rc = _run([py, "-m", "pytest", "-p", "no:cacheprovider", "--junitxml", junit] + tests, env=env)
    if not os.path.exists(junit):
        return 0, 1
    p, f = _junit_counts([junit])
    if rc != 0 and f == 0:
        f = 1
    for line in _failures([junit]):
        print("FAILED py38 %s" % line)
    return p, f


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--workspace", required=True, help="catkin workspace holding src/lics")
    parser.add_argument("--skip-ros", action="store_true", help="run only ruff and pytest (and the 3.8 job)")
    parser.add_argument("--skip-py38", action="store_true", help="do not run the Python 3.8 run-time job")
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

    skipped = 0
    if not args.skip_py38:
        interp = find_python38()
        if interp and os.path.exists(interp):
            print("Python 3.8 run-time job with %s" % interp, flush=True)
            p, f = py38_job(interp)
            results.append(("pytest-py3.8", p, f))
        else:
            skipped += 1
            print("#" * 100 + "\n# NO PYTHON 3.8 INTERPRETER (set PYTHON38, or install pyenv's 3.8): "
                  "the run-time job on Python 3.8 was SKIPPED\n" + "#" * 100, flush=True)

    if not args.skip_ros:
        results_dir = os.path.join(args.workspace, "build", "test_results")
        shutil.rmtree(results_dir, ignore_errors=True)
        env["PWD"] = args.workspace  # catkin_make takes its base path from $PWD
        log = os.path.join(ROOT, "build", "run_tests.log")
        rc = _run(["catkin_make", "run_tests", "-j1"], cwd=args.workspace, env=env, log=log)
        gtest = glob.glob(os.path.join(results_dir, "lics", "gtest-*.xml"))
        rtest = glob.glob(os.path.join(results_dir, "lics", "rostest-*.xml"))
        # rostest writes two files per .test: rostest-*.xml, whose one wrapper case only says whether the test
        # node ran (it passes when the node's own assertions fail), and rosunit-*.xml with the node's test cases.
        # Passes and failures come from rosunit-*; a failing wrapper (the node never started, or timed out) adds
        # a failure; a .test without any rosunit result is a failure.
        runit = glob.glob(os.path.join(results_dir, "lics", "rosunit-*.xml"))
        for name, files in (("gtest", gtest), ("rostest", rtest)):
            if not files:
                results.append((name, 0, 1))
                print("%s produced no result files under %s" % (name, results_dir))
                continue
            if name == "rostest":
                p, f = _junit_counts(runit) if runit else (0, 0)
                f += len(_failures(files)) + max(0, len(files) - len(runit))
                bad = _failures(runit) + _failures(files)
            else:
                p, f = _junit_counts(files)
                bad = _failures(files)
            results.append((name, p, f))
            for line in bad:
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
    if skipped:
        print("  %-12s %4d skipped (no Python 3.8 interpreter)" % ("pytest-py3.8", skipped))
        print("%d passed, %d failed, %d skipped" % (total_p, total_f, skipped))
    else:
        print("%d passed, %d failed" % (total_p, total_f))
    return 1 if total_f else 0


if __name__ == "__main__":
    sys.exit(main())
