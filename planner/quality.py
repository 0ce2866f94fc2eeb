"""How well goals represent a pattern (docs/architecture.md section 10).

Filled patterns (area A, n goals):
- ``cvt_energy``: G = E n / (2 A^2) with E = integral over the pattern of the squared distance
  to the nearest goal; dimensionless, 5 / (36 sqrt 3) = 0.0802 for a hexagonal lattice.
- ``min_distance_ratio``: d_min / d_hex, d_hex = sqrt(2 A / (sqrt(3) n)) the hexagonal spacing.
- ``covering_radius_ratio``: the largest distance from a pattern point to its nearest goal over
  sqrt(A / n) (0.62 for an infinite hexagonal lattice).

Line patterns (length L) use the 1-D analogues with L in place of A: G = E n^2 / L^3 with E the
line integral (1/12 = 0.0833 for equal spacing), d_min / (L / n), covering radius / (L / n)
(0.5 for equal spacing).

The integrals are quadratures on a grid of at least 40 000 points (400 per goal) over the
pattern, plus its boundary sampled at half the grid step for the covering radius.
"""

from __future__ import annotations

import math

import numpy as np
import shapely
from scipy.spatial import cKDTree

from planner.patterns import Pattern

_POINTS_PER_GOAL = 400
_MIN_POINTS = 40_000
_MAX_POINTS = 1_000_000


def cvt_energy(goals: np.ndarray, pattern: Pattern) -> float:
    """Normalised CVT energy G of goals (n, 2) m for the pattern (module docstring)."""
    goals = _goals(goals)
    n = len(goals)
    if pattern.is_line:
        pts, ds = _line_samples(pattern, n)
        d = cKDTree(goals).query(pts)[0]
        length = pattern.length
        return float(np.sum(d**2 * ds) * n**2 / length**3)
    pts = _area_samples(pattern, n)
    d = cKDTree(goals).query(pts)[0]
    area = pattern.area
    energy = float(np.mean(d**2)) * area
    return energy * n / (2.0 * area**2)


def min_distance_ratio(goals: np.ndarray, pattern: Pattern) -> float:
    """d_min / d_hex (filled) or d_min / (L / n) (line); inf for a single goal."""
    goals = _goals(goals)
    n = len(goals)
    if n < 2:
        return math.inf
    d_min = float(np.min(cKDTree(goals).query(goals, k=2)[0][:, 1]))
    if pattern.is_line:
        return d_min / (pattern.length / n)
    return d_min / math.sqrt(2.0 * pattern.area / (math.sqrt(3.0) * n))


def covering_radius_ratio(goals: np.ndarray, pattern: Pattern) -> float:
    """max over the pattern of the distance to the nearest goal, over sqrt(A / n) (filled) or
    L / n (line)."""
    goals = _goals(goals)
    n = len(goals)
    tree = cKDTree(goals)
    if pattern.is_line:
        pts, _ = _line_samples(pattern, n)
        return float(np.max(tree.query(pts)[0])) / (pattern.length / n)
    pts = np.vstack([_area_samples(pattern, n), _boundary_samples(pattern, n)])
    return float(np.max(tree.query(pts)[0])) / math.sqrt(pattern.area / n)


def all_inside(goals: np.ndarray, pattern: Pattern) -> bool:
    """True when every goal lies in the pattern (on a line pattern: within 1e-9 m of it)."""
    goals = _goals(goals)
    return bool(np.all(pattern.contains(goals, tol=1e-9)))


def _goals(goals: np.ndarray) -> np.ndarray:
    g = np.asarray(goals, dtype=np.float64).reshape(-1, 2)
    if len(g) == 0:
        raise ValueError("no goals to measure")
    return g


def _step(pattern: Pattern, n: int) -> float:
    count = min(max(_POINTS_PER_GOAL * n, _MIN_POINTS), _MAX_POINTS)
    return math.sqrt(pattern.area / count)


def _area_samples(pattern: Pattern, n: int) -> np.ndarray:
    h = _step(pattern, n)
    x0, y0, x1, y1 = pattern.geometry.bounds
    gx, gy = np.meshgrid(np.arange(x0 + 0.5 * h, x1, h), np.arange(y0 + 0.5 * h, y1, h))
    gx, gy = gx.ravel(), gy.ravel()
    shapely.prepare(pattern.geometry)
    inside = shapely.contains_xy(pattern.geometry, gx, gy)
    return np.column_stack([gx[inside], gy[inside]])


def _boundary_samples(pattern: Pattern, n: int) -> np.ndarray:
    h = _step(pattern, n)
    boundary = shapely.segmentize(pattern.geometry.boundary, 0.5 * h)
    return shapely.get_coordinates(boundary)


def _line_samples(pattern: Pattern, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Midpoints (k, 2) of short equal arcs along the line(s) and their lengths (k,)."""
    pts, ds = [], []
    for line in pattern.lines():
        k = max(_POINTS_PER_GOAL * n, 4000)
        t = (np.arange(k) + 0.5) * line.length / k
        pts.append(shapely.get_coordinates(shapely.line_interpolate_point(line, t)))
        ds.append(np.full(k, line.length / k))
    # include the end points for the covering radius
    for line in pattern.lines():
        c = np.asarray(line.coords)[:, :2]
        pts.append(c[[0, -1]])
        ds.append(np.zeros(2))
    return np.vstack(pts), np.concatenate(ds)
