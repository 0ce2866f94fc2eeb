"""The warm repricing's two limits (planner.assign._RESCANS, _CYCLE_WALK) against the work they
cause downstream (issue 21): variants of planner.assign._sparse_reprice compiled from its
source with other limits, the recorded crowd of scripts/assign_replay.py solved with each
(CPU per warm tick, best of --repeat, and the solver's counters). Usage:
python scripts/reprice_rescans.py 10000 [--rescans 2 3 5] [--walk 24] [--repeat 2]
"""

from __future__ import annotations

import argparse
import inspect
import time

import numba
import numpy as np

from planner import assign
from planner.sparse_lap import _c, _heap_pop, _heap_push

ORIGINAL = assign._sparse_reprice


def variant(rescans: int, walk: int):
    src = inspect.getsource(ORIGINAL.py_func).replace("@numba.njit(cache=True)\n", "")
    ns = {"np": np, "_c": _c, "_heap_pop": _heap_pop, "_heap_push": _heap_push}
    ns["_RESCANS"] = rescans
    ns["_CYCLE_WALK"] = walk
    exec(src, ns)
    return numba.njit(ns["_sparse_reprice"])


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("n", type=int)
    ap.add_argument("--ticks", type=int, default=31)
    ap.add_argument("--rescans", type=int, nargs="+", default=[2, 3, 5])
    ap.add_argument("--walk", type=int, nargs="+", default=[24])
    ap.add_argument("--repeat", type=int, default=2)
    args = ap.parse_args()
    data = np.load(f"/tmp/crowd{args.n}_{args.ticks}.npz")
    seq, goals = data["positions"], data["goals"]
    for walk in args.walk:
        for rescans in args.rescans:
            assign._sparse_reprice = variant(rescans, walk)
            best = None
            for _ in range(args.repeat):
                solver = assign.WarmAssignment()
                cpu, stats = [], []
                for p in seq:
                    c0 = time.process_time()
                    solver.solve(p, goals)
                    cpu.append(time.process_time() - c0)
                    stats.append(solver.stats)
                c = np.asarray(cpu[6:]) * 1e3
                best = c if best is None else np.minimum(best, c)
            s = stats[6:]
            figures = {
                k: float(np.median([getattr(t, k) for t in s]))
                for k in ("freed", "scans", "reprice", "rounds", "changed")
            }
            print(
                f"rescans {rescans:3d} walk {walk:3d}: median {np.median(best):6.2f} ms, "
                f"max {best.max():6.2f} ms, {figures}",
                flush=True,
            )


if __name__ == "__main__":
    main()
