"""Goal assignment (seed paper eq. 4): the robots -> goals bijection of least squared distance.

Two entry points:

- :func:`assign_goals` (stateless): scipy's ``linear_sum_assignment`` on the dense cost matrix,
  the reference optimum.
- :class:`WarmAssignment` (stateful, what the planner calls every tick): an exact
  Jonker-Volgenant shortest-augmenting-path solver (Jonker & Volgenant, Computing 38, 1987)
  that keeps its column prices (dual variables) and its assignment from one call to the next.
  None of scipy (``linear_sum_assignment``, ``min_weight_full_bipartite_matching``), ``lap`` or
  ``lapjv`` accepts a starting solution or starting duals, so the solver is written here, compiled
  with numba (cached on disk).

Exactness. The solver keeps one price v_j per goal; robot i may hold goal j only while j
minimises c_ij - v_j over all goals (c_ij the squared distance), which with u_i = min_j (c_ij -
v_j) is dual feasibility plus complementary slackness: an assignment that every robot holds this
way is optimal (linear-programming duality). Every call ends with that certificate checked over
the full dense cost, O(n^2); should it fail beyond round-off the call falls back to scipy.

Warm start. When the goals are those of the previous call (same count, same positions), the
previous prices and assignment are kept, every robot whose previous goal still minimises
c_ij - v_j keeps it, and only the others are re-inserted by shortest augmenting paths, which are
short because the prices are nearly right. When the goals (or their number) change, the solve is
cold: column reduction, reduction transfer, two passes of augmenting row reduction, then
augmenting paths, as in LAPJV.

Ties. Where the previous tick's assignment is still optimal it is kept: the difference between
the new and the previous assignment splits into disjoint cycles of robots, and every cycle on
which the previous goals cost no more than the new ones (to round-off, 1e-12 of the cycle's
cost) is switched back. A robot therefore changes goal only where that strictly lowers the
total cost.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np
from scipy.optimize import linear_sum_assignment
from scipy.spatial.distance import cdist

# Relative round-off allowed in the optimality certificate (against the largest |c - v|) and
# in the tie-keeping cycle test (against the cycle's cost).
_CERTIFICATE_TOL = 1e-13
_TIE_TOL = 1e-12
_ARR_PASSES = 2  # augmenting row reduction passes of a cold solve (as in LAPJV)
_REPRICE_VISITS = 8  # relabellings of one goal before the repricing gives up (see _reprice)
_REPRICE_BUDGET = 4  # row scans of the repricing, in units of n


def assign_goals(positions: np.ndarray, goals: np.ndarray) -> np.ndarray:
    """Optimal assignment of n robots to n goals (Hungarian / Jonker-Volgenant via scipy).

    positions: (n, 2) robot positions, m. goals: (n, 2) goal positions, m.
    Returns (n,) int64: ``goal_index[i]`` is the goal of robot i; it is a permutation of
    0..n-1 minimising sum_i ||goals[goal_index[i]] - positions[i]||^2.
    Raises ValueError on bad shapes, unequal counts or non-finite input.
    """
    p, g = _checked(positions, goals)
    n = p.shape[0]
    if n == 0:
        return np.zeros(0, dtype=np.int64)
    return _scipy_assignment(p, g)


def assignment_cost(positions: np.ndarray, goals: np.ndarray, goal_index: np.ndarray) -> float:
    """Sum of squared distances of an assignment, m^2 (the objective of eq. 4)."""
    d = np.asarray(goals)[np.asarray(goal_index)] - np.asarray(positions)
    return float(np.einsum("ij,ij->", d, d))


@dataclass(frozen=True)
class SolveStats:
    """What one :meth:`WarmAssignment.solve` did.

    cold:      the solve started from scratch (first call, new goals or a new count)
    reprice:   rows scanned by the warm repricing after its first full pass
    freed:     robots without a goal after the start (cold: after the reductions; warm: those
               whose previous goal was no longer a best choice)
    paths:     augmenting paths searched (robots still free after the row reduction)
    scans:     robots' rows scanned by the path searches, O(n) each
    kept:      robots switched back to their previous goal by the tie rule
    changed:   robots whose goal differs from the previous call's (0 on a cold solve)
    violation: the certificate's largest reduced-cost violation, m^2 (round-off only)
    fallback:  the certificate failed and scipy's assignment was returned instead
    """

    cold: bool
    reprice: int
    freed: int
    paths: int
    scans: int
    kept: int
    changed: int
    violation: float
    fallback: bool


class WarmAssignment:
    """Exact eq.-4 assignment that starts from the previous call's solution (module docstring).

    ``solve(positions, goals)`` returns the same total cost as scipy's linear_sum_assignment
    (to round-off). It resets itself when the goals or their count change; :meth:`reset` forces
    the next solve to be cold. ``stats`` describes the last solve.
    """

    def __init__(self) -> None:
        self._goals: np.ndarray | None = None  # (n, 2) goals of the previous call
        self._x: np.ndarray | None = None  # (n,) int64 goal per robot
        self._v: np.ndarray | None = None  # (n,) float64 price per goal, m^2
        self.stats: SolveStats | None = None

    def reset(self) -> None:
        """Forget the previous solution: the next solve is cold."""
        self._goals = self._x = self._v = None

    def solve(self, positions: np.ndarray, goals: np.ndarray) -> np.ndarray:
        """(n,) int64 goal index per robot, a permutation of 0..n-1 minimising the sum of
        squared distances. positions (n, 2) m, goals (n, 2) m; ValueError on bad input."""
        p, g = _checked(positions, goals)
        n = p.shape[0]
        if n == 0:
            self.reset()
            self.stats = SolveStats(True, 0, 0, 0, 0, 0, 0, 0.0, False)
            return np.zeros(0, dtype=np.int64)
        px, py = np.ascontiguousarray(p[:, 0]), np.ascontiguousarray(p[:, 1])
        gx, gy = np.ascontiguousarray(g[:, 0]), np.ascontiguousarray(g[:, 1])
        warm = (
            self._goals is not None
            and self._goals.shape == g.shape
            and np.array_equal(self._goals, g)
        )
        kept = changed = 0
        second = np.empty(n)
        if warm:
            assert self._x is not None and self._v is not None
            prev = self._x
            x, v = prev.copy(), self._v.copy()
            y = np.empty(n, np.int64)
            y[x] = np.arange(n, dtype=np.int64)
            violation, reprice, freed, scans = _jv_warm(px, py, gx, gy, x, y, v, second)
            paths = freed
        else:
            prev = None
            x = np.full(n, -1, np.int64)
            y = np.full(n, -1, np.int64)
            v = np.zeros(n)
            freed, paths, scans = _jv_cold(px, py, gx, gy, x, y, v)
            reprice = 0
            violation = _margins(px, py, gx, gy, x, v, second)
        scale = _cost_scale(px, py, gx, gy, x, v)
        fallback = not violation <= _CERTIFICATE_TOL * scale
        if fallback:
            x = _scipy_assignment(p, g)
            self.reset()
        else:
            if prev is not None:
                kept = _keep_ties(px, py, gx, gy, x, y, prev, _TIE_TOL)
                changed = int(np.count_nonzero(x != prev))
            self._goals = g.copy()
            self._x = x
            self._v = v - v.max()  # only differences matter; keep the prices near zero
        self.stats = SolveStats(
            not warm,
            int(reprice),
            int(freed),
            int(paths),
            int(scans),
            kept,
            changed,
            float(violation),
            fallback,
        )
        return x.copy()


# --------------------------------------------------------------------------------------------
# Helpers


def _checked(positions: np.ndarray, goals: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    p = np.asarray(positions, dtype=np.float64)
    g = np.asarray(goals, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 2:
        raise ValueError(f"positions must have shape (n, 2), got {p.shape}")
    if g.ndim != 2 or g.shape[1] != 2:
        raise ValueError(f"goals must have shape (n, 2), got {g.shape}")
    if p.shape[0] != g.shape[0]:
        raise ValueError(f"need as many goals as robots: {p.shape[0]} robots, {g.shape[0]} goals")
    if not (np.isfinite(p).all() and np.isfinite(g).all()):
        raise ValueError("positions and goals must be finite")
    return p, g


def _scipy_assignment(p: np.ndarray, g: np.ndarray) -> np.ndarray:
    rows, cols = linear_sum_assignment(cdist(p, g, "sqeuclidean"))
    out = np.empty(p.shape[0], dtype=np.int64)
    out[rows] = cols
    return out


# --------------------------------------------------------------------------------------------
# The compiled solver. Costs are squared distances computed on the fly (no n x n matrix):
# c(i, j) = (px[i] - gx[j])^2 + (py[i] - gy[j])^2. x[i] is robot i's goal, y[j] goal j's robot
# (-1: none), v[j] goal j's price. Invariant: every assigned robot's goal minimises c(i, .) - v.


@numba.njit(cache=True, inline="always")
def _c(px, py, gx, gy, i, j):
    dx = px[i] - gx[j]
    dy = py[i] - gy[j]
    return dx * dx + dy * dy


@numba.njit(cache=True)
def _jv_warm(px, py, gx, gy, x, y, v, second):
    """A warm solve from the previous assignment x and prices v (module docstring).

    1. Reprice (:func:`_reprice`): lower prices, as little as possible, so that every robot's
       previous goal is its best choice again at the new positions; free the robots on the
       negative cycles found on the way (where the previous assignment stopped being optimal).
    2. Certify (:func:`_margins`); free robots and robots that still prefer another goal are
       re-inserted by augmenting paths, and the result is certified again.
    Returns (largest violation, repricing scans, robots freed, path scans).
    """
    n = px.shape[0]
    reprice_scans = _reprice(px, py, gx, gy, x, y, v)
    worst = _margins(px, py, gx, gy, x, v, second)
    nfree = 0
    scans = 0
    if worst > 0.0 or np.any(x < 0):
        free = np.empty(n, np.int64)
        for i in range(n):
            if x[i] < 0 or second[i] < 0.0:
                free[nfree] = i
                nfree += 1
        for k in range(nfree):
            i = free[k]
            if x[i] >= 0:
                y[x[i]] = -1
                x[i] = -1
        scans = _augment_all(px, py, gx, gy, x, y, v, free[:nfree])
        worst = _margins(px, py, gx, gy, x, v, second)
    return worst, reprice_scans, nfree, scans


@numba.njit(cache=True)
def _reprice(px, py, gx, gy, x, y, v):
    """Lower prices so that every robot's goal x_i minimises c(i, .) - v again, as little as
    possible, and free the robots whose goals the previous assignment no longer gets right.

    The price changes are shortest-path labels d_j <= 0 with d_l <= c(k, l) - v_l - (c(k, j) -
    v_j - d_j) for every robot k holding goal j (an edge j -> l of weight r(k, l), the reduced
    cost at the old prices, negative only where robot k now prefers l). One dense pass sets
    the labels from the old prices; then the goals whose label dropped are scanned lowest
    label first (a dense Dijkstra; a goal is scanned again only when a negative edge lowers it
    after its scan). A cycle in the predecessor graph is a negative cycle: moving its robots
    one goal along it lowers the total cost, so the previous assignment is no longer optimal
    there. Its robots are freed (x = -1, for the augmenting paths) and their constraints drop
    out. Caps (_REPRICE_VISITS scans of a goal, _REPRICE_BUDGET n scans in all) bound the
    work; whatever violation remains, the certificate finds. Returns the goals scanned."""
    n = px.shape[0]
    d = np.zeros(n)
    pred = np.full(n, -1, np.int64)
    for i in range(n):
        a = x[i]
        u = _c(px, py, gx, gy, i, a) - v[a]
        pxi, pyi = px[i], py[i]
        for j in range(n):  # written as selects, so that it vectorises
            dx = pxi - gx[j]
            dy = pyi - gy[j]
            h = dx * dx + dy * dy - v[j] - u
            lower = h < d[j]
            d[j] = h if lower else d[j]
            pred[j] = a if lower else pred[j]
    waiting = d < 0.0  # labelled since its last scan
    visits = np.zeros(n, np.int64)
    row = np.empty(n)
    scans = 0
    while scans < _REPRICE_BUDGET * n:
        j = -1
        low = 0.0
        for l in range(n):
            if waiting[l] and d[l] < low:
                low = d[l]
                j = l
        if j < 0:
            break
        waiting[j] = False
        k = y[j]
        if k < 0:
            continue  # its robot was freed on a negative cycle
        visits[j] += 1
        if visits[j] > _REPRICE_VISITS:
            # relabelled again and again: on a negative cycle the walks did not close
            x[k] = -1
            y[j] = -1
            pred[j] = -1
            continue
        scans += 1
        u = _c(px, py, gx, gy, k, j) - v[j] - d[j]
        pxk, pyk = px[k], py[k]
        again = 0
        for l in range(n):  # goals never scanned: relabel with selects (vectorises)
            dx = pxk - gx[l]
            dy = pyk - gy[l]
            h = dx * dx + dy * dy - v[l] - u
            row[l] = h
            lower = (h < d[l]) & (l != j)
            fresh = lower & (visits[l] == 0)
            d[l] = h if fresh else d[l]
            pred[l] = j if fresh else pred[l]
            waiting[l] = True if fresh else waiting[l]
            again += lower & (visits[l] > 0)
        if again == 0:
            continue
        for l in range(n):  # goals scanned before: j -> l may close a negative cycle
            h = row[l]
            if h < d[l] and l != j and visits[l] > 0:
                p = pred[j]
                steps = 0
                while p >= 0 and p != l and steps < n:
                    p = pred[p]
                    steps += 1
                if p == l:
                    # free the robots of the cycle l -> ... -> j -> l
                    p = j
                    while True:
                        q = pred[p]
                        r = y[p]
                        if r >= 0:
                            x[r] = -1
                            y[p] = -1
                        pred[p] = -1
                        if p == l:
                            break
                        p = q
                    break  # robot k (holding j) is free now: its row no longer counts
                d[l] = h
                pred[l] = j
                waiting[l] = True
    for j in range(n):
        v[j] += d[j]
    return scans


@numba.njit(cache=True)
def _jv_cold(px, py, gx, gy, x, y, v):
    """LAPJV from scratch: column reduction, reduction transfer, augmenting row reduction,
    augmenting paths. Returns how many robots were left for the augmenting paths."""
    n = px.shape[0]
    matches = np.zeros(n, np.int64)
    # column reduction: each goal's price is its least cost; it goes to that robot if free
    for j in range(n - 1, -1, -1):
        best = np.inf
        imin = 0
        for i in range(n):
            h = _c(px, py, gx, gy, i, j)
            if h < best:
                best = h
                imin = i
        v[j] = best
        matches[imin] += 1
        if matches[imin] == 1:
            x[imin] = j
            y[j] = imin
        elif v[j] < v[x[imin]]:
            j1 = x[imin]
            x[imin] = j
            y[j] = imin
            y[j1] = -1
        else:
            y[j] = -1
    # reduction transfer: a robot that took exactly one goal lowers that goal's price to its
    # second-best reduced cost (the goal stays its best choice)
    free = np.empty(n, np.int64)
    nfree = 0
    for i in range(n):
        if matches[i] == 0:
            free[nfree] = i
            nfree += 1
        elif matches[i] == 1:
            j1 = x[i]
            u = _c(px, py, gx, gy, i, j1) - v[j1]
            best = np.inf
            for j in range(n):
                if j != j1:
                    h = _c(px, py, gx, gy, i, j) - v[j]
                    if h < best:
                        best = h
            if best < np.inf:  # n == 1 has no second goal
                v[j1] -= best - u
    _row_reduction(px, py, gx, gy, x, y, v, free, nfree, _ARR_PASSES)
    count = 0
    for i in range(n):
        if x[i] < 0:
            free[count] = i
            count += 1
    scans = _augment_all(px, py, gx, gy, x, y, v, free[:count])
    return count, count, scans


@numba.njit(cache=True)
def _row_reduction(px, py, gx, gy, x, y, v, free, nfree, passes):
    """Augmenting row reduction (LAPJV) of the free robots free[:nfree]: a free robot takes its
    best goal, lowering that goal's price to its second-best reduced cost; the robot it
    displaces is processed next. The steps are capped (4 n) so that near-ties cannot make it
    crawl. Robots left free have x = -1."""
    n = px.shape[0]
    steps = 0
    for _ in range(passes):
        k = 0
        prev_free = nfree
        nfree = 0
        while k < prev_free and steps <= 4 * n:
            i = free[k]
            k += 1
            steps += 1
            umin = np.inf
            usub = np.inf
            j1 = 0
            j2 = 0
            for j in range(n):
                h = _c(px, py, gx, gy, i, j) - v[j]
                if h < usub:
                    if h >= umin:
                        usub = h
                        j2 = j
                    else:
                        usub = umin
                        umin = h
                        j2 = j1
                        j1 = j
            i0 = y[j1]
            if umin < usub:
                v[j1] -= usub - umin
            elif i0 >= 0:
                j1 = j2
                i0 = y[j2]
            x[i] = j1
            y[j1] = i
            if i0 >= 0:
                x[i0] = -1
                if umin < usub:
                    k -= 1
                    free[k] = i0
                else:
                    free[nfree] = i0
                    nfree += 1


@numba.njit(cache=True)
def _augment_all(px, py, gx, gy, x, y, v, free):
    n = px.shape[0]
    d = np.empty(n)
    pred = np.empty(n, np.int64)
    cols = np.empty(n, np.int64)
    scans = 0
    for k in range(free.shape[0]):
        scans += _augment(free[k], px, py, gx, gy, x, y, v, d, pred, cols)
    return scans


@numba.njit(cache=True)
def _augment(f, px, py, gx, gy, x, y, v, d, pred, cols):
    """Dijkstra on reduced costs from free robot f to the nearest free goal, then the prices
    of the goals reached update and the path flips (JV's augmentation step)."""
    n = px.shape[0]
    for j in range(n):
        d[j] = _c(px, py, gx, gy, f, j) - v[j]
        pred[j] = f
        cols[j] = j
    # cols[:low] done, cols[low:up] at the current least distance dmin, cols[up:] the rest
    low = 0
    up = 0
    last = 0
    dmin = 0.0
    end = -1
    while end < 0:
        if up == low:
            last = low
            dmin = d[cols[up]]
            up += 1
            for k in range(up, n):
                j = cols[k]
                h = d[j]
                if h <= dmin:
                    if h < dmin:
                        up = low
                        dmin = h
                    cols[k] = cols[up]
                    cols[up] = j
                    up += 1
            for k in range(low, up):
                if y[cols[k]] < 0:
                    end = cols[k]
                    break
            if end >= 0:
                break
        j1 = cols[low]
        low += 1
        i = y[j1]
        u1 = _c(px, py, gx, gy, i, j1) - v[j1] - dmin
        for k in range(up, n):
            j = cols[k]
            h = _c(px, py, gx, gy, i, j) - v[j] - u1
            if h < d[j]:
                pred[j] = i
                if h == dmin:
                    if y[j] < 0:
                        end = j
                        break
                    cols[k] = cols[up]
                    cols[up] = j
                    up += 1
                d[j] = h
    for k in range(last):
        j = cols[k]
        v[j] += d[j] - dmin
    while True:
        i = pred[end]
        y[end] = i
        j1 = end
        end = x[i]
        x[i] = j1
        if i == f:
            break
    return low


@numba.njit(cache=True)
def _margins(px, py, gx, gy, x, v, second):
    """The certificate: one dense pass over the reduced costs r(i, j) = c(i, j) - v_j -
    (c(i, x_i) - v(x_i)). Fills second (n,) with each robot's least r over the other goals
    (< 0: it prefers another goal; inf for a free robot) and returns the largest violation
    max(0, -second), m^2: 0 for an optimal assignment with its prices (dual feasibility and
    complementary slackness over the full dense cost)."""
    n = px.shape[0]
    u = np.empty(n)
    for i in range(n):
        a = x[i]
        second[i] = np.inf
        u[i] = _c(px, py, gx, gy, i, a) - v[a] if a >= 0 else -np.inf
    # goals outside, robots inside: the update of second is elementwise and vectorises
    for j in range(n):
        gxj, gyj, vj = gx[j], gy[j], v[j]
        for i in range(n):
            dx = px[i] - gxj
            dy = py[i] - gyj
            h = dx * dx + dy * dy - vj - u[i]
            lower = (h < second[i]) & (x[i] != j)
            second[i] = h if lower else second[i]
    worst = 0.0
    for i in range(n):
        if -second[i] > worst:
            worst = -second[i]
    return worst


@numba.njit(cache=True)
def _cost_scale(px, py, gx, gy, x, v):
    """The magnitude of the reduced costs, m^2, for the certificate's round-off tolerance."""
    n = px.shape[0]
    big = 1e-300
    for i in range(n):
        h = abs(_c(px, py, gx, gy, i, x[i])) + abs(v[x[i]])
        if h > big:
            big = h
    return big


@numba.njit(cache=True)
def _keep_ties(px, py, gx, gy, x, y, prev, tol):
    """Switch back to the previous goals on every cycle of the difference between x and prev
    where that costs no more (to ``tol`` of the cycle's cost). Returns the robots switched."""
    n = px.shape[0]
    seen = np.zeros(n, np.bool_)
    kept = 0
    for start in range(n):
        if seen[start] or x[start] == prev[start]:
            continue
        # robot i takes its previous goal, whose current holder y[prev[i]] comes next
        delta = 0.0
        total = 0.0
        i = start
        while True:
            seen[i] = True
            a = _c(px, py, gx, gy, i, prev[i])
            b = _c(px, py, gx, gy, i, x[i])
            delta += a - b
            total += a + b
            i = y[prev[i]]
            if i == start:
                break
        if delta <= tol * total:
            i = start
            while True:
                nxt = y[prev[i]]  # y still describes x before the switch
                x[i] = prev[i]
                kept += 1
                i = nxt
                if i == start:
                    break
    for i in range(n):
        y[x[i]] = i
    return kept
