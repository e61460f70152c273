"""Pictures of a trial: the world to scale, the reference path and the robot's trajectory coloured by speed.

The picture is rotated so the robot drives left to right: the horizontal axis is world y, the vertical axis is
world x pointing down (which keeps the robot's left at the top, i.e. the picture is not mirrored).

:func:`render_trial_png` draws one trial; :func:`render_grid_png` draws several (same world for several
policies, or several worlds for one policy) in a grid of panels sharing one speed colour bar.

A world with moving obstacles (DynaBARN) is drawn by :func:`draw_moving_trial` instead (``render_trial_png``
switches to it): the 20 m field turned half a turn so the robot again drives left to right (the picture is not
mirrored), the robot's path and every obstacle's path during the trial coloured by the trial's time, the
obstacles where they were at the start (faint) and at the end (outlined), and the contact point of a collision.
"""

from __future__ import annotations

import math
import os
import tempfile
from dataclasses import dataclass
from typing import Any, List, Optional, Sequence, Union

import numpy as np

from lics.types import Path
from lics.world import BARN_GOAL_WORLD, BARN_START_WORLD, World

__all__ = ["RenderError", "TrialPanel", "draw_moving_trial", "draw_trial", "render_grid_png", "render_trial_png"]

_OUTCOME_COLOUR = {"success": "#1a9850", "collision": "#d73027", "timeout": "#f46d43", "stop": "#777777"}


class RenderError(RuntimeError):
    """The picture could not be drawn or written."""


@dataclass(frozen=True)
class TrialPanel:
    """One panel of a grid.

    Attributes:
        world: the world of the trial.
        result: its :class:`lics.barn.TrialResult` (or any object with ``trajectory``, ``time``, ``nav_metric``,
            ``outcome``), or None for the world alone.
        title: first title line (default: the world name).
        plan: optional global plan, a :class:`Path` in odom or ``(n, 2)`` world-frame points.
    """

    world: World
    result: Any = None
    title: Optional[str] = None
    plan: Optional[Union[Path, np.ndarray]] = None


def _footprint(ax, x: float, y: float, yaw: float, length: float, width: float, **kw) -> None:
    from matplotlib.patches import Polygon

    c, s = math.cos(yaw), math.sin(yaw)
    corners = np.array(
        [[length / 2, width / 2], [length / 2, -width / 2], [-length / 2, -width / 2], [-length / 2, width / 2]]
    )
    wx = x + c * corners[:, 0] - s * corners[:, 1]
    wy = y + s * corners[:, 0] + c * corners[:, 1]
    ax.add_patch(Polygon(np.stack([wy, wx], axis=1), closed=True, **kw))
    # heading tick
    ax.plot(
        [y, y + s * length * 0.45],
        [x, x + c * length * 0.45],
        color=kw.get("edgecolor", "k"),
        lw=1.0,
        zorder=kw.get("zorder", 5),
    )


def _speeds(result: Any, traj: np.ndarray) -> Optional[np.ndarray]:
    """``(n,)`` speed at each trajectory row: the recorded velocities, else finite differences at 20 Hz."""
    vel = getattr(result, "velocities", None)
    if vel is not None and len(vel) == len(traj) and len(traj):
        return np.abs(np.asarray(vel, dtype=np.float64).reshape(-1, 2)[:, 0])
    if traj.shape[0] > 1:
        d = np.hypot(*np.diff(traj[:, :2], axis=0).T) * 20.0
        return np.concatenate([d[:1], d])
    return None


