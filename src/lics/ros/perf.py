"""``lics perf`` for the ROS runtime: scan-in → cmd-out latency through lics_node and the safety nodelet.

:func:`measure` starts ``lics.launch`` (lics_node + the safety nodelet; no planner: the probe publishes the
plan) on a private ROS master, then runs a probe node in a child process that publishes the BARN inputs — the
static laser tf, odometry at 50 Hz (a pose that advances along the plan at 0.5 m/s; ``LICS_PERF_STUCK=1``: a
robot that does not move, so the escape memory searches all the time), a straight 40 m plan, and 720-beam
scans at 20 Hz — and times, for every scan,
the first ``/cmd_vel`` that follows it (both ends in the probe's clock, so the number includes every hop:
serialisation, lics_node's policy step, the nodelet's check and the two transports). The full run lasts 60 s;
``quick`` 8 s.

Needs the built catkin workspace (``make setup``: ``build/ws``, or ``$LICS_WS``). Keys: ``ros_latency_ms_p50``,
``ros_latency_ms_p99``, ``ros_latency_ms_max``, ``ros_latency_samples``, ``ros_latency_missed`` (scans with no
command before the next scan), ``ros_latency_policy``, ``ros_latency_duration_s``, ``ros_latency_scenario`` —
``host_*`` (:func:`host_jitter`: how late a bare 1 ms sleep wakes up on this host, measured first) — or
``ros_latency_error`` saying why it could not run. ``LICS_PERF_DUMP=FILE`` writes every period's latency.

``python -m lics.ros.perf [--quick]`` prints the JSON.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
from typing import Any, Dict, List, Optional

__all__ = ["PerfError", "measure", "probe"]

log = logging.getLogger(__name__)

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__)))))


class PerfError(RuntimeError):
    """The benchmark could not run (no workspace, the stack did not come up)."""


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("localhost", 0))
        return int(s.getsockname()[1])


def _ros_env(workspace: str, port: int, ros_home: str) -> Dict[str, str]:
    setup = os.path.join(workspace, "devel", "setup.bash")
    if not os.path.isfile(setup):
        raise PerfError("%s not found: build the workspace first (make setup)" % setup)
    env = dict(os.environ)
    env.update({"ROS_MASTER_URI": "http://localhost:%d" % port, "ROS_HOSTNAME": "localhost", "ROS_HOME": ros_home})
    out = subprocess.run(["bash", "-c", "source %s && env -0" % setup], env=env, capture_output=True, check=True)
    for item in out.stdout.split(b"\0"):
        if b"=" in item:
            k, _, v = item.partition(b"=")
            env[k.decode()] = v.decode()
    env["ROS_MASTER_URI"] = "http://localhost:%d" % port
    return env


def measure(quick: bool = False, policy: Optional[str] = None, duration: Optional[float] = None,
            nice: int = 0) -> Dict[str, Any]:
    """Runs the latency benchmark (see the module docstring) and returns its keys.

    Args:
        quick: 8 s instead of 60 s.
        policy: lics_node's policy (default ``lics`` with ``models/lics.pt``, else ``fsmt``).
        duration: measured seconds (overrides ``quick``).
        nice: run lics_node, the safety node and the probe at this niceness (e.g. -10, as a robot would run
            its control loop above best-effort jobs; negative values need root). Reported in the result.
    """
    dur = float(duration if duration is not None else (8.0 if quick else 60.0))
    model = os.path.join(ROOT, "models", "lics.pt")
    name = policy or ("lics" if os.path.isfile(model) else "fsmt")
    try:
        return _measure(dur, name, model, int(nice))
    except (PerfError, subprocess.SubprocessError, OSError) as exc:
        log.warning("ROS latency benchmark did not run: %s", exc)
        return {"ros_latency_error": str(exc), "ros_latency_policy": name}


def host_jitter(seconds: float = 10.0) -> Dict[str, Any]:
    """The floor under any latency here: how late a bare ``time.sleep(1 ms)`` wakes up on this host.

    On a 2-core virtual machine an otherwise idle Python process oversleeps by more than 20 ms about once a
    second (up to ~70 ms): the hypervisor's scheduling, not ROS. A chain of three processes (probe, lics_node,
    nodelet) meets such stalls in a few per cent of its periods, which bounds the p99 this host can show.
    """
    import numpy as np

    over: List[float] = []
    t_end = time.perf_counter() + seconds
    while time.perf_counter() < t_end:
        t0 = time.perf_counter()
        time.sleep(0.001)
        over.append((time.perf_counter() - t0) * 1000.0 - 1.0)
    o = np.asarray(over)
    return {"host_wakeup_late_ms_p99": round(float(np.percentile(o, 99)), 3),
            "host_wakeup_late_ms_max": round(float(o.max()), 3),
            "host_stalls_over_10ms_per_min": round(float((o > 10.0).sum()) * 60.0 / seconds, 1)}


def _measure(duration: float, policy: str, model: str, nice: int) -> Dict[str, Any]:
    jitter = host_jitter(min(10.0, max(2.0, duration / 6.0)))
    workspace = os.environ.get("LICS_WS") or os.path.join(ROOT, "build", "ws")
    port = _free_port()
    with tempfile.TemporaryDirectory(prefix="lics_perf_") as tmp:
        env = _ros_env(workspace, port, tmp)
        launch = os.path.join(ROOT, "launch", "lics.launch")
        args = ["roslaunch", "-p", str(port), "--screen", launch, "use_move_base:=true",
                "use_safety:=true", "policy:=%s" % policy, "model:=%s" % model, "plan_topic:=/lics_perf/plan",
                "max_v:=1.0"]
        prefix = ["nice", "-n", str(nice)] if nice else []
        if nice:
            args.append("launch_prefix:=nice -n %d" % nice)
        with open(os.path.join(tmp, "roslaunch.log"), "w") as logf:
            stack = subprocess.Popen(args, env=env, stdout=logf, stderr=subprocess.STDOUT, start_new_session=True)
            try:
                probe_cmd = prefix + [sys.executable, "-m", "lics.ros.perf", "--probe", "--duration", str(duration)]
                out = subprocess.run(probe_cmd, env=env, capture_output=True, text=True, timeout=duration + 90)
            finally:
                os.killpg(stack.pid, signal.SIGINT)  # the roslaunch we started, and its children
                try:
                    stack.wait(timeout=20)
                except subprocess.TimeoutExpired:
                    os.killpg(stack.pid, signal.SIGKILL)
                    stack.wait()
        if out.returncode != 0:
            with open(os.path.join(tmp, "roslaunch.log")) as f:
                tail = f.read()[-2000:]
            raise PerfError("probe failed (%d): %s\n--- roslaunch ---\n%s" % (out.returncode, out.stderr[-2000:], tail))
    result = json.loads(out.stdout.strip().splitlines()[-1])
    result["ros_latency_policy"] = policy
    result["ros_latency_nice"] = nice
    result["ros_latency_loadavg_1min"] = round(os.getloadavg()[0], 2)
    result.update(jitter)
    return result


def _percentile(values: List[float], q: float) -> float:
    import numpy as np

    return float(np.percentile(np.asarray(values, dtype=np.float64), q)) if values else float("nan")


def probe(duration: float, rate: float = 20.0) -> Dict[str, Any]:  # pragma: no cover - runs under a ROS master
    """The measuring node: publishes the inputs, times every scan → /cmd_vel (call in a fresh process)."""
    import threading

    import numpy as np
    import rospy
    import tf2_ros
    from geometry_msgs.msg import Twist
    from nav_msgs.msg import Odometry
    from nav_msgs.msg import Path as PathMsg
    from sensor_msgs.msg import LaserScan

    from lics.ros.convert import odometry_msg, path_to_msg, scan_to_msg, transform_stamped
    from lics.ros.rosutil import tune_for_latency
    from lics.types import BARN_SCAN, Action, Path, Pose2D, Scan

    rospy.init_node("lics_perf_probe", disable_signals=True)
    tune_for_latency()  # the probe's own receive thread must not add the jitter it measures
    arrivals: List[float] = []
    lock = threading.Lock()

    def on_cmd(_msg: Any) -> None:
        t = time.perf_counter()
        with lock:
            arrivals.append(t)

    rospy.Subscriber("/cmd_vel", Twist, on_cmd, queue_size=100, tcp_nodelay=True)
    scan_pub = rospy.Publisher("/front/scan", LaserScan, queue_size=1, tcp_nodelay=True)
    odom_pub = rospy.Publisher("/odometry/filtered", Odometry, queue_size=1, tcp_nodelay=True)
    plan_pub = rospy.Publisher("/lics_perf/plan", PathMsg, queue_size=1, latch=True)
    tf_pub = tf2_ros.StaticTransformBroadcaster()
    tf_pub.sendTransform(transform_stamped("base_link", "front_laser", BARN_SCAN.mount, rospy.get_time(), z=0.24))
    deadline = time.monotonic() + 60.0
    while not (scan_pub.get_num_connections() and odom_pub.get_num_connections() and plan_pub.get_num_connections()):
        if time.monotonic() > deadline:
            raise PerfError("lics_node did not subscribe within 60 s")
        time.sleep(0.05)
    plan = Path(np.stack([np.zeros(401), np.linspace(0.0, 40.0, 401)], axis=1))
    plan_pub.publish(path_to_msg(plan, rospy.get_time()))
    stop = threading.Event()
    stuck = os.environ.get("LICS_PERF_STUCK", "") == "1"

    t_odom0 = time.monotonic()

    def odom_loop() -> None:
        # the pose advances along the plan at the reported 0.5 m/s, as a driving robot's would (a robot that
        # reports speed but never moves is "stuck": LICS_PERF_STUCK=1 measures that case, where lics_node's
        # escape memory searches in the background all the time)
        while not stop.is_set():
            y = 0.0 if stuck else 0.5 * (time.monotonic() - t_odom0)
            odom_pub.publish(odometry_msg(Pose2D(0.0, y, 1.5708), Action(0.5, 0.0), rospy.get_time()))
            time.sleep(0.02)

    threading.Thread(target=odom_loop, daemon=True).start()
    # A cluttered-looking scan (a few obstacles well outside the corridor so the command passes the check).
    ranges = np.full(BARN_SCAN.beams, 4.0)
    ranges[::37] = 1.5
    ranges[:60] = 0.8
    scan_msg = scan_to_msg(Scan(ranges, BARN_SCAN), "front_laser")
    period = 1.0 / rate
    sent: List[float] = []
    warmup = 2.0  # s: the policy's first steps (tables, JIT) are not steady state
    t_next = time.perf_counter() + 0.5
    t_end = t_next + warmup + duration
    while t_next < t_end:
        while time.perf_counter() < t_next:
            time.sleep(min(0.001, max(0.0, t_next - time.perf_counter())))
        scan_msg.header.stamp = rospy.Time.now()
        t = time.perf_counter()
        scan_pub.publish(scan_msg)
        sent.append(t)
        t_next += period
    time.sleep(0.2)
    stop.set()
    with lock:
        got = sorted(arrivals)
    lat: List[float] = []
    lat_all: List[Optional[float]] = []
    missed = 0
    t_first = sent[0] + warmup
    arr = np.asarray(got)
    for i, t in enumerate(sent):
        if t < t_first:
            continue
        t_stop = sent[i + 1] if i + 1 < len(sent) else t + period
        k = int(np.searchsorted(arr, t))
        if k < arr.size and arr[k] < t_stop:
            lat.append(1000.0 * (arr[k] - t))
            lat_all.append(lat[-1])
        else:
            missed += 1
            lat_all.append(None)
    dump = os.environ.get("LICS_PERF_DUMP")
    if dump:  # every period's latency (ms; missed periods as null), for finding where a tail comes from
        with open(dump, "w") as f:
            json.dump({"sent": [t - sent[0] for t in sent], "latency_ms": lat_all}, f)
    return {
        "ros_latency_ms_p50": round(_percentile(lat, 50), 3),
        "ros_latency_ms_p99": round(_percentile(lat, 99), 3),
        "ros_latency_ms_max": round(max(lat), 3) if lat else float("nan"),
        "ros_latency_samples": len(lat),
        "ros_latency_missed": missed,
        "ros_latency_rate_hz": rate,
        "ros_latency_duration_s": duration,
        "ros_latency_scenario": "stuck" if stuck else "driving",
    }


def main(argv: Optional[List[str]] = None) -> int:  # pragma: no cover - command line
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="8 s instead of 60 s")
    parser.add_argument("--policy", default=None, help="policy for lics_node (default: lics if models/lics.pt)")
    parser.add_argument("--duration", type=float, default=None, help="measured seconds")
    parser.add_argument("--nice", type=int, default=0, help="niceness of the measured nodes and the probe")
    parser.add_argument("--probe", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.probe:
        print(json.dumps(probe(args.duration or 8.0)))
        return 0
    print(json.dumps(measure(args.quick, args.policy, args.duration, args.nice), indent=2, sort_keys=True))
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
