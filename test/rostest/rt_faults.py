#!/usr/bin/env python3
"""rostest fault suite: each fault a robot meets, injected by fault_relay between the simulator and the stack
while the robot drives through clutter at 1.4 m/s; then the safety check and lics_node are killed; then the robot
must stop at the goal.

For every fault: the first zero command on /cmd_vel must come within the fault's budget (its timeout + one
period, ROS time), no non-zero command may follow while the fault lasts, a node must log a line naming it, the
robot must not collide, and it must drive again when the fault ends. The table goes to ~report (JSON) and stdout.
"""

from __future__ import annotations

import json
import os
import signal
import time
import unittest
import xmlrpc.client
from typing import Any, Dict, List, Optional

import rosgraph
import rospy
from geometry_msgs.msg import Twist
from nav_msgs.msg import Odometry
from rosgraph_msgs.msg import Log
from rt_common import Recorder, wait_for
from std_msgs.msg import Bool, Header, String

import rostest
from lics.fault_injection import CLOCK_SHIFT, FAULTS

SCAN_PERIOD = 0.05  # s, barn_sim scan_rate 20 Hz (ROS time)
CONTROL_PERIOD = 0.05  # s, lics_node rate 20 Hz
ODOM_PERIOD = 0.02  # s, barn_sim odom_rate 50 Hz
GOAL_WORLD = (-2.25, 13.0)

# fault -> (text a node must log, the relevant timeout in s of ROS time (0: judged on arrival), period)
EXPECT = {
    "scan_inf": ("blind or covered", 0.0, SCAN_PERIOD + CONTROL_PERIOD),
    "scan_zero": ("blind or covered", 0.0, SCAN_PERIOD + CONTROL_PERIOD),
    "scan_negative": ("blind or covered", 0.0, SCAN_PERIOD + CONTROL_PERIOD),
    "scan_nan": ("blind or covered", 0.0, SCAN_PERIOD + CONTROL_PERIOD),
    "scan_nan_front": ("front sector", 0.0, SCAN_PERIOD + CONTROL_PERIOD),
    "scan_stale": ("in the past", 0.0, SCAN_PERIOD + CONTROL_PERIOD),
    "scan_future": ("in the future", 0.0, SCAN_PERIOD + CONTROL_PERIOD),
    "scan_10_beams": ("10 beams", 0.0, SCAN_PERIOD + CONTROL_PERIOD),
    "odom_jump_forward": ("odometry jumped", 0.0, ODOM_PERIOD + CONTROL_PERIOD),
    "odom_jump_side": ("odometry jumped", 0.0, ODOM_PERIOD + CONTROL_PERIOD),
    "odom_nan": ("non-finite", 0.0, ODOM_PERIOD + CONTROL_PERIOD),
    "clock_back": ("moved backwards", 0.0, SCAN_PERIOD + CONTROL_PERIOD),
}
# The blind-sensor faults come first, among the obstacles: in the open (the last metre of a BARN world sees
# nothing) a sensor judged blind cannot be told from a working one, and the robot stays stopped.
SEQUENCE = ["scan_inf", "scan_zero", "scan_nan", "scan_negative", "scan_nan_front", "kill_safety", "scan_stale",
            "scan_future", "scan_10_beams", "scan_reversed", "clock_back", "kill_lics_node", "odom_nan",
            "odom_jump_forward", "odom_jump_side"]
HOLD = 1.0  # s of ROS time each fault lasts
JUMP_HOLD = 0.5  # s, lics_node's jump_hold: after an odometry jump it may drive on (on the new pose) after this
LATENCY = 0.03  # s of wall time allowed for the relay and rospy hops (x rtf in ROS time)


def _pid_of(node: str) -> int:
    uri = rosgraph.Master("/test_faults").lookupNode(node)
    code, msg, pid = xmlrpc.client.ServerProxy(uri).getPid("/test_faults")
    if code != 1:
        raise AssertionError("getPid(%s) failed: %s" % (node, msg))
    return int(pid)


def _moving(m: Twist) -> bool:
    return abs(m.linear.x) > 1e-6 or abs(m.angular.z) > 1e-6