def draw_trial(
    ax,
    world: World,
    result: Any = None,
    plan: Optional[Union[Path, np.ndarray]] = None,
    title: Optional[str] = None,
    vmax: Optional[float] = None,
    compact: bool = False,
):
    """Draws one trial on a matplotlib axes (world frame rotated, see the module docstring).

    Args:
        ax: the axes.
        world: the world of the trial.
        result: a :class:`lics.barn.TrialResult` or None (world and reference path only).
        plan: optional global plan, a :class:`Path` in odom or ``(n, 2)`` world-frame points.
        title: first title line (default: the world name).
        vmax: top of the speed colour scale, m/s (default: the trajectory's top speed, at least 0.5).
        compact: smaller fonts, two-line title, no legend and no axis labels (grid panels).

    Returns:
        The trajectory's ``LineCollection`` (for a colour bar), or None when there is no trajectory.
    """
    from matplotlib.collections import LineCollection, PatchCollection
    from matplotlib.colors import Normalize
    from matplotlib.patches import Circle

    from lics.sim.simulator import JACKAL_LENGTH, JACKAL_WIDTH

    ax.set_facecolor("#f7f7f2")
    cyl = world.cylinders
    pen = cyl[:, 1] < 5.1
    r = world.radius
    pen_patches = [Circle((cy, cx), r) for cx, cy in cyl[pen]]
    field_patches = [Circle((cy, cx), r) for cx, cy in cyl[~pen]]
    ax.add_collection(PatchCollection(pen_patches, facecolor="#4a6fa5", edgecolor="#2b4570", lw=0.5, zorder=2))
    ax.add_collection(PatchCollection(field_patches, facecolor="#555555", edgecolor="#222222", lw=0.5, zorder=2))
    for x0, y0, x1, y1 in world.walls:
        ax.plot([y0, y1], [x0, x1], color="#222222", lw=2.5, zorder=2)

    ref = world.path_points()
    if ref.shape[0]:
        ax.plot(ref[:, 1], ref[:, 0], ls="--", color="#3182bd", lw=1.4, alpha=0.9, zorder=3, label="reference path")
    if plan is not None:
        pts = np.asarray(plan.points if isinstance(plan, Path) else plan, dtype=np.float64).reshape(-1, 2)
        if isinstance(plan, Path) and plan.frame_id == "odom":
            pts = pts + np.array(BARN_START_WORLD[:2])
        if pts.shape[0]:
            ax.plot(pts[:, 1], pts[:, 0], color="#9e9ac8", lw=1.2, zorder=3, label="global plan")

    sx, sy, syaw = BARN_START_WORLD
    gx, gy = BARN_GOAL_WORLD
    ax.add_patch(Circle((gy, gx), 1.0, facecolor="#1a9850", alpha=0.12, edgecolor="#1a9850", ls=":", zorder=1))
    ax.plot(
        [gy],
        [gx],
        marker="*",
        ms=11 if compact else 16,
        color="#1a9850",
        mec="k",
        mew=0.6,
        zorder=6,
        ls="none",
        label="goal (1 m)",
    )
    ax.plot([sy], [sx], marker="o", ms=6 if compact else 8, color="white", mec="k", zorder=6, ls="none", label="start")

    traj = np.zeros((0, 3)) if result is None else np.asarray(result.trajectory, dtype=np.float64).reshape(-1, 3)
    speed = _speeds(result, traj)
    lc = None
    if traj.shape[0] > 1 and speed is not None:
        seg = np.stack([traj[:-1, [1, 0]], traj[1:, [1, 0]]], axis=1)
        top = vmax if vmax is not None else max(0.5, float(np.nanmax(speed)))
        lc = LineCollection(
            seg, cmap="plasma", norm=Normalize(0.0, top), lw=2.2 if compact else 3.0, zorder=4, capstyle="round"
        )
        lc.set_array(0.5 * (speed[:-1] + speed[1:]))
        ax.add_collection(lc)
        # ghost footprints once per second
        for k in range(0, traj.shape[0], 20):
            _footprint(
                ax, *traj[k], JACKAL_LENGTH, JACKAL_WIDTH, facecolor="none", edgecolor="#999999", lw=0.5, zorder=3
            )
    if traj.shape[0]:
        outcome = getattr(result, "outcome", "stop")
        col = _OUTCOME_COLOUR.get(outcome, "#777777")
        _footprint(
            ax, *traj[-1], JACKAL_LENGTH, JACKAL_WIDTH, facecolor=col, alpha=0.35, edgecolor=col, lw=1.5, zorder=5
        )
    cp = None if result is None else getattr(result, "collision_point", None)
    if cp is not None:
        ax.plot(
            [cp[1]],
            [cp[0]],
            marker="X",
            ms=10 if compact else 14,
            color="#d73027",
            mec="k",
            mew=0.8,
            zorder=7,
            ls="none",
            label="collision",
        )

    ax.set_aspect("equal")
    ax.set_xlim(-0.3, 14.3)
    ax.set_ylim(0.3, -4.8)  # world x pointing down keeps the picture unmirrored
    ax.grid(True, color="#dddddd", lw=0.5, zorder=0)
    head = title or world.name
    try:
        t_star = world.optimal_time() if world.path_cells is not None else float("nan")
    except ValueError:
        t_star = float("nan")
    sep = "\n" if compact else " — "
    fs = 9 if compact else 12
    if result is None:
        ax.set_title("%s%sT* = %.2f s" % (head, sep, t_star), fontsize=fs)
    else:
        outcome = getattr(result, "outcome", "?")
        ax.set_title(
            "%s%s%s   T = %.2f s   T* = %.2f s   score = %.4f"
            % (head, sep, outcome.upper(), result.time, t_star, result.nav_metric),
            color=_OUTCOME_COLOUR.get(outcome, "k"),
            fontsize=fs,
        )
    if compact:
        ax.tick_params(labelsize=7)
    else:
        ax.set_xlabel("world y [m]  (driving direction →)")
        ax.set_ylabel("world x [m]")
        ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.13), ncol=7, fontsize=9, frameon=False)
    return lc


