"""The benchmark harness: policies × planners × max speeds × worlds × trials, in the package's simulator.

:func:`run_bench` expands a :class:`BenchConfig` into one :class:`TrialTask` per trial, runs them on an
:mod:`executor <lics.executor>` (serial or local processes; a cluster engine can be plugged in), and
aggregates with :func:`lics.barn.aggregate` (per-world average first, then over worlds). :func:`write_outputs`
writes the run folder:

- ``results.json``: the command, the configuration, every trial (with its seed, so any one can be re-run)
  and the aggregates per policy × planner × speed (success, collision, timeout, avg_time of successes,
  avg_score);
- ``out.txt``: the harness's result lines (``world_idx success collided timeout time nav_metric``), one
  ``# policy=… planner=… max_v=…`` header per group;
- ``summary.md``: the paper's tables (rows = policies, columns = max speeds; success % / avg time / avg score);
- ``success.png``, ``time.png``, ``score.png``: each metric against max speed, one line per policy (and
  planner).

Resume: with ``journal`` (the CLI's ``OUT/trials.jsonl``) every finished trial is appended to that file the
moment it arrives (one JSON line, flushed and fsynced), keyed by a hash of its whole :class:`TrialTask`, of the
files its options name (size, mtime) and of the package's sources (:func:`code_fingerprint`). A run
started again with the same arguments reads the journal first and runs only the tasks it lacks: an interrupted
run (Ctrl-C, a dead node, a killed driver) loses at most the trials in flight, and a trial is never counted twice
(the first line of a key wins; a torn last line is ignored). A changed argument changes the keys it touches, so
those trials run again; changed code or a retrained model file runs them all again.

Determinism: trial ``k`` on world ``w`` gets the seed ``trial_seed(seed, w, k)`` (the same for every policy,
planner and speed: paired comparisons), so results are identical for a given seed whatever the worker count.

DynaBARN worlds (``--split dynabarn``, indices 300-359, a folder with a ``keyframes.json``) run the harness's
protocol for them (:mod:`lics.barn`); the trial's seed also decides where the moving obstacles are at its start
(the same for every policy and speed: paired again), unless ``BenchConfig.phase`` fixes that animation time.
Their records add ``protocol: "dynabarn"``, ``harness_nav_metric`` (run.py's score, 0.125 for every success;
the ``out_line`` carries it, as the harness writes it), ``phase``, ``collision_kind`` (``robot``: the robot moved
into the obstacle, ``obstacle``: it was hit while standing, turning away or backing off) and ``collision``
(approach speeds); their ``nav_metric`` and the aggregates' ``avg_score`` are the intended score
(T* = 10 s). Without a world folder the split's DynaBARN worlds are generated
(:func:`lics.world.generate_dynabarn_world`).
"""

from __future__ import annotations

import functools
import hashlib
import json
import logging
import math
import os
import time
from dataclasses import asdict, dataclass, field
from typing import Any, Callable, Dict, List, Optional, Sequence, Tuple

import numpy as np

from lics.executor import SerialExecutor
from lics.fileutil import atomic_write_text

__all__ = [
    "BenchConfig",
    "BenchError",
    "BenchResult",
    "TrialTask",
    "aggregate_trials",
    "code_fingerprint",
    "expand_tasks",
    "prepare_worlds",
    "read_journal",
    "render_summary",
    "run_bench",
    "run_task",
    "task_key",
    "trial_seed",
    "write_outputs",
]

LOG = logging.getLogger(__name__)

DEFAULT_SPEEDS = (1.2, 1.4, 1.6, 1.8, 2.0)
FAST_WORLDS = 4


class BenchError(ValueError):
    """Invalid benchmark configuration (unknown policy, empty split, bad speeds, ...)."""


