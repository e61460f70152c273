"""Benchmark report: merges ``lics bench`` result folders into the paper's tables, plots and the model card.

Input: one or more folders written by ``lics bench --out DIR`` (their ``results.json``: every trial plus the
command that ran them). Each trial becomes a :class:`TrialRecord`; records are grouped by **variant** =
(label, planner, max speed, safety) and aggregated with :func:`lics.barn.aggregate` (per-world average first,
then over worlds — the same definition ``lics bench`` uses). The label is the policy name the bench recorded
unless overridden (``DIR=NAME`` or ``DIR:POLICY=NAME``), so the same policy ``lics`` run with different
models can be told apart (``lics_mlp``, ``lics_sigma0``, ...).

Tables (markdown, the paper's layout; cells are ``success % / avg time s / avg score``):

- **Table I** — static plan, rows = policies, columns = max speeds;
- **Table II** — A* plan at one speed (1.4 m/s), success / collision / timeout / time / score per policy;
- **Table III** — the N (16) hardest worlds by the experts' results: worlds ranked by the experts' mean success
  then mean score over every expert run given (all planners and speeds), each policy's numbers on them in the
  Table II setting (A* at 1.4 m/s; the static plan at that speed when no A* run was given);
- **Ablation** — every non-expert label (architectures, σ = 0, ...) with the static plan, experts as reference;
- **Safety** — each (label, planner) that was run with the safety filter on and off, side by side.

Tables I–III and the ablation use the trials with the safety filter off (``safety_main``), falling back to the
safety-on trials for a label that has only those. Every number shown is also in ``report.json``.
"""

from __future__ import annotations

import json
import logging
import math
import os
import re
import tempfile
import time as _time
from dataclasses import dataclass, field
from typing import Any, Callable, Dict, Iterable, List, Optional, Sequence, Tuple

import numpy as np

from lics.barn import aggregate
from lics.fileutil import atomic_write_text

__all__ = [
    "DEFAULT_EXPERTS",
    "DEFAULT_POLICIES",
    "MARKER_BEGIN",
    "MARKER_END",
    "ReportConfig",
    "ReportError",
    "TABLES",
    "TrialRecord",
    "Variant",
    "build_report",
    "hardest_worlds",
    "load_results",
    "parse_labels",
    "plot_speed_sweep",
    "record_from_dict",
    "render_markdown",
    "replace_section",
    "rerun_trial",
    "trajectory_grid",
    "write_report",
]

log = logging.getLogger(__name__)

DEFAULT_POLICIES = ("lics", "fsmt", "dwa")
DEFAULT_EXPERTS = ("fsmt", "dwa")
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
        planner: global planner name (``static``, ``astar``).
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
        planner=str(_get(d, "planner", defaults) or "static"),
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
    )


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


# ----------------------------------------------------------------------------------------------------------
# Aggregation and tables


@dataclass(frozen=True)
class ReportConfig:
    """What goes into the tables.

    Attributes:
        policies: rows of Tables I–III, in order (labels not present are skipped; when none is present,
            every label).
        experts: the labels whose results define the hardest worlds (and the ablation's reference rows).
        static_planner: planner name of Table I and the ablation.
        astar_planner: planner name of Table II / III.
        astar_speed: max speed of Table II / III, m/s.
        hard_count: how many hardest worlds Table III keeps (16).
        safety_main: the safety setting of Tables I–III and the ablation (False = off).
    """

    policies: Tuple[str, ...] = DEFAULT_POLICIES
    experts: Tuple[str, ...] = DEFAULT_EXPERTS
    static_planner: str = "static"
    astar_planner: str = "astar"
    astar_speed: float = 1.4
    hard_count: int = 16
    safety_main: bool = False

    def check(self) -> ReportConfig:
        """Raises :class:`ReportError` naming the first invalid value; returns self."""
        if not self.policies:
            raise ReportError("ReportConfig.policies must not be empty")
        if not (self.astar_speed > 0 and math.isfinite(self.astar_speed)):
            raise ReportError("ReportConfig.astar_speed=%r must be positive" % self.astar_speed)
        if self.hard_count < 1:
            raise ReportError("ReportConfig.hard_count=%r must be >= 1" % self.hard_count)
        return self


def _r(x: float, nd: int) -> Optional[float]:
    """Rounded for display / JSON; None for nan."""
    if x is None or not math.isfinite(float(x)):
        return None
    return round(float(x), nd)


def _metrics(recs: Sequence[TrialRecord]) -> Dict[str, Any]:
    """Aggregate of ``recs`` (:func:`lics.barn.aggregate`) in display units, rounded as the tables show them."""
    a = aggregate(recs)
    return {
        "success_pct": _r(100.0 * a["success"], 2),
        "collision_pct": _r(100.0 * a["collision"], 2),
        "timeout_pct": _r(100.0 * a["timeout"], 2),
        "avg_time_s": _r(a["avg_time"], 2),
        "avg_score": _r(a["avg_score"], 4),
        "n_trials": a["n_trials"],
        "n_worlds": a["n_worlds"],
    }


