"""Simulator calibration against a Gazebo harness log: the same policy, planner and speed, compared per world.

A harness log is the BARN ``run.py`` output: one line per trial, ``world_idx success collided timeout time
nav_metric`` (``../shared/peer/gazebo_out_lics_release.txt`` is the authors' released weights in Gazebo, A* /
move_base at 1.5 m/s, 10 trials on each of the 50 test worlds). :func:`calibrate` runs the policy in the
package's simulator on the log's worlds (through :func:`lics.bench.run_bench`, the benchmark's trial protocol)
and compares, per world: success and collision rates, the mean time of successes, their ratio sim / Gazebo
(its median and 10th–90th percentiles), the Pearson correlation of the per-world mean times, and the worlds that
disagree (success rates apart by at least ``disagree_success``, or a time ratio outside ``1 ± disagree_ratio``).

``subset_worlds(log, n)`` picks ``n`` worlds spread over the log's range of times (a small check that still
spans easy and hard worlds; what the fidelity test runs).
"""

from __future__ import annotations

import logging
import math
import os
from dataclasses import dataclass, field
from typing import Any, Dict, List, Optional, Sequence

import numpy as np

__all__ = [
    "CalibrationConfig",
    "CalibrationError",
    "HarnessTrial",
    "calibrate",
    "compare",
    "fit_dynamics",
    "fit_objective",
    "parse_fit_grid",
    "render_fit_markdown",
    "parse_harness_log",
    "per_world",
    "plot_calibration",
    "render_markdown",
    "subset_worlds",
]


LOG_FIT = logging.getLogger(__name__ + ".fit")


class CalibrationError(ValueError):
    """An unreadable harness log, or a comparison with nothing to compare."""


@dataclass(frozen=True)
class HarnessTrial:
    """One result line ``world_idx success collided timeout time nav_metric``."""

    world_idx: int
    success: bool
    collided: bool
    timeout: bool
    time: float
    nav_metric: float


def parse_harness_log(path: str) -> List[HarnessTrial]:
    """The trials of a harness log (blank lines and ``#`` comments skipped).

    Raises:
        CalibrationError: a line that is not six numbers, naming the file and line.
    """
    out = []
    try:
        with open(path) as f:
            lines = f.read().splitlines()
    except OSError as exc:
        raise CalibrationError("cannot read harness log %s: %s" % (path, exc)) from None
    for n, line in enumerate(lines, 1):
        s = line.strip()
        if not s or s.startswith("#"):
            continue
        parts = s.split()
        try:
            if len(parts) != 6:
                raise ValueError("%d fields" % len(parts))
            w, ok, col, to = (int(float(p)) for p in parts[:4])
            out.append(HarnessTrial(w, bool(ok), bool(col), bool(to), float(parts[4]), float(parts[5])))
        except ValueError as exc:
            raise CalibrationError("%s:%d: %r is not 'world_idx success collided timeout time nav_metric' (%s)"
                                   % (path, n, line, exc)) from None
    if not out:
        raise CalibrationError("harness log %s has no trial lines" % path)
    return out


def per_world(trials: Sequence[Any]) -> Dict[int, Dict[str, Any]]:
    """Per world: ``trials, success, collision`` (rates) and ``time`` (mean of successes, None if none)."""
    by: Dict[int, List[Any]] = {}
    for t in trials:
        by.setdefault(int(t.world_idx), []).append(t)
    out = {}
    for w, ts in sorted(by.items()):
        times = [float(t.time) for t in ts if t.success]
        out[w] = {
            "trials": len(ts),
            "success": float(np.mean([bool(t.success) for t in ts])),
            "collision": float(np.mean([bool(t.collided) for t in ts])),
            "time": float(np.mean(times)) if times else None,
        }
    return out


def subset_worlds(trials: Sequence[HarnessTrial], count: int) -> List[int]:
    """``count`` worlds of the log spread evenly over its sorted per-world mean times (worlds with successes)."""
    pw = per_world(trials)
    timed = sorted((v["time"], w) for w, v in pw.items() if v["time"] is not None)
    if count >= len(timed):
        return sorted(w for _, w in timed)
    picks = np.unique(np.round(np.linspace(0, len(timed) - 1, count)).astype(int))
    return sorted(timed[i][1] for i in picks)


def _r(x: Optional[float], nd: int = 4) -> Optional[float]:
    return None if x is None or not math.isfinite(x) else round(float(x), nd)