@dataclass(frozen=True)
class BenchConfig:
    """What to run.

    Attributes:
        worlds: BARN world folder; None = generate the split's worlds into ``generated_dir``.
        split: world split (``test50``, ``train``, ``all``, ``0-9``, ``3,5,7``).
        policies: policy names (:func:`lics.policies.make_policy`).
        planners: global planner names (``reference``, ``straight``, ``astar``; the old ``static`` is ``straight``).
        speeds: max forward speeds, m/s.
        trials: trials per world and setting.
        seed: base seed of the trial seeds.
        max_w: max turn rate, rad/s.
        exec_noise: σ of the Gaussian noise on the executed command.
        trial_timeout: s of simulated time per trial.
        safety: filter every command through ``lics.safety.SafetyCheck``.
        policy_options: per policy name, options passed to its factory (``{"lics": {"model": "m.pt"}}``).
        planner_options: options passed to every planner factory.
        max_worlds: use only the first N worlds of the split (``--fast``).
        world_seed: generated world N is ``generate_world(world_seed + N)`` (as ``lics worlds generate``).
        generated_dir: where generated worlds are written when ``worlds`` is None.
        store_trajectories: keep each trial's trajectory (every 5th row, mm) in ``results.json``.
        dynamics: the robot's dynamics (:class:`lics.sim.dynamics.Dynamics`; default the ``gazebo`` profile).
        phase: the moving obstacles' animation time at every trial's start, s (DynaBARN); None (default) draws it
            from each trial's seed.
    """

    worlds: Optional[str] = None
    split: str = "test50"
    policies: Tuple[str, ...] = ("fsmt",)
    planners: Tuple[str, ...] = ("reference",)
    speeds: Tuple[float, ...] = DEFAULT_SPEEDS
    trials: int = 3
    seed: int = 0
    max_w: float = 3.14
    exec_noise: float = 0.0
    trial_timeout: float = 100.0
    safety: bool = False
    policy_options: Dict[str, Dict[str, Any]] = field(default_factory=dict)
    planner_options: Dict[str, Any] = field(default_factory=dict)
    max_worlds: Optional[int] = None
    world_seed: int = 0
    generated_dir: Optional[str] = None
    store_trajectories: bool = False
    dynamics: Any = None
    phase: Optional[float] = None

    def __post_init__(self) -> None:
        from lics.sim.dynamics import resolve_dynamics

        object.__setattr__(self, "dynamics", resolve_dynamics(self.dynamics))

    def check(self) -> BenchConfig:
        """Raises :class:`BenchError` on inconsistent values; returns ``self``."""
        if not self.policies:
            raise BenchError("no policy given")
        if not self.planners:
            raise BenchError("no planner given")
        if not self.speeds or any(not (s > 0 and math.isfinite(s)) for s in self.speeds):
            raise BenchError("speeds=%r must be positive m/s values" % (self.speeds,))
        if self.trials < 1:
            raise BenchError("trials=%r must be ≥ 1" % (self.trials,))
        if self.max_worlds is not None and self.max_worlds < 1:
            raise BenchError("max_worlds=%r must be ≥ 1" % (self.max_worlds,))
        if not (self.max_w > 0 and math.isfinite(self.max_w)):
            raise BenchError("max_w=%r must be a positive turn rate" % (self.max_w,))
        if not (self.exec_noise >= 0 and self.trial_timeout > 0):
            raise BenchError("exec_noise must be ≥ 0 and trial_timeout > 0")
        if self.phase is not None and not (math.isfinite(self.phase) and self.phase >= 0):
            raise BenchError("phase=%r must be an animation time >= 0 s" % (self.phase,))
        if self.worlds is None and self.generated_dir is None:
            raise BenchError("without a world folder, generated_dir must say where to generate worlds")
        unknown = set(self.policy_options) - set(self.policies)
        if unknown:
            raise BenchError("options given for policies not run: %s" % ", ".join(sorted(unknown)))
        return self


@dataclass(frozen=True)
class TrialTask:
    """One trial, everything a worker needs (picklable)."""

    world_dir: str
    world_idx: int
    policy: str
    options: Dict[str, Any]
    planner: str
    planner_options: Dict[str, Any]
    max_v: float
    max_w: float
    trial: int
    seed: int
    exec_noise: float
    trial_timeout: float
    safety: bool
    store_trajectory: bool = False
    dynamics: Dict[str, Any] = field(default_factory=dict)
    phase: Optional[float] = None  # a fixed DynaBARN animation time at the start, s; None: from the seed

    @property
    def group(self) -> Tuple[str, str, float, bool]:
        return (self.policy, self.planner, self.max_v, self.safety)


