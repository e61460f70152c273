"""The report's figures: the speed sweep and the grid of example trajectories (re-run from their seeds)."""

from __future__ import annotations

import logging
import os
import tempfile
from typing import Any, Callable, Dict, List, Optional, Sequence

import numpy as np

from lics.report.records import _SPEED_DECIMALS, ReportError, TrialRecord, _fmt_speed
from lics.report.tables import _r, _safety_suffix

log = logging.getLogger("lics.report")

# ----------------------------------------------------------------------------------------------------------
# Plots


_COLOURS = {"lics": "#d62728", "fsmt": "#1f77b4", "dwa": "#2ca02c", "goal": "#7f7f7f"}
_EXTRA = ["#9467bd", "#ff7f0e", "#8c564b", "#e377c2", "#17becf", "#bcbd22", "#393b79", "#637939"]


def plot_speed_sweep(report: Dict[str, Any], path: str, title: Optional[str] = None) -> Optional[str]:
    """Success %, avg time and avg score against max speed, one line per policy (reference path), 3 panels, PNG.

    Uses Table I's rows plus the ablation's. Returns the written path, or None when there is no reference-path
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
        fig.suptitle(title or "Reference path, %d worlds: success, time and score against max speed" % n, fontsize=13)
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
        planner = make_planner(record.planner, world=world, **record.planner_options)
        safety = None
        if record.safety:
            from lics.safety import SafetyCheck

            safety = SafetyCheck()
        from lics.sim.dynamics import resolve_dynamics
        from lics.sim.simulator import SimConfig

        phase = None
        if record.phase is not None and getattr(world, "moving", ()):
            from lics.sim.simulator import animation_phase

            drawn = animation_phase(max(0, record.seed), max(o.loop_s for o in world.moving))
            if abs(drawn - record.phase) > 1e-5:  # the run fixed the phase (lics bench --phase)
                phase = record.phase
        cfg = TrialConfig(
            sim=SimConfig(dynamics=resolve_dynamics(record.dynamics_spec or record.dynamics), dynabarn_phase=phase),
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
    two worlds), the reference path (else the straight segment) at the highest speed all of them ran. Each drawn
    trial is re-run with :func:`rerun_trial` (full-rate trajectory and speeds; deterministic from the recorded
    seed, and checked against the recorded outcome and time — a panel whose re-run differs says so); with
    ``rerun=False`` a trajectory the bench stored (``--store-trajectories``) is drawn as is and only the others
    are re-run.

    Returns:
        ``{"path", "planner", "max_v", "panels": [{"label", "world_idx", "trial", "outcome", "recorded_outcome",
        "rerun", "reproduced"}]}``, or None when there is nothing to draw.
    """
    from lics.sim.render import TrialPanel, render_grid_png

    cfg = report["config"]
    if planner is None:  # the reference path when it was run, else the straight segment
        have = {r.planner for r in records}
        planner = cfg["reference_planner"] if cfg["reference_planner"] in have else cfg["straight_planner"]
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


def dynabarn_picture(
    records: Sequence[TrialRecord],
    path: str,
    label: Optional[str] = None,
    world_dir: Optional[str] = None,
    world_loader: Optional[Callable] = None,
) -> Optional[Dict[str, Any]]:
    """One DynaBARN trial re-run from its seed and drawn with the obstacles' paths coloured by time
    (:func:`lics.sim.render.draw_moving_trial`).

    The trial: of ``label`` (default: the first of ``lics``, ``fsmt``, ``dwa`` that ran, else any), the first
    success at the highest speed (lowest world, then trial), else its first trial there.

    Returns:
        ``{"path", "label", "world_idx", "trial", "seed", "max_v", "outcome", "recorded_outcome", "reproduced"}``
        or None when there is no DynaBARN trial.
    """
    from lics.sim.render import render_trial_png

    dyna = [r for r in records if r.protocol == "dynabarn"]
    if not dyna:
        return None
    labels = [x for x in ("lics", "fsmt", "dwa") if any(r.label == x for r in dyna)] or sorted({r.label for r in dyna})
    lab = label if label is not None else labels[0]
    cand = [r for r in dyna if r.label == lab]
    if not cand:
        return None
    top = max(r.max_v for r in cand)
    cand = sorted((r for r in cand if r.max_v == top), key=lambda r: (not r.success, r.world_idx, r.trial))
    rec = cand[0]
    world, res = rerun_trial(rec, world_dir, world_loader)
    reproduced = res.outcome == rec.outcome and abs(res.time - rec.time) < 0.06
    title = "%s · world %d · trial %d · %s m/s · %s plan%s" % (
        lab, rec.world_idx, rec.trial, _fmt_speed(top), rec.planner, "" if reproduced else " (re-run differs)")
    render_trial_png(world, res, path, title=title)
    return {"path": path, "label": lab, "world_idx": rec.world_idx, "trial": rec.trial, "seed": rec.seed,
            "max_v": top, "outcome": res.outcome, "recorded_outcome": rec.outcome, "reproduced": bool(reproduced)}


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

