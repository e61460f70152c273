#!/usr/bin/env python3
"""rostest: record_fsmt.launch produces a demonstration bag that the training reader turns into samples."""

from __future__ import annotations

import os
import time
import unittest

import numpy as np
import rosnode
import rospy
from rt_common import Recorder, wait_for
from std_msgs.msg import String

import rostest
from lics.data.reader import read_bag


class RecordFsmtTest(unittest.TestCase):
    def test_bag_is_readable_for_training(self) -> None:
        bag = rospy.get_param("/bag_path")
        for stale in (bag, bag + ".active"):
            if os.path.exists(stale) and os.path.getmtime(stale) < time.time() - 30:
                os.remove(stale)  # left over from an earlier run
        result = Recorder("/barn_trial/result", String)
        line = wait_for(result.last, 45.0, "the end of the recorded trial").data
        self.assertEqual(line.split()[1:4], ["1", "0", "0"], "the demonstration failed: %s" % line)
        time.sleep(1.0)  # barn_trial publishes /lics/metadata after the result line
        rosnode.kill_nodes(["/record"])  # rosbag closes the bag on shutdown
        wait_for(lambda: os.path.exists(bag) and not os.path.exists(bag + ".active"), 15.0, "the closed bag")
        samples = read_bag(bag)
        self.assertGreater(len(samples), 50, "too few samples in %s" % bag)
        self.assertEqual(samples.label_topic, "/lics/expert_cmd")
        self.assertEqual(samples.scans.shape[1], 720)
        self.assertTrue(np.isfinite(samples.actions).all())
        self.assertGreater(float(np.abs(samples.actions[:, 0]).max()), 0.3, "the expert never drove")
        meta = samples.meta
        self.assertIsNotNone(meta, "no /lics/metadata in the bag")
        self.assertEqual((meta.expert, meta.noise_sigma, meta.success, meta.world_index), ("fsmt", 0.25, True, 6))
        print("%s: %d samples, %s" % (bag, len(samples), line))
        os.remove(bag)


if __name__ == "__main__":
    rospy.init_node("test_record_fsmt")
    rostest.rosrun("lics", "record_fsmt", RecordFsmtTest)
