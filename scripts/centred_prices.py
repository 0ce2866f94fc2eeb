"""Experiment (issue 21): does a warm solve need less repair when it starts from prices moved
towards the middle of their feasible range, instead of the last solve's (a vertex of the dual
polytope, tight on ~n edges beyond the assignment)? On the recorded crowd of
scripts/assign_replay.py, after every solve the stored start prices are replaced (the certified
ones are kept for the drift): each goal's price moves by beta / 2 of (up slack - down slack)
over the goal graph (its holder against its K nearest goals, their holders against it), a
move that keeps the goal graph's reduced costs >= 0 for beta <= 1. Prints the solver's
counters and CPU per warm tick for each beta (0: the solver as it is). Usage:
python scripts/centred_prices.py 10000 [--beta 0 0.5 1] [--passes 1]
"""

from __future__ import annotations

import argparse
import time

import numba
import numpy as np

from planner import assign


@numba.njit(cache=True)
def centre(px, py, gx, gy, x, y, v, nbr, beta, out):
    n = gx.shape[0]
    for j in range(n):
        k = y[j]
        own = (px[k] - gx[j]) ** 2 + (py[k] - gy[j]) ** 2 - v[j]
        down = np.inf  # how far v_j may fall before its holder prefers a neighbour goal
        up = np.inf  # how far it may rise before a neighbour goal's holder prefers j
        for t in range(nbr.shape[1]):
            l = nbr[j, t]
            down = min(down, (px[k] - gx[l]) ** 2 + (py[k] - gy[l]) ** 2 - v[l] - own)
            i = y[l]
            ui = (px[i] - gx[l]) ** 2 + (py[i] - gy[l]) ** 2 - v[l]
            up = min(up, (px[i] - gx[j]) ** 2 + (py[i] - gy[j]) ** 2 - v[j] - ui)
        down = max(down, 0.0)
        up = max(up, 0.0)
        out[j] = v[j] + 0.25 * beta * (up - down)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("n", type=int)
    ap.add_argument("--ticks", type=int, default=31)
    ap.add_argument("--beta", type=float, nargs="+", default=[0.0, 0.5, 1.0])
    ap.add_argument("--passes", type=int, default=1)
    args = ap.parse_args()
    data = np.load(f"/tmp/crowd{args.n}_{args.ticks}.npz")
    seq, goals = data["positions"], data["goals"]
    o = goals.mean(axis=0)
    gx = np.ascontiguousarray(goals[:, 0] - o[0])
    gy = np.ascontiguousarray(goals[:, 1] - o[1])
    for beta in args.beta:
        solver = assign.WarmAssignment()
        cpu, stats = [], []
        certified = None
        for p in seq:
            c0 = time.process_time()
            x = solver.solve(p, goals)
            cpu.append(time.process_time() - c0)
            stats.append(solver.stats)
            v = solver.prices
            if certified is not None and solver._drift is not None:
                solver._drift = v - certified  # both mean-free
            certified = v
            if beta > 0.0 and solver._nbr is not None:
                px = np.ascontiguousarray(p[:, 0] - o[0])
                py = np.ascontiguousarray(p[:, 1] - o[1])
                y = np.empty_like(x)
                y[x] = np.arange(x.shape[0])
                w = v.copy()
                for _ in range(args.passes):
                    out = np.empty_like(w)
                    centre(px, py, gx, gy, x, y, w, solver._nbr, beta, out)
                    w = out
                solver._v = w - w.mean()
        s = stats[6:]
        c = np.asarray(cpu[6:]) * 1e3
        figures = {
            k: float(np.median([getattr(t, k) for t in s]))
            for k in ("freed", "scans", "reprice", "rounds", "changed")
        }
        print(f"beta {beta}: median {np.median(c):6.2f} ms max {c.max():6.2f} ms {figures}")


if __name__ == "__main__":
    main()