def compare(sim: Sequence[Any], gazebo: Sequence[Any], disagree_success: float = 0.5,
            disagree_ratio: float = 0.1) -> Dict[str, Any]:
    """The comparison of simulator trials with the log's, on the worlds both ran.

    Both sequences hold objects with ``world_idx success collided time`` (:class:`HarnessTrial`, bench records
    wrapped, :class:`lics.barn.TrialResult`).

    Returns:
        ``{"worlds", "sim", "gazebo"}`` (success / collision % and mean time over the common worlds),
        ``"time_ratio": {median, p10, p90, n}``, ``"time_correlation"`` (Pearson, per-world mean times),
        ``"per_world"`` rows and ``"disagree"`` (the worlds that disagree, with why).
    """
    s_pw, g_pw = per_world(sim), per_world(gazebo)
    common = sorted(set(s_pw) & set(g_pw))
    if not common:
        raise CalibrationError("the simulator and the log share no world (sim %s, log %s)"
                               % (sorted(s_pw)[:5], sorted(g_pw)[:5]))
    rows, ratios, st, gt, disagree = [], [], [], [], []
    for w in common:
        s, g = s_pw[w], g_pw[w]
        ratio = s["time"] / g["time"] if s["time"] is not None and g["time"] else None
        row = {"world_idx": w, "sim_success": _r(s["success"]), "gazebo_success": _r(g["success"]),
               "sim_collision": _r(s["collision"]), "gazebo_collision": _r(g["collision"]),
               "sim_time": _r(s["time"], 3), "gazebo_time": _r(g["time"], 3), "time_ratio": _r(ratio),
               "sim_trials": s["trials"], "gazebo_trials": g["trials"]}
        rows.append(row)
        if ratio is not None:
            ratios.append(ratio)
            st.append(s["time"])
            gt.append(g["time"])
        why = []
        if abs(s["success"] - g["success"]) >= disagree_success:
            why.append("success %.0f %% vs %.0f %%" % (100 * s["success"], 100 * g["success"]))
        if ratio is not None and abs(ratio - 1.0) > disagree_ratio:
            why.append("time ratio %.3f" % ratio)
        if why:
            disagree.append({"world_idx": w, "why": "; ".join(why)})

    def side(pw: Dict[int, Dict[str, Any]]) -> Dict[str, Any]:
        n = sum(pw[w]["trials"] for w in common)
        succ = sum(pw[w]["success"] * pw[w]["trials"] for w in common) / n
        coll = sum(pw[w]["collision"] * pw[w]["trials"] for w in common) / n
        times = [pw[w]["time"] for w in common if pw[w]["time"] is not None]
        return {"trials": n, "success_pct": _r(100 * succ, 2), "collision_pct": _r(100 * coll, 2),
                "mean_time_s": _r(float(np.mean(times)) if times else None, 3)}

    corr = None
    if len(st) >= 3 and np.std(st) > 0 and np.std(gt) > 0:
        corr = float(np.corrcoef(st, gt)[0, 1])
    q = np.percentile(ratios, [10, 50, 90]) if ratios else [None] * 3
    return {
        "worlds": common,
        "sim": side(s_pw),
        "gazebo": side(g_pw),
        "time_ratio": {"median": _r(q[1]), "p10": _r(q[0]), "p90": _r(q[2]), "n": len(ratios)},
        "time_correlation": _r(corr),
        "per_world": rows,
        "disagree": disagree,
        "disagree_rule": "success rates %.0f points apart or more, or a time ratio outside %.2f-%.2f"
                         % (100 * disagree_success, 1 - disagree_ratio, 1 + disagree_ratio),
    }


