"""How much work the certificate's quadtree query does per robot on a recorded warm tick of
the crowd (issue 21): nodes whose bound is evaluated, leaf cells scanned and goals offered per
query, and where a robot's moved query point lies relative to its own goal (in cells). Uses a
copy of planner.sparse_lap._grid_query with counters. Usage (after scripts/assign_replay.py):
python scripts/query_cost.py 10000 [--ticks 31] [--tick 20]
"""

from __future__ import annotations

import argparse
import time

import numba
import numpy as np

from planner import assign, sparse_lap
from planner.sparse_lap import _box_gap

START_OWN = True  # start the search from the own goal's cell (as planner.sparse_lap does)


@numba.njit(cache=True)
def counted_query(x0, y0, h, g, levels, off, start, items, node, qx, qy, hx, hy, r, own):
    """_grid_query with k = 1 and own, returning per query (bounds evaluated, cells scanned,
    goals offered, the level of the highest node descended into)."""
    n = qx.shape[0]
    out = np.zeros((n, 4), np.int64)
    stack = np.empty(4 * (levels + 2) * 4, np.int64)
    for i in range(n):
        px = qx[i]
        py = qy[i]
        j = own[i]
        sx, sy = (hx[j], hy[j]) if START_OWN else (px, py)
        cx = max(0, min(int((sx - x0) / h), g - 1))
        cy = max(0, min(int((sy - y0) / h), g - 1))
        dx = hx[j] - px
        dy = hy[j] - py
        best = dx * dx + dy * dy - r[j]
        c = cy * g + cx
        out[i, 1] += 1
        for t in range(start[c], start[c + 1]):
            jj = items[t]
            if jj == j:
                continue
            out[i, 2] += 1
            dx = hx[jj] - px
            dy = hy[jj] - py
            best = min(best, dx * dx + dy * dy - r[jj])
        for lv in range(levels):
            sx0 = (cx >> (lv + 1)) << 1
            sy0 = (cy >> (lv + 1)) << 1
            for sib in range(4):
                nx_ = sx0 + (sib & 1)
                ny_ = sy0 + (sib >> 1)
                if nx_ == (cx >> lv) and ny_ == (cy >> lv):
                    continue
                stack[0] = lv
                stack[1] = nx_
                stack[2] = ny_
                top = 3
                while top > 0:
                    top -= 3
                    l2 = stack[top]
                    ix = stack[top + 1]
                    iy = stack[top + 2]
                    t = off[l2] + iy * (g >> l2) + ix
                    if node[t, 0] == -np.inf:
                        continue
                    out[i, 0] += 1
                    size = h * (1 << l2)
                    ax, ay = node[t, 1], node[t, 2]
                    bound = _box_gap(
                        px + ax,
                        py + ay,
                        x0 + ix * size,
                        y0 + iy * size,
                        x0 + (ix + 1) * size,
                        y0 + (iy + 1) * size,
                    )
                    bound -= 2.0 * (ax * px + ay * py) + node[t, 3] + node[t, 0]
                    if bound >= best:
                        continue
                    out[i, 3] = max(out[i, 3], l2)
                    if l2 == 0:
                        out[i, 1] += 1
                        c = iy * g + ix
                        for tt in range(start[c], start[c + 1]):
                            jj = items[tt]
                            out[i, 2] += 1
                            dx = hx[jj] - px
                            dy = hy[jj] - py
                            best = min(best, dx * dx + dy * dy - r[jj])
                        continue
                    for ch in range(4):
                        stack[top] = l2 - 1
                        stack[top + 1] = 2 * ix + (ch & 1)
                        stack[top + 2] = 2 * iy + (ch >> 1)
                        top += 3
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("n", type=int)
    ap.add_argument("--ticks", type=int, default=31)
    ap.add_argument("--tick", type=int, default=20)
    args = ap.parse_args()
    data = np.load(f"/tmp/crowd{args.n}_{args.ticks}.npz")
    seq, goals = data["positions"], data["goals"]
    solver = assign.WarmAssignment()
    for p in seq[: args.tick]:
        x = solver.solve(p, goals)
    v = solver.prices
    o = goals.mean(axis=0)
    px, py = np.ascontiguousarray(p[:, 0] - o[0]), np.ascontiguousarray(p[:, 1] - o[1])
    gx, gy = np.ascontiguousarray(goals[:, 0] - o[0]), np.ascontiguousarray(goals[:, 1] - o[1])
    c0 = time.process_time()
    index = sparse_lap.PowerIndex(px, py, gx, gy, v)
    c1 = time.process_time()
    rows = np.arange(args.n)
    best = index.query(rows, 1, x)
    c2 = time.process_time()
    for _ in range(5):
        index.query(rows, 1, x)
    c3 = time.process_time()
    c3 = c2 + (c3 - c2) / 5
    near = index.query(rows, 8)
    print("own kept:", np.mean(best[:, 0] == x), "k=8 checksum:", int(near.sum()))
    grid = index._grid
    cnt = counted_query(*grid, index._qx, index._qy, index._hx, index._hy, index._r, x)
    h = grid[2]
    off_cells = np.hypot(index._qx - index._hx[x], index._qy - index._hy[x]) / h
    print(f"build {1e3 * (c1 - c0):.2f} ms, query {1e3 * (c2 - c1):.2f} / {1e3 * (c3 - c2):.2f} ms")
    print(f"grid {grid[3]} x {grid[3]} cells, levels {grid[4]}, cell {h:.4f}")
    for k, name in enumerate(("bounds", "cells", "goals offered", "top level descended")):
        c = cnt[:, k]
        p99 = np.percentile(c, 99)
        print(f"  {name:20s} mean {c.mean():7.2f}  median {np.median(c):5.0f}  p99 {p99:6.0f}")
    med, p99 = np.median(off_cells), np.percentile(off_cells, 99)
    print(f"  query point to own goal, cells: median {med:.2f} p99 {p99:.2f}")
    r = index._r
    print(f"  weights r: span {r.max() - r.min():.4f} m^2 (cell^2 {h * h:.4f})")


if __name__ == "__main__":
    main()