def _times(result: Any, n: int) -> np.ndarray:
    """``(n,)`` simulated time of each trajectory row, s (one row per control step from t = 0)."""
    dt = float(getattr(result, "control_dt", 0.05) or 0.05)
    return np.arange(n, dtype=np.float64) * dt


def draw_moving_trial(ax, world: World, result: Any = None, title: Optional[str] = None, phase: float = 0.0):
    """Draws one trial in a world with moving obstacles, paths coloured by the trial's time.

    The horizontal axis is world x decreasing, the vertical one world y decreasing (a half turn, not a mirror):
    the DynaBARN robot, spawned at x = 11 facing -x, drives left to right.

    Args:
        ax: the axes.
        world: the world (its walls and ``moving`` obstacles).
        result: a :class:`lics.barn.TrialResult` (trajectory, ``phase``, ``control_dt``, outcome) or None: then
            the obstacles' paths over ``phase`` .. ``phase`` + 20 s are drawn.
        title: first title line (default: the world name).
        phase: the animation time at the trial's start when ``result`` is None, s.

    Returns:
        The robot path's ``LineCollection`` (for a time colour bar), or the obstacles' when there is no result.
    """
    from matplotlib.collections import LineCollection
    from matplotlib.colors import Normalize
    from matplotlib.patches import Circle

    from lics.sim.simulator import JACKAL_LENGTH, JACKAL_WIDTH
    from lics.world import dynabarn

    ax.set_facecolor("#f7f7f2")
    for x0, y0, x1, y1 in world.walls:
        ax.plot([x0, x1], [y0, y1], color="#2b4570", lw=3.0, zorder=2, solid_capstyle="butt")
    for cx, cy in world.cylinders:
        ax.add_patch(Circle((cx, cy), world.radius, facecolor="#555555", edgecolor="#222222", lw=0.5, zorder=2))
    traj = np.zeros((0, 3)) if result is None else np.asarray(result.trajectory, dtype=np.float64).reshape(-1, 3)
    if result is not None:
        phase = float(getattr(result, "phase", 0.0))
    times = _times(result, traj.shape[0]) if traj.shape[0] > 1 else np.arange(0.0, 20.0 + 1e-9, 0.05)
    t_end = float(times[-1]) if times.size else 0.0
    norm = Normalize(0.0, max(t_end, 1e-3))
    cmap = "viridis"
    obs_lc = None
    for o in world.moving:
        pts = np.array([o.position(phase + t) for t in times], dtype=np.float64)
        if pts.shape[0] > 1:
            seg = np.stack([pts[:-1], pts[1:]], axis=1)
            mid = 0.5 * (times[:-1] + times[1:])
            jump = np.hypot(*(pts[1:] - pts[:-1]).T) > 1.0  # the loop's wrap: the obstacle jumps back
            obs_lc = LineCollection(seg[~jump], cmap=cmap, norm=norm, lw=1.6, zorder=3, alpha=0.85)
            obs_lc.set_array(mid[~jump])
            ax.add_collection(obs_lc)
        ax.add_patch(Circle(tuple(pts[0]), o.radius, facecolor="#bbbbbb", edgecolor="none", alpha=0.35, zorder=2))
        end_col = "#d73027" if result is not None and getattr(result, "collided", False) else "#444444"
        ax.add_patch(Circle(tuple(pts[-1]), o.radius, facecolor="none", edgecolor=end_col, lw=1.2, zorder=4))
    sx, sy, _ = dynabarn.START_WORLD
    gx, gy = dynabarn.GOAL_WORLD
    ax.add_patch(Circle((gx, gy), dynabarn.GOAL_RADIUS, facecolor="#1a9850", alpha=0.12, edgecolor="#1a9850",
                        ls=":", zorder=1))
    ax.plot([gx], [gy], marker="*", ms=16, color="#1a9850", mec="k", mew=0.6, zorder=6, ls="none",
            label="goal (1 m)")
    ax.plot([sx], [sy], marker="o", ms=8, color="white", mec="k", zorder=6, ls="none", label="start")
    lc = None
    if traj.shape[0] > 1:
        seg = np.stack([traj[:-1, :2], traj[1:, :2]], axis=1)
        ax.plot(traj[:, 0], traj[:, 1], color="k", lw=4.6, zorder=4.5, solid_capstyle="round")
        lc = LineCollection(seg, cmap=cmap, norm=norm, lw=3.0, zorder=5, capstyle="round")
        lc.set_array(0.5 * (times[:-1] + times[1:]))
        ax.add_collection(lc)
    if traj.shape[0]:
        outcome = getattr(result, "outcome", "stop")
        col = _OUTCOME_COLOUR.get(outcome, "#777777")
        x, y, yaw = traj[-1]
        c, s = math.cos(yaw), math.sin(yaw)
        from matplotlib.patches import Polygon

        corners = np.array([[JACKAL_LENGTH / 2, JACKAL_WIDTH / 2], [JACKAL_LENGTH / 2, -JACKAL_WIDTH / 2],
                            [-JACKAL_LENGTH / 2, -JACKAL_WIDTH / 2], [-JACKAL_LENGTH / 2, JACKAL_WIDTH / 2]])
        wx = x + c * corners[:, 0] - s * corners[:, 1]
        wy = y + s * corners[:, 0] + c * corners[:, 1]
        ax.add_patch(Polygon(np.stack([wx, wy], axis=1), closed=True, facecolor=col, alpha=0.5, edgecolor=col,
                             lw=1.5, zorder=6))
    cp = None if result is None else getattr(result, "collision_point", None)
    if cp is not None:
        ax.plot([cp[0]], [cp[1]], marker="X", ms=14, color="#d73027", mec="k", mew=0.8, zorder=7, ls="none",
                label="collision")
    ax.set_aspect("equal")
    ax.set_xlim(12.5, -10.8)  # x decreasing and y decreasing: a half turn of the world frame
    ax.set_ylim(10.8, -10.8)
    ax.grid(True, color="#dddddd", lw=0.5, zorder=0)
    ax.set_xlabel("world x [m]  (driving direction →)")
    ax.set_ylabel("world y [m]")
    head = title or world.name
    if result is None:
        ax.set_title("%s — obstacles from animation time %.2f s" % (head, phase), fontsize=12)
    else:
        outcome = getattr(result, "outcome", "?")
        extra = ""
        kind = getattr(result, "collision_kind", None)
        if kind:
            extra = "  (%s)" % ("robot moved into the obstacle" if kind == "robot" else "hit by the obstacle")
        ax.set_title(
            "%s\n%s%s   T = %.2f s   score = %.4f (intended, T* = 10 s; harness %.4f)   phase %.2f s"
            % (head, outcome.upper(), extra, result.time, result.nav_metric,
               float(getattr(result, "harness_nav_metric", float("nan"))), phase),
            color=_OUTCOME_COLOUR.get(outcome, "k"), fontsize=11,
        )
    if world.moving:  # legend entries for the obstacles (their patches are not labelled one by one)
        from matplotlib.lines import Line2D

        ax.add_line(Line2D([], [], color="#bbbbbb", marker="o", ls="none", ms=10, alpha=0.6,
                           label="obstacle at the start"))
        ax.add_line(Line2D([], [], color="#444444", marker="o", mfc="none", ls="none", ms=10,
                           label="obstacle at the end"))
        ax.add_line(Line2D([], [], color="#21918c", lw=1.6, label="obstacle paths (colour = time)"))
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.08), ncol=6, fontsize=9, frameon=False)
    return lc if lc is not None else obs_lc


