"""`swarmstage goals`: the goals a show (or one drawn pattern) gives for N robots.

Prints one line per step (goals per pattern and the quality figures of
docs/architecture.md section 10), optionally writes them as JSON (``--out``) and draws them like
the paper's Fig. 1 (``--plot``).
"""

from __future__ import annotations

import argparse
from pathlib import Path

HELP = "goals of a show (built-in name, .toml) or a drawn pattern (.svg, .png) for N robots"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "show",
        metavar="SHOW|FILE",
        help="built-in show name (e.g. paper), a show .toml, or an .svg / .png pattern file "
        "(fitted into the arena inset by one robot diameter)",
    )
    parser.add_argument("--robots", type=int, required=True, metavar="N", help="robot count")
    parser.add_argument("--seed", type=int, default=0, metavar="S", help="goal seed (default 0)")
    parser.add_argument("--out", type=Path, metavar="F.json", help="write the goals as JSON")
    parser.add_argument("--plot", type=Path, metavar="F.png", help="draw patterns and goals")
    parser.add_argument("--arena", type=Path, metavar="FILE", help="arena.toml (default config)")
    parser.add_argument("--robot", default="epuck", metavar="TYPE", help="robot type (epuck)")
    parser.add_argument(
        "--mode", choices=("fill", "stroke"), default="fill", help=".svg: fill or stroke paths"
    )
    parser.add_argument(
        "--threshold", type=float, default=127, help=".png: grey level above which is inside"
    )


def run(args: argparse.Namespace) -> int:
    import json

    import numpy as np

    from planner.goals import CapacityError, generate_goals
    from planner.quality import (
        all_inside,
        covering_radius_ratio,
        cvt_energy,
        min_distance_ratio,
    )
    from swarmstage.config import ConfigError, load_arena, load_robot_type
    from swarmstage.shows import load_pattern_file, load_show

    robot = load_robot_type(args.robot)
    arena = load_arena(args.arena).arena if args.arena else None
    if args.robots < 1:
        raise ConfigError(f"--robots: must be >= 1, got {args.robots}")
    suffix = Path(args.show).suffix.lower()
    if suffix in (".svg", ".png"):
        loaded = load_pattern_file(
            args.show,
            robots=args.robots,
            arena=arena,
            robot=robot,
            mode=args.mode,
            threshold=args.threshold,
        )
    else:
        loaded = load_show(args.show, robots=args.robots, arena=arena, robot=robot)
    show = loaded.show
    print(
        f"{show.name}: {args.robots} robots, arena {loaded.arena.size[0]:.2f} x "
        f"{loaded.arena.size[1]:.2f} m (scale {loaded.scale:.3f}), seed {args.seed}"
    )
    results = []
    for i, step in enumerate(show.steps):
        try:
            goals = generate_goals(
                step.patterns, args.robots, seed=args.seed, min_spacing=robot.min_goal_spacing
            )
        except CapacityError as e:
            raise ConfigError(f"{loaded.source}: step[{i}] ({step.name}): {e}") from None
        counts, figures = [], []
        for k, pattern in enumerate(step.patterns):
            pts = goals.positions[goals.pattern == k]
            counts.append(len(pts))
            figures.append(
                (
                    cvt_energy(pts, pattern),
                    min_distance_ratio(pts, pattern),
                    covering_radius_ratio(pts, pattern),
                    all_inside(pts, pattern),
                )
            )
        results.append((step, goals))
        f = np.array([x[:3] for x in figures])
        gaps = _closest(goals.positions)
        print(
            f"  step {i} {step.name!r}: n={counts} spacing {goals.spacing:.3f} m, "
            f"closest {gaps:.3f} m | G={_fmt(f[:, 0], 4)} d_min/d_hex={_fmt(f[:, 1], 2)} "
            f"cover={_fmt(f[:, 2], 2)} inside={'yes' if all(x[3] for x in figures) else 'NO'}"
        )
    if args.out:
        doc = {
            "show": show.name,
            "robots": args.robots,
            "seed": args.seed,
            "scale": loaded.scale,
            "arena_size": list(loaded.arena.size),
            "steps": [
                {
                    "name": step.name,
                    "goals": goals.positions.tolist(),
                    "pattern": goals.pattern.tolist(),
                    "colors": goals.colors.tolist(),
                }
                for step, goals in results
            ],
        }
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(doc, indent=1) + "\n")
        print(f"wrote {args.out}")
    if args.plot:
        plot_goals(args.plot, show.name, results, loaded.arena.half_extent, robot.radius)
        print(f"wrote {args.plot}")
    return 0


def _closest(positions) -> float:
    import numpy as np
    from scipy.spatial import cKDTree

    if len(positions) < 2:
        return float("inf")
    return float(np.min(cKDTree(positions).query(positions, k=2)[0][:, 1]))


def _fmt(values, digits: int) -> str:
    text = [f"{v:.{digits}f}" if v != float("inf") else "-" for v in values]
    return text[0] if len(text) == 1 else "[" + ", ".join(text) + "]"


def plot_goals(path: Path, title: str, results, half_extent, robot_radius: float) -> None:
    """One panel per step: the patterns filled in their colour, the goals as robot-sized discs."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Circle, PathPatch, Rectangle
    from matplotlib.path import Path as MplPath
    from shapely.geometry.polygon import orient

    cols = min(len(results), 3)
    rows = (len(results) + cols - 1) // cols
    fig, axes = plt.subplots(rows, cols, figsize=(4.0 * cols, 4.0 * rows), squeeze=False)
    hx, hy = float(half_extent[0]), float(half_extent[1])
    for ax in axes.ravel()[len(results) :]:
        ax.axis("off")
    for ax, (step, goals) in zip(axes.ravel(), results, strict=False):
        ax.add_patch(Rectangle((-hx, -hy), 2 * hx, 2 * hy, fill=False, lw=1.0, ec="0.4"))
        for pattern in step.patterns:
            rgb = tuple(c / 255 for c in pattern.color)
            if pattern.is_line:
                for line in pattern.outline():
                    ax.plot(line[:, 0], line[:, 1], color=rgb, lw=3, alpha=0.6)
                continue
            for poly in pattern.polygons():
                poly = orient(poly, 1.0)  # holes run the other way round: nonzero fill skips them
                verts, codes = [], []
                for ring in (poly.exterior, *poly.interiors):
                    xy = list(ring.coords)
                    verts += xy
                    codes += (
                        [MplPath.MOVETO] + [MplPath.LINETO] * (len(xy) - 2) + [MplPath.CLOSEPOLY]
                    )
                ax.add_patch(PathPatch(MplPath(verts, codes), fc=rgb, ec=rgb, alpha=0.35, lw=1.0))
        for (x, y), c in zip(goals.positions, goals.colors, strict=True):
            ax.add_patch(Circle((x, y), robot_radius, fc=tuple(c / 255), ec="k", lw=0.8))
        ax.plot(goals.positions[:, 0], goals.positions[:, 1], "k.", ms=2)
        ax.set_xlim(-hx, hx)
        ax.set_ylim(-hy, hy)
        ax.set_aspect("equal")
        ax.set_xticks([])
        ax.set_yticks([])
        counts = [int((goals.pattern == k).sum()) for k in range(len(step.patterns))]
        ax.set_title(f"{step.name}  n={counts}", fontsize=10)
    fig.suptitle(f"{title}: {len(results[0][1])} robots", fontsize=12)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)
