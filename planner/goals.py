"""Goal generation: n goal positions that represent a step's patterns (paper section III).

1. **Split** n over the patterns by effective area (:func:`split_counts`). Every goal is given
   the cell of a hexagonal lattice with nearest-neighbour spacing s, area ``HEX * s^2``
   (HEX = sqrt(3)/2). A filled pattern of area A holds A / (HEX s^2) goals, a line of length L
   holds L / s goals (its effective area is L * HEX * s). The common spacing s solves
   ``sum(A) + HEX * s * sum(L) = n * HEX * s^2``; the counts are rounded by largest remainder
   with at least 1 goal per pattern, 2 per line and 3 per ring.
2. **Filled patterns**: weighted Lloyd iteration (centroidal Voronoi tessellation) with density
   1 inside the pattern and exp(-(d / sigma)^2) at distance d outside (sigma = 0.1 s, cut at
   3 sigma), over the pattern's convex enclosing region. The Voronoi cells are evaluated on a
   quadrature grid (64 points per goal up to 100 goals, 40 beyond, 24 from 2000 goals in a
   pattern on, at least 2048): nearest generator by cKDTree, weighted centroids by bincount.
   Starts are seeded samples inside the pattern spread by best-candidate sampling; below 200
   goals min(8, 400 // goals) starts run 30 steps each and the one whose closest two goals are
   farthest apart goes on (up to 60 steps, over-relaxed by 1.6, until no goal moves more than
   1e-3 s), then 15 plain steps on a 2.5x finer grid. Goals that end outside are snapped to
   the nearest point 0.02 s inside.
3. **Lines** are placed by arc length (the exact 1-D CVT): the midpoints of n equal arcs of an
   open line, n equally spaced points (from the first point on) along a closed one.

Capacity: when the spacing would fall below ``min_spacing`` (robot diameter + 2 eps_max) --
nominally by the split, or in fact between two generated goals -- :class:`CapacityError` names
the pattern and says how many robots fit.

Bands (:func:`fit_lines`, used by shows): a line holds L / s goals, so a show scaled up by
sqrt(N / drawn) crowds its lines (length ~ sqrt N) long before its filled patterns (area ~ N).
When a step with lines cannot hold its robots at ``min_spacing`` (its lines crowded, or its
filled patterns crowded because the lines cannot take their share), every line of the step is
drawn as a band instead, a thick stroke that Lloyd fills with parallel rows: the line thickened
to a width w (flat ends, round joins) and filled like any other pattern. w is the width at which
the step's common spacing, the lines counting their area L w, is BAND_MARGIN min_spacing (about
w / (HEX s) rows), widened while the generated goals do not keep min_spacing.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import lru_cache

import numba
import numpy as np
import shapely
from scipy.spatial import cKDTree

from planner.patterns import Pattern

HEX = math.sqrt(3.0) / 2.0  # hexagonal cell area / spacing^2

_POINTS_PER_GOAL = 40  # quadrature points per goal in the Lloyd iteration
_POINTS_PER_GOAL_FEW = 64  # ... for up to _FEW goals, where it is cheap
_FEW = 100
_POINTS_PER_GOAL_MANY = 24  # ... and for _MANY goals or more in a pattern (grid ~s / 4.5)
_MANY = 2000
_MIN_POINTS = 2048  # quadrature points per pattern at least (few goals, fine shapes)
_START_ITERATIONS = 30  # Lloyd steps per start before choosing the best start
_START_TOLERANCE = 5e-3
_MAX_ITERATIONS = 60  # further steps for the chosen start
_MULTISTART_GOALS = 400  # starts = clip(400 // goals, 1, 8)
_MAX_STARTS = 8
_POLISH_ITERATIONS = 15  # further iterations on a finer grid, to converge the coarse result
_POLISH_REFINE = 2.5  # times the points of the coarse grid
_TOLERANCE = 1e-3  # stop when the largest move is below this fraction of the spacing
_CANDIDATES = 8  # best-candidate sampling of the start positions
_RELAX = 1.6  # over-relaxation of the Lloyd steps before the polish
_SIGMA = 0.1  # density decay length outside the pattern, fraction of the spacing
_LATTICE_GOALS = 100  # from this many goals on, Lloyd starts from a hexagonal lattice
_LATTICE_ITERATIONS = 12  # Lloyd steps from the lattice start
_LATTICE_INSET = 0.1  # the lattice start fills the pattern eroded by this fraction of s
_HOLE_COVER = 0.9  # a hole: a pattern point this far from every goal, in units of sqrt(A / n)
_HOLE_ROUNDS = 3  # rounds of moving goals into holes (sharp tips), each followed by ...
_HOLE_ITERATIONS = 6  # ... this many Lloyd steps


class CapacityError(ValueError):
    """Too many robots for a step (goal spacing below the minimum) or too few for its patterns."""

    def __init__(self, message: str, *, pattern_index: int | None = None, fit: int | None = None):
        super().__init__(message)
        self.pattern_index = pattern_index
        self.fit = fit  # how many robots fit the step (None when too few were given)


@dataclass(frozen=True)
class Goals:
    """Goals for one step.

    positions: (n, 2) float64 m, grouped by pattern in pattern order
    pattern:   (n,) int64 index of each goal's pattern in the step
    colors:    (n, 3) uint8 RGB of each goal's pattern
    spacing:   the nominal goal spacing s of the split, m (NaN when n == 0)
    """

    positions: np.ndarray
    pattern: np.ndarray
    colors: np.ndarray
    spacing: float = field(default=math.nan)

    def __len__(self) -> int:
        return int(self.positions.shape[0])


def minimum_counts(patterns: Sequence[Pattern]) -> np.ndarray:
    """(m,) int64: the fewest goals each pattern may get (1, 2 for a line, 3 for a ring)."""
    return np.array(
        [3 if p.kind == "ring" else 2 if p.is_line else 1 for p in patterns], dtype=np.int64
    )


def goal_spacing(patterns: Sequence[Pattern], n: int) -> float:
    """The common nominal goal spacing s (m) for n goals over the patterns (module docstring)."""
    if n <= 0:
        return math.nan
    area = sum(p.area for p in patterns if not p.is_line)
    length = sum(p.length for p in patterns if p.is_line)
    return _common_spacing(area, length, n)


def _common_spacing(area: float, length: float, n: int) -> float:
    """s solving area + HEX s length = n HEX s^2 (module docstring)."""
    return (HEX * length + math.sqrt((HEX * length) ** 2 + 4 * HEX * n * area)) / (2 * HEX * n)


def split_counts(patterns: Sequence[Pattern], n: int) -> np.ndarray:
    """(m,) int64 goals per pattern, summing to n, proportional to effective area, with the
    minimums of :func:`minimum_counts`. Raises CapacityError when n is below their sum."""
    patterns = tuple(patterns)
    m = len(patterns)
    if m == 0:
        raise ValueError("a step needs at least one pattern")
    mins = minimum_counts(patterns)
    if n < mins.sum():
        raise CapacityError(
            f"too few robots: this step needs at least {int(mins.sum())} "
            f"(1 per pattern, 2 per line, 3 per ring), got {n}"
        )
    s = goal_spacing(patterns, n)
    ideal = np.array(
        [p.length / s if p.is_line else p.area / (HEX * s * s) for p in patterns], dtype=np.float64
    )
    counts = np.maximum(mins, np.floor(ideal).astype(np.int64))
    # Largest remainder; the loops run at most m times beyond the minimums' excess.
    while counts.sum() < n:
        counts[int(np.argmax(ideal - counts))] += 1
    while counts.sum() > n:
        over = np.where(counts > mins, counts - ideal, -np.inf)
        counts[int(np.argmax(over))] -= 1
    return counts


def pattern_spacings(patterns: Sequence[Pattern], counts: np.ndarray) -> np.ndarray:
    """(m,) nominal spacing per pattern for the given counts, m: sqrt(A / (HEX n)) for filled
    patterns, L / n along a line."""
    return np.array(
        [
            p.length / c if p.is_line else math.sqrt(p.area / (HEX * c))
            for p, c in zip(patterns, counts, strict=True)
        ],
        dtype=np.float64,
    )


def capacity(patterns: Sequence[Pattern], min_spacing: float) -> int:
    """The most robots whose nominal split keeps every pattern's spacing >= min_spacing."""
    patterns = tuple(patterns)
    area = sum(p.area for p in patterns if not p.is_line)
    length = sum(p.length for p in patterns if p.is_line)
    n = int(math.floor((area + HEX * length * min_spacing) / (HEX * min_spacing**2) + 1e-9))
    lowest = int(minimum_counts(patterns).sum())
    while n >= lowest:
        if np.all(pattern_spacings(patterns, split_counts(patterns, n)) >= min_spacing - 1e-12):
            return n
        n -= 1
    return 0


