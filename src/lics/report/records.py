"""Benchmark results as :class:`TrialRecord` s: reading ``lics bench`` folders and other results files."""

from __future__ import annotations

import json
import logging
import os
import re
from dataclasses import dataclass, field
from typing import Any, Dict, List, Optional, Sequence, Tuple

import numpy as np

from lics.planning.base import canonical_planner

log = logging.getLogger("lics.report")

MARKER_BEGIN = "<!-- BEGIN %s -->"
MARKER_END = "<!-- END %s -->"
RESULTS_FILE = "results.json"
_SPEED_DECIMALS = 3



class ReportError(ValueError):
    """Results that cannot be read or merged, a bad option, or a model card that cannot be updated."""


# ----------------------------------------------------------------------------------------------------------
# Records


@dataclass(frozen=True, eq=False)
class TrialRecord:
    """One benchmark trial as the report sees it (duck-types :class:`lics.barn.TrialResult` for aggregation).

    Attributes:
        label: the row name (the recorded policy name unless overridden).
        policy: the policy name the bench ran (``make_policy`` name).
        planner: global planner name (``reference``, ``straight``, ``astar``; an old ``static`` reads as ``straight``).
        max_v: max forward speed, m/s.
        safety: whether the safety filter was on.
        world_idx: world index.
        trial: trial number within (variant, world).
        seed: the trial's seed (``TrialConfig.seed``), or -1 when not recorded.
        success, collided, timeout: outcome flags.
        time: T, s.
        nav_metric: the BARN score.
        optimal_time: T*, s (nan when unknown).
        source: the results folder the record came from.
        world_name: the world's name ('' when not recorded).
        worlds: the world folder of the run (None for unknown).
        max_w: max turn rate, rad/s.
        exec_noise: σ of the execution noise, m/s and rad/s.
        trial_timeout: the trial's timeout, s.
        options: policy options of the run (e.g. ``{"model": "models/lics.pt"}``).
        planner_options: planner options of the run.
        trajectory: ``(n, 3)`` world-frame trajectory when the bench stored it (possibly every k-th control step),
            else None.
        steps: control steps of the trial (0 when not recorded).
        collision_point: ``(2,)`` world-frame contact point, or None.
        dynamics: the name of the robot dynamics the trial ran under (:mod:`lics.sim.dynamics`; ``ideal`` for
            results written before the simulator had dynamics); ``dynamics_spec`` its values as recorded.
        protocol: ``"barn"``, or ``"dynabarn"`` for a trial of the DynaBARN protocol (moving obstacles; its
            ``nav_metric`` is the intended score, T* = 10 s).
        harness_nav_metric: a DynaBARN trial's score as the harness's run.py computes it (0.125 per success).
        phase: a DynaBARN trial's animation time at its start, s.
        collision_kind: a DynaBARN collision's kind: ``"robot"`` (it moved into the obstacle) or ``"obstacle"``
            (hit while standing, turning away or backing off).
        collision_moving: whether that collision was with a moving obstacle (False: a wall), None if unknown.
    """

    label: str
    policy: str
    planner: str
    max_v: float
    safety: bool
    world_idx: int
    trial: int
    seed: int
    success: bool
    collided: bool
    timeout: bool
    time: float
    nav_metric: float
    optimal_time: float = float("nan")
    source: str = ""
    world_name: str = ""
    worlds: Optional[str] = None
    max_w: float = 3.14
    exec_noise: float = 0.0
    trial_timeout: float = 100.0
    options: Dict[str, Any] = field(default_factory=dict)
    planner_options: Dict[str, Any] = field(default_factory=dict)
    trajectory: Optional[np.ndarray] = None
    steps: int = 0
    collision_point: Optional[np.ndarray] = None
    dynamics: str = "ideal"
    dynamics_spec: Optional[Dict[str, Any]] = None
    protocol: str = "barn"
    harness_nav_metric: Optional[float] = None
    phase: Optional[float] = None
    collision_kind: Optional[str] = None
    collision_moving: Optional[bool] = None

    @property
    def outcome(self) -> str:
        return "success" if self.success else "collision" if self.collided else "timeout" if self.timeout else "stop"

    @property
    def variant(self) -> Variant:
        return Variant(self.label, self.planner, round(float(self.max_v), _SPEED_DECIMALS), bool(self.safety))


@dataclass(frozen=True, order=True)
class Variant:
    """What one aggregate is over: (label, planner, max speed m/s, safety on)."""

    label: str
    planner: str
    max_v: float
    safety: bool

    def key(self) -> str:
        """``label|planner|max_v|safety-on/off``: the key of :attr:`report["aggregates"]`."""
        return "%s|%s|%s|safety-%s" % (self.label, self.planner, _fmt_speed(self.max_v), "on" if self.safety else "off")