def _cell(m: Optional[Dict[str, Any]]) -> str:
    if not m:
        return "–"

    def f(v: Optional[float], fmt: str) -> str:
        return "–" if v is None else fmt % v

    return "%s / %s / %s" % (f(m["success_pct"], "%.2f"), f(m["avg_time_s"], "%.2f"), f(m["avg_score"], "%.4f"))


def _group(records: Iterable[TrialRecord]) -> Dict[Variant, List[TrialRecord]]:
    out: Dict[Variant, List[TrialRecord]] = {}
    for r in records:
        out.setdefault(r.variant, []).append(r)
    return out


def _main_safety(groups: Dict[Variant, List[TrialRecord]], label: str, planner: str, want: bool) -> Optional[bool]:
    """The safety setting to show for (label, planner): ``want`` if run that way, else the other one, else None."""
    have = {v.safety for v in groups if v.label == label and v.planner == planner}
    if want in have:
        return want
    if have:
        return (not want) if (not want) in have else None
    return None


def _ordered_labels(labels: Iterable[str], first: Sequence[str]) -> List[str]:
    labels = set(labels)
    head = [x for x in first if x in labels]
    return head + sorted(labels - set(head))


def hardest_worlds(records: Sequence[TrialRecord], experts: Sequence[str], count: int) -> List[Dict[str, Any]]:
    """The ``count`` hardest worlds by the experts' results.

    Every trial of every expert label (all planners, speeds and safety settings given) counts: worlds are sorted by
    the experts' mean success rate, then mean score (failures score 0), ascending, then by the mean T / T* of
    their successes, descending (slower = harder: separates worlds the experts all solve at the top score), then
    by index.

    Returns:
        ``[{"world_idx", "expert_success_pct", "expert_score", "expert_trials"}, ...]`` hardest first.

    Raises:
        ReportError: no trial of any expert label.
    """
    by_world: Dict[int, List[TrialRecord]] = {}
    for r in records:
        if r.label in experts:
            by_world.setdefault(r.world_idx, []).append(r)
    if not by_world:
        raise ReportError("no trials of the experts %s to rank the worlds by" % ", ".join(experts))
    rows = []
    for w, rs in by_world.items():
        succ = float(np.mean([x.success for x in rs]))
        sc = float(np.mean([x.nav_metric if x.success and math.isfinite(x.nav_metric) else 0.0 for x in rs]))
        ratios = [x.time / x.optimal_time for x in rs if x.success and x.optimal_time > 0]
        slow = float(np.mean(ratios)) if ratios else 0.0
        rows.append((succ, sc, -slow, w, len(rs)))
    rows.sort()
    return [
        {"world_idx": int(w), "expert_success_pct": _r(100.0 * s, 2), "expert_score": _r(c, 4), "expert_trials": n}
        for s, c, _, w, n in rows[:count]
    ]