def check_capacity(patterns: Sequence[Pattern], n: int, min_spacing: float) -> np.ndarray:
    """The split counts (m,) for n robots; CapacityError when a pattern's nominal spacing is
    below min_spacing (naming the pattern and how many robots fit nominally, see
    :func:`capacity`) or n is too small. A cheap check: generate_goals also checks the
    generated goals and searches the count that really fits."""
    patterns = tuple(patterns)
    counts = split_counts(patterns, n)
    if min_spacing > 0:
        spacing = pattern_spacings(patterns, counts)
        worst = int(np.argmin(spacing))
        if spacing[worst] < min_spacing - 1e-12:
            fit = capacity(patterns, min_spacing)
            raise _too_many(
                patterns, n, worst, int(counts[worst]), spacing[worst], min_spacing, fit
            )
    return counts


BAND_MARGIN = 1.3  # a band's nominal spacing over min_spacing (Lloyd's d_min is ~0.8 of it)
_BAND_TRIES = 4  # widenings tried, each by _BAND_WIDEN
_BAND_WIDEN = 1.15


def band_width(
    patterns: Sequence[Pattern], n: int, min_spacing: float, *, nominal: bool = True
) -> float:
    """The stroke width, m, of the step's lines as bands for n goals (module docstring, Bands):
    the width w at which the step's common spacing, the lines counting their area L w, is
    BAND_MARGIN min_spacing (at least one row, HEX s, wide). With ``nominal``: 0 (no band)
    while the split keeps every line's spacing >= min_spacing, or without lines."""
    patterns = tuple(patterns)
    if min_spacing <= 0 or n <= 0 or not any(p.is_line for p in patterns):
        return 0.0
    if nominal:
        counts = split_counts(patterns, n)
        spacing = pattern_spacings(patterns, counts)
        lines = [sp for p, sp in zip(patterns, spacing, strict=True) if p.is_line]
        if min(lines) >= min_spacing - 1e-12:
            return 0.0
    area = sum(p.area for p in patterns if not p.is_line)
    length = sum(p.length for p in patterns if p.is_line)
    s = BAND_MARGIN * min_spacing
    return max(HEX * s, (n * HEX * s * s - area) / length)