@dataclass
class BenchResult:
    """Every trial record (sorted) and the aggregates per policy × planner × speed × safety."""

    config: BenchConfig
    trials: List[Dict[str, Any]]
    aggregates: List[Dict[str, Any]]
    worlds: str
    indices: List[int]
    wall_time: float
    resumed: int = 0


def trial_seed(seed: int, world_idx: int, trial: int) -> int:
    """The simulator seed of trial ``trial`` on world ``world_idx`` (independent of order and workers)."""
    ss = np.random.SeedSequence([int(seed) & 0xFFFFFFFF, int(world_idx) & 0xFFFFFFFF, int(trial) & 0xFFFFFFFF])
    return int(ss.generate_state(1)[0] & 0x7FFFFFFF)


def code_fingerprint() -> str:
    """A hash of the package's Python sources (committed or not): a trial of other code is another trial."""
    root = os.path.dirname(os.path.abspath(__file__))
    h = hashlib.sha1()
    for folder, dirs, files in os.walk(root):
        dirs[:] = sorted(d for d in dirs if d != "__pycache__")
        for name in sorted(files):
            if name.endswith(".py"):
                path = os.path.join(folder, name)
                h.update(os.path.relpath(path, root).encode("utf-8"))
                with open(path, "rb") as f:
                    h.update(f.read())
    return h.hexdigest()[:16]


def _file_stamps(task: TrialTask) -> Dict[str, List[int]]:
    """Size and mtime of every option value that names a file (a model): a retrained model reruns its trials."""
    out: Dict[str, List[int]] = {}
    for value in list(task.options.values()) + list(task.planner_options.values()):
        if isinstance(value, str) and os.path.isfile(value):
            st = os.stat(value)
            out[os.path.abspath(value)] = [int(st.st_size), int(st.st_mtime_ns)]
    return out


def task_key(task: TrialTask, code: str = "") -> str:
    """A hash of everything that decides a trial's result: the task (the world folder as an absolute path),
    the files its options name, and ``code`` (:func:`code_fingerprint`)."""
    d = asdict(task)
    if d.get("phase") is None:  # the default: keys of trials run before the option existed stay valid
        d.pop("phase", None)
    d["world_dir"] = os.path.abspath(task.world_dir)
    d["_files"] = _file_stamps(task)
    d["_code"] = code
    return hashlib.sha1(json.dumps(d, sort_keys=True, default=str).encode("utf-8")).hexdigest()[:20]


# ------------------------------------------------------------------------------------------------ journal
def read_journal(path: str) -> Dict[str, Dict[str, Any]]:
    """``{task key: trial record}`` from a ``trials.jsonl`` (empty when the file does not exist).

    A line that does not parse (the torn last line of a killed run) is skipped with a warning; of two lines
    with the same key the first is kept.
    """
    out: Dict[str, Dict[str, Any]] = {}
    if not os.path.exists(path):
        return out
    bad = 0
    with open(path, encoding="utf-8") as f:
        for line in f:
            line = line.strip()
            if not line:
                continue
            try:
                rec = json.loads(line)
                key = rec.pop("task_key")
            except (ValueError, KeyError, AttributeError, TypeError):
                bad += 1
                continue
            out.setdefault(str(key), rec)
    if bad:
        LOG.warning("%s: %d damaged line(s) ignored (a write cut short); those trials run again", path, bad)
    return out


class _Journal:
    """Appends trial records to ``trials.jsonl``, one flushed and fsynced line each."""

    def __init__(self, path: str) -> None:
        folder = os.path.dirname(os.path.abspath(path))
        os.makedirs(folder, exist_ok=True)
        self._f = open(path, "a+b")
        self._f.seek(0, os.SEEK_END)
        if self._f.tell() > 0:  # a torn last line must not swallow the next record
            self._f.seek(-1, os.SEEK_END)
            if self._f.read(1) != b"\n":
                self._f.write(b"\n")

    def append(self, key: str, rec: Dict[str, Any]) -> None:
        line = json.dumps(dict(rec, task_key=key), allow_nan=False) + "\n"
        self._f.write(line.encode("utf-8"))
        self._f.flush()
        os.fsync(self._f.fileno())

    def close(self) -> None:
        self._f.close()