def build_report(
    records: Sequence[TrialRecord], config: Optional[ReportConfig] = None, sources: Optional[List[Dict]] = None
) -> Dict[str, Any]:
    """Every aggregate and table of the report as one JSON-able dict.

    Args:
        records: the trials (:func:`load_results`).
        config: table settings.
        sources: what :func:`load_results` returned about the inputs (kept in the report).

    Returns:
        ``{"config", "sources", "labels", "n_trials", "aggregates": {Variant.key(): metrics}, "table1", "table2",
        "table3", "ablation", "safety"}``. Speed tables (Table I, ablation, safety) hold ``speeds`` and ``rows``
        of ``{"label", "safety", "cells": {"1.4": metrics or None}}``; Tables II/III hold ``rows`` of metrics
        (Table III also ``worlds``, the ranking, and ``per_world`` successes). Metrics are the numbers the markdown
        shows: ``success_pct, collision_pct, timeout_pct, avg_time_s, avg_score, n_trials, n_worlds`` (None where
        undefined). A table is ``None`` when the inputs have no trial for it.

    Raises:
        ReportError: no records.
    """
    cfg = (config or ReportConfig()).check()
    if not records:
        raise ReportError("no trials to report")
    groups = _group(records)
    aggregates = {v.key(): dict(_metrics(rs), **v.__dict__) for v, rs in sorted(groups.items())}
    all_labels = sorted({v.label for v in groups})
    main = [x for x in cfg.policies if x in all_labels] or _ordered_labels(all_labels, ())

    def metrics_of(label: str, planner: str, speed: float, safety: Optional[bool]) -> Optional[Dict[str, Any]]:
        if safety is None:
            return None
        rs = groups.get(Variant(label, planner, round(speed, _SPEED_DECIMALS), safety))
        return _metrics(rs) if rs else None

    def speed_table(labels: Sequence[str], planner: str) -> Optional[Dict[str, Any]]:
        speeds = sorted({v.max_v for v in groups if v.planner == planner and v.label in labels})
        if not speeds:
            return None
        rows = []
        for lab in labels:
            s = _main_safety(groups, lab, planner, cfg.safety_main)
            if s is None:
                continue
            cells = {_fmt_speed(sp): metrics_of(lab, planner, sp, s) for sp in speeds}
            rows.append({"label": lab, "safety": s, "cells": cells, "model": _model_of(records, lab)})
        # only the speeds some row has numbers for (another safety setting may have run more speeds)
        speeds = [sp for sp in speeds if any(r["cells"][_fmt_speed(sp)] for r in rows)]
        for r in rows:
            r["cells"] = {_fmt_speed(sp): r["cells"][_fmt_speed(sp)] for sp in speeds}
        return {"planner": planner, "speeds": speeds, "rows": rows} if rows and speeds else None

    table1 = speed_table(main, cfg.static_planner)

    # Table II: A* at astar_speed
    table2 = None
    t2_rows = []
    for lab in main:
        s = _main_safety(groups, lab, cfg.astar_planner, cfg.safety_main)
        m = metrics_of(lab, cfg.astar_planner, cfg.astar_speed, s)
        if m:
            t2_rows.append(dict(m, label=lab, safety=s))
    if t2_rows:
        table2 = {"planner": cfg.astar_planner, "max_v": cfg.astar_speed, "rows": t2_rows}

    # Table III: the hardest worlds in the Table II setting (static plan at that speed if no A* run)
    table3 = None
    experts = [e for e in cfg.experts if e in all_labels]
    if experts:
        hard = hardest_worlds(records, experts, cfg.hard_count)
        hard_set = {h["world_idx"] for h in hard}
        planner = cfg.astar_planner
        if not any(v.planner == planner and v.max_v == round(cfg.astar_speed, _SPEED_DECIMALS) for v in groups):
            planner = cfg.static_planner
        rows3 = []
        per_world: Dict[str, Dict[str, Optional[str]]] = {str(h["world_idx"]): {} for h in hard}
        for lab in main:
            s = _main_safety(groups, lab, planner, cfg.safety_main)
            if s is None:
                continue
            rs = [
                r
                for r in groups.get(Variant(lab, planner, round(cfg.astar_speed, _SPEED_DECIMALS), s), [])
                if r.world_idx in hard_set
            ]
            if not rs:
                continue
            rows3.append(dict(_metrics(rs), label=lab, safety=s))
            for h in hard:
                wr = [r for r in rs if r.world_idx == h["world_idx"]]
                per_world[str(h["world_idx"])][lab] = "%d/%d" % (sum(r.success for r in wr), len(wr)) if wr else None
        table3 = {
            "planner": planner,
            "max_v": cfg.astar_speed,
            "count": len(hard),
            "requested": cfg.hard_count,
            "ranked_by": experts,
            "worlds": hard,
            "rows": rows3,
            "per_world": per_world,
        }

    # Ablation: every label that is not an expert (static plan), experts as reference rows
    learned = _ordered_labels([x for x in all_labels if x not in cfg.experts], cfg.policies)
    ablation = None
    if learned and (len(learned) > 1 or learned[0] not in cfg.policies):
        ablation = speed_table(learned + experts, cfg.static_planner)
        if ablation is not None:
            for row in ablation["rows"]:
                row["reference"] = row["label"] in cfg.experts

    # Safety on/off: every (label, planner) run both ways, at the speeds run with safety on
    safety_rows = []
    for lab in _ordered_labels(all_labels, cfg.policies):
        for planner in sorted({v.planner for v in groups if v.label == lab}):
            on = sorted({v.max_v for v in groups if v.label == lab and v.planner == planner and v.safety})
            off = {v.max_v for v in groups if v.label == lab and v.planner == planner and not v.safety}
            speeds = [sp for sp in on if sp in off]
            if not speeds:
                continue
            for s in (False, True):
                safety_rows.append(
                    {
                        "label": lab,
                        "planner": planner,
                        "safety": s,
                        "cells": {_fmt_speed(sp): metrics_of(lab, planner, sp, s) for sp in speeds},
                    }
                )
    safety = {"rows": safety_rows, "speeds": sorted({float(k) for r in safety_rows for k in r["cells"]})}
    return {
        "config": {
            "policies": list(cfg.policies),
            "experts": list(cfg.experts),
            "static_planner": cfg.static_planner,
            "astar_planner": cfg.astar_planner,
            "astar_speed": cfg.astar_speed,
            "hard_count": cfg.hard_count,
            "safety_main": cfg.safety_main,
        },
        "sources": list(sources or []),
        "labels": all_labels,
        "n_trials": len(records),
        "aggregates": aggregates,
        "table1": table1,
        "table2": table2,
        "table3": table3,
        "ablation": ablation,
        "safety": safety if safety_rows else None,
    }


def _model_of(records: Sequence[TrialRecord], label: str) -> Optional[str]:
    for r in records:
        if r.label == label and r.options.get("model") is not None:
            return str(r.options["model"])
    return None


# ----------------------------------------------------------------------------------------------------------
# Markdown


