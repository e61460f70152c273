"""The BARN trial protocol on the simulator: one navigation trial, its result line and the aggregate metrics.

What the BARN harness (``run.py``) does, reproduced here:

- spawn at (-2.25, 3.0, yaw 1.57) in the world frame, goal (-2.25, 13.0), i.e. (0, 10) in ``odom``;
- the clock starts once the robot has moved 0.1 m from the spawn;
- success: within 1 m of the goal; any footprint contact ends the trial as a collision; timeout after 100 s of
  (simulated) time counted from the clock start (from t = 0 if the robot never moves);
- score (``nav_metric``) = success · T* / clip(T, 2T*, 8T*), T* = reference path length / 2 m/s;
- one ``out.txt`` line per trial: ``world_idx success collided timeout time nav_metric``.

DynaBARN worlds (indices 300-359, :class:`lics.world.dynabarn.DynaBarnWorld`: moving cylinders) run the
harness's protocol for them: spawn (11, 0, yaw 3.14), goal (-9, 0) (i.e. (-20, 0) in ``odom``) within 1 m, the
same 100 s timeout from the moment the robot has moved 0.1 m, a collision (with a wall or a moving obstacle,
whoever moved) ends the trial. The obstacles start at an animation time drawn from the trial's seed
(:func:`lics.sim.simulator.animation_phase`) unless ``SimConfig.dynabarn_phase`` fixes it. The score has two
versions: ``harness_nav_metric``, run.py's own (0.125 for every success: its T* is negative), which the
``out.txt`` line carries as the harness writes it; and ``nav_metric``, the intended one (T* = 20 m / 2 m/s =
10 s), which the tables show. The global planner sees the static world only (a scan without the moving
obstacles: the walls a map would hold), unless ``TrialConfig.planner_sees_moving``.

Each control step (``control_rate`` Hz): scan + odometry → ``planner.update`` → ``policy.act`` (the label) →
Gaussian execution noise (``exec_noise``, clipped to the speed limits) → ``safety.filter`` (the last gate before
the motors, as the safety nodelet) → simulator. A policy or safety filter that raises is logged and its command
replaced by STOP for that step: the control loop never dies.
"""

from __future__ import annotations

import dataclasses
import logging
import math
from dataclasses import dataclass, field
from typing import Any, Callable, Dict, Iterable, List, Optional

import numpy as np

from lics.planning.base import GlobalPlanner, StraightPlanner
from lics.planning.reference import ReferencePlanner
from lics.policies import Policy
from lics.sim import SimConfig, Simulator
from lics.sim.simulator import animation_phase
from lics.types import STOP, Action, Observation, Path, Pose2D, Scan
from lics.world import BARN_GOAL_WORLD, BARN_START_WORLD, World
from lics.world import dynabarn as _dynabarn

try:
    from typing import Protocol
except ImportError:  # pragma: no cover
    Protocol = object  # type: ignore[assignment,misc]

__all__ = [
    "BarnError",
    "GOAL_RADIUS",
    "START_DISTANCE",
    "SafetyFilter",
    "StepRecord",
    "TrialConfig",
    "TrialResult",
    "aggregate",
    "goal_odom",
    "is_dynabarn",
    "run_trial",
    "score",
]

log = logging.getLogger(__name__)

GOAL_RADIUS = 1.0  # m, success distance to the goal
START_DISTANCE = 0.1  # m of motion that starts the clock


class BarnError(ValueError):
    """Invalid trial configuration or results that cannot be aggregated."""


class SafetyFilter(Protocol):
    """Anything with ``filter(scan, cmd) -> Action`` (``lics.safety.SafetyCheck``)."""

    def filter(self, scan: Scan, cmd: Action) -> Action: ...


@dataclass(frozen=True)
class TrialConfig:
    """One trial's settings.

    Attributes:
        max_v, max_w: the policy's speed limits (m/s, rad/s); executed commands are clipped to them.
        control_rate: control (and scan) rate, Hz.
        timeout: s of simulated time from the clock start.
        lookahead: local-goal distance L for the policies, m (informational; policies hold their own).
        seed: seeds the scan noise, odometry drift and execution noise.
        exec_noise: σ of the Gaussian noise added to the executed v (m/s) and ω (rad/s).
        scan_noise: σ of the LiDAR range noise, m.
        sim: simulator parameters; ``scan_noise`` above overrides ``sim.scan_noise``.
        planner_sees_moving: in a world with moving obstacles, give the global planner the full scan (True) instead
            of the scan of the static world alone (False, the default: it plans on the walls).
    """

    max_v: float = 0.5
    max_w: float = 3.14
    control_rate: float = 20.0
    timeout: float = 100.0
    lookahead: float = 2.0
    seed: int = 0
    exec_noise: float = 0.0
    scan_noise: float = 0.001
    sim: SimConfig = field(default_factory=SimConfig)
    planner_sees_moving: bool = False

    def check(self) -> None:
        """Raises :class:`BarnError` naming the first invalid value."""
        for name in ("max_v", "max_w", "control_rate", "timeout", "lookahead"):
            val = getattr(self, name)
            if not (isinstance(val, (int, float)) and math.isfinite(val) and val > 0):
                raise BarnError("TrialConfig.%s=%r must be a positive finite number" % (name, val))
        for name in ("exec_noise", "scan_noise"):
            val = getattr(self, name)
            if not (math.isfinite(val) and val >= 0):
                raise BarnError("TrialConfig.%s=%r must be >= 0" % (name, val))
        if self.max_v > self.sim.max_v or self.max_w > self.sim.max_w:
            raise BarnError(
                "TrialConfig max_v=%g / max_w=%g exceed the robot's limits %g m/s / %g rad/s"
                % (self.max_v, self.max_w, self.sim.max_v, self.sim.max_w)
            )
        self.sim.check()


