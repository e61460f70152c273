#!/usr/bin/env python3
"""rostest: PS4 js events in a FIFO -> joy_driver -> record_joystick.launch (simulator) -> a bag -> `lics dataset`
samples whose labels are what the events command -> `lics train`; the pad vanishing mid-run stops the robot."""

from __future__ import annotations

import errno
import glob
import os
import stat
import time
import unittest

import numpy as np
import rospy
from geometry_msgs.msg import Twist
from nav_msgs.msg import Odometry, Path
from rosgraph_msgs.msg import Log
from rt_common import Recorder, wait_for
from rt_teleop_common import LaunchedTeleop, close_bag, label_match, lics, lics_dataset, log_line, remove_stale
from sensor_msgs.msg import Joy
from std_msgs.msg import String

import rostest
from lics.teleop.joystick import JS_EVENT_AXIS, JS_EVENT_BUTTON, JS_EVENT_INIT, JoystickConfig, JoystickState, JsEvent

L1, R1, LEFT_Y, RIGHT_X = 4, 5, 1, 3


class _Pad:
    """Writes js events into the FIFO and keeps the state the driver should see."""

    def __init__(self, path: str) -> None:
        self.fd = wait_for(lambda: self._open(path), 20.0, "joy_driver to open %s" % path)
        self.state = JoystickState(JoystickConfig())
        self.t0 = time.monotonic()
        for n in range(8):  # the initial-state events a js device sends when opened
            self.send(JsEvent(0, 0, JS_EVENT_AXIS | JS_EVENT_INIT, n))

    @staticmethod
    def _open(path: str):
        try:
            return os.open(path, os.O_WRONLY | os.O_NONBLOCK)
        except OSError as exc:
            if exc.errno == errno.ENXIO:  # no reader yet
                return None
            raise

    def send(self, ev: JsEvent) -> None:
        ev = ev._replace(time_ms=int((time.monotonic() - self.t0) * 1000))
        os.write(self.fd, ev.encode())
        self.state.apply(ev)

    def axis(self, n: int, value: int) -> None:
        self.send(JsEvent(0, value, JS_EVENT_AXIS, n))

    def button(self, n: int, pressed: bool) -> None:
        self.send(JsEvent(0, int(pressed), JS_EVENT_BUTTON, n))

    def unplug(self) -> None:
        os.close(self.fd)


class RecordGamepadTest(unittest.TestCase):
    def test_pad_events_become_training_samples(self) -> None:
        fifo, bag = rospy.get_param("/fifo"), rospy.get_param("/bag_path")
        remove_stale(bag, bag + ".active")
        if not (os.path.exists(fifo) and stat.S_ISFIFO(os.stat(fifo).st_mode)):
            if os.path.lexists(fifo):
                os.remove(fifo)
            os.mkfifo(fifo)
        teleop = LaunchedTeleop(max_v=1.0, max_w=2.0)
        joy = Recorder("/joy", Joy)
        cmd = Recorder("/cmd_vel", Twist)
        truth = Recorder("/barn_sim/ground_truth", Odometry)
        rosout = Recorder("/rosout", Log)
        plan = Recorder("/move_base/GlobalPlanner/plan", Path)
        wait_for(lambda: truth.last() is not None, 30.0, "the simulator")
        wait_for(plan.last, 30.0, "the first global plan")  # samples need one; A* compiles its kernels first
        wait_for(joy.last, 20.0, "/joy from joy_driver")
        pad = _Pad(fifo)
        expected = []

        pad.axis(LEFT_Y, -32767)  # stick fully forward, deadman released: nothing moves, nothing is recorded
        time.sleep(1.0)
        self.assertLess(abs(truth.last().twist.twist.linear.x), 1e-3, "moved without the deadman")

        pad.axis(LEFT_Y, -16384)  # half forward
        pad.button(L1, True)
        expected.append(teleop.command(*pad.state.value()))
        time.sleep(2.5)
        pad.button(R1, True)  # turbo, and a turn to the left
        pad.axis(RIGHT_X, -12000)
        expected.append(teleop.command(*pad.state.value()))
        time.sleep(1.5)
        self.assertGreater(truth.last().twist.twist.linear.x, 0.2, "the pad did not drive the robot")

        t_unplug = time.monotonic()
        pad.unplug()  # the pad vanishes with the deadman held and the stick forward
        wait_for(lambda: cmd.last() is not None and cmd.last().linear.x == 0.0 and cmd.last().angular.z == 0.0, 1.0,
                 "a zero /cmd_vel after the pad vanished")
        t_zero = time.monotonic() - t_unplug
        wait_for(lambda: abs(truth.last().twist.twist.linear.x) < 1e-3, 3.0, "the robot to stop")
        last_joy = joy.last()
        self.assertEqual((set(last_joy.axes), set(last_joy.buttons)), ({0.0}, {0}), "Joy after unplugging")
        self.assertTrue(any("vanished" in m.msg and m.level == Log.WARN for _, _, m in rosout.snapshot()),
                        "no warning about the vanished pad on /rosout")
        result = Recorder("/barn_trial/result", String)
        line = wait_for(result.last, 20.0, "the end of the trial (its time limit)").data
        self.assertEqual(line.split()[:4], ["6", "0", "0", "1"], "expected a time-out: %s" % line)
        time.sleep(1.0)  # barn_trial publishes /lics/metadata after the result line

        close_bag(bag)
        npz = bag[:-4] + ".npz"
        summary, ds = lics_dataset(bag, npz)
        self.assertEqual((summary["experts"], summary["worlds"]), (["joystick"], 1), "metadata: %s" % summary)
        self.assertEqual(summary["label_topics"], ["/cmd_vel"])
        self.assertGreater(summary["skipped_scans"].get("deadman_released", 0), 10, summary)
        labels = ds.actions.astype(np.float64)
        match = label_match(labels, expected)
        # Only scans with the deadman held count (about 4 s at 20 Hz); a scan right after a change of the pad may
        # still pair with the previous command (joy_teleop republishes at 20 Hz).
        self.assertGreater(len(ds), 50, summary)
        self.assertGreaterEqual(match.mean(), 0.9, "labels %s, expected %s" % (np.unique(labels, axis=0), expected))
        for e in expected:
            self.assertGreater(int(label_match(labels, [e]).sum()), 15, "too few samples of %s" % (e,))
        self.assertFalse(np.any(label_match(labels, [teleop.command([0, 1.0, 0, 0], [0, 0, 0, 0, 1])]) & ~match),
                         "a sample of the stick without the deadman")

        out = lics("train", "--data", npz, "--out", bag[:-4] + ".pt", "--epochs", "1", "--batch", "32",
                   "--threads", "1", "--no-progress", timeout=180.0)
        self.assertTrue(os.path.exists(bag[:-4] + ".pt"), out[-2000:])
        log_line("%s: %d samples (%.0f %% labelled as the events command), zero /cmd_vel %.3f s after the pad "
                 "vanished; trained one epoch" % (bag, len(ds), 100 * match.mean(), t_zero))
        for p in [bag, fifo] + glob.glob(bag[:-4] + ".*"):  # the checkpoint and what lics train writes beside it
            if os.path.lexists(p):
                os.remove(p)


if __name__ == "__main__":
    rospy.init_node("test_record_gamepad")
    rostest.rosrun("lics", "record_gamepad", RecordGamepadTest)