def thicken_lines(patterns: Sequence[Pattern], width: float) -> tuple[Pattern, ...]:
    """The patterns with every line drawn as a band ``width`` m wide; unchanged for width 0."""
    patterns = tuple(patterns)
    if width <= 0:
        return patterns
    return tuple(p.thickened(width) if p.is_line else p for p in patterns)


def fit_lines(
    patterns: Sequence[Pattern],
    n: int,
    min_spacing: float,
    *,
    seed: int = 0,
    check: bool = True,
) -> tuple[Pattern, ...]:
    """The step's patterns for n robots, its lines drawn as bands where the step cannot hold
    the robots otherwise (module docstring, Bands). With ``check``: unchanged when the goals
    generated for them (seed) keep min_spacing; else bands of :func:`band_width`, widened by
    _BAND_WIDEN up to _BAND_TRIES times until the goals keep it. Without: bands of the
    nominal :func:`band_width` (no goals generated)."""
    patterns = tuple(patterns)
    if min_spacing <= 0 or n <= 1 or not any(p.is_line for p in patterns):
        return patterns
    if not check:
        return thicken_lines(patterns, band_width(patterns, n, min_spacing))
    if _keeps_spacing(patterns, n, seed, min_spacing):
        return patterns
    width = band_width(patterns, n, min_spacing, nominal=False)
    for k in range(_BAND_TRIES + 1):
        banded = thicken_lines(patterns, width * _BAND_WIDEN**k)
        if _keeps_spacing(banded, n, seed, min_spacing):
            return banded
    return thicken_lines(patterns, width)