# ------------------------------------------------------------------------------------------------ worlds
def prepare_worlds(config: BenchConfig) -> Tuple[str, List[int]]:
    """The world folder and the indices to run; generates the worlds when no folder is given."""
    from lics.world import WorldError, generate_world, split_indices, write_world

    try:
        if config.worlds is not None:
            if not os.path.isdir(config.worlds):
                raise BenchError("world folder %s does not exist" % config.worlds)
            indices = split_indices(config.split, config.worlds)
        else:
            indices = split_indices(config.split)
    except WorldError as exc:
        raise BenchError(str(exc)) from None
    if config.max_worlds is not None:
        indices = indices[: config.max_worlds]
    if not indices:
        where = " in " + config.worlds if config.worlds else ""
        raise BenchError("split %r selects no worlds%s" % (config.split, where))
    if config.worlds is not None:
        return config.worlds, indices
    folder = str(config.generated_dir)
    from lics.world.dynabarn import DYNABARN_FIRST_INDEX, generate_dynabarn_world, write_dynabarn_folder

    dyna = [i for i in indices if i >= DYNABARN_FIRST_INDEX]
    if dyna and len(dyna) != len(indices):
        raise BenchError("split %r mixes BARN and DynaBARN indices; generate them into separate runs" % config.split)
    if dyna:
        write_dynabarn_folder(folder, [generate_dynabarn_world(config.world_seed, index=i) for i in dyna])
        _load_world.cache_clear()
    for i in indices if not dyna else []:
        w = generate_world(config.world_seed + i, index=i)
        write_world(w, folder, i)
    LOG.info("generated %d worlds into %s", len(indices), folder)
    return folder, indices


@functools.lru_cache(maxsize=64)
def _load_world(folder: str, index: int) -> Any:
    from lics.world import load_world

    return load_world(folder, index)


# ------------------------------------------------------------------------------------------------ trials
def expand_tasks(config: BenchConfig, folder: str, indices: Sequence[int]) -> List[TrialTask]:
    """One task per (policy, planner, speed, world, trial), in a fixed order."""
    tasks = []
    for policy in config.policies:
        opts = dict(config.policy_options.get(policy, {}))
        for planner in config.planners:
            for speed in config.speeds:
                for idx in indices:
                    for k in range(config.trials):
                        tasks.append(
                            TrialTask(
                                world_dir=folder,
                                world_idx=int(idx),
                                policy=policy,
                                options=opts,
                                planner=planner,
                                planner_options=dict(config.planner_options),
                                max_v=float(speed),
                                max_w=float(config.max_w),
                                trial=k,
                                seed=trial_seed(config.seed, idx, k),
                                exec_noise=float(config.exec_noise),
                                trial_timeout=float(config.trial_timeout),
                                safety=bool(config.safety),
                                store_trajectory=bool(config.store_trajectories),
                                dynamics=config.dynamics.to_dict(),
                                phase=None if config.phase is None else float(config.phase),
                            )
                        )
    return tasks


def _finite_or_none(x: float) -> Optional[float]:
    return float(x) if x is not None and math.isfinite(x) else None