@dataclass(frozen=True)
class CalibrationConfig:
    """The simulator side of a calibration: the harness log's setting.

    Attributes:
        log: the harness log.
        worlds: the BARN world folder the log's world indices refer to.
        policy: the policy name (``lics_release`` for the authors' log).
        policy_options: options of its factory.
        planner: ``astar`` (the harness's move_base plan), ``reference`` or ``straight``.
        max_v: the log's max speed, m/s (1.5 for the release's submission).
        trials: simulator trials per world.
        count: 0 = every world of the log; else a subset of that many worlds (:func:`subset_worlds`).
        seed: base seed of the trial seeds.
        safety: run the package's safety filter (the authors' submission had none).
        dynamics: the robot's dynamics in the simulator (:class:`lics.sim.dynamics.Dynamics`; default ``gazebo``).
    """

    log: str
    worlds: str
    policy: str = "lics_release"
    policy_options: Dict[str, Any] = field(default_factory=dict)
    planner: str = "astar"
    max_v: float = 1.5
    trials: int = 3
    count: int = 0
    seed: int = 0
    safety: bool = False
    dynamics: Any = None

    def __post_init__(self) -> None:
        from lics.sim.dynamics import resolve_dynamics

        object.__setattr__(self, "dynamics", resolve_dynamics(self.dynamics))

    def check(self) -> CalibrationConfig:
        if not (self.max_v > 0 and math.isfinite(self.max_v)):
            raise CalibrationError("max_v=%r must be a positive speed in m/s" % (self.max_v,))
        if self.trials < 1 or self.count < 0:
            raise CalibrationError("trials=%r must be >= 1 and count=%r >= 0" % (self.trials, self.count))
        if not os.path.isdir(self.worlds):
            raise CalibrationError("world folder %s not found (the BARN worlds the log ran on)" % self.worlds)
        return self


class _Rec:
    __slots__ = ("world_idx", "success", "collided", "time")

    def __init__(self, d: Dict[str, Any]) -> None:
        self.world_idx, self.success, self.collided, self.time = (int(d["world_idx"]), bool(d["success"]),
                                                                  bool(d["collided"]), float(d["time"]))


def calibrate(config: CalibrationConfig, executor: Optional[Any] = None, progress: bool = False) -> Dict[str, Any]:
    """Runs the policy on the log's worlds in the simulator and compares (:func:`compare`).

    Returns:
        The comparison plus ``"config"`` (the setting) and ``"trials"`` (the simulator's records, trimmed).
    """
    from dataclasses import asdict

    from lics.bench import BenchConfig, run_bench

    cfg = config.check()
    log = parse_harness_log(cfg.log)
    indices = subset_worlds(log, cfg.count) if cfg.count else sorted({t.world_idx for t in log})
    bench = BenchConfig(worlds=cfg.worlds, split=",".join(str(i) for i in indices), policies=(cfg.policy,),
                        planners=(cfg.planner,), speeds=(cfg.max_v,), trials=cfg.trials, seed=cfg.seed,
                        safety=cfg.safety, policy_options={cfg.policy: dict(cfg.policy_options)}
                        if cfg.policy_options else {}, dynamics=cfg.dynamics)
    result = run_bench(bench, executor=executor, progress=progress)
    sim = [_Rec(t) for t in result.trials]
    out = compare(sim, [t for t in log if t.world_idx in set(indices)])
    out["config"] = dict(asdict(cfg), log=os.path.basename(cfg.log), worlds=os.path.basename(
        os.path.normpath(cfg.worlds)), world_indices=indices)
    out["trials"] = [{k: t[k] for k in ("world_idx", "trial", "seed", "outcome", "time", "nav_metric")}
                     for t in result.trials]
    out["wall_s"] = round(result.wall_time, 1)
    return out