def _keeps_spacing(patterns: tuple[Pattern, ...], n: int, seed: int, min_spacing: float) -> bool:
    """Whether n goals for the patterns keep min_spacing, nominally and in fact (the check of
    generate_goals without its search for how many would fit)."""
    counts = split_counts(patterns, n)
    if np.any(pattern_spacings(patterns, counts) < min_spacing - 1e-12):
        return False
    close = _closest_pair(_generate_memo(patterns, n, seed).positions)
    return close is None or close[2] >= min_spacing - 1e-9


def generate_goals(
    patterns: Sequence[Pattern], n: int, *, seed: int = 0, min_spacing: float = 0.0
) -> Goals:
    """n goals representing the patterns (module docstring). Deterministic for a seed.

    min_spacing: the closest two goals may be, m (robot diameter + 2 eps_max = 0.11 m for the
    e-puck; 0 turns the check off). Raises CapacityError when it cannot be kept.
    """
    g = _generate_cached(tuple(patterns), int(n), int(seed), float(min_spacing))
    return Goals(g.positions.copy(), g.pattern.copy(), g.colors.copy(), g.spacing)


@lru_cache(maxsize=512)
def _generate_cached(patterns: tuple[Pattern, ...], n: int, seed: int, min_spacing: float) -> Goals:
    if min_spacing > 0 and n > 0:
        counts = split_counts(patterns, n)
        spacing = pattern_spacings(patterns, counts)
        worst = int(np.argmin(spacing))
        if spacing[worst] < min_spacing - 1e-12:
            fit = _actual_capacity(patterns, n, seed, min_spacing)
            raise _too_many(
                patterns, n, worst, int(counts[worst]), spacing[worst], min_spacing, fit
            )
    goals = _generate_memo(patterns, n, seed)
    if min_spacing > 0 and n >= 2:
        close = _closest_pair(goals.positions)
        if close is not None and close[2] < min_spacing - 1e-9:
            i, j, d = close
            pi, pj = int(goals.pattern[i]), int(goals.pattern[j])
            if pi != pj:
                raise CapacityError(
                    f"goals of pattern[{pj}] and pattern[{pi}] ({patterns[pi].kind}) come "
                    f"{d:.3f} m apart, below the minimum goal spacing {min_spacing:.3f} m: "
                    "move the patterns further apart",
                    pattern_index=pi,
                )
            counts = split_counts(patterns, n)
            fit = _actual_capacity(patterns, n, seed, min_spacing)
            raise _too_many(patterns, n, pi, int(counts[pi]), d, min_spacing, fit)
    return goals


def clear_cache() -> None:
    """Forget every memoised goal set (benchmarks and determinism tests recompute)."""
    _generate_cached.cache_clear()
    _generate_memo.cache_clear()


@lru_cache(maxsize=64)
def _generate_memo(patterns: tuple[Pattern, ...], n: int, seed: int) -> Goals:
    """_generate, memoised (its arrays are shared: callers copy)."""
    return _generate(patterns, n, seed)


def _generate(patterns: tuple[Pattern, ...], n: int, seed: int) -> Goals:
    if n == 0:
        return Goals(np.zeros((0, 2)), np.zeros(0, np.int64), np.zeros((0, 3), np.uint8))
    if not patterns:
        raise ValueError("a step needs at least one pattern")
    counts = check_capacity(patterns, n, 0.0)
    s = goal_spacing(patterns, n)
    pieces = []
    for index, (p, c) in enumerate(zip(patterns, counts, strict=True)):
        if p.is_line:
            pieces.append(_on_lines(p, int(c)))
        else:
            rng = np.random.default_rng([seed, index])
            pieces.append(_lloyd(p, int(c), rng))
    positions = np.vstack(pieces)
    pattern = np.repeat(np.arange(len(patterns), dtype=np.int64), counts)
    colors = np.array([p.color for p in patterns], dtype=np.uint8)[pattern]
    return Goals(positions, pattern, colors, float(s))


def _too_many(
    patterns: tuple[Pattern, ...],
    n: int,
    index: int,
    count: int,
    spacing: float,
    min_spacing: float,
    fit: int,
) -> CapacityError:
    return CapacityError(
        f"too many robots for pattern[{index}] ({patterns[index].kind}): {count} of {n} goals "
        f"would be {spacing:.3f} m apart, below the minimum goal spacing {min_spacing:.3f} m "
        f"(robot diameter + 2 eps_max); at most {fit} robots fit this step",
        pattern_index=index,
        fit=fit,
    )


