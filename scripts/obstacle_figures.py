"""Figures of docs/architecture.md section 13 for the report: the closest approaches of robots to
static obstacles and to intruders, and how long the full loop takes to notice a dead robot.

    .venv/bin/python scripts/obstacle_figures.py --out out/obstacles [--seeds 3]

Runs (each seed): the pillar-and-wall show in the ideal loop; an intruder of radius 0.08 m crossing
a held formation at 0.1 m/s in the ideal loop; the pillar-and-wall show in the full loop with robot
3 dead at 4 s (detection latency = when its goal is freed, from the trace). Writes
``obstacles.json`` (every figure, per seed) and ``obstacles.png`` next to it.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests" / "swarmstage" / "backends"))

from test_obstacles_loop import HOLD, PILLAR_AND_WALL  # noqa: E402

from simrobots.intruders import Intruder  # noqa: E402
from swarmstage.backends.sim import run_full  # noqa: E402
from swarmstage.bus import loopback_endpoint  # noqa: E402
from swarmstage.config import load_robot_type  # noqa: E402
from swarmstage.ideal_loop import run_ideal  # noqa: E402
from swarmstage.shows import load_show  # noqa: E402
from swarmstage.simulation import SimOptions  # noqa: E402


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", default="out/obstacles")
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--no-full", action="store_true", help="skip the full-loop failure runs")
    args = ap.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "pillar_wall.toml").write_text(PILLAR_AND_WALL)
    (out / "hold.toml").write_text(HOLD)
    robot = load_robot_type("epuck")
    pillar = load_show(out / "pillar_wall.toml", robots=6)
    hold = load_show(out / "hold.toml", robots=6)
    walk = Intruder(10.0, 25.0, (-0.75, 0.02), (0.75, 0.02), 0.08)
    rows: dict[str, list] = {"obstacle": [], "intruder": [], "failure": []}
    for seed in range(args.seeds):
        r = run_ideal(robot, pillar, 6, SimOptions(seed=seed))
        rows["obstacle"].append({"seed": seed, **r.extra["obstacles"], "contacts": r.contacts})
        r = run_ideal(robot, hold, 6, SimOptions(seed=seed, intruders=(walk,), duration=30.0))
        rows["intruder"].append({"seed": seed, **r.extra["obstacles"], "contacts": r.contacts})
        if not args.no_full:
            t_fail, dead = 4.0, 3
            opts = SimOptions(seed=seed, fail=((t_fail, (dead,)),))
            r = run_full(robot, pillar, 6, opts, endpoint=loopback_endpoint())
            tr = r.trace
            row = int(np.flatnonzero(tr["id"] == dead)[0])
            freed = np.isnan(tr["goal"][:, row, 0]) & (tr["t"] >= t_fail)
            latency = float(tr["t"][np.argmax(freed)] - t_fail) if freed.any() else None
            rows["failure"].append(
                {
                    "seed": seed,
                    "latency_s": latency,
                    "completed": r.completed,
                    "contacts": r.contacts,
                    **r.extra["obstacles"],
                }
            )
        print(json.dumps({k: v[-1] for k, v in rows.items() if v}), flush=True)
    (out / "obstacles.json").write_text(json.dumps(rows, indent=2) + "\n")
    plot(rows, out / "obstacles.png")
    return 0


def plot(rows: dict[str, list], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(9, 3.5))
    ax = axes[0]
    for k, (key, label) in enumerate(
        (("min_obstacle_clearance", "obstacle"), ("min_intruder_clearance", "intruder"))
    ):
        src = rows["obstacle"] if label == "obstacle" else rows["intruder"]
        vals = [1000 * r[key] for r in src if r[key] is not None]
        ax.plot(np.full(len(vals), k), vals, "o", label=label)
    fail = [1000 * r["min_obstacle_clearance"] for r in rows["failure"]]
    ax.plot(np.full(len(fail), 2), fail, "o", label="obstacle, full loop")
    ax.axhline(0, color="k", lw=0.8)
    ax.set_xticks([0, 1, 2], ["pillar+wall\n(ideal)", "intruder\n(ideal)", "pillar+wall\n(full)"])
    ax.set_ylabel("closest approach, mm (disc to obstacle)")
    ax.set_title("closest approaches per seed")
    ax = axes[1]
    lat = [r["latency_s"] for r in rows["failure"] if r["latency_s"] is not None]
    ax.plot(np.arange(len(lat)), lat, "s")
    ax.axhline(1.0, color="0.5", ls="--", lw=0.8, label="rule window 1 s")
    ax.axhline(2.0, color="r", ls=":", lw=0.8, label="required <= 2 s")
    ax.set_ylim(0, 2.5)
    ax.set_xlabel("seed")
    ax.set_ylabel("s from failure to goal freed")
    ax.set_title("failure detection latency (full loop)")
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


if __name__ == "__main__":
    raise SystemExit(main())
