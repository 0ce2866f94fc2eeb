"""The planner bench's moving crowd (swarmstage.bench.planner.planner_step_crowd) with the old
assignment (planner/assign.py and planner/sparse_lap.py of a git revision, default main
e05d11e, loaded from git by scripts/revision_solver.py) and the new one (the working tree's),
one after the other in one process, with RVO2 beside each. Usage:
python scripts/crowd_old_new.py 1000 3000 [--ticks 40] [--old REV] [--new-only] [--old-only]
[--json F]"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from swarmstage.bench.planner import planner_step_crowd
from swarmstage.config import load_robot_type

OLD = "e05d11e"


def old_solver(rev: str = OLD):
    from revision_solver import solver_at

    solver = solver_at(rev)
    _compile(solver)
    return solver


def _compile(solver) -> None:
    """A cold and a warm solve on a small instance: the numba kernels compiled beforehand."""
    import numpy as np

    rng = np.random.default_rng(0)
    p, g = rng.uniform(-1, 1, (300, 2)), rng.uniform(-1, 1, (300, 2))
    s = solver()
    s.solve(p, g)
    s.solve(p + 0.01, g)


def summary(row: dict) -> dict:
    rvo = row.get("rvo2_do_step") or {}
    return {
        "first_tick_s": row["first_tick"]["wall_s"],
        "first_tick_cpu_s": row["first_tick"]["cpu_s"],
        "tick_median_ms": row["planner_step"]["median_ms"],
        "tick_max_ms": row["planner_step"]["max_ms"],
        "tick_cpu_median_ms": row["planner_step"]["cpu_median_ms"],
        "tick_cpu_max_ms": row["planner_step"]["cpu_max_ms"],
        "rvo2_median_ms": rvo.get("median_ms"),
        "rvo2_cpu_median_ms": rvo.get("cpu_median_ms"),
        "ratio": row.get("planner_step_over_rvo2"),
        "ratio_cpu": row.get("planner_step_over_rvo2_cpu"),
        "optimal": row["every_checked_tick_optimal"],
        "checks": [
            {
                k: c.get(k)
                for k in ("tick", "dense_certificate_violation_m2", "relative_cost_difference")
            }
            for c in row["checked_ticks"]
        ],
    }


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("sizes", type=int, nargs="+")
    ap.add_argument("--ticks", type=int, default=40)
    ap.add_argument("--old", default=OLD, help="git revision of the old assignment")
    ap.add_argument("--new-only", action="store_true")
    ap.add_argument("--old-only", action="store_true")
    ap.add_argument("--json")
    args = ap.parse_args()
    robot = load_robot_type("epuck")
    out: dict = {}
    old = None if args.new_only else old_solver(args.old)
    from planner.assign import WarmAssignment

    _compile(WarmAssignment)
    for n in args.sizes:
        out[str(n)] = {}
        if not args.old_only:
            out[str(n)]["new"] = summary(planner_step_crowd(n, args.ticks, robot))
            print(n, "new", out[str(n)]["new"], flush=True)
        if old is not None:
            row = planner_step_crowd(n, args.ticks, robot, assigner=old)
            out[str(n)]["old"] = summary(row)
            print(n, "old", out[str(n)]["old"], flush=True)
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