def plot_calibration(report: Dict[str, Any], path: str, title: str = "") -> str:
    """Scatter of per-world mean time of successes, simulator against Gazebo, with y = x; PNG at ``path``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = [r for r in report["per_world"] if r["sim_time"] is not None and r["gazebo_time"] is not None]
    dis = {d["world_idx"] for d in report["disagree"]}
    fig, ax = plt.subplots(figsize=(5.2, 5.0))
    g = np.array([r["gazebo_time"] for r in rows])
    s = np.array([r["sim_time"] for r in rows])
    bad = np.array([r["world_idx"] in dis for r in rows], dtype=bool)
    lo, hi = (min(g.min(), s.min()) * 0.95, max(g.max(), s.max()) * 1.05) if len(rows) else (0, 1)
    ax.plot([lo, hi], [lo, hi], color="#999999", lw=1, label="sim = Gazebo")
    ax.scatter(g[~bad], s[~bad], s=22, color="#1f77b4", label="world")
    if bad.any():
        ax.scatter(g[bad], s[bad], s=30, color="#d62728", marker="x", label="disagrees")
    for r in rows:
        if r["world_idx"] in dis:
            ax.annotate(str(r["world_idx"]), (r["gazebo_time"], r["sim_time"]), fontsize=7)
    tr = report["time_ratio"]
    ax.set_xlabel("Gazebo: mean time of successes (s)")
    ax.set_ylabel("simulator: mean time of successes (s)")
    ax.set_title(title or "per-world time, simulator vs Gazebo", fontsize=9)
    txt = "r = %s, median ratio %s (p10-p90 %s-%s)\nsuccess sim %s %% / Gazebo %s %%" % (
        report["time_correlation"], tr["median"], tr["p10"], tr["p90"], report["sim"]["success_pct"],
        report["gazebo"]["success_pct"])
    ax.text(0.02, 0.98, txt, transform=ax.transAxes, va="top", fontsize=7.5)
    ax.legend(loc="lower right", fontsize=7.5)
    ax.set_xlim(lo, hi)
    ax.set_ylim(lo, hi)
    fig.tight_layout()
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    fig.savefig(path, dpi=130)
    plt.close(fig)
    return path


def render_markdown(report: Dict[str, Any], png: str = "calibration.png") -> str:
    """A markdown block of the calibration (for a model card): the headline table, the disagreeing worlds, the
    plot and the command."""
    c = report["config"]
    tr = report["time_ratio"]
    s, g = report["sim"], report["gazebo"]
    lines = [
        "#### Simulator vs Gazebo: %s, %s plan at %s m/s, %d worlds (%s)"
        % (c["policy"], c["planner"], c["max_v"], len(report["worlds"]), c["log"]),
        "",
        "| | trials | success % | collision % | mean over worlds of the mean time of successes (s) |",
        "|---|---:|---:|---:|---:|",
        "| simulator | %d | %s | %s | %s |" % (s["trials"], s["success_pct"], s["collision_pct"], s["mean_time_s"]),
        "| Gazebo log | %d | %s | %s | %s |" % (g["trials"], g["success_pct"], g["collision_pct"], g["mean_time_s"]),
        "",
        "Per world, time of successes sim / Gazebo: median %s (10th-90th percentile %s-%s, %d worlds); "
        "correlation of the per-world mean times r = %s. Worlds that disagree (%s): %s."
        % (tr["median"], tr["p10"], tr["p90"], tr["n"], report["time_correlation"], report["disagree_rule"],
           ", ".join("%d (%s)" % (d["world_idx"], d["why"]) for d in report["disagree"]) or "none"),
        "",
        "![per-world time, simulator vs Gazebo](%s)" % png,
    ]
    if report.get("command"):
        lines += ["", "```bash", report["command"], "```"]
    return "\n".join(lines) + "\n"


# ------------------------------------------------------------------------------------------------ dynamics fit
def parse_fit_grid(items: Sequence[str]) -> Dict[str, List[float]]:
    """``["latency=0,0.05,0.1", "tau=0,0.1"]`` -> ``{"latency": [...], "tau": [...]}``; ``tau`` sets ``tau_v`` and
    ``tau_w`` together, every other key is a :data:`lics.sim.dynamics.DYNAMICS_KEYS` entry.

    Raises:
        CalibrationError: an item that is not ``KEY=V1,V2,...`` or an unknown key.
    """
    from lics.sim.dynamics import DYNAMICS_KEYS

    out: Dict[str, List[float]] = {}
    for item in items:
        key, sep, vals = str(item).partition("=")
        key = key.strip()
        if not sep or key not in set(DYNAMICS_KEYS) | {"tau"}:
            raise CalibrationError("--fit %r must be KEY=V1,V2,... with KEY one of tau, %s"
                                   % (item, ", ".join(DYNAMICS_KEYS)))
        try:
            out[key] = [float(v) for v in vals.split(",") if v.strip()]
        except ValueError:
            raise CalibrationError("--fit %r: the values must be numbers" % (item,)) from None
        if not out[key]:
            raise CalibrationError("--fit %r: no value given" % (item,))
    return out


def fit_objective(report: Dict[str, Any]) -> Dict[str, Optional[float]]:
    """How far one calibration is from its log, per world.

    ``success_deviance``: the Gazebo successes of each world scored under the simulator's success rate there
    (a binomial log-likelihood with the rate smoothed by +0.5 / +1, so a rate of 0 or 1 is not infinitely
    sure), as the deviance per Gazebo trial. ``time_rms_log``: the root mean square of the per-world log time
    ratio (successes on both sides). ``objective``: their sum (both are about 0.1 for a good match on the
    released weights' log; neither dominates).
    """
    dev, n, logs = 0.0, 0, []
    for row in report["per_world"]:
        ks = row["sim_success"] * row["sim_trials"]
        p = (ks + 0.5) / (row["sim_trials"] + 1.0)
        kg = row["gazebo_success"] * row["gazebo_trials"]
        dev += -2.0 * (kg * math.log(p) + (row["gazebo_trials"] - kg) * math.log(1.0 - p))
        n += row["gazebo_trials"]
        if row["time_ratio"]:
            logs.append(math.log(row["time_ratio"]))
    sd = dev / n if n else None
    tr = float(np.sqrt(np.mean(np.square(logs)))) if logs else None
    return {"success_deviance": _r(sd), "time_rms_log": _r(tr),
            "median_log_ratio": _r(float(np.median(logs)) if logs else None),
            "objective": _r(sd + tr) if sd is not None and tr is not None else None}


def fit_dynamics(config: CalibrationConfig, grid: Dict[str, List[float]], executor: Optional[Any] = None,
                 progress: bool = False, tolerance: float = 0.1) -> Dict[str, Any]:
    """Calibrates once per point of ``grid`` (every combination, on top of ``config.dynamics``) and ranks them.

    Returns:
        ``points`` (each: the overrides, the resolved dynamics, :func:`fit_objective`, the headline of its
        comparison), ``best`` (the point of lowest objective) and ``constrained``: per key, the values whose
        best objective lies within ``tolerance`` (relative) of the overall best -- a key with every value inside
        is not constrained by the log.
    """
    import itertools
    from dataclasses import replace

    from lics.sim.dynamics import resolve_dynamics

    keys = list(grid)
    points = []
    for combo in itertools.product(*(grid[k] for k in keys)):
        ov: Dict[str, float] = {}
        for k, v in zip(keys, combo):
            if k == "tau":
                ov["tau_v"] = ov["tau_w"] = float(v)
            else:
                ov[k] = float(v)
        dyn = resolve_dynamics(config.dynamics, ov)
        rep = calibrate(replace(config, dynamics=dyn), executor=executor, progress=progress)
        obj = fit_objective(rep)
        points.append({"grid": dict(zip(keys, combo)), "dynamics": dyn.to_dict(), "fit": obj,
                       "sim": rep["sim"], "gazebo": rep["gazebo"], "time_ratio": rep["time_ratio"],
                       "time_correlation": rep["time_correlation"], "wall_s": rep["wall_s"]})
        LOG_FIT.info("fit %s: %s", dict(zip(keys, combo)), obj)
    scored = [p for p in points if p["fit"]["objective"] is not None]
    if not scored:
        raise CalibrationError("no grid point gave a comparable result (no success on either side)")
    best = min(scored, key=lambda p: p["fit"]["objective"])
    limit = best["fit"]["objective"] * (1.0 + tolerance)
    constrained = {}
    for k in keys:
        inside = sorted({p["grid"][k] for p in scored if p["fit"]["objective"] <= limit})
        constrained[k] = {"within_tolerance": inside, "grid": list(grid[k]),
                          "constrained": len(inside) < len(grid[k])}
    return {"grid": grid, "base": config.dynamics.to_dict(), "points": points, "best": best,
            "tolerance": tolerance, "constrained": constrained}


def render_fit_markdown(fit: Dict[str, Any]) -> str:
    """A markdown table of a :func:`fit_dynamics` result (one row per grid point, best first)."""
    keys = list(fit["grid"])
    lines = ["| " + " | ".join(keys) + " | sim success % | Gazebo success % | time ratio median | r | "
             "success deviance | time rms log | objective |",
             "|" + "---:|" * (len(keys) + 7)]
    for p in sorted(fit["points"], key=lambda p: (p["fit"]["objective"] is None, p["fit"]["objective"] or 0)):
        f = p["fit"]
        lines.append("| " + " | ".join("%g" % p["grid"][k] for k in keys) + " | %s | %s | %s | %s | %s | %s | %s |"
                     % (p["sim"]["success_pct"], p["gazebo"]["success_pct"], p["time_ratio"]["median"],
                        p["time_correlation"], f["success_deviance"], f["time_rms_log"], f["objective"]))
    lines.append("")
    for k, c in fit["constrained"].items():
        lines.append("- `%s`: values within %.0f %% of the best objective: %s of %s (%s)"
                     % (k, 100 * fit["tolerance"], c["within_tolerance"], c["grid"],
                        "constrained" if c["constrained"] else "not constrained by this log"))
    return "\n".join(lines) + "\n"
