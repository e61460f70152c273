"""The report's tables: aggregates per variant, the paper's tables as JSON (:func:`build_report`) and markdown."""

from __future__ import annotations

import logging
import math
import os
from dataclasses import dataclass
from typing import Any, Dict, Iterable, List, Optional, Sequence, Tuple

import numpy as np

from lics.barn import aggregate
from lics.report.records import _SPEED_DECIMALS, ReportError, TrialRecord, Variant, _fmt_speed

log = logging.getLogger("lics.report")

# rows of the tables, in order: the shipped chain, the paper's two configurations, the released weights, experts
DEFAULT_POLICIES = ("lics", "lics_paper", "lics_paper_safety", "lics_release", "fsmt", "dwa")
DEFAULT_EXPERTS = ("fsmt", "dwa")
# ----------------------------------------------------------------------------------------------------------
# Aggregation and tables


@dataclass(frozen=True)
class ReportConfig:
    """What goes into the tables.

    Attributes:
        policies: rows of Tables I–III, in order (labels not present are skipped; when none is present,
            every label).
        experts: the labels whose results define the hardest worlds (and the ablation's reference rows).
        reference_planner: planner name of Table I and the ablation (the world's reference path, the paper's
            "static" plan).
        straight_planner: planner name of the straight-segment table (harder than the paper's setting).
        astar_planner: planner name of Table II / III.
        astar_speed: max speed of Table II / III, m/s.
        hard_count: how many hardest worlds Table III keeps (16).
        safety_main: the safety setting of Tables I–III and the ablation (False = off).
    """

    policies: Tuple[str, ...] = DEFAULT_POLICIES
    experts: Tuple[str, ...] = DEFAULT_EXPERTS
    reference_planner: str = "reference"
    straight_planner: str = "straight"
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
    dynamics = sorted({r.dynamics for r in records})
    if len(dynamics) > 1:
        raise ReportError("the results mix robot dynamics (%s): report one at a time (lics report --dynamics NAME)"
                          % ", ".join(dynamics))
    every = list(records)
    dyna_records = [r for r in every if r.protocol == "dynabarn"]
    records = [r for r in every if r.protocol != "dynabarn"]  # the BARN tables: the static worlds' trials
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

    table1 = speed_table(main, cfg.reference_planner)
    straight = speed_table(main, cfg.straight_planner)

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

    # Table III: the hardest worlds in the Table II setting (reference path at that speed if no A* run)
    table3 = None
    experts = [e for e in cfg.experts if e in all_labels]
    if experts:
        hard = hardest_worlds(records, experts, cfg.hard_count)
        hard_set = {h["world_idx"] for h in hard}
        planner = cfg.astar_planner
        if not any(v.planner == planner and v.max_v == round(cfg.astar_speed, _SPEED_DECIMALS) for v in groups):
            planner = cfg.reference_planner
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

    # Ablation: every label that is not an expert (reference path), experts as reference rows
    learned = _ordered_labels([x for x in all_labels if x not in cfg.experts], cfg.policies)
    ablation = None
    if learned and (len(learned) > 1 or learned[0] not in cfg.policies):
        ablation = speed_table(learned + experts, cfg.reference_planner)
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
    out = {
        "config": {
            "policies": list(cfg.policies),
            "experts": list(cfg.experts),
            "reference_planner": cfg.reference_planner,
            "straight_planner": cfg.straight_planner,
            "astar_planner": cfg.astar_planner,
            "astar_speed": cfg.astar_speed,
            "hard_count": cfg.hard_count,
            "safety_main": cfg.safety_main,
        },
        "sources": list(sources or []),
        "dynamics": dynamics[0],
        "dynamics_spec": next((r.dynamics_spec for r in records if r.dynamics_spec), None),
        "labels": sorted({r.label for r in every}),
        "n_trials": len(every),
        "aggregates": aggregates,
        "table1": table1,
        "straight": straight,
        "table2": table2,
        "table3": table3,
        "ablation": ablation,
        "safety": safety if safety_rows else None,
        "human": {"label": HUMAN_LABEL, "present": HUMAN_LABEL in all_labels, "note": HUMAN_NOTE},
    }
    if dyna_records:  # only then: a BARN report keeps its keys
        out["dynabarn"] = dynabarn_table(dyna_records, cfg)
    return out


