"""Uniform-grid neighbour search over small point sets in the plane (compiled with numba,
cached on disk): the blobs of one frame, the hot spots. A k-d tree costs more to build than
the whole search for a few hundred points."""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def cell_lists(xy, size):
    """A uniform grid of cells at least ``size`` wide (m) over the points ``xy`` (m, 2): (cell
    x, cell y per point, grid width, height, first point per cell (-1 none), next point in the
    same cell, the grid's origin x0, y0 and its cell size). A point that is not finite sits in
    cell 0 and is nobody's neighbour (its distances are NaN)."""
    m = xy.shape[0]
    x0, y0, x1, y1 = np.inf, np.inf, -np.inf, -np.inf
    for i in range(m):
        if np.isfinite(xy[i, 0]) and np.isfinite(xy[i, 1]):
            x0, x1 = min(x0, xy[i, 0]), max(x1, xy[i, 0])
            y0, y1 = min(y0, xy[i, 1]), max(y1, xy[i, 1])
    if x0 > x1:  # no finite point
        x0, y0, x1, y1 = 0.0, 0.0, 0.0, 0.0
    # a few blobs far out (reflections off the arena) must not make a huge grid
    while ((x1 - x0) / size + 1) * ((y1 - y0) / size + 1) > 4 * m + 4096:
        size *= 2.0
    gw = int((x1 - x0) / size) + 1
    gh = int((y1 - y0) / size) + 1
    cx = np.zeros(m, np.int64)
    cy = np.zeros(m, np.int64)
    head = np.full(gw * gh, -1, np.int64)
    nxt = np.full(m, -1, np.int64)
    for i in range(m - 1, -1, -1):
        if np.isfinite(xy[i, 0]) and np.isfinite(xy[i, 1]):
            cx[i] = min(int((xy[i, 0] - x0) / size), gw - 1)
            cy[i] = min(int((xy[i, 1] - y0) / size), gh - 1)
        c = cy[i] * gw + cx[i]
        nxt[i] = head[c]
        head[c] = i
    return cx, cy, gw, gh, head, nxt, x0, y0, size


@njit(cache=True, inline="always")
def nearest_in_cells(px, py, xy, tol, gw, gh, head, nxt, x0, y0, size):
    """Index of the point of ``xy`` nearest to (px, py) within ``tol`` (<= the cell size), -1
    if none; the grid from :func:`cell_lists`."""
    fx = np.floor((px - x0) / size)
    fy = np.floor((py - y0) / size)
    if not (-1.0 <= fx <= gw and -1.0 <= fy <= gh):  # no cell in reach (or not finite)
        return -1
    ci, cj = int(fx), int(fy)
    best, best_d2 = -1, tol * tol
    for gy in range(max(cj - 1, 0), min(cj + 2, gh)):
        for gx in range(max(ci - 1, 0), min(ci + 2, gw)):
            j = head[gy * gw + gx]
            while j >= 0:
                dx, dy = xy[j, 0] - px, xy[j, 1] - py
                d2 = dx * dx + dy * dy
                if d2 <= best_d2 and (best < 0 or d2 < best_d2 or j < best):
                    best, best_d2 = j, d2
                j = nxt[j]
    return best


@njit(cache=True)
def nearest_within(points, query, tol):
    """(q,) int64: for each of ``query`` (q, 2), the index of the nearest of ``points`` (n, 2)
    within ``tol`` (same unit), -1 when there is none."""
    out = np.full(query.shape[0], -1, np.int64)
    if points.shape[0] == 0:
        return out
    _, _, gw, gh, head, nxt, x0, y0, size = cell_lists(points, tol)
    for i in range(query.shape[0]):
        px, py = query[i, 0], query[i, 1]
        if np.isfinite(px) and np.isfinite(py):
            out[i] = nearest_in_cells(px, py, points, tol, gw, gh, head, nxt, x0, y0, size)
    return out