def _md_table(header: List[str], rows: List[List[str]], align: Optional[Sequence[str]] = None) -> str:
    align = align or ["l"] + ["r"] * (len(header) - 1)
    sep = ["---:" if a == "r" else ":---:" if a == "c" else "---" for a in align]
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join(sep) + "|"]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines)


def _safety_suffix(safety: bool, safety_main: bool) -> str:
    """`` (safety on)`` / `` (safety off)`` for a row run otherwise than the tables' main setting, else ``""``."""
    return " (safety %s)" % ("on" if safety else "off") if safety != safety_main else ""


def _row_name(label: str, safety: bool, safety_main: bool) -> str:
    return ("**%s**" % label if label == "lics" else label) + _safety_suffix(safety, safety_main)


def _speed_table_md(t: Dict[str, Any], safety_main: bool, model_col: bool = False) -> str:
    header = ["policy"] + (["model"] if model_col else []) + ["%s m/s" % _fmt_speed(s) for s in t["speeds"]]
    rows = []
    for row in t["rows"]:
        name = _row_name(row["label"], row["safety"], safety_main)
        if row.get("reference"):
            name += " (expert)"
        line = [name]
        if model_col:
            line.append("`%s`" % os.path.basename(row["model"]) if row.get("model") else "–")
        line += [_cell(row["cells"].get(_fmt_speed(s))) for s in t["speeds"]]
        rows.append(line)
    return _md_table(header, rows, ["l"] * (2 if model_col else 1) + ["r"] * len(t["speeds"]))


def _num(v: Optional[float], fmt: str) -> str:
    return "–" if v is None else fmt % v


TABLES = ("table1", "table2", "table3", "ablation", "safety")


def render_markdown(
    report: Dict[str, Any], commands: Optional[Sequence[str]] = None, tables: Sequence[str] = TABLES
) -> str:
    """The tables of ``report`` (:func:`build_report`) as markdown, with the commands that produced them.

    Args:
        report: the report dict.
        commands: command lines to list under the tables (the bench runs and the report itself).
        tables: which tables, of :data:`TABLES` (e.g. only ``table1`` for a README's headline).
    """
    bad = [t for t in tables if t not in TABLES]
    if bad:
        raise ReportError("unknown table(s) %s; choose from %s" % (", ".join(bad), ", ".join(TABLES)))
    report = {k: (v if k not in TABLES or k in tables else None) for k, v in report.items()}
    cfg = report["config"]
    sm = cfg["safety_main"]
    out: List[str] = []
    note = (
        "Cells: success %% / avg time of successes (s) / avg score; per-world averages first, then over worlds; "
        "safety filter %s unless a row says otherwise." % ("on" if sm else "off")
    )
    t1 = report.get("table1")
    if t1:
        n = max((m["n_worlds"] for r in t1["rows"] for m in r["cells"].values() if m), default=0)
        out += [
            "#### Table I — static plan, success %% / avg time (s) / avg score by max speed (%d world%s)"
            % (n, "" if n == 1 else "s"),
            "",
        ]
        out += [_speed_table_md(t1, sm), "", note, ""]
    t2 = report.get("table2")
    if t2:
        out += ["#### Table II — A* global planner at %s m/s" % _fmt_speed(t2["max_v"]), ""]
        rows = [
            [
                _row_name(r["label"], r["safety"], sm),
                _num(r["success_pct"], "%.2f"),
                _num(r["collision_pct"], "%.2f"),
                _num(r["timeout_pct"], "%.2f"),
                _num(r["avg_time_s"], "%.2f"),
                _num(r["avg_score"], "%.4f"),
                "%d / %d" % (r["n_worlds"], r["n_trials"]),
            ]
            for r in t2["rows"]
        ]
        header = ["policy", "success %", "collision %", "timeout %", "avg time (s)", "avg score", "worlds / trials"]
        out += [_md_table(header, rows), ""]
    t3 = report.get("table3")
    if t3 and t3["rows"]:
        plan = "A*" if t3["planner"] == cfg["astar_planner"] else t3["planner"] + " plan"
        out += [
            "#### Table III — the %d hardest world%s (by %s results), %s at %s m/s"
            % (
                t3["count"],
                "" if t3["count"] == 1 else "s",
                " + ".join(t3["ranked_by"]),
                plan,
                _fmt_speed(t3["max_v"]),
            ),
            "",
        ]
        rows = [
            [
                _row_name(r["label"], r["safety"], sm),
                _num(r["success_pct"], "%.2f"),
                _num(r["avg_time_s"], "%.2f"),
                _num(r["avg_score"], "%.4f"),
                "%d / %d" % (r["n_worlds"], r["n_trials"]),
            ]
            for r in t3["rows"]
        ]
        out += [_md_table(["policy", "success %", "avg time (s)", "avg score", "worlds / trials"], rows), ""]
        labs = [r["label"] for r in t3["rows"]]
        wrows = [
            ["%d" % h["world_idx"], _num(h["expert_success_pct"], "%.1f"), _num(h["expert_score"], "%.4f")]
            + [t3["per_world"][str(h["world_idx"])].get(lab) or "–" for lab in labs]
            for h in t3["worlds"]
        ]
        out += [
            "<details><summary>the %d worlds: experts' mean success %% / score over all their runs, and successes "
            "per policy in this setting</summary>" % t3["count"],
            "",
            _md_table(["world", "experts success %", "experts score"] + labs, wrows),
            "",
            "</details>",
            "",
        ]
        if t3["count"] < t3["requested"]:
            out += [
                "(only %d world%s run; Table III keeps all)" % (t3["count"], " was" if t3["count"] == 1 else "s were"),
                "",
            ]
    ab = report.get("ablation")
    if ab:
        out += ["#### Ablation — architecture and noise injection, static plan", ""]
        out += [_speed_table_md(ab, sm, model_col=True), "", note, ""]
    sf = report.get("safety")
    if sf:
        out += ["#### Safety layer on vs off", ""]
        speeds = sf["speeds"]
        rows = []
        for r in sf["rows"]:
            rows.append(
                ["%s · %s" % (r["label"], r["planner"]), "on" if r["safety"] else "off"]
                + [_cell(r["cells"].get(_fmt_speed(s))) for s in speeds]
            )
        header = ["policy · plan", "safety"] + ["%s m/s" % _fmt_speed(s) for s in speeds]
        out += [_md_table(header, rows, ["l", "l"] + ["r"] * len(speeds)), ""]
        out += ["Cells: success % / avg time (s) / avg score.", ""]
    if commands:
        out += ["Produced by:", "", "```bash"] + list(commands) + ["```", ""]
    return "\n".join(out).rstrip() + "\n"