def run_task(task: TrialTask) -> Dict[str, Any]:
    """Runs one trial and returns its record (the per-trial dict of ``results.json``)."""
    from lics.barn import TrialConfig, run_trial
    from lics.planning.base import make_planner
    from lics.policies import make_policy
    from lics.sim import SimConfig
    from lics.sim.dynamics import resolve_dynamics

    world = _load_world(task.world_dir, task.world_idx)
    policy = make_policy(task.policy, max_v=task.max_v, max_w=task.max_w, **task.options)
    planner = make_planner(task.planner, world=world, **task.planner_options)
    safety = None
    if task.safety:
        from lics.safety import SafetyCheck  # imported only when a benchmark asks for the filter

        safety = SafetyCheck()
    dynamics = resolve_dynamics(task.dynamics or "ideal")
    cfg = TrialConfig(
        max_v=task.max_v, max_w=task.max_w, seed=task.seed, exec_noise=task.exec_noise, timeout=task.trial_timeout,
        sim=SimConfig(dynamics=dynamics, dynabarn_phase=task.phase),
    )
    t0 = time.perf_counter()
    r = run_trial(world, policy, planner, cfg, safety=safety)
    rec: Dict[str, Any] = {
        "policy": task.policy,
        "planner": task.planner,
        "max_v": task.max_v,
        "max_w": task.max_w,
        "safety": task.safety,
        "world_idx": int(r.world_idx if r.world_idx >= 0 else task.world_idx),
        "world_name": r.world_name,
        "trial": task.trial,
        "seed": task.seed,
        "success": bool(r.success),
        "collided": bool(r.collided),
        "timeout": bool(r.timeout),
        "outcome": r.outcome,
        "time": float(r.time),
        "nav_metric": _finite_or_none(r.nav_metric),
        "optimal_time": _finite_or_none(r.optimal_time),
        "steps": int(r.steps),
        "exec_noise": task.exec_noise,
        "trial_timeout": task.trial_timeout,
        "options": dict(task.options),
        "planner_options": dict(task.planner_options),
        "dynamics": dynamics.to_dict(),
        "out_line": r.out_line(),
        "wall_s": round(time.perf_counter() - t0, 3),
    }
    if r.collision_point is not None:
        rec["collision_point"] = [round(float(v), 4) for v in r.collision_point]
    if r.dynabarn:
        rec["protocol"] = "dynabarn"
        rec["harness_nav_metric"] = _finite_or_none(r.harness_nav_metric)
        rec["phase"] = float(r.phase)
        rec["collision_kind"] = r.collision_kind
        if r.collision_info is not None:
            rec["collision"] = {k: (round(float(v), 4) if isinstance(v, float) and math.isfinite(v) else v)
                                for k, v in r.collision_info.items()}
    if task.store_trajectory:
        rec["trajectory"] = np.round(r.trajectory[::5], 3).tolist()
    return rec


def _check_factories(config: BenchConfig) -> None:
    """Builds every policy and planner once here, so a bad name or option fails before any worker starts."""
    from lics.planning.base import make_planner
    from lics.policies import make_policy

    for policy in config.policies:
        try:
            make_policy(policy, max_v=max(config.speeds), max_w=config.max_w, **config.policy_options.get(policy, {}))
        except Exception as exc:  # noqa: BLE001 - any factory error is a configuration error here
            raise BenchError("policy %r: %s" % (policy, exc)) from exc
    for planner in config.planners:
        try:
            make_planner(planner, **config.planner_options)
        except Exception as exc:  # noqa: BLE001
            raise BenchError("planner %r: %s" % (planner, exc)) from exc
    if config.safety:
        try:
            from lics.safety import SafetyCheck

            SafetyCheck()
        except Exception as exc:  # noqa: BLE001
            raise BenchError("--safety on needs lics.safety.SafetyCheck: %s" % exc) from exc


class _Row:
    """The attributes :func:`lics.barn.aggregate` reads, from a trial record."""

    __slots__ = ("world_idx", "success", "collided", "timeout", "time", "nav_metric")

    def __init__(self, rec: Dict[str, Any]) -> None:
        self.world_idx = int(rec["world_idx"])
        self.success = bool(rec["success"])
        self.collided = bool(rec["collided"])
        self.timeout = bool(rec["timeout"])
        self.time = float(rec["time"])
        nm = rec.get("nav_metric")
        self.nav_metric = float(nm) if nm is not None else 0.0


def _dynamics_name(rec: Dict[str, Any]) -> str:
    """The dynamics profile a trial record ran under (records written before dynamics existed: ``ideal``)."""
    d = rec.get("dynamics")
    return str(d.get("name", "custom")) if isinstance(d, dict) else "ideal"


def _group_key(rec: Dict[str, Any]) -> Tuple[str, str, float, bool]:
    return (str(rec["policy"]), str(rec["planner"]), float(rec["max_v"]), bool(rec.get("safety", False)))


