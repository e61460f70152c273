"""The space-time planner and the lics_dyn switch: a cylinder crossing the robot's way is avoided where driving
straight collides, an obstacle driving at a standing robot is dodged, and in a static world lics_dyn drives as
lics does (every world is built or generated here)."""

from __future__ import annotations

import numpy as np
import pytest

from lics.barn import TrialConfig, run_trial
from lics.experts.spacetime import SpaceTimeConfig, SpaceTimeError, make_spacetime
from lics.planning.base import make_planner
from lics.policies import GoalSeeker, make_policy
from lics.runtime.dynamic import SwitchError, make_lics_dyn
from lics.sim import SimConfig
from lics.sim.dynamics import resolve_dynamics
from lics.types import STOP, Observation, Pose2D, Scan
from lics.world import dynabarn as D
from lics.world import generate_world
from lics.world.moving import MovingObstacle


def line_obstacle(start, velocity, seconds=40, radius=0.5):
    """A cylinder moving at constant ``velocity`` from ``start`` (collinear key frames one second apart)."""
    t = np.arange(seconds + 1, dtype=np.float64)
    rows = np.stack([t, start[0] + velocity[0] * t, start[1] + velocity[1] * t], axis=1)
    return MovingObstacle(radius=radius, keyframes=rows, loop_s=float(seconds), name="easylibobs_0")


def dyna_world(*moving):
    """A DynaBARN field (walls, spawn (11, 0) facing -x, goal (-9, 0)) with the given moving cylinders."""
    return D.DynaBarnWorld(cylinders=np.zeros((0, 2)), walls=D.standard_walls(), index=300, name="world_300",
                           moving=tuple(moving))


def trial(world, policy, max_v=1.5):
    cfg = TrialConfig(max_v=max_v, seed=3, sim=SimConfig(dynabarn_phase=0.0, dynamics=resolve_dynamics("gazebo")))
    return run_trial(world, policy, make_planner("reference", world), cfg)


# A cylinder crossing the straight way at world x = 7: it reaches y = 0 about when a robot driving straight at
# 1.5 m/s gets there.
CROSSING = line_obstacle((7.0, 4.5), (0.0, -1.4))


def test_driving_straight_collides_with_the_crossing_cylinder():
    result = trial(dyna_world(CROSSING), GoalSeeker(max_v=1.5, max_w=3.14))
    assert result.collided


@pytest.mark.parametrize("name", ["st", "lics_dyn"])
def test_the_space_time_planner_avoids_the_crossing_cylinder(name):
    result = trial(dyna_world(CROSSING), make_policy(name, max_v=1.5, max_w=3.14))
    assert result.success and not result.collided
    assert result.time < 25.0


def test_a_standing_robot_dodges_an_obstacle_driving_at_it():
    # head-on along the robot's way, 1.2 m/s: waiting for it means being hit
    head_on = line_obstacle((3.0, 0.0), (1.2, 0.0))
    world = dyna_world(head_on)

    class Wait:
        name = "wait"

        def reset(self):
            pass

        def act(self, obs):
            return STOP

    hit = trial(world, Wait())
    assert hit.collided and hit.collision_kind == "obstacle"
    dodged = trial(world, make_policy("st", max_v=1.5, max_w=3.14))
    assert not dodged.collided


def test_lics_dyn_on_a_static_world_drives_exactly_as_lics():
    world = generate_world(1001, index=1001)
    cfg = TrialConfig(max_v=2.0, seed=5, sim=SimConfig(dynamics=resolve_dynamics("gazebo")))
    a = run_trial(world, make_policy("lics", max_v=2.0, max_w=3.14), make_planner("reference", world), cfg)
    dyn = make_policy("lics_dyn", max_v=2.0, max_w=3.14)
    b = run_trial(world, dyn, make_planner("reference", world), cfg)
    assert a.out_line() == b.out_line()
    assert np.array_equal(a.trajectory, b.trajectory)
    assert dyn.switches == 0


def test_bad_input_stops_and_bad_options_are_refused():
    st = make_spacetime(max_v=1.0)
    scan = Scan(np.full(720, np.inf))
    assert st.act(Observation(scan=scan, pose=Pose2D(0.0, 0.0, 0.0), plan=None)) == STOP
    assert st.debug["why"] == "no-plan"
    with pytest.raises(SpaceTimeError, match="unknown option"):
        make_spacetime(max_v=1.0, nonsense=1)
    with pytest.raises(SpaceTimeError, match="min_v"):
        SpaceTimeConfig(min_v=0.5).check()
    with pytest.raises(SwitchError, match="unknown switch option"):
        make_lics_dyn(max_v=1.0, switch_nonsense=1)