@dataclass(frozen=True)
class StepRecord:
    """What one control step saw and did (odom frame).

    Attributes:
        t: simulated time, s.
        scan: the LiDAR sweep the policy saw.
        pose: base_link in odom.
        velocity: measured ``(v, w)``.
        plan: the global plan the policy saw.
        command: the policy's output (the imitation label).
        executed: what went to the motors (after execution noise and the safety filter).
        guide: the plan the policy followed instead of ``plan`` this step (its escape memory's path), or None.
    """

    t: float
    scan: Scan
    pose: Pose2D
    velocity: Action
    plan: Path
    command: Action
    executed: Action
    guide: Optional[Path] = None


@dataclass(frozen=True, eq=False)
class TrialResult:
    """The outcome of one trial.

    Attributes:
        world_idx: BARN world index (-1 for an unnumbered world).
        success, collided, timeout: the outcome flags (exactly one is True).
        time: T, s from the clock start to the end of the trial.
        nav_metric: the score, :func:`score`.
        optimal_time: T*, s (nan when the world has no reference path).
        trajectory: ``(n, 3)`` base_link ``x, y, yaw`` in the world frame, one row per control step + the end.
        collision_point: ``(2,)`` world-frame contact point, or None.
        steps: number of control steps.
        velocities: ``(n, 2)`` the true ``(v, w)`` at each trajectory row.
        world_name: the world's name.
        harness_nav_metric: the score as the harness's ``run.py`` computes it (for a DynaBARN world 0.125 for
            every success, its T* being negative; elsewhere equal to ``nav_metric``).
        dynabarn: the trial ran the DynaBARN protocol (moving obstacles).
        phase: the moving obstacles' animation time at the trial's start, s (0 without moving obstacles).
        collision_kind: ``"robot"`` (the robot moved into the obstacle) or ``"obstacle"`` (hit while standing,
            turning away or backing off), None without a collision (:attr:`lics.sim.Simulator.collision_kind`).
        collision_info: the simulator's :attr:`~lics.sim.Simulator.collision_info` (approach speeds, obstacle),
            or None.
        control_dt: s between two trajectory rows.
    """

    world_idx: int
    success: bool
    collided: bool
    timeout: bool
    time: float
    nav_metric: float
    optimal_time: float
    trajectory: np.ndarray
    collision_point: Optional[np.ndarray]
    steps: int
    velocities: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    world_name: str = ""
    harness_nav_metric: float = float("nan")
    dynabarn: bool = False
    phase: float = 0.0
    collision_kind: Optional[str] = None
    collision_info: Optional[Dict[str, Any]] = None
    control_dt: float = 0.05

    @property
    def outcome(self) -> str:
        return "success" if self.success else "collision" if self.collided else "timeout" if self.timeout else "stop"

    def out_line(self) -> str:
        """The harness's ``out.txt`` line: ``world_idx success collided timeout time nav_metric``.

        The last column is the score the harness writes: for a DynaBARN trial run.py's own
        (:attr:`harness_nav_metric`, 0.125 for every success), elsewhere :attr:`nav_metric`.
        """
        return "%d %d %d %d %.4f %.4f" % (
            self.world_idx,
            int(self.success),
            int(self.collided),
            int(self.timeout),
            self.time,
            self.harness_nav_metric if self.dynabarn else self.nav_metric,
        )


def score(success: bool, time: float, optimal_time: float) -> float:
    """BARN's ``nav_metric`` = 1[success] · T* / clip(T, 2T*, 8T*) ∈ [0, 0.5]."""
    if not success:
        return 0.0
    if not (optimal_time > 0 and math.isfinite(optimal_time)):
        return float("nan")
    return float(optimal_time / np.clip(time, 2.0 * optimal_time, 8.0 * optimal_time))


