"""Pictures of a trial: the world to scale, the reference path and the robot's trajectory coloured by speed.

The picture is rotated so the robot drives left to right: the horizontal axis is world y, the vertical axis is
world x pointing down (which keeps the robot's left at the top, i.e. the picture is not mirrored).
"""

from __future__ import annotations

import math
import os
import tempfile
from typing import Optional, Union

import numpy as np

from lics.types import Path
from lics.world import BARN_GOAL_WORLD, BARN_START_WORLD, World

__all__ = ["RenderError", "render_trial_png"]

_OUTCOME_COLOUR = {"success": "#1a9850", "collision": "#d73027", "timeout": "#f46d43", "stop": "#777777"}


class RenderError(RuntimeError):
    """The picture could not be drawn or written."""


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


def render_trial_png(
    world: World,
    result,
    path: Union[str, os.PathLike[str]],
    plan: Optional[Union[Path, np.ndarray]] = None,
    title: Optional[str] = None,
    dpi: int = 150,
) -> str:
    """Draws one trial and writes it as a PNG (atomically).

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
    from matplotlib.collections import LineCollection, PatchCollection
    from matplotlib.colors import Normalize
    from matplotlib.patches import Circle

    from lics.sim.simulator import JACKAL_LENGTH, JACKAL_WIDTH

    fig, ax = plt.subplots(figsize=(13.0, 5.6))
    try:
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
            [gy], [gx], marker="*", ms=16, color="#1a9850", mec="k", mew=0.6, zorder=6, ls="none", label="goal (1 m)"
        )
        ax.plot([sy], [sx], marker="o", ms=8, color="white", mec="k", zorder=6, ls="none", label="start")

        traj = np.zeros((0, 3)) if result is None else np.asarray(result.trajectory, dtype=np.float64).reshape(-1, 3)
        speed = None
        vel = getattr(result, "velocities", None)
        if vel is not None and len(vel) == len(traj):
            speed = np.abs(np.asarray(vel)[:, 0])
        elif traj.shape[0] > 1:
            d = np.hypot(*np.diff(traj[:, :2], axis=0).T) * 20.0
            speed = np.concatenate([d[:1], d])
        if traj.shape[0] > 1:
            seg = np.stack([traj[:-1, [1, 0]], traj[1:, [1, 0]]], axis=1)
            vmax = max(0.5, float(np.nanmax(speed)) if speed is not None else 1.0)
            lc = LineCollection(seg, cmap="plasma", norm=Normalize(0.0, vmax), lw=3.0, zorder=4, capstyle="round")
            lc.set_array(0.5 * (speed[:-1] + speed[1:]))
            ax.add_collection(lc)
            cb = fig.colorbar(lc, ax=ax, pad=0.01, fraction=0.03)
            cb.set_label("speed [m/s]")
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
                ms=14,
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
        ax.set_xlabel("world y [m]  (driving direction →)")
        ax.set_ylabel("world x [m]")
        ax.grid(True, color="#dddddd", lw=0.5, zorder=0)
        ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.13), ncol=7, fontsize=9, frameon=False)
        head = title or world.name
        t_star = world.optimal_time() if world.path_cells is not None else float("nan")
        if result is None:
            ax.set_title("%s   T* = %.2f s" % (head, t_star), fontsize=12)
        else:
            outcome = getattr(result, "outcome", "?")
            ax.set_title(
                "%s — %s   T = %.2f s   T* = %.2f s   score = %.4f"
                % (head, outcome.upper(), result.time, t_star, result.nav_metric),
                color=_OUTCOME_COLOUR.get(outcome, "k"),
                fontsize=12,
            )
        fig.tight_layout()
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
    except OSError as exc:
        raise RenderError("cannot write %s: %s" % (os.fspath(path), exc)) from None
    finally:
        plt.close(fig)
