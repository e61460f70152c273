"""The shared escape memory (FSMT and LiCS): progress watchdog, stuck events, the A* guide on remembered scans."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest

from lics.experts.escape import EscapeConfig, EscapeMemory
from lics.experts.fsmt import FsmtConfig
from lics.learning.policy import LicsPolicyError, make_lics
from lics.types import Observation, Path, Pose2D, Scan

PLAN = np.stack([np.zeros(51), np.linspace(0.0, 10.0, 51)], 1)  # straight ahead along +y (odom)


def _wall_scan():
    """A wall 1.5 m ahead of a robot facing +y, open to both sides."""
    ang = np.linspace(-math.pi, math.pi, 720, endpoint=False)
    r = np.full(720, np.inf)
    ahead = np.abs(ang) < 0.5
    r[ahead] = 1.5 / np.cos(ang[ahead])
    return Scan(r)


def test_no_progress_for_the_window_makes_the_memory_guide_then_it_lets_go():
    mem = EscapeMemory(EscapeConfig(progress_window=2.0, escape_time=3.0, memory_every=1))
    pose = Pose2D(0.0, 0.0, math.pi / 2)
    scan = _wall_scan()
    guided = []
    for k in range(140):  # 7 s at 20 Hz, standing still in front of the wall
        pts, g = mem.guide(scan, pose, PLAN, 0.05 * k)
        guided.append(g)
    first = guided.index(True)
    assert 2.0 <= 0.05 * first <= 2.2  # the watchdog fired after the progress window
    pts, g = mem.guide(scan, pose, PLAN, 0.05 * first)
    assert g and pts.shape[1] == 2 and not np.array_equal(pts, PLAN)
    # the memory path goes around the remembered wall: it leaves the straight line
    assert np.abs(pts[:, 0]).max() > 0.3
    mem.reset()  # a new trial: no memory of the stuck event
    pts, g = mem.guide(scan, pose, PLAN, 0.0)
    assert not g and pts is PLAN


def test_progress_keeps_the_given_plan_and_a_stuck_event_guides_at_once():
    mem = EscapeMemory(EscapeConfig(progress_window=1.0))
    for k in range(100):  # driving 1 m/s along the plan: progress all the time
        pts, g = mem.guide(Scan(np.full(720, np.inf)), Pose2D(0.0, 0.05 * k, math.pi / 2), PLAN, 0.05 * k)
        assert not g and pts is PLAN
    mem.stuck(5.0)
    assert mem.guiding(5.0) and mem.guiding(5.0 + mem.config.escape_time) and not mem.guiding(16.0)
    with pytest.raises(ValueError, match="escape_time"):
        EscapeConfig(escape_time=0.0).check()


def test_fsmt_and_lics_share_the_settings_and_lics_can_turn_it_off():
    assert FsmtConfig().escape_config() == EscapeMemory(FsmtConfig().escape_config()).config
    on = make_lics(2.0, 3.14)
    off = make_lics(2.0, 3.14, escape="false")
    assert on.escape is not None and on.escape.config == FsmtConfig().escape_config()
    assert off.escape is None
    with pytest.raises(LicsPolicyError, match="escape"):
        make_lics(2.0, 3.14, escape="maybe")
    # standing still in front of a wall, LiCS with the memory starts following a guide; without it, never
    scan = _wall_scan()
    for p in (on, off):
        p.reset()
        for k in range(200):
            p.act(Observation(scan=scan, pose=Pose2D(0.0, 0.0, math.pi / 2), plan=Path(PLAN), stamp=0.05 * k))
    assert on.guide_plan is not None and off.guide_plan is None


def test_background_search_guides_with_the_path_the_caller_would_have_found():
    scan = _wall_scan()
    pose = Pose2D(0.0, 0.0, math.pi / 2)
    cfg = EscapeConfig(progress_window=1.0, memory_every=1)
    sync, bg = EscapeMemory(cfg), EscapeMemory(cfg, background=True)
    for k in range(30):
        sync.guide(scan, pose, PLAN, 0.05 * k)
        bg.guide(scan, pose, PLAN, 0.05 * k)
    want, g = sync.guide(scan, pose, PLAN, 1.5)
    assert g
    got, g = bg.guide(scan, pose, PLAN, 1.5)  # the search runs in the worker: the given plan meanwhile
    for _ in range(200):
        if g:
            break
        time.sleep(0.01)
        got, g = bg.guide(scan, pose, PLAN, 1.5)
    assert g and np.allclose(got, want)
    bg.reset()  # waits for any search in flight


class _Frozen:
    """An inference back-end that always answers (0, 0): a network stalled in front of an obstacle."""

    name = "frozen"

    def run(self, scans, goals):
        return np.zeros((scans.shape[0], 2), np.float32)


def test_stall_recovery_turns_toward_the_open_side_then_hands_back():
    from lics.learning.checkpoint import load_checkpoint
    from lics.learning.policy import LicsPolicy
    from lics.types import Action

    policy = LicsPolicy(load_checkpoint("models/lics.pt"), _Frozen(), 2.0, 3.14, escape=False)
    ang = np.linspace(-2.35619, 2.35619, 720)
    r = np.full(720, np.inf)
    r[ang < 0.4] = 0.8  # obstacles ahead and to the right; the left is open
    obs = [Observation(scan=Scan(r), pose=Pose2D(0.0, 0.0, math.pi / 2), velocity=Action(0.0, 0.0), plan=Path(PLAN),
                       stamp=0.05 * k) for k in range(80)]
    out = [policy.act(o) for o in obs]
    first = next(k for k, a in enumerate(out) if a.w != 0.0)
    assert 0.95 <= 0.05 * first <= 1.1  # after 1 s standing still
    assert out[first].w > 0 and out[first].v == 0.0  # in place, toward the open (left) side
    cfg = policy.recovery.config
    n_turn = int(round(cfg.recover_time / 0.05))
    assert all(a.w > 0 for a in out[first:first + n_turn])  # one recovery lasts recover_time ...
    assert out[first + n_turn] == Action(0.0, 0.0)  # ... then the network has the robot again
    assert policy.recovery.recoveries == 2  # still stalled (the robot never moved here): a second one
    r[:] = 0.3  # obstacles all around, inside the swept rotation: it can turn neither way, so it backs up
    policy.reset()
    out = [policy.act(o) for o in obs]
    assert any(a.v < 0 and a.w == 0.0 for a in out)
    off = LicsPolicy(load_checkpoint("models/lics.pt"), _Frozen(), 2.0, 3.14, escape=False, recovery=False)
    assert all(off.act(o) == Action(0.0, 0.0) for o in obs)


def test_a_command_the_robot_does_not_execute_counts_as_a_stall_too():
    """A safety layer downstream holds the robot in front of a gap the network keeps driving at: the policy
    commands full speed, odometry says the robot stands still. Judged on what the robot does, that is a stall."""
    from lics.experts.escape import StallConfig, StallRecovery
    from lics.types import Action

    rec = StallRecovery(StallConfig())
    ang = np.linspace(-2.35619, 2.35619, 720)
    r = np.full(720, np.inf)
    r[ang > -0.4] = 0.8  # obstacles ahead and to the left; the right is open
    scan = Scan(r)
    out = [rec.filter(1.5, 0.0, scan, 0.0, 0.05 * k, 0.0) for k in range(30)]
    first = next(k for k, (_, _, recovering) in enumerate(out) if recovering)
    assert 0.95 <= 0.05 * first <= 1.1
    assert out[first][0] == 0.0 and out[first][1] < 0  # in place, toward the open (right) side
    # a robot that moves (or turns in place) as commanded is never a stall, however long it runs
    rec.reset()
    assert not any(rec.filter(1.5, 0.0, scan, 1.4, 0.05 * k, 0.0)[2] for k in range(100))
    assert not any(rec.filter(0.0, 1.0, scan, 0.0, 0.05 * k, 1.0)[2] for k in range(100))
    assert Action(*rec.filter(1.5, 0.2, scan, 1.4, 99.0, 0.2)[:2]) == Action(1.5, 0.2)


def test_a_stall_recovery_makes_the_escape_memory_guide_at_once():
    """As FSMT reports its recoveries as stuck events, so does the network's stall recovery: the memory's A*
    guide takes over right after the first recovery instead of after a whole progress window."""
    from lics.learning.checkpoint import load_checkpoint
    from lics.learning.policy import LicsPolicy
    from lics.types import Action

    policy = LicsPolicy(load_checkpoint("models/lics.pt"), _Frozen(), 2.0, 3.14)
    window = policy.escape.config.progress_window
    obs = [Observation(scan=_wall_scan(), pose=Pose2D(0.0, 0.0, math.pi / 2), velocity=Action(0.0, 0.0),
                       plan=Path(PLAN), stamp=0.05 * k) for k in range(40)]
    for o in obs:
        policy.act(o)
    assert policy.recovery.recoveries >= 1 and 0.05 * 40 < window
    assert policy.escape.guiding(obs[-1].stamp)  # stuck since the recovery, long before the progress window


def test_the_recovery_turns_the_other_way_when_the_footprint_cannot_turn_toward_the_open_side():
    from lics.experts.escape import StallConfig, StallRecovery, _clearance
    from lics.safety import SafetyConfig, time_to_collision

    rec = StallRecovery(StallConfig())
    ang = np.linspace(-2.35619, 2.35619, 720)
    r = np.full(720, 3.0)
    r[(ang > 0.95) & (ang < 1.0)] = 0.3  # one thin post at the left front corner: turning left sweeps into it
    r[(ang < -0.2) & (ang > -1.5)] = 1.0  # the right side is more cluttered (but far enough to turn)
    pts = Scan(r).points_base(max_range=3.0)
    d = np.hypot(pts[:, 0], pts[:, 1])
    assert _clearance(d[pts[:, 1] > 0]) > _clearance(d[pts[:, 1] < 0])  # by clearance, left is more open ...
    assert time_to_collision(pts, 0.0, 1.2, SafetyConfig()) < 0.5 <= time_to_collision(pts, 0.0, -1.2, SafetyConfig())
    out = [rec.filter(0.0, 0.0, Scan(r), 0.0, 0.05 * k, 0.0) for k in range(30)]
    v, w, recovering = next(o for o in out if o[2])
    assert v == 0.0 and w < 0  # ... but only a right turn is free


def test_a_reversal_into_a_return_the_laser_saw_a_moment_ago_is_blocked():
    """The laser sees ±135°: behind the robot it is blind, and so is the safety layer. The recovery remembers
    the returns near the robot in odom, so backing into a post the robot has just turned away from is refused."""
    from lics.experts.escape import StallConfig, StallRecovery

    rec = StallRecovery(StallConfig())
    ang = np.linspace(-2.35619, 2.35619, 720)
    post = np.full(720, np.inf)
    post[np.abs(ang) < 0.1] = 0.3  # a post 0.355 m ahead of base_link, 0.07 m off the front edge
    facing = Pose2D(0.0, 0.0, 0.0)
    rec.filter(0.5, 0.0, Scan(post), 0.5, 0.0, 0.0, facing)
    turned = Pose2D(0.0, 0.0, math.pi)  # now it is behind, where the laser cannot see it
    rec.filter(0.5, 0.0, Scan(np.full(720, np.inf)), 0.5, 0.05, 0.0, turned)
    assert rec.reverse_blocked(-0.3, 0.0, turned)
    assert not rec.reverse_blocked(0.3, 0.0, turned)  # only reversals are vetted here
    assert not rec.reverse_blocked(-0.3, 0.0, Pose2D(0.0, 0.0, 0.0))  # facing it again: backing away is free
    assert not rec.reverse_blocked(-0.3, 0.0, None)  # without a pose nothing is remembered
    rec.filter(0.0, 0.0, Scan(np.full(720, np.inf)), 0.0, 60.0, 0.0, turned)
    assert rec.reverse_blocked(-0.3, 0.0, turned)  # a minute of wriggling in a pocket does not wipe it ...
    rec.filter(0.0, 0.0, Scan(np.full(720, np.inf)), 0.0, 0.1 + rec.config.memory_time, 0.0, turned)
    assert not rec.reverse_blocked(-0.3, 0.0, turned)  # ... but memory_time does (odometry drifts)


def test_a_blocked_reversal_keeps_its_turn_when_turning_in_place_is_free():
    """A policy that turns with a slight backward creep, next to a post behind it: the reversal is taken out
    but the turn is kept (stopping both trapped a robot in world 254: stopped, it stalled, the recovery turned it
    away, the policy turned it back); when the turn sweeps into the post as well, it stops."""
    from lics.experts.escape import StallConfig, StallRecovery

    ang = np.linspace(-2.35619, 2.35619, 720)
    turned = Pose2D(0.0, 0.0, math.pi)
    for dist, expect in ((0.4, (0.0, 1.0)), (0.3, (0.0, 0.0))):
        rec = StallRecovery(StallConfig())
        post = np.full(720, np.inf)
        post[np.abs(ang) < 0.1] = dist
        rec.filter(0.5, 0.0, Scan(post), 0.5, 0.0, 0.0, Pose2D(0.0, 0.0, 0.0))
        rec.filter(0.5, 0.0, Scan(np.full(720, np.inf)), 0.5, 0.05, 0.0, turned)  # the post is behind now
        assert rec.reverse_blocked(-0.3, 1.0, turned)
        assert rec.blind_safe(-0.3, 1.0, turned) == expect
        assert rec.blind_safe(0.3, 1.0, turned) == (0.3, 1.0)  # forward: the scan's business, not the memory's
    assert rec.blind_safe(-0.3, 1.0, None) == (-0.3, 1.0)  # no pose: nothing remembered


def test_the_memory_stands_for_the_hidden_part_of_what_the_laser_saw():
    """Only an obstacle's near face is seen: behind it, along each ray, the memory keeps two more points
    (hidden_depth / 2 and hidden_depth farther), so a post whose seen face clears the footprint but whose body
    does not is still avoided once it is out of view."""
    from lics.experts.escape import StallConfig, StallRecovery

    rec = StallRecovery(StallConfig())
    ang = np.linspace(-2.35619, 2.35619, 720)
    face = np.full(720, np.inf)
    k = int(np.argmin(np.abs(ang)))
    face[k] = 1.0 - 0.055  # one return 1.0 m ahead of base_link (the laser sits 0.055 m forward)
    rec.filter(0.0, 0.0, Scan(face), 0.0, 0.0, 0.0, Pose2D(0.0, 0.0, 0.0))
    behind = rec._recalled(Pose2D(0.0, 0.0, math.pi))  # turned round: the post is now in the blind sector
    xs = np.sort(behind[np.abs(behind[:, 1]) < 0.05, 0])
    depth = rec.config.hidden_depth
    cell = rec.config.memory_cell
    assert len(xs) == 3
    assert np.allclose(xs, [-1.0 - depth, -1.0 - depth / 2, -1.0], atol=cell)  # the face and two hidden points


def test_a_guided_recovery_backs_out_of_a_pocket_along_the_way_out():
    """In a dead end that is too narrow to turn in, with the escape memory's way out behind the robot, the
    recovery backs out along it instead of rotating (blocked) or waiting."""
    from lics.experts.escape import StallConfig, StallRecovery
    from lics.safety import SafetyConfig, time_to_collision

    ang = np.linspace(-2.35619, 2.35619, 720)
    c, sn = np.cos(ang), np.sin(ang)
    mx = 0.055  # the laser's x in base_link
    with np.errstate(divide="ignore", invalid="ignore"):  # walls at y = ±0.30 beside it and x = 0.40 ahead
        side = np.where(np.abs(sn) > 1e-6, 0.30 / np.abs(sn), np.inf)
        front = np.where(c > 1e-6, (0.40 - mx) / c, np.inf)
    r = np.minimum(side, front)
    scan = Scan(r)
    pts = scan.points_base(max_range=3.0)
    fp = SafetyConfig()
    assert time_to_collision(pts, 0.0, 1.2, fp) < 0.5 and time_to_collision(pts, 0.0, -1.2, fp) < 0.5  # no turning
    pose = Pose2D(0.0, 0.0, 0.0)
    way_out = np.stack([np.linspace(0.0, -3.0, 31), np.zeros(31)], 1)  # straight back, then (not shown) on
    calls = []

    def guide():
        calls.append(1)
        return way_out

    rec = StallRecovery(StallConfig())
    out = [rec.filter(0.0, 0.0, scan, 0.0, 0.05 * k, 0.0, pose, guide=guide) for k in range(30)]
    v, w, recovering = next(o for o in out if o[2])
    assert recovering and v < 0 and abs(w) <= 0.3 + 1e-9  # backs out, (nearly) straight
    assert rec.guided_recoveries == 1 and len(calls) == 1  # asked once, when the recovery started
    # no way out given (or guided recoveries off): the unguided recovery (here: back up straight, if free)
    for r2 in (StallRecovery(StallConfig()), StallRecovery(StallConfig(guided=False))):
        out = [r2.filter(0.0, 0.0, scan, 0.0, 0.05 * k, 0.0, pose,
                         guide=(guide if not r2.config.guided else (lambda: None))) for k in range(30)]
        assert r2.guided_recoveries == 0
        assert next(o for o in out if o[2])[:2] == (-r2.config.backup_speed, 0.0)


def test_a_second_stall_in_the_same_trap_chains_primitives_along_the_way_out():
    """The policy undid the first recovery (drove back into the pocket): the next recovery there does not hand
    back after one primitive but chains them toward the way out, for up to chain_time."""
    from lics.experts.escape import StallConfig, StallRecovery

    ang = np.linspace(-2.35619, 2.35619, 720)
    c, sn = np.cos(ang), np.sin(ang)
    with np.errstate(divide="ignore", invalid="ignore"):  # the pocket of the test above
        r = np.minimum(np.where(np.abs(sn) > 1e-6, 0.30 / np.abs(sn), np.inf),
                       np.where(c > 1e-6, (0.40 - 0.055) / c, np.inf))
    scan, pose = Scan(r), Pose2D(0.0, 0.0, 0.0)
    way_out = np.stack([np.linspace(0.0, -3.0, 31), np.zeros(31)], 1)
    cfg = StallConfig()
    rec = StallRecovery(cfg)
    flags = [rec.filter(0.0, 0.0, scan, 0.0, 0.05 * k, 0.0, pose, guide=lambda: way_out)[2] for k in range(200)]
    runs, n = [], 0  # lengths of the recoveries, s (the robot is held in place here: it never gets out)
    for f in flags + [False]:
        if f:
            n += 1
        elif n:
            runs.append(0.05 * n)
            n = 0
    assert runs[0] <= cfg.recover_time + 1e-9  # the first one: one primitive, then the policy's turn
    assert cfg.recover_time + 0.1 < runs[1] <= cfg.chain_time + 1e-9  # the second one, in the same place
    assert rec.chained_recoveries >= 1
    # elsewhere (or much later) a stall is a first one again
    rec2 = StallRecovery(StallConfig(repeat_radius=0.0))
    flags = [rec2.filter(0.0, 0.0, scan, 0.0, 0.05 * k, 0.0, pose, guide=lambda: way_out)[2] for k in range(200)]
    assert rec2.chained_recoveries == 0 and sum(flags) * 0.05 <= 5 * cfg.recover_time


def test_circling_at_speed_starts_a_chained_recovery_but_one_detour_does_not():
    """A robot that keeps driving round a loop (no stall ever fires; generated world 2: the network turned away
    from the gap the way out leads through, lap after lap) gets a chained recovery at its second return; a
    robot that drives out of a dead end and back once, to try elsewhere, does not."""
    from lics.experts.escape import StallConfig, StallRecovery

    empty = Scan(np.full(720, np.inf))
    way_out = np.stack([np.linspace(0.0, 5.0, 51), np.zeros(51)], 1)
    cfg = StallConfig()
    rec = StallRecovery(cfg)
    radius, speed = 1.3, 1.0  # an 8.2 m lap in 8.2 s
    started = None
    for k in range(int(30.0 / 0.05)):
        t = 0.05 * k
        th = speed * t / radius
        pose = Pose2D(radius * math.cos(th), radius * math.sin(th), th + math.pi / 2)
        if rec.filter(speed, speed / radius, empty, speed, t, speed / radius, pose, guide=lambda: way_out)[2]:
            started = t
            break
    lap = 2 * math.pi * radius / speed
    assert started is not None and 2 * lap - 0.5 < started < 2 * lap + 1.0  # at the second return
    assert rec.loops == 1 and rec.chained_recoveries == 1

    rec = StallRecovery(cfg)
    flags = []
    for k in range(int(12.0 / 0.05)):  # 4 m out along +y, turn round in place, 4 m back, and on past the start
        t = 0.05 * k
        if t < 4.0:
            pose = Pose2D(0.0, t, math.pi / 2)
        elif t < 5.5:
            pose = Pose2D(0.0, 4.0, math.pi / 2 + (t - 4.0) * math.pi / 1.5)
        else:
            pose = Pose2D(0.0, 4.0 - (t - 5.5), -math.pi / 2)
        flags.append(rec.filter(1.0, 0.0, empty, 1.0, t, 0.0, pose, guide=lambda: way_out)[2])
    assert rec.loops == 0 and not any(flags)


def test_a_guided_recovery_gives_up_to_the_unguided_one_when_nothing_gets_nearer():
    """Walls all round, inside every primitive's sweep: nothing gets nearer the way out, so the recovery is the
    unguided one (which here can only wait)."""
    from lics.experts.escape import StallConfig, StallRecovery

    rec = StallRecovery(StallConfig())
    r = np.full(720, 0.3)
    way_out = np.stack([np.linspace(0.0, -3.0, 31), np.zeros(31)], 1)
    pose = Pose2D(0.0, 0.0, 0.0)
    # the robot turned round in here a moment ago: the wall behind it is remembered too
    rec.filter(0.0, 0.0, Scan(r), 0.0, 0.0, 0.0, Pose2D(0.0, 0.0, math.pi))
    out = [rec.filter(0.0, 0.0, Scan(r), 0.0, 0.05 * k, 0.0, pose, guide=lambda: way_out) for k in range(1, 30)]
    assert next(o for o in out if o[2])[:2] == (0.0, 0.0) and rec.guided_recoveries == 0


def test_the_escape_memory_gives_its_way_out_at_once_and_lics_can_turn_guidance_off():
    from lics.experts.escape import EscapeMemory

    mem = EscapeMemory(FsmtConfig().escape_config())
    assert mem.way_out(Pose2D(0.0, 0.0, math.pi / 2), 0.0) is None  # no map yet
    mem.guide(_wall_scan(), Pose2D(0.0, 0.0, math.pi / 2), PLAN, 0.0)
    path = mem.way_out(Pose2D(0.0, 0.0, math.pi / 2), 0.05)
    assert path is not None and path.shape[1] == 2 and mem.guiding(0.05)  # a stuck event with its path
    assert np.hypot(*(path[-1] - PLAN[-1])) < 0.5  # toward the plan's end
    policy = make_lics(2.0, 3.14, guided_recovery="false")
    assert policy.recovery.config.guided is False
    assert make_lics(2.0, 3.14).recovery.config.guided is True
    with pytest.raises(LicsPolicyError, match="guided_recovery"):
        make_lics(2.0, 3.14, guided_recovery="maybe")


def test_a_wedged_robot_moves_to_where_it_has_room_when_nothing_gets_nearer():
    """A post 1.5 cm off the robot's left side blocks every turn in place. When no primitive gets nearer the way
    out, the recovery takes the free one that ends with the most room around the footprint (here: ahead or back, off
    the post) rather than waiting for ever; when there is no room to gain, nothing."""
    from lics.experts.escape import StallConfig, StallRecovery
    from lics.safety import SafetyConfig, time_to_collision

    fp = SafetyConfig()
    post = np.stack([np.linspace(-0.03, 0.03, 7), np.full(7, fp.half_width + 0.015)], 1)  # base_link
    assert time_to_collision(post, 0.0, 1.2, fp) < 0.4 and time_to_collision(post, 0.0, -1.2, fp) < 0.4
    rec = StallRecovery(StallConfig())
    v, w, t = rec._unwedge(post, np.zeros((0, 2)), 1.2)
    assert v != 0.0 and t >= rec.config.guided_min_time  # drives (ahead or back), not a turn in place ...
    assert time_to_collision(post, v, w, fp) >= t  # ... and the whole primitive is free
    walls = np.concatenate([np.stack([np.linspace(-3, 3, 300), np.full(300, s * (fp.half_width + 0.015))], 1)
                            for s in (1.0, -1.0)])  # a corridor just wider than the robot: no room to gain
    assert rec._unwedge(walls, np.zeros((0, 2)), 1.2) is None