def aggregate_trials(trials: Sequence[Dict[str, Any]]) -> List[Dict[str, Any]]:
    """Aggregates per policy × planner × speed × safety with :func:`lics.barn.aggregate`.

    Returns:
        One dict per group: ``policy, planner, max_v, safety, success, collision, timeout, avg_time,
        avg_score, n_trials, n_worlds`` (rates in [0, 1], avg_time in s or None when nothing succeeded).
    """
    from lics.barn import aggregate

    groups: Dict[Tuple[str, str, float, bool], List[Dict[str, Any]]] = {}
    order: List[Tuple[str, str, float, bool]] = []
    for rec in trials:
        key = _group_key(rec)
        if key not in groups:
            groups[key] = []
            order.append(key)
        groups[key].append(rec)
    out = []
    for key in order:
        agg = aggregate([_Row(r) for r in groups[key]])
        out.append(
            {
                "policy": key[0],
                "planner": key[1],
                "max_v": key[2],
                "safety": key[3],
                "success": agg["success"],
                "collision": agg["collision"],
                "timeout": agg["timeout"],
                "avg_time": _finite_or_none(agg["avg_time"]),
                "avg_score": agg["avg_score"],
                "n_trials": agg["n_trials"],
                "n_worlds": agg["n_worlds"],
                "dynamics": _dynamics_name(groups[key][0]),
            }
        )
        dyna = [r for r in groups[key] if r.get("protocol") == "dynabarn"]
        if dyna:
            harness = [float(r.get("harness_nav_metric") or 0.0) for r in dyna]
            out[-1].update({
                "protocol": "dynabarn",
                "score": "intended: T* = 10 s (20 m at 2 m/s)",
                "harness_avg_score": float(np.mean(harness)),
                "collisions_robot": sum(1 for r in dyna if r.get("collision_kind") == "robot"),
                "collisions_obstacle": sum(1 for r in dyna if r.get("collision_kind") == "obstacle"),
            })
    return out


def _sort_key(rec: Dict[str, Any], policies: Sequence[str], planners: Sequence[str]) -> Tuple:
    p = list(policies).index(rec["policy"]) if rec["policy"] in policies else len(policies)
    q = list(planners).index(rec["planner"]) if rec["planner"] in planners else len(planners)
    return (p, q, rec["max_v"], rec["world_idx"], rec["trial"])


def run_bench(
    config: BenchConfig,
    executor: Optional[Any] = None,
    progress: bool = True,
    on_result: Optional[Callable[[Dict[str, Any]], None]] = None,
    journal: Optional[str] = None,
) -> BenchResult:
    """Runs the benchmark.

    Args:
        config: what to run.
        executor: an :class:`lics.executor.Executor` (default: serial, in this process).
        progress: show a tqdm progress bar on stderr.
        on_result: called with each trial record as it arrives (completion order), after it is journaled.
        journal: ``trials.jsonl`` to resume from and append to (see the module docstring); None: neither.

    Returns:
        A :class:`BenchResult` with the trials sorted by policy, planner, speed, world, trial.
    """
    config.check()
    _check_factories(config)
    folder, indices = prepare_worlds(config)
    tasks = expand_tasks(config, folder, indices)
    executor = executor or SerialExecutor()
    t0 = time.perf_counter()
    records: List[Optional[Dict[str, Any]]] = [None] * len(tasks)
    code = code_fingerprint() if journal else ""
    keys = [task_key(t, code) for t in tasks]
    done_before = read_journal(journal) if journal else {}
    todo = []
    for i, key in enumerate(keys):
        if key in done_before:
            records[i] = done_before[key]
        else:
            todo.append(i)
    resumed = len(tasks) - len(todo)
    if resumed:
        LOG.warning("resuming from %s: %d of %d trials already done, %d to run", journal, resumed, len(tasks),
                    len(todo))
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(tasks), initial=resumed, desc="bench", unit="trial", dynamic_ncols=True)
    fails = sum(int(not r["success"]) for r in records if r is not None)
    writer = _Journal(journal) if journal and todo else None
    try:
        for j, rec in executor.run(run_task, [tasks[i] for i in todo]):
            i = todo[j]
            if records[i] is not None:  # a task delivered twice: keep the first, count it once
                continue
            records[i] = rec
            if writer is not None:
                writer.append(keys[i], rec)
            fails += int(not rec["success"])
            if on_result is not None:
                on_result(rec)
            if bar is not None:
                bar.set_postfix_str("fail %d" % fails, refresh=False)
                bar.update(1)
    finally:
        if writer is not None:
            writer.close()
        if bar is not None:
            bar.close()
    done = [r for r in records if r is not None]
    if len(done) != len(tasks):
        raise BenchError("%d of %d trials returned no result" % (len(tasks) - len(done), len(tasks)))
    done.sort(key=lambda r: _sort_key(r, config.policies, config.planners))
    return BenchResult(
        config=config,
        trials=done,
        aggregates=aggregate_trials(done),
        worlds=folder,
        indices=list(indices),
        wall_time=time.perf_counter() - t0,
        resumed=resumed,
    )


