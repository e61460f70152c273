#!/usr/bin/env python3
"""rostest: keys typed into a pseudo-terminal -> keyboard_teleop -> record_joystick.launch (simulator) -> a bag ->
`lics dataset` samples whose labels are what the keys command; the terminal vanishing mid-run stops the robot."""

from __future__ import annotations

import os
import select
import time
import unittest

import numpy as np
import rospy
from geometry_msgs.msg import Twist
from nav_msgs.msg import Odometry, Path
from rosgraph_msgs.msg import Log
from rt_common import Recorder, wait_for
from rt_teleop_common import LaunchedTeleop, close_bag, label_match, lics_dataset, log_line, remove_stale
from sensor_msgs.msg import Joy
from std_msgs.msg import String

import rostest
from lics.teleop.keyboard import KeyboardConfig, KeyboardTeleop

L1 = 4


class _Typist:
    """The master side of the pseudo-terminal the node reads."""

    def __init__(self, link: str) -> None:
        self.master, self.slave = os.openpty()
        if os.path.lexists(link):
            os.remove(link)
        os.symlink(os.ttyname(self.slave), link)
        self.seen = b""
        wait_for(lambda: b"speed" in self._drain(), 20.0, "keyboard_teleop to open the terminal")

    def _drain(self) -> bytes:
        while select.select([self.master], [], [], 0)[0]:
            self.seen += os.read(self.master, 4096)
        return self.seen

    def type(self, keys: bytes) -> None:
        os.write(self.master, keys)

    def hold(self, key: bytes, seconds: float, interval: float = 0.03) -> None:
        """A held key: the terminal's autorepeat."""
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.type(key)
            time.sleep(interval)

    def hang_up(self) -> None:
        os.close(self.master)


class RecordKeyboardTest(unittest.TestCase):
    def test_keys_become_training_samples(self) -> None:
        link, bag = rospy.get_param("/tty_link"), rospy.get_param("/bag_path")
        remove_stale(bag, bag + ".active")
        teleop = LaunchedTeleop(max_v=0.6, max_w=2.0)
        keys = KeyboardTeleop(KeyboardConfig())  # what the node makes of the same keys
        joy = Recorder("/joy", Joy)
        cmd = Recorder("/cmd_vel", Twist)
        truth = Recorder("/barn_sim/ground_truth", Odometry)
        rosout = Recorder("/rosout", Log)
        plan = Recorder("/move_base/GlobalPlanner/plan", Path)
        wait_for(lambda: truth.last() is not None, 30.0, "the simulator")
        wait_for(plan.last, 30.0, "the first global plan")
        kb = _Typist(link)
        wait_for(joy.last, 10.0, "/joy from keyboard_teleop")
        time.sleep(1.0)  # nothing pressed: nothing moves, nothing is recorded
        self.assertLess(abs(truth.last().twist.twist.linear.x), 1e-3, "moved without a key")

        expected = []
        kb.hold(b"\x1b[A", 2.5)  # Up held
        keys.on_key("up", 0.0)
        expected.append(teleop.command(*keys.value(0.0)))
        self.assertGreater(truth.last().twist.twist.linear.x, 0.2, "the key did not drive the robot")
        kb.type(b"+")  # speed step: 60 %
        keys.on_key("+", 0.0)
        kb.hold(b"q", 1.5)  # forward + left
        keys.on_key("q", 1.0)
        expected.append(teleop.command(*keys.value(1.0)))
        t_release = time.monotonic()
        wait_for(lambda: cmd.last().linear.x == 0.0 and cmd.last().angular.z == 0.0, 1.0,
                 "a zero /cmd_vel after the key was released")
        t_stop = time.monotonic() - t_release

        kb.hold(b"w", 0.8)
        keys.on_key("w", 2.0)
        expected.append(teleop.command(*keys.value(2.0)))  # forward at 60 %
        screen = kb._drain().decode("utf-8", "replace")
        self.assertIn("oo^oo", screen, "no driver's view (the robot) in the terminal")
        self.assertIn("command", screen, "no executed command in the driver's view")
        self.assertNotIn("no view", screen)
        t_hangup = time.monotonic()
        kb.hang_up()  # the terminal goes away while w is held
        wait_for(lambda: cmd.last().linear.x == 0.0 and cmd.last().angular.z == 0.0, 1.0,
                 "a zero /cmd_vel after the terminal vanished")
        t_gone = time.monotonic() - t_hangup
        wait_for(lambda: abs(truth.last().twist.twist.linear.x) < 1e-3, 3.0, "the robot to stop")
        self.assertEqual(joy.last().buttons[L1], 0, "the deadman is still held after the terminal vanished")
        self.assertTrue(any("vanished" in m.msg and m.level == Log.WARN for _, _, m in rosout.snapshot()),
                        "no warning about the vanished terminal on /rosout")
        result = Recorder("/barn_trial/result", String)
        line = wait_for(result.last, 20.0, "the end of the trial (its time limit)").data
        self.assertEqual(line.split()[:4], ["6", "0", "0", "1"], "expected a time-out: %s" % line)
        time.sleep(1.0)  # barn_trial publishes /lics/metadata after the result line

        close_bag(bag)
        npz = bag[:-4] + ".npz"
        summary, ds = lics_dataset(bag, npz)
        self.assertEqual((summary["experts"], summary["worlds"]), (["keyboard"], 1), "metadata: %s" % summary)
        self.assertEqual(summary["label_topics"], ["/cmd_vel"])
        self.assertGreater(summary["skipped_scans"].get("deadman_released", 0), 10, summary)
        labels = ds.actions.astype(np.float64)
        match = label_match(labels, expected)
        self.assertGreater(len(ds), 60, summary)
        self.assertGreaterEqual(match.mean(), 0.9, "labels %s, expected %s" % (np.unique(labels, axis=0), expected))
        for e in expected:
            self.assertGreater(int(label_match(labels, [e]).sum()), 15, "too few samples of %s" % (e,))
        log_line("%s: %d samples (%.0f %% labelled as the keys command); zero /cmd_vel %.3f s after the key was "
                 "released, %.3f s after the terminal vanished" % (bag, len(ds), 100 * match.mean(), t_stop, t_gone))
        os.close(kb.slave)
        for p in (bag, npz, link):
            if os.path.lexists(p):
                os.remove(p)


if __name__ == "__main__":
    rospy.init_node("test_record_keyboard")
    rostest.rosrun("lics", "record_keyboard", RecordKeyboardTest)