def _fmt_speed(v: float) -> str:
    s = ("%.3f" % v).rstrip("0")
    return s + "0" if s.endswith(".") else s


_ALIASES: Dict[str, Tuple[str, ...]] = {
    "policy": ("policy", "policy_name", "method"),
    "planner": ("planner", "global_planner", "plan"),
    "max_v": ("max_v", "speed", "max_speed", "max_vel"),
    "max_w": ("max_w",),
    "dynamics": ("dynamics",),
    "world_idx": ("world_idx", "world", "world_index", "index"),
    "trial": ("trial", "trial_idx", "repeat", "rep"),
    "seed": ("seed", "trial_seed"),
    "success": ("success", "succeeded"),
    "collided": ("collided", "collision"),
    "timeout": ("timeout", "timed_out"),
    "time": ("time", "t", "duration"),
    "nav_metric": ("nav_metric", "score"),
    "optimal_time": ("optimal_time", "t_star"),
    "safety": ("safety", "safety_on", "use_safety"),
    "world_name": ("world_name", "name"),
    "worlds": ("worlds", "world_dir", "worlds_dir", "world_folder"),
    "exec_noise": ("exec_noise", "noise"),
    "trial_timeout": ("trial_timeout", "timeout_s", "time_limit"),
    "options": ("options", "policy_options", "opts", "opt"),
    "planner_options": ("planner_options", "planner_opts"),
    "trajectory": ("trajectory", "traj"),
    "steps": ("steps",),
    "label": ("label",),
}


def _get(d: Dict[str, Any], name: str, defaults: Dict[str, Any]) -> Any:
    for key in _ALIASES[name]:
        if key in d:
            return d[key]
    for key in _ALIASES[name]:
        if key in defaults:
            return defaults[key]
    return None


def _as_bool(v: Any, where: str) -> bool:
    if isinstance(v, bool):
        return v
    if isinstance(v, (int, float)) and v in (0, 1):
        return bool(v)
    if isinstance(v, str) and v.lower() in ("1", "true", "on", "yes", "0", "false", "off", "no", "none", ""):
        return v.lower() in ("1", "true", "on", "yes")
    raise ReportError("%s: %r is not a boolean" % (where, v))


def _as_float(v: Any, where: str, default: Optional[float] = None) -> float:
    if v is None:
        if default is None:
            raise ReportError("%s is missing" % where)
        return default
    try:
        return float(v)
    except (TypeError, ValueError):
        raise ReportError("%s: %r is not a number" % (where, v)) from None


def _as_options(v: Any, where: str) -> Dict[str, Any]:
    if v is None:
        return {}
    if isinstance(v, dict):
        return dict(v)
    if isinstance(v, (list, tuple)):  # ["model=x", ...]
        from lics.commands.sim import parse_options

        try:
            return parse_options([str(x) for x in v])
        except ValueError as exc:
            raise ReportError("%s: %s" % (where, exc)) from None
    raise ReportError("%s: options %r are neither a dict nor a KEY=VALUE list" % (where, v))


