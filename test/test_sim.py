"""Simulator: exact ray casting, footprint collision without tunnelling, kinematics, limits and odometry."""

from __future__ import annotations

import math

import numpy as np
import pytest

from lics.sim import JACKAL_LENGTH, SimConfig, SimError, Simulator
from lics.sim.dynamics import Dynamics
from lics.types import Action, Pose2D, ScanSpec
from lics.world import World, generate_world

MOUNT = 0.055
R = 0.075
# almost no acceleration limit (the simulator's none, the ground's of the dynamics its largest): commands take effect
# within a few milliseconds
FAST = dict(max_acc_v=1e9, max_acc_w=1e9, dynamics=Dynamics(name="fast", max_acc_v=100.0, max_acc_w=200.0))


def _one_cylinder(x: float, y: float) -> World:
    return World(cylinders=np.array([[x, y]]), name="one")


def _sim(world: World, **kw) -> Simulator:
    kw.setdefault("scan_noise", 0.0)
    sim = Simulator(world, SimConfig(**kw), seed=0)
    sim.reset(Pose2D(0.0, 0.0, 0.0))
    return sim


def _closed_form_circle(angles: np.ndarray, d: float) -> np.ndarray:
    """Range along each beam from the laser to a circle of radius R centred ``d`` ahead of the laser."""
    b = d * np.cos(angles)
    disc = R**2 - (d * np.sin(angles)) ** 2
    out = np.full(angles.shape, np.inf)
    ok = (disc >= 0) & (b > 0)
    out[ok] = b[ok] - np.sqrt(disc[ok])
    return out


def test_ray_cast_against_one_cylinder_matches_closed_form():
    spec = ScanSpec(beams=1441, angle_min=-0.2, angle_max=0.2)
    sim = _sim(_one_cylinder(3.0, 0.0), scan=spec)
    r = sim.scan().ranges
    expected = _closed_form_circle(spec.angles(), 3.0 - MOUNT)
    hit = np.isfinite(expected)
    assert hit.sum() > 20
    np.testing.assert_array_equal(np.isfinite(r), hit)
    np.testing.assert_allclose(r[hit], expected[hit], atol=1e-12)
    assert r[720] == pytest.approx(3.0 - MOUNT - R, abs=1e-12)  # the centre beam


def test_ray_cast_rotated_robot_and_mount():
    # robot at (1, 2) facing +y; cylinder 2 m ahead of the laser
    sim = _sim(_one_cylinder(1.0, 2.0 + MOUNT + 2.0), scan=ScanSpec(beams=3, angle_min=-0.01, angle_max=0.01))
    sim.reset(Pose2D(1.0, 2.0, math.pi / 2))
    assert sim.scan().ranges[1] == pytest.approx(2.0 - R, abs=1e-12)


def test_ray_cast_against_a_wall_segment():
    spec = ScanSpec(beams=181, angle_min=-1.0, angle_max=1.0)
    world = World(cylinders=np.zeros((0, 2)), walls=np.array([[2.0, -1.0, 2.0, 1.0]]))
    r = _sim(world, scan=spec).scan().ranges
    a = spec.angles()
    t = (2.0 - MOUNT) / np.cos(a)
    inside = np.abs(t * np.sin(a)) <= 1.0
    np.testing.assert_allclose(r[inside], t[inside], atol=1e-12)
    assert np.all(np.isinf(r[~inside]))


def test_no_return_reads_inf_or_range_max():
    world = _one_cylinder(40.0, 0.0)  # beyond the 30 m range
    assert np.all(np.isinf(_sim(world).scan().ranges))
    r = _sim(world, report_inf=False).scan().ranges
    assert np.all(r == 30.0)
    # with noise the no-return beams stay exactly inf / range_max
    assert np.all(np.isinf(_sim(world, scan_noise=0.01).scan().ranges))


