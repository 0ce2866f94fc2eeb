"""planner.assign._CENTRE_PASSES against the warm solve's CPU on the recorded crowd of
scripts/assign_replay.py (issue 21), the candidates interleaved tick by tick in one process
(best of --repeat per tick) with the solver's counters. Usage:
python scripts/centre_passes.py 10000 [--passes 0 1 2 4 8] [--repeat 2]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from planner import assign


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("n", type=int)
    ap.add_argument("--ticks", type=int, default=31)
    ap.add_argument("--passes", type=int, nargs="+", default=[0, 1, 2, 4, 8])
    ap.add_argument("--repeat", type=int, default=2)
    args = ap.parse_args()
    data = np.load(f"/tmp/crowd{args.n}_{args.ticks}.npz")
    seq, goals = data["positions"], data["goals"]
    best: dict[int, np.ndarray] = {}
    counters: dict[int, dict[str, float]] = {}
    for _ in range(args.repeat):
        solvers = {k: assign.WarmAssignment() for k in args.passes}
        cpu: dict[int, list[float]] = {k: [] for k in args.passes}
        stats: dict[int, list] = {k: [] for k in args.passes}
        for p in seq:
            for k, s in solvers.items():
                assign._CENTRE_PASSES = k
                c0 = time.process_time()
                s.solve(p, goals)
                cpu[k].append(time.process_time() - c0)
                stats[k].append(s.stats)
        for k in args.passes:
            c = np.asarray(cpu[k][6:]) * 1e3
            best[k] = c if k not in best else np.minimum(best[k], c)
            counters[k] = {
                name: float(np.median([getattr(t, name) for t in stats[k][6:]]))
                for name in ("freed", "scans", "reprice")
            }
    for k in args.passes:
        c = best[k]
        print(f"passes {k}: median {np.median(c):6.2f} ms, max {c.max():6.2f} ms, {counters[k]}")


if __name__ == "__main__":
    main()