def record_from_dict(d: Dict[str, Any], defaults: Optional[Dict[str, Any]] = None, source: str = "") -> TrialRecord:
    """One per-trial dict of a ``results.json`` → :class:`TrialRecord`.

    Field names are read as ``lics bench`` writes them (``policy, planner, max_v, world_idx, trial, seed,
    success, collided, timeout, time, nav_metric, optimal_time, safety``, plus optional ``label, max_w,
    exec_noise, options, trajectory, world_name, worlds``); a few aliases (``speed``, ``score``, ``world``, ...)
    are accepted, and fields missing from a trial are taken from ``defaults`` (the run's configuration).

    Raises:
        ReportError: a required field is missing or malformed.
    """
    defaults = defaults or {}
    where = "%s: trial %s" % (source or "results", {k: d.get(k) for k in ("policy", "world_idx", "trial") if k in d})
    policy = _get(d, "policy", defaults)
    if not policy:
        raise ReportError("%s has no policy name" % where)
    world_idx = _get(d, "world_idx", defaults)
    if world_idx is None:
        raise ReportError("%s has no world index" % where)
    success = _as_bool(_get(d, "success", defaults), where + " success")
    collided = _as_bool(_get(d, "collided", defaults) or False, where + " collided")
    tout = _get(d, "timeout", {})  # a run-wide "timeout" is the time limit, not an outcome
    timeout = _as_bool(tout, where + " timeout") if tout is not None else (not success and not collided)
    traj = _get(d, "trajectory", {})
    trajectory = None
    if traj is not None:
        arr = np.asarray(traj, dtype=np.float64)
        if arr.size and arr.ndim == 2 and arr.shape[1] >= 2:
            if arr.shape[1] == 2:
                arr = np.concatenate([arr, np.zeros((arr.shape[0], 1))], axis=1)
            trajectory = arr[:, :3]
    label = d.get("label") or str(policy)
    seed = _get(d, "seed", {})
    trial = _get(d, "trial", {})
    safety = _get(d, "safety", defaults)
    return TrialRecord(
        label=str(label),
        policy=str(policy),
        # "static" is the old name of the straight segment (old result folders stay readable)
        planner=canonical_planner(str(_get(d, "planner", defaults) or "straight")),
        max_v=_as_float(_get(d, "max_v", defaults), where + " max_v"),
        safety=_as_bool(safety, where + " safety") if safety is not None else False,
        world_idx=int(world_idx),
        trial=int(trial) if trial is not None else 0,
        seed=int(seed) if seed is not None else -1,
        success=success,
        collided=collided,
        timeout=timeout,
        time=_as_float(_get(d, "time", defaults), where + " time"),
        nav_metric=_as_float(_get(d, "nav_metric", defaults), where + " nav_metric", 0.0),
        optimal_time=_as_float(_get(d, "optimal_time", defaults), where + " optimal_time", float("nan")),
        source=source,
        world_name=str(_get(d, "world_name", {}) or ""),
        worlds=_get(d, "worlds", defaults),
        max_w=_as_float(_get(d, "max_w", defaults), where + " max_w", 3.14),
        exec_noise=_as_float(_get(d, "exec_noise", defaults), where + " exec_noise", 0.0),
        trial_timeout=_as_float(_get(d, "trial_timeout", defaults), where + " trial_timeout", 100.0),
        options=_as_options(_get(d, "options", defaults), where),
        planner_options=_as_options(_get(d, "planner_options", defaults), where),
        trajectory=trajectory,
        steps=int(_get(d, "steps", {}) or 0),
        collision_point=None if d.get("collision_point") is None else np.asarray(d["collision_point"], dtype=float),
        dynamics=_dynamics_name(_get(d, "dynamics", defaults)),
        dynamics_spec=_get(d, "dynamics", defaults) if isinstance(_get(d, "dynamics", defaults), dict) else None,
        **_dynabarn_fields(d, where),
    )


def _dynabarn_fields(d: Dict[str, Any], where: str) -> Dict[str, Any]:
    """The DynaBARN fields of a trial dict (none for a BARN trial)."""
    if d.get("protocol") != "dynabarn":
        return {}
    hn = d.get("harness_nav_metric")
    ph = d.get("phase")
    coll = d.get("collision") if isinstance(d.get("collision"), dict) else {}
    kind = d.get("collision_kind")
    if kind is not None and kind not in ("robot", "obstacle"):
        raise ReportError("%s: collision_kind %r is neither 'robot' nor 'obstacle'" % (where, kind))
    return {
        "protocol": "dynabarn",
        "harness_nav_metric": None if hn is None else _as_float(hn, where + " harness_nav_metric"),
        "phase": None if ph is None else _as_float(ph, where + " phase"),
        "collision_kind": kind,
        "collision_moving": None if coll.get("moving") is None else bool(coll["moving"]),
    }


def _dynamics_name(d: Any) -> str:
    """The robot dynamics a trial ran under (results written before the simulator had dynamics: ``ideal``)."""
    if isinstance(d, dict):
        return str(d.get("name") or "custom")
    return str(d) if d else "ideal"


def _trial_list(doc: Any) -> Tuple[List[Dict[str, Any]], Dict[str, Any]]:
    """The per-trial dicts and the run-wide defaults of a ``results.json`` document."""
    if isinstance(doc, list):
        return [t for t in doc if isinstance(t, dict)], {}
    if not isinstance(doc, dict):
        raise ReportError("results.json is neither a list of trials nor an object")
    trials = None
    for key in ("trials", "results", "records", "runs"):
        if isinstance(doc.get(key), list):
            trials = doc[key]
            break
    if trials is None:
        raise ReportError("results.json has no list of trials ('trials', 'results' or 'records')")
    defaults: Dict[str, Any] = {}
    for key in ("config", "settings", "args", "meta", "bench"):
        if isinstance(doc.get(key), dict):
            defaults.update({k: v for k, v in doc[key].items() if not isinstance(v, (list, dict)) or k == "options"})
    for k, v in doc.items():
        if not isinstance(v, (list, dict)) or k in ("options", "planner_options"):
            defaults.setdefault(k, v)
    # a run over several policies/speeds records lists there: these are no per-trial defaults
    for k in ("policy", "planner", "max_v", "speed", "speeds", "policies", "planners"):
        if isinstance(defaults.get(k), (list, tuple)):
            defaults.pop(k)
    return [t for t in trials if isinstance(t, dict)], defaults