def test_range_limits_and_full_circle_field_of_view():
    spec = ScanSpec(beams=360, angle_min=-math.pi, angle_max=math.pi - 2 * math.pi / 360, range_max=5.0)
    sim = _sim(World(cylinders=np.array([[-2.0, 0.0], [0.0, 4.0], [0.0, 6.0]])), scan=spec)
    r = sim.scan().ranges
    assert r[0] == pytest.approx(2.0 + MOUNT - R, abs=1e-9)  # straight behind: the wrap-around beam
    assert np.min(r[np.isfinite(r)]) == pytest.approx(2.0 + MOUNT - R, abs=1e-9)
    assert r[270] == pytest.approx(4.0 - math.sqrt(R**2 - MOUNT**2), abs=1e-9)  # beam along +y, offset 0.055
    assert np.sum(np.isfinite(r)) < 20  # the cylinder at 6 m is beyond range_max
    near = _sim(_one_cylinder(MOUNT + 0.12, 0.0), scan=ScanSpec(beams=3, angle_min=-0.01, angle_max=0.01))
    assert np.isinf(near.ranges()[1])  # closer than range_min (0.1 m): not seen


def test_barn_scan_matches_brute_force():
    world = generate_world(3)
    sim = Simulator(world, SimConfig(scan_noise=0.0), seed=0)
    pose = sim.pose_world
    spec = sim.config.scan
    ox, oy = pose.x + MOUNT * math.cos(pose.yaw), pose.y + MOUNT * math.sin(pose.yaw)
    ang = spec.angles() + pose.yaw
    d = world.cylinders - np.array([ox, oy])
    b = d[:, :1] * np.cos(ang) + d[:, 1:] * np.sin(ang)
    disc = R**2 - (np.sum(d**2, axis=1)[:, None] - b**2)
    t = np.where(disc > 1e-12, b - np.sqrt(np.maximum(disc, 0)), np.inf)
    t[t < spec.range_min] = np.inf
    ref = t.min(axis=0)
    r = sim.scan().ranges
    both = np.isfinite(ref) & np.isfinite(r)
    assert np.sum(np.isfinite(ref) != np.isfinite(r)) <= 2  # only exactly tangent beams may differ
    np.testing.assert_allclose(r[both], ref[both], atol=1e-9)
    assert r.shape == (720,) and np.sum(both) > 600


def test_scan_noise_sigma():
    sim = _sim(World(cylinders=np.zeros((0, 2)), walls=np.array([[3.0, -50.0, 3.0, 50.0]])), scan_noise=0.001)
    exact = sim.ranges().copy()
    hit = np.isfinite(exact)
    err = np.concatenate([sim.scan().ranges[hit] - exact[hit] for _ in range(20)])
    assert np.std(err) == pytest.approx(0.001, rel=0.1) and abs(np.mean(err)) < 2e-4


@pytest.mark.parametrize("dt", [0.05, 0.5, 3.0])
def test_straight_drive_into_cylinder_collides_at_contact_and_never_passes(dt):
    sim = _sim(_one_cylinder(2.0, 0.0), **FAST)
    contact_x = 2.0 - R - JACKAL_LENGTH / 2  # base_link x when the front bumper touches the cylinder
    for _ in range(int(math.ceil(3.0 / dt))):
        assert sim.pose_world.x <= contact_x + 1e-4
        if sim.step(Action(2.0, 0.0), dt):
            break
    assert sim.collided
    assert sim.pose_world.x == pytest.approx(contact_x, abs=2e-4)
    np.testing.assert_allclose(sim.collision_point, [2.0 - R, 0.0], atol=2e-4)
    x = sim.pose_world.x
    assert sim.step(Action(2.0, 0.0), dt) and sim.pose_world.x == x  # stays where it touched


def test_thin_pass_without_contact():
    # the cylinder's edge passes 5 mm beside the footprint's side: no collision
    sim = _sim(_one_cylinder(2.0, 0.215 + R + 0.005), **FAST)
    for _ in range(40):
        assert not sim.step(Action(2.0, 0.0), 0.05)
    assert sim.pose_world.x > 3.0