# ------------------------------------------------------------------------------------------------ outputs
def _fmt(x: Optional[float], spec: str) -> str:
    return "–" if x is None or not math.isfinite(x) else spec % x


def render_summary(result: BenchResult, command: str = "") -> str:
    """``summary.md``: per planner (and safety setting) a table rows = policies × columns = max speeds."""
    cfg = result.config
    lines = ["# Benchmark summary", ""]
    if command:
        lines += ["```", command, "```", ""]
    lines += [
        "Worlds: `%s`, split `%s` (%d worlds), %d trial(s) each, seed %d, exec noise σ=%g, safety %s, dynamics `%s`."
        % (result.worlds, cfg.split, len(result.indices), cfg.trials, cfg.seed, cfg.exec_noise,
           "on" if cfg.safety else "off", cfg.dynamics.name),
        "Dynamics `%s`: %s." % (cfg.dynamics.name, ", ".join("%s %g" % kv for kv in cfg.dynamics.params().items())),
        "Cells: success % / avg time of successes (s) / avg score. Aggregation: per world first, then over worlds.",
        "",
    ]
    if any(a.get("protocol") == "dynabarn" for a in result.aggregates):
        lines += [
            "DynaBARN (moving obstacles): the avg score is the intended one (T* = 10 s: 20 m at 2 m/s); the "
            "harness's run.py scores every success 0.125 (its T* is negative), which `out.txt` carries as it "
            "writes it.",
            "",
        ]
    by_group = {(a["policy"], a["planner"], a["max_v"], a["safety"]): a for a in result.aggregates}
    speeds = sorted({a["max_v"] for a in result.aggregates})
    for planner in cfg.planners:
        for safety in sorted({a["safety"] for a in result.aggregates}):
            lines.append("## Planner `%s`%s" % (planner, " (safety on)" if safety else ""))
            lines.append("")
            lines.append("| policy | " + " | ".join("%.1f m/s" % s for s in speeds) + " |")
            lines.append("|---|" + "---|" * len(speeds))
            for policy in cfg.policies:
                cells = []
                for s in speeds:
                    a = by_group.get((policy, planner, s, safety))
                    if a is None:
                        cells.append("")
                        continue
                    cells.append(
                        "%s / %s / %s"
                        % (_fmt(100 * a["success"], "%.1f"), _fmt(a["avg_time"], "%.2f"), _fmt(a["avg_score"], "%.4f"))
                    )
                lines.append("| %s | %s |" % (policy, " | ".join(cells)))
            lines.append("")
            lines.append("Outcomes (success / collision / timeout %):")
            lines.append("")
            lines.append("| policy | " + " | ".join("%.1f m/s" % s for s in speeds) + " |")
            lines.append("|---|" + "---|" * len(speeds))
            for policy in cfg.policies:
                cells = []
                for s in speeds:
                    a = by_group.get((policy, planner, s, safety))
                    cells.append(
                        ""
                        if a is None
                        else "%.1f / %.1f / %.1f" % (100 * a["success"], 100 * a["collision"], 100 * a["timeout"])
                    )
                lines.append("| %s | %s |" % (policy, " | ".join(cells)))
            lines.append("")
    failed = [t for t in result.trials if not t["success"]]
    lines.append("Failed trials: %d of %d." % (len(failed), len(result.trials)))
    if failed:
        lines.append("")
        lines.append("| policy | planner | max_v | world | trial | outcome | time (s) |")
        lines.append("|---|---|---|---|---|---|---|")
        for t in failed[:200]:
            lines.append(
                "| %s | %s | %.1f | %d | %d | %s | %.2f |"
                % (t["policy"], t["planner"], t["max_v"], t["world_idx"], t["trial"], t["outcome"], t["time"])
            )
    lines.append("")
    return "\n".join(lines)


