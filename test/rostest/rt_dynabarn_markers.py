#!/usr/bin/env python3
"""rostest: barn_sim on a DynaBARN world from a folder publishes the moving obstacles as a MarkerArray that moves
with simulated time (and puts the robot at the DynaBARN spawn)."""

from __future__ import annotations

import os
import shutil
import tempfile
import unittest

import numpy as np
import roslaunch.parent
import roslaunch.rlutil
import roslib.packages
import rospy
from nav_msgs.msg import Odometry
from rt_common import Recorder, wait_for
from visualization_msgs.msg import MarkerArray

import rostest
from lics.ros.convert import markers_to_centres
from lics.world import generate_dynabarn_world, write_dynabarn_folder
from lics.world.dynabarn import START_WORLD

CLOCK_START = 1.0  # s: barn_sim's clock_start (config/barn_sim.yaml); animation time = stamp - clock_start (phase 0)


class DynaBarnMarkersTest(unittest.TestCase):
    @classmethod
    def setUpClass(cls) -> None:
        cls.folder = tempfile.mkdtemp(prefix="lics_rostest_dynabarn_")
        cls.world = generate_dynabarn_world(seed=21, index=300)
        write_dynabarn_folder(cls.folder, [cls.world])
        cls.markers = Recorder("/lics/obstacles", MarkerArray)
        cls.truth = Recorder("/barn_sim/ground_truth", Odometry)
        launch = os.path.join(roslib.packages.get_pkg_dir("lics"), "launch", "barn_sim.launch")
        args = ["world_idx:=300", "worlds_dir:=%s" % cls.folder, "stack:=false", "trial:=false",
                "dynabarn_phase:=0.0", "real_time_factor:=2.0", "scan_rate:=10.0"]
        uuid = roslaunch.rlutil.get_or_generate_uuid(None, False)
        cls.launch = roslaunch.parent.ROSLaunchParent(uuid, [(launch, args)], is_core=False)
        cls.launch.start()

    @classmethod
    def tearDownClass(cls) -> None:
        cls.launch.shutdown()
        shutil.rmtree(cls.folder, ignore_errors=True)

    def test_markers_follow_the_key_frames_and_move(self) -> None:
        wait_for(lambda: len(self.markers.snapshot()) >= 12, 60.0, "12 MarkerArrays on /lics/obstacles")
        items = self.markers.snapshot()
        spawn = np.array(START_WORLD[:2])
        radii = np.array([o.radius for o in self.world.moving])
        stamps = []
        centres = []
        for _, _, msg in items:
            self.assertEqual(len(msg.markers), len(self.world.moving))
            self.assertEqual({m.header.frame_id for m in msg.markers}, {"odom"})
            stamp = msg.markers[0].header.stamp.to_sec()
            got, got_r = markers_to_centres(msg)
            np.testing.assert_array_equal(got_r, radii)
            # where the key frames put them at that simulated time, in odom (world axes, origin at the spawn)
            want = self.world.obstacle_positions(stamp - CLOCK_START) - spawn
            np.testing.assert_allclose(got, want, atol=1e-6, err_msg="at stamp %.3f" % stamp)
            stamps.append(stamp)
            centres.append(got)
        self.assertTrue(all(b > a for a, b in zip(stamps, stamps[1:])), "stamps increase: %s" % stamps[:5])
        self.assertGreater(stamps[-1] - stamps[0], 0.5)
        moved = np.hypot(*(centres[-1] - centres[0]).T)
        self.assertTrue(np.all(moved > 0.05), "every obstacle moved: %s" % moved)
        # the robot stands at the DynaBARN spawn, not BARN's
        odom = wait_for(self.truth.last, 10.0, "/barn_sim/ground_truth")
        p = odom.pose.pose.position
        self.assertAlmostEqual(p.x, START_WORLD[0], places=6)
        self.assertAlmostEqual(p.y, START_WORLD[1], places=6)


if __name__ == "__main__":
    rospy.init_node("test_dynabarn_markers")
    rostest.rosrun("lics", "dynabarn_markers", DynaBarnMarkersTest)