def goal_odom(world: Optional[World] = None) -> np.ndarray:
    """The goal in odom, ``(2,)``: (0, 10) in BARN, (-20, 0) in a DynaBARN ``world``."""
    if world is not None and is_dynabarn(world):
        sx, sy, _ = _dynabarn.START_WORLD
        gx, gy = _dynabarn.GOAL_WORLD
        return np.array([gx - sx, gy - sy])
    return np.array([BARN_GOAL_WORLD[0] - BARN_START_WORLD[0], BARN_GOAL_WORLD[1] - BARN_START_WORLD[1]])


def is_dynabarn(world: World) -> bool:
    """Whether ``world`` runs the DynaBARN protocol: a :class:`lics.world.dynabarn.DynaBarnWorld`, or a world
    with moving obstacles and a DynaBARN index (300-359)."""
    if isinstance(world, _dynabarn.DynaBarnWorld):
        return True
    return bool(world.moving) and world.index is not None and int(world.index) in _dynabarn.DYNABARN_INDICES


def _safe_action(a: object, where: str) -> Action:
    if isinstance(a, Action) and math.isfinite(a.v) and math.isfinite(a.w):
        return a
    log.warning("%s returned %r, not a finite Action: STOP for this step", where, a)
    return STOP


def _guide(policy: Any) -> Optional[Path]:
    pts = getattr(policy, "guide_plan", None)
    return None if pts is None else Path(np.asarray(pts, dtype=np.float64).reshape(-1, 2))