def _command_of(doc: Any) -> str:
    if not isinstance(doc, dict):
        return ""
    for holder in (doc, doc.get("config") or {}, doc.get("meta") or {}):
        if not isinstance(holder, dict):
            continue
        for key in ("command", "cmdline", "command_line", "argv"):
            v = holder.get(key)
            if isinstance(v, str) and v.strip():
                return v.strip()
            if isinstance(v, list) and v:
                import shlex

                return " ".join(shlex.quote(str(a)) for a in v)
    return ""


def parse_labels(items: Sequence[str]) -> Dict[Tuple[str, Optional[str]], str]:
    """``["DIR=NAME", "DIR:POLICY=NAME"]`` → ``{(realpath DIR, POLICY or None): NAME}``."""
    out: Dict[Tuple[str, Optional[str]], str] = {}
    for item in items:
        lhs, sep, name = item.rpartition("=")
        if not sep or not lhs or not name:
            raise ReportError("--label %r is not DIR=NAME or DIR:POLICY=NAME" % item)
        policy: Optional[str] = None
        folder = lhs
        if ":" in lhs and not os.path.exists(lhs):
            folder, _, policy = lhs.rpartition(":")
        if not re.match(r"^[A-Za-z0-9_.+\-]+$", name):
            raise ReportError("--label %r: the name may use letters, digits and _ . + - only" % item)
        out[(os.path.realpath(_results_path(folder)), policy or None)] = name
    return out


def _results_path(path: str) -> str:
    return os.path.join(path, RESULTS_FILE) if os.path.isdir(path) else path


def load_results(
    paths: Sequence[str], labels: Optional[Dict[Tuple[str, Optional[str]], str]] = None
) -> Tuple[List[TrialRecord], List[Dict[str, Any]]]:
    """Reads the ``results.json`` of each folder (or file) in ``paths``.

    Args:
        paths: ``lics bench --out`` folders, or ``results.json`` files.
        labels: overrides from :func:`parse_labels`.

    Returns:
        ``(records, sources)``: every trial, and per source ``{"path", "command", "trials", "labels"}``.

    Raises:
        ReportError: a file is missing or malformed, a ``DIR=NAME`` label names a folder with several
            policies, or one label would merge trials of different models.
    """
    labels = dict(labels or {})
    used = set()
    records: List[TrialRecord] = []
    sources: List[Dict[str, Any]] = []
    for p in paths:
        fname = _results_path(p)
        real = os.path.realpath(fname)
        try:
            with open(fname) as f:
                doc = json.load(f)
        except OSError as exc:
            raise ReportError("cannot read %s: %s" % (fname, exc)) from None
        except ValueError as exc:
            raise ReportError("%s is not valid JSON: %s" % (fname, exc)) from None
        trials, defaults = _trial_list(doc)
        recs = [record_from_dict(t, defaults, source=p) for t in trials]
        if not recs:
            raise ReportError("%s holds no trials" % fname)
        policies = sorted({r.policy for r in recs})
        relabelled = []
        for r in recs:
            name = labels.get((real, r.policy))
            if name is not None:
                used.add((real, r.policy))
            elif (real, None) in labels:
                if len(policies) > 1:
                    raise ReportError(
                        "--label %s=%s: %s holds several policies (%s); use %s:POLICY=%s"
                        % (p, labels[(real, None)], fname, ", ".join(policies), p, labels[(real, None)])
                    )
                name = labels[(real, None)]
                used.add((real, None))
            relabelled.append(r if name is None else _replace(r, label=name))
        records.extend(relabelled)
        sources.append(
            {
                "path": p,
                "command": _command_of(doc),
                "trials": len(relabelled),
                "labels": sorted({r.label for r in relabelled}),
            }
        )
    unused = [k for k in labels if k not in used]
    if unused:
        raise ReportError("--label for %s matched no trials" % ", ".join("%s:%s" % (a, b or "*") for a, b in unused))
    models: Dict[str, set] = {}
    for r in records:
        m = r.options.get("model")
        if m is not None:
            models.setdefault(r.label, set()).add(str(m))
    for lab, ms in models.items():
        if len(ms) > 1:
            raise ReportError(
                "label %r holds trials of %d models (%s): tell them apart with --label DIR=NAME"
                % (lab, len(ms), ", ".join(sorted(ms)))
            )
    return records, sources


def _replace(r: TrialRecord, **kw: Any) -> TrialRecord:
    import dataclasses

    return dataclasses.replace(r, **kw)