def _actual_capacity(patterns: tuple[Pattern, ...], n: int, seed: int, min_spacing: float) -> int:
    """The largest count below n whose generated goals keep min_spacing: from the nominal
    capacity down, guided by the spacing ratio, then bisected up to the lowest failing count."""
    lowest = int(minimum_counts(patterns).sum())

    def gap(count: int) -> float:
        close = _closest_pair(_generate(patterns, count, seed).positions)
        return math.inf if close is None else close[2]

    failed, trial = n, min(n - 1, capacity(patterns, min_spacing))
    while trial >= lowest:
        d = gap(trial)
        if d >= min_spacing - 1e-9:
            break
        failed, trial = trial, min(trial - 1, int(trial * (d / min_spacing) ** 2))
    else:
        return 0
    ok = trial
    while failed - ok > 1:
        mid = (ok + failed) // 2
        if gap(mid) >= min_spacing - 1e-9:
            ok = mid
        else:
            failed = mid
    return ok


def _closest_pair(positions: np.ndarray) -> tuple[int, int, float] | None:
    if len(positions) < 2:
        return None
    d, idx = cKDTree(positions).query(positions, k=2)
    i = int(np.argmin(d[:, 1]))
    return i, int(idx[i, 1]), float(d[i, 1])


def _on_lines(p: Pattern, count: int) -> np.ndarray:
    """(count, 2) points along a line pattern by arc length (exact 1-D CVT)."""
    lines = p.lines()
    lengths = np.array([ln.length for ln in lines])
    total = float(lengths.sum())
    closed = len(lines) == 1 and lines[0].is_ring
    offset = 0.0 if closed else 0.5
    t = (np.arange(count) + offset) * total / count
    starts = np.concatenate([[0.0], np.cumsum(lengths)[:-1]])
    which = np.clip(np.searchsorted(starts, t, side="right") - 1, 0, len(lines) - 1)
    out = np.empty((count, 2))
    for k, line in enumerate(lines):
        sel = which == k
        if np.any(sel):
            pts = shapely.line_interpolate_point(line, t[sel] - starts[k])
            out[sel] = shapely.get_coordinates(pts)
    return out