def _plot(result: BenchResult, metric: str, ylabel: str, path: str, scale: float = 1.0) -> None:
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5.5, 3.8))
    try:
        styles = ["-", "--", ":", "-."]
        for pi, planner in enumerate(result.config.planners):
            for safety in sorted({a["safety"] for a in result.aggregates}):
                for policy in result.config.policies:
                    pts = sorted(
                        (a["max_v"], a[metric])
                        for a in result.aggregates
                        if a["policy"] == policy and a["planner"] == planner and a["safety"] == safety
                    )
                    xs = [p[0] for p in pts]
                    ys = [np.nan if p[1] is None else p[1] * scale for p in pts]
                    if not xs:
                        continue
                    label = policy
                    if len(result.config.planners) > 1:
                        label += " (%s)" % planner
                    if safety:
                        label += " +safety"
                    ax.plot(xs, ys, styles[pi % len(styles)], marker="o", label=label)
        ax.set_xlabel("max speed (m/s)")
        ax.set_ylabel(ylabel)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
        fig.tight_layout()
        tmp = path + ".tmp.png"
        fig.savefig(tmp, dpi=120)
        os.replace(tmp, path)
    finally:
        plt.close(fig)


def write_outputs(
    result: BenchResult, out_dir: str, command: str = "", argv: Optional[List[str]] = None
) -> Dict[str, str]:
    """Writes ``results.json``, ``out.txt``, ``summary.md`` and the three plots into ``out_dir``.

    Returns:
        ``{name: path}`` of the written files.
    """
    os.makedirs(out_dir, exist_ok=True)
    cfg = result.config
    conf = asdict(cfg)
    conf["worlds"] = result.worlds
    conf["policies"] = list(cfg.policies)
    conf["planners"] = list(cfg.planners)
    conf["speeds"] = list(cfg.speeds)
    conf["dynamics"] = cfg.dynamics.to_dict()
    doc = {
        "command": command,
        "argv": list(argv or []),
        "created": time.strftime("%Y-%m-%dT%H:%M:%S"),
        "wall_s": round(result.wall_time, 2),
        "resumed_trials": result.resumed,
        "config": conf,
        "worlds": result.worlds,
        "indices": result.indices,
        "aggregates": result.aggregates,
        "trials": result.trials,
    }
    paths = {
        "results": os.path.join(out_dir, "results.json"),
        "out": os.path.join(out_dir, "out.txt"),
        "summary": os.path.join(out_dir, "summary.md"),
        "success_png": os.path.join(out_dir, "success.png"),
        "time_png": os.path.join(out_dir, "time.png"),
        "score_png": os.path.join(out_dir, "score.png"),
    }
    atomic_write_text(paths["results"], json.dumps(doc, indent=1, allow_nan=False) + "\n")
    lines = []
    last = None
    for t in result.trials:
        key = _group_key(t)
        if key != last:
            safety = "on" if key[3] else "off"
            lines.append("# policy=%s planner=%s max_v=%g safety=%s dynamics=%s"
                         % (key[0], key[1], key[2], safety, _dynamics_name(t)))
            last = key
        lines.append(t["out_line"])
    atomic_write_text(paths["out"], "\n".join(lines) + "\n")
    atomic_write_text(paths["summary"], render_summary(result, command))
    try:
        import matplotlib  # noqa: F401  (a training-set dependency: the run time installs without it)
    except ImportError:
        LOG.warning("matplotlib is not installed: %s has no plots (pip install matplotlib)", out_dir)
        for key in ("success_png", "time_png", "score_png"):
            del paths[key]
        return paths
    _plot(result, "success", "success rate (%)", paths["success_png"], scale=100.0)
    _plot(result, "avg_time", "avg time of successes (s)", paths["time_png"])
    _plot(result, "avg_score", "avg score", paths["score_png"])
    return paths