def test_rotating_in_place_next_to_a_cylinder_hits_with_the_corner():
    # a cylinder just outside the side but inside the swept circle of the corners
    sim = _sim(_one_cylinder(0.2, 0.215 + R + 0.01), **FAST)
    hit = False
    for _ in range(20):
        hit = sim.step(Action(0.0, 4.0), 0.05)
        if hit:
            break
    assert hit and 0.0 < sim.pose_world.yaw < 1.0


def test_exact_arc_integration():
    sim = _sim(World(cylinders=np.zeros((0, 2))), **FAST)
    sim.step(Action(1.0, 1.0), 0.1)  # up to speed (the ground's acceleration bound)
    assert sim.velocity == Action(1.0, 1.0)
    p0 = sim.pose_world
    for _ in range(10):
        sim.step(Action(1.0, 1.0), math.pi / 20)  # then a quarter circle of radius 1, exactly
    p = p0.inverse().compose(sim.pose_world)
    assert (p.x, p.y, p.yaw) == pytest.approx((1.0, 1.0, math.pi / 2), abs=1e-9)


def test_velocity_and_acceleration_limits():
    sim = _sim(World(cylinders=np.zeros((0, 2))))
    sim.step(Action(5.0, 9.0), 0.05)
    v = sim.velocity
    assert v.v == pytest.approx(1.0) and v.w == pytest.approx(1.25)  # 20 m/s² and 25 rad/s² for 0.05 s
    for _ in range(10):
        sim.step(Action(5.0, 9.0), 0.05)
    assert sim.velocity.v == pytest.approx(2.0) and sim.velocity.w == pytest.approx(4.0)
    sim.step(Action(float("nan"), 0.0), 0.05)  # garbage command = 0
    assert sim.velocity.v == pytest.approx(1.0)


def test_odometry_frame_and_drift():
    world = World(cylinders=np.zeros((0, 2)))
    sim = Simulator(world, SimConfig(scan_noise=0.0))
    sim.reset(Pose2D(-2.25, 3.0, 1.57))
    pose, vel = sim.odometry()
    assert (pose.x, pose.y, pose.yaw) == (0.0, 0.0, pytest.approx(1.57))
    for _ in range(20):
        sim.step(Action(1.0, 0.3), 0.05)
    pose, vel = sim.odometry()
    pw = sim.pose_world
    assert (pose.x, pose.y, pose.yaw) == pytest.approx((pw.x + 2.25, pw.y - 3.0, pw.yaw), abs=1e-12)
    assert vel.v == pytest.approx(1.0) and vel.w == pytest.approx(0.3)
    noisy = Simulator(world, SimConfig(scan_noise=0.0, odom_noise_v=0.05, odom_noise_w=0.05), seed=1)
    noisy.reset(Pose2D(-2.25, 3.0, 1.57))
    for _ in range(20):
        noisy.step(Action(1.0, 0.3), 0.05)
    pn, _ = noisy.odometry()
    err = math.hypot(pn.x - pose.x, pn.y - pose.y)
    assert 1e-4 < err < 0.2  # drifted, but still odometry


def test_reset_in_collision_and_config_checks():
    sim = Simulator(_one_cylinder(0.0, 0.0))
    assert sim.reset(Pose2D(0.1, 0.0, 0.0)) and sim.collided
    assert not sim.reset(Pose2D(2.0, 0.0, 0.0))
    assert not sim.in_collision(Pose2D(2.0, 0.0, 0.0)) and sim.in_collision(Pose2D(0.0, 0.28, 0.0))
    with pytest.raises(SimError, match="max_v"):
        SimConfig(max_v=-1.0).check()
    with pytest.raises(SimError, match="range"):
        SimConfig(scan=ScanSpec(range_min=5.0, range_max=1.0)).check()
    with pytest.raises(SimError, match="dt"):
        sim.step(Action(1.0, 0.0), 0.0)