def _save(fig, path: Union[str, os.PathLike], dpi: int) -> str:
    """Writes ``fig`` as a PNG atomically (temp file + rename)."""
    out = os.fspath(path)
    folder = os.path.dirname(os.path.abspath(out))
    os.makedirs(folder, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=".render.", suffix=".png", dir=folder)
    os.close(fd)
    try:
        fig.savefig(tmp, dpi=dpi, format="png", bbox_inches="tight")
        os.replace(tmp, out)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return out


def render_trial_png(
    world: World,
    result,
    path: Union[str, os.PathLike],
    plan: Optional[Union[Path, np.ndarray]] = None,
    title: Optional[str] = None,
    dpi: int = 150,
) -> str:
    """Draws one trial and writes it as a PNG (atomically); a world with moving obstacles is drawn by
    :func:`draw_moving_trial` (paths coloured by time, ``plan`` not drawn).

    Args:
        world: the world of the trial.
        result: its :class:`lics.barn.TrialResult` (trajectory, velocities, collision point, outcome), or
            None to draw the world and its reference path only.
        path: output file.
        plan: optional global plan, a :class:`Path` in odom or ``(n, 2)`` world-frame points.
        title: first title line (default: the world name); the outcome, T, T* and score follow.
        dpi: resolution.

    Returns:
        The written path.
    """
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    moving = bool(getattr(world, "moving", ()))
    fig, ax = plt.subplots(figsize=(10.0, 9.6) if moving else (13.0, 5.6))
    try:
        if moving:
            lc = draw_moving_trial(ax, world, result, title=title)
        else:
            lc = draw_trial(ax, world, result, plan=plan, title=title)
        if lc is not None:
            cb = fig.colorbar(lc, ax=ax, pad=0.01, fraction=0.03 if not moving else 0.045)
            cb.set_label("time since the trial's start [s]" if moving else "speed [m/s]")
        fig.tight_layout()
        return _save(fig, path, dpi)
    except OSError as exc:
        raise RenderError("cannot write %s: %s" % (os.fspath(path), exc)) from None
    finally:
        plt.close(fig)