# ----------------------------------------------------------------------------------------------------------
# Plots


_COLOURS = {"lics": "#d62728", "fsmt": "#1f77b4", "dwa": "#2ca02c", "goal": "#7f7f7f"}
_EXTRA = ["#9467bd", "#ff7f0e", "#8c564b", "#e377c2", "#17becf", "#bcbd22", "#393b79", "#637939"]


def plot_speed_sweep(report: Dict[str, Any], path: str, title: Optional[str] = None) -> Optional[str]:
    """Success %, avg time and avg score against max speed, one line per policy (static plan), 3 panels, PNG.

    Uses Table I's rows plus the ablation's. Returns the written path, or None when there is no static-plan
    speed sweep in the report.
    """
    rows: List[Dict[str, Any]] = []
    seen = set()
    for t in (report.get("table1"), report.get("ablation")):
        for r in (t or {}).get("rows", []):
            if r["label"] not in seen:
                seen.add(r["label"])
                rows.append(r)
    if not rows:
        return None
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    panels = [("success_pct", "success [%]"), ("avg_time_s", "avg time of successes [s]"), ("avg_score", "avg score")]
    fig, axes = plt.subplots(1, 3, figsize=(15.0, 4.4))
    try:
        extra = iter(_EXTRA)
        experts = set(report["config"]["experts"])
        for r in rows:
            lab = r["label"]
            col = _COLOURS.get(lab) or next(extra, None) or "#000000"
            sp = sorted(float(k) for k, m in r["cells"].items() if m)
            for ax, (key, _) in zip(axes, panels):
                ys = [r["cells"][_fmt_speed(s)][key] for s in sp]
                xs = [s for s, y in zip(sp, ys) if y is not None]
                ys = [y for y in ys if y is not None]
                if not xs:
                    continue
                ax.plot(
                    xs,
                    ys,
                    marker="o" if lab not in experts else "s",
                    ms=6,
                    lw=2.4 if lab == "lics" else 1.7,
                    ls="--" if lab in experts else "-",
                    color=col,
                    label=lab + _safety_suffix(r["safety"], report["config"]["safety_main"]),
                    zorder=4 if lab == "lics" else 3,
                )
        all_speeds = sorted({float(k) for r in rows for k, m in r["cells"].items() if m})
        for ax, (_key, ylabel) in zip(axes, panels):
            ax.set_xticks(all_speeds)
            ax.set_xlabel("max speed [m/s]")
            ax.set_ylabel(ylabel)
            ax.grid(True, color="#dddddd", lw=0.6)
            ax.spines["top"].set_visible(False)
            ax.spines["right"].set_visible(False)
        axes[0].set_ylim(top=101.0)
        handles, labels = axes[0].get_legend_handles_labels()
        fig.legend(handles, labels, loc="lower center", ncol=min(8, len(labels)), frameon=False, fontsize=10)
        n = max((m["n_worlds"] for r in rows for m in r["cells"].values() if m), default=0)
        fig.suptitle(title or "Static plan, %d worlds: success, time and score against max speed" % n, fontsize=13)
        fig.tight_layout(rect=(0.0, 0.08, 1.0, 0.95))
        return _save_fig(fig, path)
    finally:
        plt.close(fig)


