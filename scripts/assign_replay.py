"""Replay the assignment problems of the planner bench's moving crowd (issue 21): the robots'
positions on every tick of swarmstage.bench.planner's crowd (Planner.step in closed loop) are
recorded once to an .npz, then solved in sequence by planner.assign.WarmAssignment, timing
each tick (CPU) and checking the cost against the dense certificate on a few ticks. For tuning the
warm solve in isolation from NH-ORCA. Usage:
python scripts/assign_replay.py 10000 [--ticks 31] [--record /tmp/crowd10000.npz] [--check 3]
"""

from __future__ import annotations

import argparse
import math
import os
import time

import numpy as np


def record(n: int, ticks: int, path: str) -> None:
    from planner.goals import clear_cache
    from planner.patterns import disk
    from planner.planner import Planner
    from swarmstage.bench.avoidance import unicycle
    from swarmstage.bench.planner import crowd_start
    from swarmstage.config import load_robot_type

    robot = load_robot_type("epuck")
    poses = crowd_start(n)
    radius = 1.3 * math.sqrt(n * robot.min_goal_spacing**2 * math.sqrt(3) / 2 / math.pi)
    planner = Planner(robot, seed=0)
    planner.set_patterns([disk((0.0, 0.0), radius, (255, 0, 0))])
    clear_cache()
    seq = []
    for tick in range(ticks):
        seq.append(poses[:, :2].copy())
        cmds = planner.step(poses, tick * robot.control_period)
        poses = unicycle(poses, cmds.v, cmds.w, robot.control_period)
    np.savez(path, positions=np.asarray(seq), goals=planner.goal_positions)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("n", type=int)
    ap.add_argument("--ticks", type=int, default=31)
    ap.add_argument("--record")
    ap.add_argument("--check", type=int, default=3, help="ticks checked by dense_violation")
    ap.add_argument("--repeat", type=int, default=1)
    args = ap.parse_args()
    path = args.record or f"/tmp/crowd{args.n}_{args.ticks}.npz"
    if not os.path.exists(path):
        record(args.n, args.ticks, path)
    data = np.load(path)
    seq, goals = data["positions"], data["goals"]
    from planner.assign import WarmAssignment, dense_violation

    per_tick = []
    for rep in range(args.repeat):
        solver = WarmAssignment()
        cpu, stats, worst = [], [], 0.0
        check = set(np.linspace(1, len(seq) - 1, args.check).astype(int).tolist())
        for k, p in enumerate(seq):
            c0 = time.process_time()
            x = solver.solve(p, goals)
            cpu.append((time.process_time() - c0) * 1e3)
            stats.append(solver.stats)
            if k in check:
                worst = max(worst, dense_violation(p, goals, x, solver.prices))
        warm = np.asarray(cpu[6:])
        per_tick.append(warm)
        print(
            f"n={args.n} cold {cpu[0]:.0f} ms; warm (ticks 6+) median {np.median(warm):.2f} ms,"
            f" max {warm.max():.2f} ms; dense violation {worst:.2e} m^2"
        )
        if rep == 0:
            s = stats[6:]
            for name in ("freed", "scans", "reprice", "rounds", "changed"):
                print(f"  {name}: median {np.median([getattr(t, name) for t in s]):.0f}")
    best = np.min(per_tick, axis=0)
    print(
        f"per tick least of {args.repeat} runs: median {np.median(best):.2f} ms, "
        f"max {best.max():.2f}"
    )


if __name__ == "__main__":
    main()
