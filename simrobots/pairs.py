"""Close pairs of robots: every pair whose centres are at most ``reach`` apart, from a uniform
grid of cells at least ``reach`` wide (a counting sort, then each cell against itself and four
of its eight neighbours, so every pair is visited once).

The referees (simrobots.world.World's Verlet list, swarmstage.measure.Meter's least gap) list
these pairs every control tick; at 10,000 robots scipy's cKDTree (a build, then
``query_pairs`` or a k = 2 query) took ~12-30 ms a tick, the grid takes ~1-2 ms. The result is
the same set as ``cKDTree(xy).query_pairs(r=reach)`` (distance <= reach), in another order.
"""

from __future__ import annotations

import numba
import numpy as np

# cells per robot at most: a sparse, far-flung swarm gets coarser cells instead of a huge grid
_MAX_CELLS_PER_ROBOT = 4


def close_pairs(xy: np.ndarray, reach: float) -> np.ndarray:
    """Index pairs (p, 2) int64, i < j in each row, of the points xy (n, 2) m that are at most
    ``reach`` m apart (centre to centre). Non-finite points are in no pair."""
    xy = np.ascontiguousarray(xy, dtype=np.float64)
    n = xy.shape[0]
    if n < 2 or not reach > 0.0:
        return np.zeros((0, 2), np.int64)
    capacity = 8 * n + 64
    while True:
        out = np.empty((capacity, 2), np.int64)
        found = _pairs_within(xy, float(reach), out)
        if found <= capacity:
            return out[:found]
        capacity = found  # the kernel counted every pair: the second pass fits


@numba.njit(cache=True)
def _pairs_within(xy, reach, out):
    """Write the pairs into out (capacity, 2) in order of discovery; return how many there are
    (more than the capacity: only the first fitted; call again with room for all)."""
    n = xy.shape[0]
    finite = np.empty(n, np.bool_)
    xmin = np.inf
    xmax = -np.inf
    ymin = np.inf
    ymax = -np.inf
    for i in range(n):
        finite[i] = np.isfinite(xy[i, 0]) and np.isfinite(xy[i, 1])
        if finite[i]:
            xmin = min(xmin, xy[i, 0])
            xmax = max(xmax, xy[i, 0])
            ymin = min(ymin, xy[i, 1])
            ymax = max(ymax, xy[i, 1])
    if not xmin <= xmax:
        return 0
    h = reach
    nx = int((xmax - xmin) / h) + 1
    ny = int((ymax - ymin) / h) + 1
    while nx * ny > _MAX_CELLS_PER_ROBOT * n + 1024:
        h *= 2.0
        nx = int((xmax - xmin) / h) + 1
        ny = int((ymax - ymin) / h) + 1
    # robots by cell, a counting sort (as planner.orca_kernel.neighbour_table's: simrobots does
    # not depend on the planner)
    cell = np.full(n, -1, np.int64)
    start = np.zeros(nx * ny + 1, np.int64)
    for i in range(n):
        if finite[i]:
            cx = min(int((xy[i, 0] - xmin) / h), nx - 1)
            cy = min(int((xy[i, 1] - ymin) / h), ny - 1)
            cell[i] = cy * nx + cx
            start[cell[i] + 1] += 1
    for c in range(nx * ny):
        start[c + 1] += start[c]
    fill = start[:-1].copy()
    items = np.empty(n, np.int64)
    for i in range(n):
        if cell[i] >= 0:
            items[fill[cell[i]]] = i
            fill[cell[i]] += 1
    reach_sq = reach * reach
    capacity = out.shape[0]
    found = 0
    # the cell itself (pairs s < t within it), then E, NE, N, NW: each neighbour pair once
    off_x = (0, 1, 1, 0, -1)
    off_y = (0, 0, 1, 1, 1)
    for cy in range(ny):
        for cx in range(nx):
            c = cy * nx + cx
            for q in range(5):
                gx = cx + off_x[q]
                gy = cy + off_y[q]
                if gx < 0 or gx >= nx or gy >= ny:
                    continue
                d = gy * nx + gx
                for s in range(start[c], start[c + 1]):
                    i = items[s]
                    for t in range(s + 1 if q == 0 else start[d], start[d + 1]):
                        j = items[t]
                        dx = xy[i, 0] - xy[j, 0]
                        dy = xy[i, 1] - xy[j, 1]
                        if dx * dx + dy * dy <= reach_sq:
                            if found < capacity:
                                out[found, 0] = min(i, j)
                                out[found, 1] = max(i, j)
                            found += 1
    return found