def _save_fig(fig, path: str, dpi: int = 130) -> str:
    folder = os.path.dirname(os.path.abspath(path))
    os.makedirs(folder, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=".plot.", suffix=".png", dir=folder)
    os.close(fd)
    try:
        fig.savefig(tmp, dpi=dpi, format="png", bbox_inches="tight")
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return path


# ----------------------------------------------------------------------------------------------------------
# Trajectories


def rerun_trial(record: TrialRecord, worlds: Optional[str] = None, world_loader: Optional[Callable] = None):
    """Runs a recorded trial again (deterministic from its seed) to get its trajectory.

    Args:
        record: the trial; its policy, options, planner, speeds, seed, execution noise, timeout and safety
            setting are reused.
        worlds: the world folder (default: the folder the bench recorded).
        world_loader: ``f(world_idx) -> World`` instead of a folder (tests, generated worlds).

    Returns:
        ``(world, TrialResult)``.

    Raises:
        ReportError: the world cannot be found or the trial cannot be set up.
    """
    from lics.barn import BarnError, TrialConfig, run_trial
    from lics.planning.base import make_planner
    from lics.policies import make_policy
    from lics.world import WorldError, load_world

    try:
        if world_loader is not None:
            world = world_loader(record.world_idx)
        else:
            folder = worlds or _world_folder(record)
            if not folder:
                raise ReportError(
                    "trial %s/%d: the results do not say which world folder was run; pass --worlds DIR"
                    % (record.label, record.world_idx)
                )
            world = load_world(folder, record.world_idx)
        policy = make_policy(record.policy, max_v=record.max_v, max_w=record.max_w, **record.options)
        planner = make_planner(record.planner, **record.planner_options)
        safety = None
        if record.safety:
            from lics.safety import SafetyCheck

            safety = SafetyCheck()
        cfg = TrialConfig(
            max_v=record.max_v,
            max_w=record.max_w,
            seed=max(0, record.seed),
            exec_noise=record.exec_noise,
            timeout=record.trial_timeout,
        )
        return world, run_trial(world, policy, planner, cfg, safety=safety)
    except (WorldError, BarnError, ValueError, ImportError, OSError) as exc:
        if isinstance(exc, ReportError):
            raise
        raise ReportError("cannot re-run %s on world %d: %s" % (record.label, record.world_idx, exc)) from None


def trajectory_grid(
    records: Sequence[TrialRecord],
    report: Dict[str, Any],
    path: str,
    policies: Optional[Sequence[str]] = None,
    worlds: Optional[Sequence[int]] = None,
    speed: Optional[float] = None,
    planner: Optional[str] = None,
    world_dir: Optional[str] = None,
    world_loader: Optional[Callable] = None,
    ncols: int = 3,
    rerun: bool = True,
) -> Optional[Dict[str, Any]]:
    """A grid of example trajectories: rows = worlds, columns = policies (trial 0 of each), one PNG.

    Defaults: the first 3 of the report's Table I policies, the 2 hardest worlds of Table III (else the first
    two worlds), the static plan at the highest speed all of them ran. Each drawn trial is re-run with
    :func:`rerun_trial` (full-rate trajectory and speeds; deterministic from the recorded seed, and checked
    against the recorded outcome and time — a panel whose re-run differs says so); with ``rerun=False`` a
    trajectory the bench stored (``--store-trajectories``) is drawn as is and only the others are re-run.

    Returns:
        ``{"path", "planner", "max_v", "panels": [{"label", "world_idx", "trial", "outcome", "recorded_outcome",
        "rerun", "reproduced"}]}``, or None when there is nothing to draw.
    """
    from lics.sim.render import TrialPanel, render_grid_png

    planner = planner or report["config"]["static_planner"]
    sm = report["config"]["safety_main"]
    cand = [r for r in records if r.planner == planner]
    if not cand:
        return None
    t1 = report.get("table1") or {}
    default_pols = [r["label"] for r in t1.get("rows", [])] or sorted({r.label for r in cand})
    pols = [p for p in (policies or default_pols[:ncols]) if any(r.label == p for r in cand)]
    if not pols:
        return None
    if speed is None:
        common = None
        for p in pols:
            s = {round(r.max_v, _SPEED_DECIMALS) for r in cand if r.label == p}
            common = s if common is None else common & s
        if not common:
            return None
        speed = max(common)
    speed = round(float(speed), _SPEED_DECIMALS)
    if worlds is None:
        t3 = report.get("table3") or {}
        hard = [h["world_idx"] for h in t3.get("worlds", [])]
        have = sorted({r.world_idx for r in cand if round(r.max_v, _SPEED_DECIMALS) == speed})
        worlds = [w for w in hard if w in have][:2] or have[:2]
    panels = []
    info = []
    for w in worlds:
        for p in pols:
            rs = [r for r in cand if r.label == p and r.world_idx == w and round(r.max_v, _SPEED_DECIMALS) == speed]
            rs.sort(key=lambda r: (r.safety != sm, r.trial))
            if not rs:
                log.warning("no %s trial on world %d at %.2f m/s to draw", p, w, speed)
                continue
            rec = rs[0]
            again = rerun or rec.trajectory is None
            if again:
                world, res = rerun_trial(rec, world_dir, world_loader)
                outcome, reproduced = res.outcome, res.outcome == rec.outcome and abs(res.time - rec.time) < 0.06
            else:
                world = world_loader(w) if world_loader is not None else _load(world_dir or _world_folder(rec), w)
                res, outcome, reproduced = _StoredTrial(rec), rec.outcome, True
            title = "%s · world %d · %s m/s%s" % (p, w, _fmt_speed(speed), "" if reproduced else " (re-run differs)")
            panels.append(TrialPanel(world=world, result=res, title=title))
            info.append(
                {
                    "label": p,
                    "world_idx": int(w),
                    "trial": rec.trial,
                    "seed": rec.seed,
                    "outcome": outcome,
                    "recorded_outcome": rec.outcome,
                    "time_s": _r(res.time, 2),
                    "recorded_time_s": _r(rec.time, 2),
                    "rerun": again,
                    "reproduced": bool(reproduced),
                }
            )
    if not panels:
        return None
    render_grid_png(
        panels,
        path,
        ncols=len(pols),
        suptitle="Example trajectories: %s plan at %s m/s (trial 0; colour = speed)" % (planner, _fmt_speed(speed)),
    )
    return {"path": path, "planner": planner, "max_v": speed, "panels": info}


