"""Static pictures with matplotlib (Agg): trajectories over the patterns (the paper's Fig. 6)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from planner.show import Show


def _filled(geometry, color):
    """A matplotlib patch of a shapely (Multi)Polygon with its holes left open."""
    from matplotlib.patches import PathPatch
    from matplotlib.path import Path as MplPath

    polys = getattr(geometry, "geoms", [geometry])
    verts, codes = [], []
    for poly in polys:
        for ring in (poly.exterior, *poly.interiors):
            xy = np.asarray(ring.coords)
            verts.append(xy)
            codes.append(
                np.r_[MplPath.MOVETO, np.full(len(xy) - 2, MplPath.LINETO), MplPath.CLOSEPOLY]
            )
    path = MplPath(np.concatenate(verts), np.concatenate(codes).astype(np.uint8))
    return PathPatch(path, facecolor=color, alpha=0.25, lw=0)


OBSTACLE_COLOR = "0.15"  # obstacles and intruders are dark, as in the camera frames


def draw_obstacles(ax, trace: dict[str, np.ndarray], sel: np.ndarray) -> None:
    """The run's static obstacles (trace key ``obstacles``: filled dark polygons, walls as thick
    dark lines) and the intruders of rows ``sel`` (trace key ``intruder``: their track dashed,
    their disc where it was last seen in the step)."""
    from matplotlib.patches import Circle, Polygon

    for poly in trace.get("obstacles", ()):
        poly = np.asarray(poly, np.float64)
        if poly.shape[0] >= 3:
            ax.add_patch(Polygon(poly, closed=True, facecolor=OBSTACLE_COLOR, edgecolor="k"))
        else:
            ax.plot(poly[:, 0], poly[:, 1], color=OBSTACLE_COLOR, lw=3, solid_capstyle="butt")
    intruder = trace.get("intruder")
    if intruder is None or intruder.size == 0 or sel.size == 0:
        return
    part = intruder[sel]  # (T, k, 3)
    for j in range(part.shape[1]):
        seen = np.flatnonzero(np.isfinite(part[:, j, 0]))
        if not seen.size:
            continue
        xy = part[seen, j, :2]
        ax.plot(xy[:, 0], xy[:, 1], "--", color=OBSTACLE_COLOR, lw=1.0)
        last = part[seen[-1], j]
        ax.add_patch(Circle(last[:2], last[2], facecolor=OBSTACLE_COLOR, alpha=0.6, lw=0))


def plot_trajectories(
    trace: dict[str, np.ndarray], show: Show, arena_half: np.ndarray, path: str | Path
) -> None:
    """One panel per show step: the step's patterns in their colours, each robot's path during
    the step, start positions as light blue stars and end positions as black circles; static
    obstacles and intruders dark (:func:`draw_obstacles`)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Circle

    steps = show.steps
    cols = min(4, len(steps))
    rows = math.ceil(len(steps) / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4 * cols, 4 * rows), squeeze=False)
    radius = trace["radius"]
    for k, ax in enumerate(axes.flat):
        if k >= len(steps):
            ax.axis("off")
            continue
        step = steps[k]
        sel = np.flatnonzero(trace["step"] == k)
        for pattern in step.patterns:
            color = np.asarray(pattern.color) / 255.0
            for ring in pattern.outline():
                if pattern.is_line:
                    ax.plot(
                        ring[:, 0],
                        ring[:, 1],
                        color=color,
                        lw=6,
                        alpha=0.35,
                        solid_capstyle="round",
                    )
                else:
                    ax.plot(ring[:, 0], ring[:, 1], color=color, lw=0.8, alpha=0.6)
            if not pattern.is_line:
                ax.add_patch(_filled(pattern.geometry, color))
        draw_obstacles(ax, trace, sel)
        if sel.size:
            pose = trace["pose"][sel]
            for i in range(pose.shape[1]):
                ax.plot(pose[:, i, 0], pose[:, i, 1], lw=0.9, color="0.25")
            ax.plot(
                pose[0, :, 0],
                pose[0, :, 1],
                "*",
                color="#7ec8ff",
                ms=9,
                mec="#3a8fd0",
                label="start",
            )
            for i in range(pose.shape[1]):
                ax.add_patch(Circle(pose[-1, i, :2], radius[i], fill=False, color="k", lw=0.9))
            dead = ~trace["alive"][sel[-1]]
            if dead.any():
                ax.plot(pose[-1, dead, 0], pose[-1, dead, 1], "x", color="r", ms=8, label="failed")
            t0, t1 = trace["t"][sel[0]], trace["t"][sel[-1]]
            ax.set_title(f"{k}: {step.name}  ({t1 - t0:.1f} s)", fontsize=10)
        else:
            ax.set_title(f"{k}: {step.name} (not reached)", fontsize=10)
        ax.set_xlim(-arena_half[0], arena_half[0])
        ax.set_ylim(-arena_half[1], arena_half[1])
        ax.set_aspect("equal")
        ax.tick_params(labelsize=7)
    fig.suptitle(
        f"{trace['pose'].shape[1]} robots: trajectories per step (stars start, circles end)"
    )
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