class FaultSuite(unittest.TestCase):
    rows: List[Dict[str, Any]] = []

    @classmethod
    def setUpClass(cls) -> None:
        cls.rtf = float(rospy.get_param("~rtf", 2.0))
        cls.report = rospy.get_param("~report", "")
        cls.cmd = Recorder("/cmd_vel", Twist, queue_size=500)
        cls.truth = Recorder("/barn_sim/ground_truth", Odometry, queue_size=500)
        cls.collision = Recorder("/collision", Bool, queue_size=500)
        cls.logs = Recorder("/rosout", Log, queue_size=500)
        cls.beats = Recorder("/safety_check/heartbeat", Header, queue_size=500)
        cls.fault_pub = rospy.Publisher("/fault_relay/fault", String, queue_size=10, latch=True)
        wait_for(lambda: cls.fault_pub.get_num_connections(), 30.0, "fault_relay to subscribe")

    # -- helpers ---------------------------------------------------------------------------------------------
    def _collided(self, after: float = 0.0) -> bool:
        return any(m.data for tw, _, m in self.collision.snapshot() if tw >= after)

    def _goal_distance(self) -> float:
        m = self.truth.last()
        if m is None:
            return float("inf")
        p = m.pose.pose.position
        return ((p.x - GOAL_WORLD[0]) ** 2 + (p.y - GOAL_WORLD[1]) ** 2) ** 0.5

    def _at_goal(self) -> bool:
        """Really there (ground truth), not where a faulty odometry put it."""
        return self._goal_distance() < 1.0

    def _speed(self) -> float:
        m = self.truth.last()
        return abs(m.twist.twist.linear.x) if m is not None else 0.0

    def _wait_driving(self, timeout: float = 20.0) -> None:
        wait_for(lambda: self._speed() > 0.3, timeout, "the robot to drive")

    def _log_after(self, text: str, t0: float, t1: float) -> Optional[Any]:
        """The first log line containing ``text`` (lics_node's first, if it has one) between wall times t0, t1."""
        hits = [(tw, m) for tw, _, m in self.logs.snapshot()
                if t0 <= tw <= t1 and text in m.msg and m.name != "/fault_relay"]
        own = [h for h in hits if h[1].name == "/lics_node"]
        return (own or hits or [None])[0]

    def _first(self, t0: float, pred, timeout: float) -> Optional[Any]:
        try:
            return wait_for(lambda: next(((tw, tr, m) for tw, tr, m in self.cmd.snapshot() if tw > t0 and pred(m)),
                                         None), timeout, "a command")
        except AssertionError:
            return None

    def _sleep_ros(self, seconds: float) -> None:
        time.sleep(seconds / self.rtf)

    def _row(self, fault: str, **kw: Any) -> Dict[str, Any]:
        row = dict(fault=fault, description=FAULTS.get(fault, kw.pop("description", fault)), **kw)
        self.rows.append(row)
        print("FAULT %-18s %s" % (fault, json.dumps({k: v for k, v in row.items() if k != "description"})))
        return row

    # -- the suite -------------------------------------------------------------------------------------------
    def test_faults(self) -> None:
        self._wait_driving(40.0)
        self._sleep_ros(1.0)
        self.t_first = time.monotonic()
        failures: List[str] = []
        previous = None
        for fault in SEQUENCE:
            if previous in ("kill_lics_node", "kill_safety"):
                # a respawned node answers its first scans while it warms up (imports, kernels from the cache):
                # the next fault is timed against a node that has driven a second since
                self._wait_driving()
                self._sleep_ros(1.0)
            previous = fault
            if fault == "kill_safety":
                row = self._kill_safety()
            elif fault == "kill_lics_node":
                row = self._kill_lics_node()
            else:
                if self._at_goal():
                    failures.append("%s: not tried, the goal was reached before it" % fault)
                    continue
                self._wait_driving()
                row = self._inject(fault)
            if not row["survived"]:
                failures.append("%s: %s" % (fault, row["why"]))
        row = self._goal()
        if not row["survived"]:
            failures.append("goal: %s" % row["why"])
        self._write()
        self.assertFalse(failures, "\n".join(failures))

    def _inject(self, fault: str) -> Dict[str, Any]:
        t0_ros, t0 = rospy.get_time(), time.monotonic()
        self.fault_pub.publish(String(data=fault))
        self._sleep_ros(HOLD if fault != "scan_reversed" else 0.5)
        t_clear = time.monotonic()
        self.fault_pub.publish(String(data="none"))
        back = CLOCK_SHIFT if fault == "clock_back" else 0.0
        why = []
        if fault == "scan_reversed":  # the same physical scan: the robot must simply drive on
            during = [m for tw, _, m in self.cmd.snapshot() if t0 < tw <= t_clear]
            mean_v = sum(m.linear.x for m in during) / max(1, len(during))
            if mean_v < 0.3 and not self._at_goal():
                why.append("mean speed %.2f m/s while the scan was described right to left" % mean_v)
            if self._collided(t0):
                why.append("collision")
            return self._row(fault, survived=not why, why="; ".join(why), time_to_stop=None, budget=None,
                             log=None, recovered=None, mean_v=round(mean_v, 3))
        text, timeout, period = EXPECT[fault]
        budget = timeout + period + LATENCY * self.rtf
        first_zero = self._first(t0, lambda m: not _moving(m), 0.5)
        stop = None
        if first_zero is None:
            why.append("no zero command")
        else:
            stop = first_zero[1] - t0_ros
            if stop < -1.0:  # stamped after the clock jumped back
                stop += back
            if stop > budget:
                why.append("first zero after %.3f s > %.3f s" % (stop, budget))
            until = t_clear
            if fault.startswith("odom_jump"):  # drives on, on the new pose, after jump_hold of consistent odometry
                until = min(t_clear, first_zero[0] + 0.9 * JUMP_HOLD / self.rtf)
            elif fault == "clock_back":  # a jump, not a state: fresh inputs follow at once
                until = first_zero[0] + 0.5 * SCAN_PERIOD / self.rtf
            moved = [m for tw, _, m in self.cmd.snapshot() if first_zero[0] < tw <= until and _moving(m)]
            if moved:
                why.append("%d non-zero commands while the fault lasted" % len(moved))
        recovered = self._first(t_clear, lambda m: m.linear.x > 0.05, 10.0)
        if recovered is None and not self._at_goal():
            why.append("did not drive again within 10 s of wall time")
        log = self._log_after(text, t0, time.monotonic() + 0.5)
        if log is None:
            time.sleep(0.5)
            log = self._log_after(text, t0, time.monotonic())
        if log is None:
            why.append("no log line containing %r" % text)
        if self._collided(t0):
            why.append("collision")
        return self._row(fault, survived=not why, why="; ".join(why),
                         time_to_stop=round(stop, 3) if stop is not None else None, budget=round(budget, 3),
                         log=log[1].name + ": " + log[1].msg if log else None,
                         recovered=round((recovered[0] - t_clear) * self.rtf, 2) if recovered else None)

    def _kill(self, node: str):
        self._wait_driving()
        pid = _pid_of(node)
        t0_ros, t0 = rospy.get_time(), time.monotonic()
        os.kill(pid, signal.SIGKILL)
        return t0_ros, t0

    def _rest_after(self, t0: float, t0_ros: float) -> Optional[float]:
        return next((tr - t0_ros for tw, tr, m in self.truth.snapshot()
                     if tw > t0 and abs(m.twist.twist.linear.x) < 1e-3 and abs(m.twist.twist.angular.z) < 1e-3), None)

    def _kill_safety(self) -> Dict[str, Any]:
        t0_ros, t0 = self._kill("/safety_check")
        time.sleep(1.0 / self.rtf + 0.3)
        why = []
        log = self._log_after("safety check gone", t0, time.monotonic())
        log_delay = None
        if log is None:
            why.append("lics_node logged nothing")
        else:
            log_delay = log[1].header.stamp.to_sec() - t0_ros
            if log_delay / self.rtf > 0.2:
                why.append("logged after %.3f s of ROS time (%.3f s real) > 0.2 s real" % (
                    log_delay, log_delay / self.rtf))
        after = [(tw, tr, m) for tw, tr, m in self.cmd.snapshot() if tw > t0 + 0.005]
        moving = [m for _, _, m in after if _moving(m)]
        if moving:
            why.append("%d non-zero commands on /cmd_vel after the kill" % len(moving))
        first_zero = next((tr - t0_ros for _, tr, m in after if not _moving(m)), None)
        rest = self._rest_after(t0, t0_ros)
        try:
            wait_for(lambda: any(tw > t0 + 0.5 for tw, _, _ in self.beats.snapshot()), 20.0, "safety_check respawn")
            recovered = self._first(time.monotonic(), lambda m: m.linear.x > 0.05, 10.0)
        except AssertionError:
            recovered = None
        if recovered is None:
            why.append("no driving after the safety check respawned")
        if self._collided(t0):
            why.append("collision")
        return self._row("kill_safety", description="the safety node killed (SIGKILL)", survived=not why,
                         why="; ".join(why), time_to_stop=round(first_zero, 3) if first_zero is not None else None,
                         budget=round(0.1 * self.rtf + CONTROL_PERIOD + LATENCY * self.rtf, 3),
                         log=log[1].msg if log else None,
                         log_delay=round(log_delay, 3) if log_delay is not None else None,
                         at_rest=round(rest, 3) if rest is not None else None)

    def _kill_lics_node(self) -> Dict[str, Any]:
        t0_ros, t0 = self._kill("/lics_node")
        time.sleep(0.5)
        why = []
        budget = 0.15 * self.rtf + 0.02 + LATENCY * self.rtf
        first_zero = self._first(t0, lambda m: not _moving(m), 1.0)
        stop = first_zero[1] - t0_ros if first_zero else None
        if stop is None or stop > budget:
            why.append("first zero after %s s > %.3f s" % (stop, budget))
        log = self._log_after("no command on lics/cmd_vel_raw", t0, time.monotonic())
        if log is None:
            why.append("the safety check logged nothing")
        rest = self._rest_after(t0, t0_ros)
        recovered = self._first(t0 + 0.5, lambda m: m.linear.x > 0.05, 30.0)
        if recovered is None:
            why.append("no driving after lics_node respawned")
        if self._collided(t0):
            why.append("collision")
        return self._row("kill_lics_node", description="lics_node killed (SIGKILL)", survived=not why,
                         why="; ".join(why), time_to_stop=round(stop, 3) if stop is not None else None,
                         budget=round(budget, 3), log=log[1].msg if log else None,
                         at_rest=round(rest, 3) if rest is not None else None,
                         recovered=round((recovered[0] - t0) * self.rtf, 2) if recovered else None)

    def _goal(self) -> Dict[str, Any]:
        why = []
        try:
            wait_for(lambda: self._goal_distance() < 0.6 and self._speed() < 1e-3, 60.0,
                     "the robot at rest at the goal")
        except AssertionError:
            why.append("not at rest within 0.6 m of the goal within 60 s")
        t1 = time.monotonic()
        self._sleep_ros(2.0)
        moving = [m for tw, _, m in self.cmd.snapshot() if tw > t1 + 0.05 and _moving(m)]
        if moving:
            why.append("%d non-zero commands after the goal was reached" % len(moving))
        pose = self.truth.last().pose.pose.position
        dist = ((pose.x - GOAL_WORLD[0]) ** 2 + (pose.y - GOAL_WORLD[1]) ** 2) ** 0.5
        if dist > 1.0:
            why.append("%.2f m from the goal" % dist)
        reached = [tw for tw, _, m in self.logs.snapshot() if "reached" in m.msg and m.name == "/lics_node"]
        if not reached:
            why.append("lics_node never logged the goal reached")
        elif any(tw > reached[-1] + 0.05 and _moving(m) for tw, _, m in self.cmd.snapshot()):
            why.append("a non-zero command after the goal was reached")
        if self._speed() > 1e-3:
            why.append("still moving at %.2f m/s" % self._speed())
        if self._collided(0.0):
            why.append("a collision in the run")
        return self._row("goal", description="after a successful trial", survived=not why, why="; ".join(why),
                         distance=round(dist, 3), time_to_stop=None, budget=None)

    def _write(self) -> None:
        print("\nfault suite at %.1fx real time (times in s of ROS time):" % self.rtf)
        for r in self.rows:
            print("  %-18s survived=%-5s stop=%-6s budget=%-6s %s" % (r["fault"], r["survived"], r.get("time_to_stop"),
                                                                     r.get("budget"), r.get("why") or ""))
        if self.report:
            os.makedirs(os.path.dirname(os.path.abspath(self.report)), exist_ok=True)
            with open(self.report, "w", encoding="utf-8") as f:
                json.dump({"real_time_factor": self.rtf, "faults": len(self.rows),
                           "survived": sum(1 for r in self.rows if r["survived"]), "rows": self.rows}, f, indent=1)


if __name__ == "__main__":
    rospy.init_node("test_faults")
    rostest.rosrun("lics", "faults", FaultSuite)