DYNABARN_SCORE_NOTE = (
    "score = the intended one, 1[success] · T* / clip(T, 2T*, 8T*) with T* = 10 s (20 m at 2 m/s); the harness's "
    "run.py scores every success 0.125 (its path length is -31 m: it mixes the relative goal with the absolute "
    "spawn), shown as the harness score and written so in out.txt"
)
DYNABARN_KIND_NOTE = (
    "collision kind: robot = the robot's contact point moved toward the obstacle faster than 0.05 m/s at contact "
    "(it drove into it); obstacle = it stood, turned away or backed off and an obstacle drove into it"
)


def dynabarn_table(records: Sequence[TrialRecord], config: Optional[ReportConfig] = None) -> Dict[str, Any]:
    """The DynaBARN section of the report: per (label, planner, speed, safety) success / collision / timeout /
    mean time / intended and harness score, the collision kinds, and per speed how many (world, trial seed)
    cases at least one policy survived (reached the goal): the upper bound of what choosing a policy per case
    could reach.

    Returns:
        ``{"score", "collision_kind", "speeds", "rows": [metrics + label, planner, max_v, safety,
        harness_avg_score, collisions, collisions_robot, collisions_obstacle, collisions_wall], "survived":
        {speed: {"cases", "survived", "survived_pct", "labels"}}}``.
    """
    cfg = (config or ReportConfig()).check()
    groups = _group(records)
    order = _ordered_labels({v.label for v in groups}, cfg.policies)
    rows = []
    for v in sorted(groups, key=lambda v: (order.index(v.label), v.planner, v.max_v, v.safety)):
        rs = groups[v]
        by_world: Dict[int, List[float]] = {}
        for r in rs:
            by_world.setdefault(r.world_idx, []).append(float(r.harness_nav_metric or 0.0) if r.success else 0.0)
        coll = [r for r in rs if r.collided]
        rows.append(dict(
            _metrics(rs),
            label=v.label,
            planner=v.planner,
            max_v=v.max_v,
            safety=v.safety,
            harness_avg_score=_r(float(np.mean([np.mean(x) for x in by_world.values()])), 4),
            collisions=len(coll),
            collisions_robot=sum(1 for r in coll if r.collision_kind == "robot"),
            collisions_obstacle=sum(1 for r in coll if r.collision_kind == "obstacle"),
            collisions_wall=sum(1 for r in coll if r.collision_moving is False),
        ))
    survived: Dict[str, Dict[str, Any]] = {}
    for sp in sorted({v.max_v for v in groups}):
        cases: Dict[Tuple[int, int], bool] = {}
        labels = set()
        for r in records:
            if round(r.max_v, _SPEED_DECIMALS) != sp:
                continue
            labels.add(r.label)
            key = (r.world_idx, r.seed if r.seed >= 0 else r.trial)
            cases[key] = cases.get(key, False) or bool(r.success)
        n_ok = sum(cases.values())
        survived[_fmt_speed(sp)] = {
            "cases": len(cases),
            "survived": int(n_ok),
            "survived_pct": _r(100.0 * n_ok / len(cases), 2) if cases else None,
            "labels": _ordered_labels(labels, cfg.policies),
        }
    return {
        "score": DYNABARN_SCORE_NOTE,
        "collision_kind": DYNABARN_KIND_NOTE,
        "speeds": sorted({v.max_v for v in groups}),
        "rows": rows,
        "survived": survived,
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
    name = "**%s**" % label if label == "lics" else label
    if label in ROW_NOTES:
        name += " (%s)" % ROW_NOTES[label]
    return name + _safety_suffix(safety, safety_main)


def _human_row(report: Dict[str, Any], cells: int) -> Optional[List[str]]:
    """The empty LiCS-man row (a table row of ``cells`` value columns), or None when its results are present."""
    h = report.get("human") or {}
    if not h or h.get("present"):
        return None
    return ["%s (LiCS-man: %s)" % (h["label"], h["note"])] + ["–"] * cells


def _speed_table_md(t: Dict[str, Any], safety_main: bool, model_col: bool = False,
                    human: Optional[List[str]] = None) -> str:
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
    if human:
        rows.append(human[:1] + (["–"] if model_col else []) + human[1:])
    return _md_table(header, rows, ["l"] * (2 if model_col else 1) + ["r"] * len(t["speeds"]))


def _num(v: Optional[float], fmt: str) -> str:
    return "–" if v is None else fmt % v


TABLES = ("table1", "straight", "table2", "table3", "ablation", "safety")

# the paper's LiCS-man row: the network trained on a person's joystick / keyboard demonstrations
HUMAN_LABEL = "lics_human"
HUMAN_NOTE = "needs a person's demonstrations, see docs/human-demonstrations.md; bench it as lics_human"
ROW_NOTES = {
    "lics": "shipped chain",
    "lics_paper": "network alone, the paper's configuration",
    "lics_paper_safety": "network + the paper's safety check, no steering",
    "lics_release": "the authors' released weights, their run-time rules",
}


def _dynabarn_md(db: Dict[str, Any], safety_main: bool) -> List[str]:
    n = max((r["n_worlds"] for r in db["rows"]), default=0)
    out = [
        "#### DynaBARN — moving obstacles (the harness's worlds 300–359, its protocol), %d world%s"
        % (n, "" if n == 1 else "s"),
        "",
    ]
    header = ["policy", "plan", "max speed", "success %", "collision %", "timeout %", "mean time (s)",
              "score (intended, T* = 10 s)", "harness score", "collisions: robot moved in / hit by obstacle",
              "worlds / trials"]
    rows = [
        [
            r["label"] + (" +safety" if r["safety"] else ""),
            r["planner"],
            "%s m/s" % _fmt_speed(r["max_v"]),
            _num(r["success_pct"], "%.2f"),
            _num(r["collision_pct"], "%.2f"),
            _num(r["timeout_pct"], "%.2f"),
            _num(r["avg_time_s"], "%.2f"),
            _num(r["avg_score"], "%.4f"),
            _num(r["harness_avg_score"], "%.4f"),
            "%d / %d%s" % (r["collisions_robot"], r["collisions_obstacle"],
                           " (%d with a wall)" % r["collisions_wall"] if r["collisions_wall"] else ""),
            "%d / %d" % (r["n_worlds"], r["n_trials"]),
        ]
        for r in db["rows"]
    ]
    out += [_md_table(header, rows, ["l", "l"] + ["r"] * (len(header) - 2)), ""]
    out += ["Mean time: of the successes. " + db["score"][0].upper() + db["score"][1:] + ". "
            + db["collision_kind"][0].upper() + db["collision_kind"][1:] + ".", ""]
    surv = db.get("survived") or {}
    if surv:
        out += ["Trials any policy survived (a (world, trial seed) case counts when at least one policy reached the "
                "goal in it: the upper bound of what picking the best policy per case could reach):", ""]
        srows = [["%s m/s" % k, "%d / %d" % (v["survived"], v["cases"]), _num(v["survived_pct"], "%.2f"),
                  ", ".join(v["labels"])] for k, v in surv.items()]
        out += [_md_table(["max speed", "survived / cases", "%", "policies"], srows, ["l", "r", "r", "l"]), ""]
    return out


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
            "#### Table I — the world's reference path (the paper's static plan), success %% / avg time (s) / "
            "avg score by max speed (%d world%s)" % (n, "" if n == 1 else "s"),
            "",
        ]
        out += [_speed_table_md(t1, sm, human=_human_row(report, len(t1["speeds"]))), "", note, ""]
    ts = report.get("straight")
    if ts:
        n = max((m["n_worlds"] for r in ts["rows"] for m in r["cells"].values() if m), default=0)
        out += [
            "#### Straight start-goal segment — harder than the paper's setting (the plan runs through walls a "
            "reactive planner cannot see around), success %% / avg time (s) / avg score (%d world%s)"
            % (n, "" if n == 1 else "s"),
            "",
        ]
        out += [_speed_table_md(ts, sm, human=_human_row(report, len(ts["speeds"]))), "", note, ""]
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
        human = _human_row(report, 6)
        if human:
            rows.append(human)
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
        out += ["#### Ablation — architecture and noise injection, reference path", ""]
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
    db = report.get("dynabarn")
    if db:
        out += _dynabarn_md(db, sm)
    if commands:
        out += ["Produced by:", "", "```bash"] + list(commands) + ["```", ""]
    dyn = report.get("dynamics")
    if dyn:  # every table says which robot it was run on
        spec = report.get("dynamics_spec") or {}
        values = ", ".join("%s %g" % (k, spec[k]) for k in ("latency", "tau_v", "tau_w", "w_gain", "scan_latency")
                           if isinstance(spec.get(k), (int, float)))
        label = " — robot dynamics `%s`%s" % (dyn, " (%s)" % values if values else "")
        out = [line + label if line.startswith("#### ") else line for line in out]
    return "\n".join(out).rstrip() + "\n"