def _world_folder(rec: TrialRecord) -> Optional[str]:
    """The world folder of a record: as recorded, else relative to the results folder, else ``SOURCE/worlds``."""
    if rec.worlds and os.path.isdir(rec.worlds):
        return rec.worlds
    base = rec.source if os.path.isdir(rec.source) else os.path.dirname(rec.source)
    for cand in ([os.path.join(base, rec.worlds)] if rec.worlds else []) + [os.path.join(base, "worlds")]:
        if os.path.isdir(cand):
            return cand
    return rec.worlds


class _StoredTrial:
    """A recorded trial with a stored trajectory, as :func:`lics.sim.render.draw_trial` reads it."""

    def __init__(self, rec: TrialRecord) -> None:
        traj = np.asarray(rec.trajectory, dtype=np.float64).reshape(-1, 3)
        # rows may be every k-th control step: spread the trial's steps (20 Hz) over the stored rows
        dt = (rec.steps / 20.0) / max(1, traj.shape[0] - 1) if rec.steps > 0 else 0.05
        d = np.hypot(*np.diff(traj[:, :2], axis=0).T) / max(dt, 1e-6) if traj.shape[0] > 1 else np.zeros(0)
        v = np.concatenate([d[:1], d]) if d.size else np.zeros(traj.shape[0])
        self.trajectory = traj
        self.velocities = np.stack([v, np.zeros_like(v)], axis=1)
        self.time = rec.time
        self.nav_metric = rec.nav_metric
        self.outcome = rec.outcome
        self.collision_point = rec.collision_point


def _load(folder: Optional[str], idx: int):
    from lics.world import WorldError, load_world

    if not folder:
        raise ReportError("the results do not say which world folder was run; pass --worlds DIR")
    try:
        return load_world(folder, idx)
    except WorldError as exc:
        raise ReportError(str(exc)) from None


# ----------------------------------------------------------------------------------------------------------
# Model card and output


def replace_section(text: str, name: str, body: str) -> str:
    """Replaces what lies between ``<!-- BEGIN name -->`` and ``<!-- END name -->`` with ``body``.

    The markers stay; everything outside them is kept byte for byte. When the markers are missing they are
    appended at the end (after one blank line).

    Raises:
        ReportError: only one of the two markers, or the END marker before the BEGIN marker, or a marker
            twice.
    """
    if not re.match(r"^[A-Za-z0-9_.\-]+$", name):
        raise ReportError("section name %r may use letters, digits and _ . - only" % name)
    begin, end = MARKER_BEGIN % name, MARKER_END % name
    nb, ne = text.count(begin), text.count(end)
    body = body.rstrip("\n") + "\n"
    if nb == 0 and ne == 0:
        sep = "" if not text else ("\n" if text.endswith("\n") else "\n\n")
        if text.endswith("\n") and not text.endswith("\n\n"):
            sep = "\n"
        return text + sep + begin + "\n" + body + end + "\n"
    if nb != 1 or ne != 1:
        raise ReportError("the model card must hold %s and %s once each (found %d and %d)" % (begin, end, nb, ne))
    i, j = text.index(begin), text.index(end)
    if j < i:
        raise ReportError("%s comes before %s in the model card" % (end, begin))
    return text[: i + len(begin)] + "\n" + body + text[j:]


