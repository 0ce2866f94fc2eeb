"""Per-stage CPU time of the warm assignment on the recorded crowd of scripts/assign_replay.py
(issue 21): wraps the kernels planner.assign calls (the repricing, the row reductions, the
augmenting paths, the certificate's index build and queries) with CPU timers and prints each
stage's median ms per warm tick (ticks 6+), best of --repeat runs per tick. Usage:
python scripts/assign_breakdown.py 10000 [--ticks 31] [--repeat 3]
(records /tmp/crowd{n}_{ticks}.npz first if missing, as assign_replay.py does)
"""

from __future__ import annotations

import argparse
import os
import time
from collections import defaultdict

import numpy as np

from planner import assign, sparse_lap

TIMES: dict[str, float] = defaultdict(float)


def _timed(name: str, fn):
    def wrapper(*args, **kwargs):
        c0 = time.process_time()
        try:
            return fn(*args, **kwargs)
        finally:
            TIMES[name] += time.process_time() - c0

    return wrapper


def _install() -> None:
    assign._sparse_reprice = _timed("reprice", assign._sparse_reprice)
    assign._keep_ties = _timed("keep_ties", assign._keep_ties)
    for name in ("augment_all", "free_infeasible", "greedy", "check", "certificate_scale"):
        if hasattr(sparse_lap, name):
            setattr(sparse_lap, name, _timed(name, getattr(sparse_lap, name)))
    for cls in (sparse_lap.PowerIndex, sparse_lap.DenseIndex):
        cls.__init__ = _timed(f"{cls.__name__}.build", cls.__init__)
        cls.query = _timed(f"{cls.__name__}.query", cls.query)
        cls.lowered = _timed(f"{cls.__name__}.lowered", cls.lowered)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("n", type=int)
    ap.add_argument("--ticks", type=int, default=31)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    path = f"/tmp/crowd{args.n}_{args.ticks}.npz"
    if not os.path.exists(path):
        raise SystemExit(f"run scripts/assign_replay.py {args.n} --ticks {args.ticks} first")
    data = np.load(path)
    seq, goals = data["positions"], data["goals"]
    _install()
    runs: list[dict[str, np.ndarray]] = []
    for _ in range(args.repeat):
        solver = assign.WarmAssignment()
        per: dict[str, list[float]] = defaultdict(list)
        for k, p in enumerate(seq):
            TIMES.clear()
            c0 = time.process_time()
            solver.solve(p, goals)
            total = time.process_time() - c0
            if k < 6:
                continue
            per["total"].append(total * 1e3)
            for name, t in TIMES.items():
                per[name].append(t * 1e3)
            per["other"].append((total - sum(TIMES.values())) * 1e3)
        runs.append({name: np.asarray(v) for name, v in per.items()})
    names = sorted(runs[0], key=lambda s: -np.median(runs[0][s]))
    print(f"n = {args.n}, warm ticks {len(runs[0]['total'])}, least of {args.repeat} runs per tick")
    for name in names:
        best = np.min([r[name] for r in runs if name in r], axis=0)
        print(f"  {name:22s} median {np.median(best):7.2f} ms  max {best.max():7.2f} ms")


if __name__ == "__main__":
    main()