def _lloyd(p: Pattern, count: int, rng: np.random.Generator) -> np.ndarray:
    """(count, 2) weighted-Lloyd goals inside the filled pattern p."""
    geom = p.geometry
    area = geom.area
    s = math.sqrt(area / (HEX * count))
    per_goal = (
        _POINTS_PER_GOAL_FEW
        if count <= _FEW
        else _POINTS_PER_GOAL_MANY
        if count >= _MANY
        else _POINTS_PER_GOAL
    )
    h = math.sqrt(area / max(per_goal * count, _MIN_POINTS))
    sigma = _SIGMA * s
    reach = 3.0 * sigma
    pts, weight = _quadrature(geom, h, sigma, reach)
    inside = weight == 1.0
    if count == 1:
        # one goal: the weighted centroid is the exact optimum
        return _snap_inside(p, (weight @ pts / weight.sum()).reshape(1, 2), 0.02 * s)
    if count >= _LATTICE_GOALS:
        # many goals: a hexagonal lattice of the nominal spacing is a centroidal Voronoi
        # tessellation already, away from the border; a few Lloyd steps settle the border
        gen = _lattice_start(geom, count, s, pts[inside], rng)
        gen = _iterate(gen, pts, weight, _LATTICE_ITERATIONS, _TOLERANCE * s, _RELAX)
        edge = shapely.get_coordinates(shapely.segmentize(geom.boundary, 0.25 * h))
        # hole candidates: every third quadrature point (h is ~s / 6: holes, ~s wide, stay
        # found) and the boundary samples; a k-d tree query of each per round
        spots = np.vstack([pts[inside][::3], edge])
        for _ in range(_HOLE_ROUNDS):
            moved = _fill_holes(gen, spots, _HOLE_COVER * math.sqrt(area / count), s)
            if not moved:
                break
            gen = _iterate(gen, pts, weight, _HOLE_ITERATIONS, _TOLERANCE * s, _RELAX)
        return _snap_inside(p, gen, 0.02 * s)
    # Lloyd ends in a local minimum that depends on the start; for few goals try a few seeded
    # starts and keep the one whose closest two goals are farthest apart.
    starts = int(np.clip(_MULTISTART_GOALS // count, 1, _MAX_STARTS))
    best, best_gap = None, -1.0
    for _ in range(starts):
        gen = _best_candidate(pts[inside], count, rng) + rng.uniform(-0.5 * h, 0.5 * h, (count, 2))
        if starts > 1:
            gen = _iterate(gen, pts, weight, _START_ITERATIONS, _START_TOLERANCE * s, _RELAX)
            gap = _closest_pair(gen)[2]
            if gap > best_gap:
                best, best_gap = gen, gap
        else:
            best = gen
    gen = _iterate(best, pts, weight, _MAX_ITERATIONS, _TOLERANCE * s, _RELAX)
    # polish on a finer grid: the coarse grid's fixed point is off by a fraction of h
    pts, weight = _quadrature(geom, h / math.sqrt(_POLISH_REFINE), sigma, reach)
    gen = _iterate(gen, pts, weight, _POLISH_ITERATIONS, _TOLERANCE * s)
    return _snap_inside(p, gen, 0.02 * s)


def _iterate(
    gen: np.ndarray,
    pts: np.ndarray,
    weight: np.ndarray,
    iterations: int,
    tolerance: float,
    relax: float = 1.0,
) -> np.ndarray:
    """Lloyd steps: each generator (n, 2) towards the weighted centroid of its Voronoi cell,
    the cells evaluated on the quadrature points pts (k, 2) with weights (k,). ``relax`` > 1
    over-relaxes (x + relax (c - x)), which reaches the same fixed points in fewer steps."""
    gen = np.ascontiguousarray(gen, dtype=np.float64).copy()
    px = np.ascontiguousarray(pts[:, 0])
    py = np.ascontiguousarray(pts[:, 1])
    w = np.ascontiguousarray(weight, dtype=np.float64)
    for _ in range(iterations):
        if _lloyd_step(gen, px, py, w, relax) < tolerance:
            break
    return gen


@numba.njit(cache=True)
def _lloyd_step(gen, px, py, w, relax):
    """One Lloyd step in place; returns the largest move before over-relaxation, m.

    The nearest generator of every quadrature point comes from a bucket grid of the
    generators (cells about one spacing wide), searched in square rings around the point's
    cell until no farther ring can hold a nearer generator: exact, and much cheaper than a
    k-d tree query for points that lie on a regular grid."""
    n = gen.shape[0]
    k = px.shape[0]
    x0 = min(gen[:, 0].min(), px.min())
    y0 = min(gen[:, 1].min(), py.min())
    x1 = max(gen[:, 0].max(), px.max())
    y1 = max(gen[:, 1].max(), py.max())
    cell = max(np.sqrt((x1 - x0) * (y1 - y0) / n), 1e-12)
    nx = int((x1 - x0) / cell) + 1
    ny = int((y1 - y0) / cell) + 1
    # counting sort of the generators into cells
    start = np.zeros(nx * ny + 1, np.int64)
    gcell = np.empty(n, np.int64)
    for i in range(n):
        c = int((gen[i, 1] - y0) / cell) * nx + int((gen[i, 0] - x0) / cell)
        gcell[i] = c
        start[c + 1] += 1
    for c in range(nx * ny):
        start[c + 1] += start[c]
    fill = start[:-1].copy()
    items = np.empty(n, np.int64)
    for i in range(n):
        items[fill[gcell[i]]] = i
        fill[gcell[i]] += 1
    mass = np.zeros(n)
    sx = np.zeros(n)
    sy = np.zeros(n)
    for q in range(k):
        qx, qy = px[q], py[q]
        cx = int((qx - x0) / cell)
        cy = int((qy - y0) / cell)
        best = np.inf
        arg = -1
        ring = 0
        while True:
            for yy in range(cy - ring, cy + ring + 1):
                if yy < 0 or yy >= ny:
                    continue
                edge = yy == cy - ring or yy == cy + ring
                step = 1 if edge else 2 * ring
                xx = cx - ring
                while xx <= cx + ring:
                    if 0 <= xx < nx:
                        c = yy * nx + xx
                        for t in range(start[c], start[c + 1]):
                            i = items[t]
                            dx = gen[i, 0] - qx
                            dy = gen[i, 1] - qy
                            d2 = dx * dx + dy * dy
                            if d2 < best:
                                best = d2
                                arg = i
                    if step == 0:
                        break
                    xx += step
            # every cell of the next ring is at least ring * cell away
            if arg >= 0 and best <= (ring * cell) ** 2:
                break
            if ring > nx + ny:
                break
            ring += 1
        mass[arg] += w[q]
        sx[arg] += w[q] * qx
        sy[arg] += w[q] * qy
    largest = 0.0
    for i in range(n):
        if mass[i] > 0:
            dx = sx[i] / mass[i] - gen[i, 0]
            dy = sy[i] / mass[i] - gen[i, 1]
            move = np.sqrt(dx * dx + dy * dy)
            if move > largest:
                largest = move
            gen[i, 0] += relax * dx
            gen[i, 1] += relax * dy
    return largest


def _lattice_start(
    geom, count: int, spacing: float, candidates: np.ndarray, rng: np.random.Generator
) -> np.ndarray:
    """(count, 2) points of a hexagonal lattice (seeded offset and rotation) inside geom eroded
    by _LATTICE_INSET spacings, the lattice spacing tuned so that about count points fall
    inside; the last few are added at the candidates (k, 2) farthest from the others, or the
    closest of the closest pairs removed."""
    x0, y0, x1, y1 = geom.bounds
    centre = np.array([(x0 + x1) / 2, (y0 + y1) / 2])
    half = 0.5 * math.hypot(x1 - x0, y1 - y0)
    offset = rng.uniform(0.0, 1.0, 2)
    angle = rng.uniform(0.0, math.pi / 3)
    rot = np.array([[math.cos(angle), math.sin(angle)], [-math.sin(angle), math.cos(angle)]])

    def inside(s: float) -> np.ndarray:
        m = int(half / (HEX * s)) + 2
        i, j = np.meshgrid(np.arange(-m, m + 1) + offset[0], np.arange(-m, m + 1) + offset[1])
        i, j = i.ravel(), j.ravel()
        q = np.column_stack([s * (i + 0.5 * j), s * HEX * j]) @ rot + centre
        inner = geom.buffer(-_LATTICE_INSET * s)
        if inner.is_empty:
            inner = geom
        shapely.prepare(inner)
        return q[shapely.contains_xy(inner, q[:, 0], q[:, 1])]

    s = spacing
    best = inside(s)
    for _ in range(8):  # the count inside goes as 1 / s^2
        if len(best) == count:
            break
        q = inside(s * math.sqrt(max(len(best), 1) / count))
        s *= math.sqrt(max(len(best), 1) / count)
        if abs(len(q) - count) <= abs(len(best) - count):
            best = q
    gen = best
    if len(gen) > count:
        for _ in range(len(gen) - count):
            d, idx = cKDTree(gen).query(gen, k=2)
            gen = np.delete(gen, int(np.argmin(d[:, 1])), axis=0)
    elif len(gen) < count:
        gap = cKDTree(gen).query(candidates)[0] if len(gen) else np.full(len(candidates), np.inf)
        extra = []
        for _ in range(count - len(gen)):
            far = int(np.argmax(gap))
            extra.append(candidates[far])
            gap = np.minimum(gap, np.hypot(*(candidates - candidates[far]).T))
        gen = np.vstack([gen, np.array(extra)]) if len(gen) else np.array(extra)
    return gen


def _fill_holes(gen: np.ndarray, spots: np.ndarray, radius: float, spacing: float) -> int:
    """Move goals into the holes of a tessellation, in place: the spots (k, 2) of the pattern
    farther than radius from every goal (the lattice start leaves them in sharp tips, which
    Lloyd steps do not fill) each get a goal of one of the closest pairs, at most one spot per
    spacing. The pairs are taken closest first, one goal of each and none twice (a goal moved
    into a hole is far from every other, so the pairs that follow are those a recomputation
    would find). Returns how many goals moved."""
    d = cKDTree(gen).query(spots)[0]
    far = np.flatnonzero(d > radius)
    far = far[np.argsort(-d[far], kind="stable")]
    picks = _spaced(np.ascontiguousarray(spots[far]), spacing)
    picks = [int(far[k]) for k in picks]
    if not picks:
        return 0
    dist, idx = cKDTree(gen).query(gen, k=2)
    used = np.zeros(gen.shape[0], bool)
    movers: list[int] = []
    for i in np.argsort(dist[:, 1], kind="stable"):
        if len(movers) == len(picks):
            break
        if used[i] or used[idx[i, 1]]:
            continue
        movers.append(int(i))
        used[i] = used[idx[i, 1]] = True
    gen[movers] = spots[picks[: len(movers)]]
    return len(movers)


@numba.njit(cache=True)
def _spaced(points, spacing):
    """Indices of the points (k, 2), in their order, each more than spacing from those taken
    before it (greedy)."""
    out = np.empty(points.shape[0], np.int64)
    count = 0
    s2 = spacing * spacing
    for q in range(points.shape[0]):
        ok = True
        for t in range(count):
            dx = points[q, 0] - points[out[t], 0]
            dy = points[q, 1] - points[out[t], 1]
            if dx * dx + dy * dy <= s2:
                ok = False
                break
        if ok:
            out[count] = q
            count += 1
    return out[:count]


def _best_candidate(candidates: np.ndarray, count: int, rng: np.random.Generator) -> np.ndarray:
    """(count, 2) seeded samples from candidates (k, 2) spread by Mitchell's best-candidate
    rule: each new sample is the one of a few random candidates farthest from those taken."""
    tries = _CANDIDATES
    pool = candidates[rng.integers(0, len(candidates), size=(count, tries))]
    out = np.empty((count, 2))
    out[0] = pool[0, 0]
    nearest = np.full((count, tries), np.inf)
    for i in range(1, count):
        d = np.hypot(pool[i:, :, 0] - out[i - 1, 0], pool[i:, :, 1] - out[i - 1, 1])
        np.minimum(nearest[i:], d, out=nearest[i:])
        out[i] = pool[i, int(np.argmax(nearest[i]))]
    return out


def _quadrature(geom, h: float, sigma: float, reach: float) -> tuple[np.ndarray, np.ndarray]:
    """Grid points (k, 2) of spacing h over the pattern's enclosing region and their density:
    1 inside, exp(-(d/sigma)^2) within ``reach`` outside (points farther out weigh < 1.3e-4
    and are left out)."""
    x0, y0, x1, y1 = geom.bounds
    xs = np.arange(x0 - reach + 0.5 * h, x1 + reach, h)
    ys = np.arange(y0 - reach + 0.5 * h, y1 + reach, h)
    gx, gy = np.meshgrid(xs, ys)
    gx, gy = gx.ravel(), gy.ravel()
    shapely.prepare(geom)
    inside = shapely.contains_xy(geom, gx, gy)
    hull = geom.convex_hull.buffer(reach, quad_segs=4)
    band = geom.buffer(reach, quad_segs=4)
    shapely.prepare(band)
    shapely.prepare(hull)
    near = ~inside & shapely.contains_xy(band, gx, gy) & shapely.contains_xy(hull, gx, gy)
    # distance to the pattern = distance to its boundary, from boundary samples h/4 apart
    # (error below h/100 here, against a density decay length of sigma > h/2)
    edge = shapely.get_coordinates(shapely.segmentize(geom.boundary, 0.25 * h))
    d = cKDTree(edge).query(np.column_stack([gx[near], gy[near]]))[0]
    pts = np.concatenate(
        [np.column_stack([gx[inside], gy[inside]]), np.column_stack([gx[near], gy[near]])]
    )
    weight = np.concatenate([np.ones(int(inside.sum())), np.exp(-((d / sigma) ** 2))])
    return pts, weight


def _snap_inside(p: Pattern, points: np.ndarray, inset: float) -> np.ndarray:
    """Move points outside the pattern to the nearest point at least ``inset`` m inside it
    (or on its boundary where it is thinner than that)."""
    out = ~p.contains(points, tol=0.0)
    if not np.any(out):
        return points
    target = p.geometry.buffer(-inset)
    if target.is_empty:
        target = p.geometry
    lines = shapely.shortest_line(target, shapely.points(points[out]))
    points = points.copy()
    points[out] = shapely.get_coordinates(lines).reshape(-1, 2, 2)[:, 0]
    return points
