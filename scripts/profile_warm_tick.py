"""Where the planner's warm tick spends its time on the bench's moving crowd (issue 21).

Runs swarmstage.bench.planner's crowd (a jittered 0.15 m grid that is to form a disk, Planner.step
in closed loop by exact unicycle integration, no RVO2) for n robots, and profiles the ticks after
the first five with cProfile (numba kernels show as one call each, so their time is theirs).
Prints the per-tick CPU median / max, the top functions by own time and the cumulative time of
the planner's stages. Usage:
python scripts/profile_warm_tick.py 10000 [--ticks 25] [--top 30]
"""

from __future__ import annotations

import argparse
import cProfile
import pstats
import time

import numpy as np

from swarmstage.bench.avoidance import WARMUP_TICKS, unicycle
from swarmstage.bench.planner import crowd_planner
from swarmstage.config import load_robot_type

STAGES = (
    "solve",  # WarmAssignment.solve
    "_sparse_reprice",
    "_sparse_solve",
    "augment_all",
    "query",
    "__init__",
    "nh_orca",
    "nh_all",
    "update",  # GoalHold / MakeWay / failures
    "settle_controls",
    "preferred_velocity",
    "perturb_preferred",
)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("n", type=int)
    ap.add_argument("--ticks", type=int, default=25)
    ap.add_argument("--top", type=int, default=30)
    args = ap.parse_args()
    robot = load_robot_type("epuck")
    n = args.n
    dt = robot.control_period
    poses, planner = crowd_planner(n, robot)
    prof = cProfile.Profile()
    cpu: list[float] = []
    stats: list = []
    for tick in range(1 + WARMUP_TICKS + args.ticks):
        timed = tick > WARMUP_TICKS
        c0 = time.process_time()
        if timed:
            prof.enable()
        cmds = planner.step(poses, tick * dt)
        if timed:
            prof.disable()
            cpu.append((time.process_time() - c0) * 1e3)
            stats.append(planner.assigner.stats)
        else:
            print(f"tick {tick}: {(time.process_time() - c0) * 1e3:.1f} ms CPU", flush=True)
        poses = unicycle(poses, cmds.v, cmds.w, dt)
    c = np.asarray(cpu)
    print(f"n = {n}: warm tick CPU median {np.median(c):.1f} ms, max {c.max():.1f} ms")
    print("per tick CPU ms:", " ".join(f"{x:.0f}" for x in c))
    print(
        "assignment per tick: rounds",
        [s.rounds for s in stats],
        "freed",
        [s.freed for s in stats],
        "scans",
        [s.scans for s in stats],
        "reprice",
        [s.reprice for s in stats],
    )
    ps = pstats.Stats(prof)
    ps.sort_stats("tottime").print_stats(args.top)
    ticks = len(cpu)
    print("cumulative ms per tick by function name:")
    for (file, line, name), row in sorted(ps.stats.items(), key=lambda kv: -kv[1][3]):
        if name in STAGES or row[3] / ticks > 2e-3:
            print(f"  {row[3] / ticks * 1e3:8.2f} ms  {name}  {file.split('/')[-1]}:{line}")


if __name__ == "__main__":
    main()