def render_grid_png(
    panels: Sequence[TrialPanel],
    path: Union[str, os.PathLike],
    ncols: int = 3,
    suptitle: Optional[str] = None,
    vmax: Optional[float] = None,
    dpi: int = 130,
) -> str:
    """Draws several trials in a grid of panels (row-major) with one shared speed colour bar; writes a PNG.

    Args:
        panels: the panels, e.g. the same world for several policies or several worlds for one policy.
        path: output file.
        ncols: panels per row (rows follow from ``len(panels)``).
        suptitle: title over the whole grid.
        vmax: top of the shared speed scale, m/s (default: the fastest speed over all panels, at least 0.5).
        dpi: resolution.

    Returns:
        The written path.
    """
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt
    from matplotlib.cm import ScalarMappable
    from matplotlib.colors import Normalize

    panels = list(panels)
    if not panels:
        raise RenderError("render_grid_png: no panels to draw")
    if ncols < 1:
        raise RenderError("render_grid_png: ncols=%r must be >= 1" % ncols)
    ncols = min(ncols, len(panels))
    nrows = int(math.ceil(len(panels) / float(ncols)))
    if vmax is None:
        tops: List[float] = [0.5]
        for p in panels:
            if p.result is None:
                continue
            traj = np.asarray(p.result.trajectory, dtype=np.float64).reshape(-1, 3)
            s = _speeds(p.result, traj)
            if s is not None and s.size and np.isfinite(s).any():
                tops.append(float(np.nanmax(s)))
        vmax = max(tops)
    fig, axes = plt.subplots(nrows, ncols, figsize=(5.6 * ncols, 2.5 * nrows + 0.9), squeeze=False)
    try:
        for k, ax in enumerate(axes.flat):
            if k >= len(panels):
                ax.set_visible(False)
                continue
            p = panels[k]
            draw_trial(ax, p.world, p.result, plan=p.plan, title=p.title, vmax=vmax, compact=True)
            if k % ncols == 0:
                ax.set_ylabel("world x [m]", fontsize=8)
            if k // ncols == nrows - 1:
                ax.set_xlabel("world y [m]  (driving direction →)", fontsize=8)
        if suptitle:
            fig.suptitle(suptitle, fontsize=13)
        fig.tight_layout(rect=(0.0, 0.0, 0.93, 0.97 if suptitle else 1.0))
        cax = fig.add_axes((0.945, 0.12, 0.012, 0.76))
        cb = fig.colorbar(ScalarMappable(norm=Normalize(0.0, vmax), cmap="plasma"), cax=cax)
        cb.set_label("speed [m/s]")
        return _save(fig, path, dpi)
    except OSError as exc:
        raise RenderError("cannot write %s: %s" % (os.fspath(path), exc)) from None
    finally:
        plt.close(fig)