def write_report(
    records: Sequence[TrialRecord],
    sources: List[Dict[str, Any]],
    out: str,
    config: Optional[ReportConfig] = None,
    command: str = "",
    grid: Optional[Dict[str, Any]] = None,
    model_card: Optional[str] = None,
    section: str = "results",
    assets: Optional[str] = None,
    card_tables: Sequence[str] = TABLES,
    readme: Optional[str] = None,
    readme_tables: Sequence[str] = ("table1",),
) -> Dict[str, Any]:
    """Builds the report and writes ``out/report.json``, ``out/tables.md``, ``out/speed_sweep.png`` and
    ``out/trajectories.png``; optionally fills the model card's section.

    Args:
        records, sources: from :func:`load_results`.
        out: output folder.
        config: table settings.
        command: this report's command line (kept in the JSON and listed under the tables).
        grid: keyword arguments of :func:`trajectory_grid` (``policies``, ``worlds``, ``speed``, ``planner``,
            ``world_dir``, ``world_loader``, ``rerun``), or None to skip the trajectory grid. ``{}`` = defaults.
        model_card: markdown file whose ``section`` is replaced with the tables, the plots and the commands.
        section: the marker name in the model card.
        assets: with ``model_card``: folder that receives a copy of ``report.json``, ``tables.md`` and the PNGs,
            which the card links to (default: a folder named ``section`` next to the model card, so the card
            never points into an ignored build folder); ``""`` = link to ``out`` itself.
        card_tables: the tables that go into the model card's section (``tables.md`` always has all of them).
        readme: with ``model_card``: a second markdown file (the README) whose ``section`` gets ``readme_tables``
            and the speed-sweep plot, linked to the same copies.
        readme_tables: the tables for ``readme`` (default the headline, Table I).

    Returns:
        The report dict (as written to ``report.json``).
    """
    import shutil

    t0 = _time.time()
    bad = [t for t in list(card_tables) + list(readme_tables) if t not in TABLES]
    if bad:
        raise ReportError("unknown table(s) %s; choose from %s" % (", ".join(bad), ", ".join(TABLES)))
    report = build_report(records, config, sources)
    os.makedirs(out, exist_ok=True)
    report["command"] = command
    report["created"] = _time.strftime("%Y-%m-%dT%H:%M:%SZ", _time.gmtime())
    files: Dict[str, str] = {}
    sweep = plot_speed_sweep(report, os.path.join(out, "speed_sweep.png"))
    if sweep:
        files["speed_sweep"] = sweep
    if grid is not None:
        g = trajectory_grid(records, report, os.path.join(out, "trajectories.png"), **grid)
        if g:
            report["trajectories"] = g
            files["trajectories"] = g["path"]
    commands = [s["command"] for s in sources if s.get("command")]
    missing = [s["path"] for s in sources if not s.get("command")]
    if missing:
        commands += ["# (no command recorded in %s)" % p for p in missing]
    if command:
        commands.append(command)
    md = render_markdown(report, commands)
    files["tables"] = os.path.join(out, "tables.md")
    files["report"] = os.path.join(out, "report.json")
    atomic_write_text(files["tables"], md)
    text = None
    if model_card:
        try:
            text = ""
            if os.path.exists(model_card):
                with open(model_card) as f:
                    text = f.read()
        except OSError as exc:
            raise ReportError("cannot read %s: %s" % (model_card, exc)) from None
        readme_text = None
        if readme:
            try:
                with open(readme) as f:
                    readme_text = f.read()
            except OSError as exc:
                raise ReportError("cannot read %s: %s" % (readme, exc)) from None
            files["readme"] = readme
        card_dir = os.path.dirname(os.path.abspath(model_card))
        target = os.path.join(card_dir, section) if assets is None else (assets or out)
        report["model_card"] = {"path": model_card, "section": section, "assets": target}
        files["model_card"] = model_card
    report["files"] = files
    report["wall_s"] = round(_time.time() - t0, 2)
    atomic_write_text(files["report"], json.dumps(report, indent=1, sort_keys=False, allow_nan=False) + "\n")
    if model_card and text is not None:
        target = report["model_card"]["assets"]
        if os.path.abspath(target) != os.path.abspath(out):
            os.makedirs(target, exist_ok=True)
            for key in ("report", "tables", "speed_sweep", "trajectories"):
                if key in files:
                    shutil.copyfile(files[key], os.path.join(target, os.path.basename(files[key])))

        def section_body(card: str, tables: Sequence[str], grid_png: bool) -> str:
            rel = os.path.relpath(os.path.abspath(target), os.path.dirname(os.path.abspath(card)))
            body = (md if tuple(tables) == TABLES else render_markdown(report, commands, tables)).rstrip("\n")
            if sweep:
                body += "\n\n![success, time and score against max speed](%s)" % os.path.join(rel, "speed_sweep.png")
            if grid_png and "trajectories" in files:
                body += "\n\n![example trajectories](%s)" % os.path.join(rel, "trajectories.png")
            return "_Generated by `lics report` on %s; every number is in `%s`._\n\n%s\n" % (
                report["created"],
                os.path.join(rel, "report.json"),
                body,
            )

        atomic_write_text(model_card, replace_section(text, section, section_body(model_card, card_tables, True)))
        if readme and readme_text is not None:
            atomic_write_text(readme, replace_section(readme_text, section, section_body(readme, readme_tables, False)))
    return report