def run_trial(
    world: World,
    policy: Policy,
    planner: GlobalPlanner,
    config: Optional[TrialConfig] = None,
    safety: Optional[SafetyFilter] = None,
    on_step: Optional[Callable[[StepRecord], None]] = None,
    driver: Optional[Policy] = None,
) -> TrialResult:
    """Runs one BARN trial of ``policy`` in ``world`` and returns its result.

    Args:
        world: the world (with a reference path for T*).
        policy: a :class:`lics.policies.Policy` (``reset()``, ``act(obs)``).
        planner: a :class:`lics.planning.base.GlobalPlanner` (``reset(start, goal)``, ``update(scan, pose, t)``),
            updated every control step.
        config: trial settings.
        safety: optional filter applied to every command before it is executed.
        on_step: called with a :class:`StepRecord` every control step (recorders, viewers).
        driver: when given, this policy drives (its action + execution noise is executed) while ``policy`` only
            labels every step (``StepRecord.command``): DAgger-style data collection, where the expert labels the
            states the learner visits. The result is then the driver's.
    """
    cfg = config or TrialConfig()
    cfg.check()
    seeds = np.random.SeedSequence(int(cfg.seed)).spawn(2)
    sim_cfg = (
        cfg.sim if cfg.sim.scan_noise == cfg.scan_noise else dataclasses.replace(cfg.sim, scan_noise=cfg.scan_noise)
    )
    sim = Simulator(world, sim_cfg, seed=int(seeds[0].generate_state(1)[0]))
    exec_rng = np.random.default_rng(seeds[1])
    dyna = is_dynabarn(world)
    if dyna:
        start = Pose2D(*_dynabarn.START_WORLD)
        goal_w = np.array(_dynabarn.GOAL_WORLD, dtype=np.float64)
        goal_radius = float(_dynabarn.GOAL_RADIUS)
    else:
        start = Pose2D(*BARN_START_WORLD)
        goal_w = np.array(BARN_GOAL_WORLD, dtype=np.float64)
        goal_radius = GOAL_RADIUS
    moving = bool(world.moving)
    if moving:
        longest = max(o.loop_s for o in world.moving)
        sim.reset(start, phase=animation_phase(int(cfg.seed), longest))  # SimConfig.dynabarn_phase wins
    else:
        sim.reset(start)
    goal = goal_odom(world)
    # the reference and straight plans never read the scan: no second cast for them
    plan_static = (moving and not cfg.planner_sees_moving
                   and not isinstance(planner, (StraightPlanner, ReferencePlanner)))
    pose0, _ = sim.odometry()
    policy.reset()
    if driver is not None:
        driver.reset()
    planner.reset(pose0, goal)
    dt = 1.0 / cfg.control_rate
    try:
        if dyna:
            t_star = float(_dynabarn.OPTIMAL_TIME)
        else:
            t_star = world.optimal_time() if world.path_cells is not None else float("nan")
    except ValueError:
        t_star = float("nan")

    traj: List[tuple] = []
    vels: List[tuple] = []
    start_time: Optional[float] = None
    steps = 0
    success = False
    plan: Optional[Path] = None
    while True:
        pw = sim.pose_world
        vw = sim.velocity
        traj.append((pw.x, pw.y, pw.yaw))
        vels.append((vw.v, vw.w))
        if sim.collided:
            break
        if math.hypot(pw.x - goal_w[0], pw.y - goal_w[1]) < goal_radius:
            success = True
            break
        if sim.time - (start_time if start_time is not None else 0.0) >= cfg.timeout - 1e-9:
            break
        t = sim.time
        scan = sim.scan()
        pose, vel = sim.odometry()
        try:
            plan = planner.update(sim.static_scan() if plan_static else scan, pose, t)
        except Exception:  # a planner failure must not kill the loop: keep the last plan
            log.exception("planner %s failed at t=%.2f; keeping the previous plan", getattr(planner, "name", "?"), t)
        obs = Observation(scan=scan, pose=pose, velocity=vel, plan=plan, goal=goal, stamp=t)
        try:
            cmd = _safe_action(policy.act(obs), "policy %s" % getattr(policy, "name", "?"))
        except Exception:
            log.exception("policy %s raised at t=%.2f: STOP for this step", getattr(policy, "name", "?"), t)
            cmd = STOP
        drive = cmd
        if driver is not None:
            try:
                drive = _safe_action(driver.act(obs), "driver %s" % getattr(driver, "name", "?"))
            except Exception:
                log.exception("driver %s raised at t=%.2f: STOP for this step", getattr(driver, "name", "?"), t)
                drive = STOP
        v, w = drive.v, drive.w
        if cfg.exec_noise > 0:
            nv, nw = exec_rng.normal(0.0, cfg.exec_noise, 2)
            v, w = v + nv, w + nw
        executed = Action(min(max(v, -cfg.max_v), cfg.max_v), min(max(w, -cfg.max_w), cfg.max_w))
        if safety is not None:
            try:
                executed = _safe_action(safety.filter(scan, executed), "safety filter")
            except Exception:
                log.exception("safety filter raised at t=%.2f: STOP for this step", t)
                executed = STOP
        if on_step is not None:
            on_step(
                StepRecord(
                    t=t,
                    scan=scan,
                    pose=pose,
                    velocity=vel,
                    plan=plan if plan is not None else Path(np.zeros((0, 2))),
                    command=cmd,
                    executed=executed,
                    guide=_guide(policy),
                )
            )
        sim.step(executed, dt)
        steps += 1
        if start_time is None:
            pn = sim.pose_world
            if math.hypot(pn.x - start.x, pn.y - start.y) >= START_DISTANCE:
                start_time = sim.time

    end = sim.time
    elapsed = end - (start_time if start_time is not None else 0.0)
    timeout = (not success) and (not sim.collided)
    nav = score(success, elapsed, t_star)  # a DynaBARN world's t_star is the intended one
    harness_nav = _dynabarn.harness_nav_metric(success, elapsed) if dyna else nav
    return TrialResult(
        world_idx=int(world.index) if world.index is not None else -1,
        success=success,
        collided=bool(sim.collided),
        timeout=timeout,
        time=float(elapsed),
        nav_metric=nav,
        optimal_time=float(t_star),
        trajectory=np.array(traj, dtype=np.float64).reshape(-1, 3),
        collision_point=None if sim.collision_point is None else np.asarray(sim.collision_point, dtype=np.float64),
        steps=steps,
        velocities=np.array(vels, dtype=np.float64).reshape(-1, 2),
        world_name=world.name,
        harness_nav_metric=harness_nav,
        dynabarn=dyna,
        phase=float(sim.phase),
        collision_kind=sim.collision_kind,
        collision_info=None if sim.collision_info is None else dict(sim.collision_info),
        control_dt=dt,
    )


def aggregate(results: Iterable[TrialResult]) -> Dict[str, float]:
    """BARN metrics averaged per world first, then over worlds.

    Returns:
        ``success``, ``collision``, ``timeout`` (rates), ``avg_time`` (mean T over successful trials; worlds
        without a success do not count; nan when none), ``avg_score``, ``n_trials``, ``n_worlds``.
    """
    by_world: Dict[int, List[TrialResult]] = {}
    for r in results:
        by_world.setdefault(r.world_idx, []).append(r)
    if not by_world:
        raise BarnError("no trial results to aggregate")
    succ, coll, tout, sc, times = [], [], [], [], []
    for rs in by_world.values():
        succ.append(np.mean([r.success for r in rs]))
        coll.append(np.mean([r.collided for r in rs]))
        tout.append(np.mean([r.timeout for r in rs]))
        sc.append(np.mean([r.nav_metric if r.success else 0.0 for r in rs]))
        ts = [r.time for r in rs if r.success]
        if ts:
            times.append(np.mean(ts))
    return {
        "success": float(np.mean(succ)),
        "collision": float(np.mean(coll)),
        "timeout": float(np.mean(tout)),
        "avg_time": float(np.mean(times)) if times else float("nan"),
        "avg_score": float(np.mean(sc)),
        "n_trials": int(sum(len(v) for v in by_world.values())),
        "n_worlds": int(len(by_world)),
    }
