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
previous prices and assignment are kept. Between ticks the robots move ~1 cm: the previous
assignment usually stays optimal, but its prices do not (a price vector of JV is a vertex of the
dual polytope, tight on ~n edges, and the crowd's motion shifts the whole dual a little every
tick: a third of the robots violate it after one tick). So the prices start from the previous
ones plus 0.9 times their last change (the dual drifts steadily), and are then repaired on a
sparse candidate graph (each goal's K nearest goals, fixed while the goals are): a
label-correcting shortest-path pass on the goal graph, O(K) per goal scanned, that lowers prices
as little as possible and finds the negative cycles where the previous assignment stopped being
optimal (their robots are freed). Then the dense certificate over all n^2 pairs; a robot that
still prefers a goal outside its candidates is freed too, and the free robots are re-inserted by
dense shortest augmenting paths, which are short because the prices are nearly right. When the
goals (or their number) change, the solve is cold: column reduction, reduction transfer, two
passes of augmenting row reduction, then augmenting paths, as in LAPJV.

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
from scipy.spatial import cKDTree
from scipy.spatial.distance import cdist

# Relative round-off allowed in the optimality certificate (against the largest |c - v|) and
# in the tie-keeping cycle test (against the cycle's cost).
_CERTIFICATE_TOL = 1e-13
_TIE_TOL = 1e-12
_ARR_PASSES = 2  # augmenting row reduction passes of a cold solve (as in LAPJV)
_CANDIDATES = 16  # goals a warm repricing considers per robot: its goal's nearest goals
# A warm solve starts from the previous prices plus this multiple of their last change: the
# crowd moves steadily, so its dual drifts steadily. The repricing only lowers prices, so a
# factor >= 1 feeds back (an over-predicted fall is never undone) and < 1 lets the drift die
# out when the crowd stops. Bench transition at n = 1000, goals scanned per warm tick (median):
# 2630 (0), 1660 (0.8), 780 (0.9), 420 (1.0), 2560 (1.5); robots at rest afterwards: 245 (0),
# 13 (0.9), 208 (1.0, the drift never decays).
_PRICE_EXTRAPOLATION = 0.9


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
        self._nbr: np.ndarray | None = None  # (n, K) int64 each goal's nearest other goals
        self._drift: np.ndarray | None = None  # (n,) last warm tick's price change, m^2
        self.stats: SolveStats | None = None

    def reset(self) -> None:
        """Forget the previous solution: the next solve is cold."""
        self._goals = self._x = self._v = self._nbr = self._drift = None

    def solve(self, positions: np.ndarray, goals: np.ndarray) -> np.ndarray:
        """(n,) int64 goal index per robot, a permutation of 0..n-1 minimising the sum of
        squared distances. positions (n, 2) m, goals (n, 2) m; ValueError on bad input."""
        p, g = _checked(positions, goals)
        n = p.shape[0]
        if n == 0:
            self.reset()
            self.stats = SolveStats(True, 0, 0, 0, 0, 0, 0, 0.0, False)
            return np.zeros(0, dtype=np.int64)
        # the cost is translation invariant: centre the coordinates on the goals so that the
        # certificate's expanded form |p|^2 + |g|^2 - 2 p.g loses no digits far from the origin
        origin = g.mean(axis=0)
        px, py = (
            np.ascontiguousarray(p[:, 0] - origin[0]),
            np.ascontiguousarray(p[:, 1] - origin[1]),
        )
        gx, gy = (
            np.ascontiguousarray(g[:, 0] - origin[0]),
            np.ascontiguousarray(g[:, 1] - origin[1]),
        )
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
            x, v0 = prev.copy(), self._v.copy()
            v = v0.copy()
            if self._drift is not None and self._drift.shape == v.shape:
                v += _PRICE_EXTRAPOLATION * self._drift
            y = np.empty(n, np.int64)
            y[x] = np.arange(n, dtype=np.int64)
            assert self._nbr is not None
            tol = _CERTIFICATE_TOL * _cost_scale(px, py, gx, gy, x, v)
            violation, reprice, freed, scans = _jv_warm(
                px, py, gx, gy, x, y, v, self._nbr, second, tol
            )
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
            if not warm:
                self._nbr = _candidates(g)
            v = v - v.mean()  # only differences matter; keep the prices near zero
            self._drift = v - v0 if warm else None
            self._goals = g.copy()
            self._x = x
            self._v = v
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


def _candidates(g: np.ndarray) -> np.ndarray:
    """(n, K) int64: each goal's K = min(_CANDIDATES, n - 1) nearest other goals (the warm
    repricing's candidate graph; n == 1 gives K = 0)."""
    n = g.shape[0]
    k = min(_CANDIDATES, n - 1)
    if k <= 0:
        return np.zeros((n, 0), np.int64)
    _, idx = cKDTree(g).query(g, k + 1)
    idx = np.asarray(idx, np.int64).reshape(n, k + 1)
    # drop each goal itself: with duplicate goals it need not come first (or at all)
    last = np.argsort(idx == np.arange(n)[:, None], axis=1, kind="stable")
    return np.ascontiguousarray(np.take_along_axis(idx, last, axis=1)[:, :k])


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
def _jv_warm(px, py, gx, gy, x, y, v, nbr, second, tol):
    """A warm solve from the previous assignment x and prices v (module docstring).

    1. Reprice on the candidate graph (:func:`_sparse_reprice`): lower prices so that every
       robot's goal is again its best among its goal's nbr (n, K) candidates; free the robots
       on negative cycles (where the previous assignment stopped being optimal).
    2. Certify over the full dense cost (:func:`_margins`); robots that still prefer another
       goal (one outside the candidates) by more than the round-off ``tol`` (m^2) are freed
       too, and every free robot is re-inserted by a dense augmenting path; then the result is
       certified again.
    Returns (largest violation, goals scanned by the repricing, robots freed, path scans).
    """
    n = px.shape[0]
    reprice_scans = _sparse_reprice(px, py, gx, gy, x, y, v, nbr)
    worst = _margins(px, py, gx, gy, x, v, second)
    nfree = 0
    scans = 0
    if worst > tol or np.any(x < 0):
        free = np.empty(n, np.int64)
        for i in range(n):
            if x[i] < 0 or second[i] < -tol:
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


@numba.njit(cache=True, inline="always")
def _heap_push(keys, vals, size, key, val):
    """Push (key, val) on the binary min-heap keys[:size], vals[:size]; returns the new size."""
    k = size
    while k > 0:
        p = (k - 1) >> 1
        if keys[p] <= key:
            break
        keys[k] = keys[p]
        vals[k] = vals[p]
        k = p
    keys[k] = key
    vals[k] = val
    return size + 1


@numba.njit(cache=True, inline="always")
def _heap_pop(keys, vals, size):
    """Pop the least (key, val) of the heap; returns (key, val, new size)."""
    key = keys[0]
    val = vals[0]
    size -= 1
    last = keys[size]
    last_val = vals[size]
    k = 0
    while True:
        c = 2 * k + 1
        if c >= size:
            break
        if c + 1 < size and keys[c + 1] < keys[c]:
            c += 1
        if last <= keys[c]:
            break
        keys[k] = keys[c]
        vals[k] = vals[c]
        k = c
    keys[k] = last
    vals[k] = last_val
    return key, val, size


@numba.njit(cache=True)
def _sparse_reprice(px, py, gx, gy, x, y, v, nbr):
    """Lower prices so that every robot's goal x_i minimises c(i, l) - v_l again over the
    candidate goals l in nbr[x_i] (its goal's K nearest goals), as little as possible, and
    free the robots on the negative cycles found on the way.

    The price changes are shortest-path labels d_j <= 0 on the goal graph: an edge j -> l
    (l in nbr[j]) of weight r(k, l) = c(k, l) - v_l - (c(k, j) - v_j) for the robot k holding
    j, the reduced cost at the old prices and the new positions, negative only where robot k
    now prefers l; d_l <= r(k, l) + d_j keeps l no better than j for k. One pass over the
    candidate edges sets the first labels; then label-correcting, lowest label first (a binary
    heap; a goal is scanned again when a negative edge lowers it after its scan). Lowering a
    scanned goal that is an ancestor of the scanning one in the predecessor tree closes a
    negative cycle: moving its robots one goal along it would lower the total cost, so the
    previous assignment is no longer optimal there; its robots are freed (x = -1, for the
    augmenting paths) and their rows drop out. O(K) per scan; whatever the candidates miss,
    the dense certificate finds. Returns the goals scanned."""
    n = px.shape[0]
    k_nb = nbr.shape[1]
    d = np.zeros(n)
    pred = np.full(n, -1, np.int64)
    scanned = np.zeros(n, np.bool_)
    cap = 4 * n * k_nb + n  # pushes beyond it are dropped: the certificate catches the rest
    keys = np.empty(cap)
    vals = np.empty(cap, np.int64)
    size = 0
    for j in range(n):
        k = y[j]
        if k < 0:
            continue
        base = _c(px, py, gx, gy, k, j) - v[j]
        for t in range(k_nb):
            l = nbr[j, t]
            h = _c(px, py, gx, gy, k, l) - v[l] - base
            if h < d[l]:
                d[l] = h
                pred[l] = j
    for l in range(n):
        if d[l] < 0.0:
            size = _heap_push(keys, vals, size, d[l], l)
    scans = 0
    while size > 0:
        key, j, size = _heap_pop(keys, vals, size)
        if key != d[j]:
            continue  # a stale entry: j was lowered again after this push
        k = y[j]
        if k < 0:
            continue  # its robot was freed on a negative cycle
        scans += 1
        scanned[j] = True
        base = _c(px, py, gx, gy, k, j) - v[j] - d[j]
        for t in range(k_nb):
            l = nbr[j, t]
            h = _c(px, py, gx, gy, k, l) - v[l] - base
            if h < d[l]:
                if scanned[l]:
                    # l scanned before: if it is an ancestor of j, j -> l closes a cycle
                    p = pred[j]
                    steps = 0
                    while p >= 0 and p != l and steps < n:
                        p = pred[p]
                        steps += 1
                    if p == l:
                        p = j
                        while True:  # free the robots of the cycle l -> ... -> j -> l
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
                if size < cap:
                    size = _heap_push(keys, vals, size, h, l)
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
    pred = np.empty(n, np.int64)
    cols = np.empty(n, np.int64)
    qx = np.empty(n)
    qy = np.empty(n)
    qv = np.empty(n)
    qd = np.empty(n)
    qp = np.empty(n, np.int64)
    qr = np.empty(n, np.int64)
    scans = 0
    for k in range(free.shape[0]):
        scans += _augment(free[k], px, py, gx, gy, x, y, v, pred, cols, qx, qy, qv, qd, qp, qr)
    return scans


@numba.njit(cache=True, inline="always")
def _swap(cols, qx, qy, qv, qd, qp, qr, a, b):
    cols[a], cols[b] = cols[b], cols[a]
    qx[a], qx[b] = qx[b], qx[a]
    qy[a], qy[b] = qy[b], qy[a]
    qv[a], qv[b] = qv[b], qv[a]
    qd[a], qd[b] = qd[b], qd[a]
    qp[a], qp[b] = qp[b], qp[a]
    qr[a], qr[b] = qr[b], qr[a]


@numba.njit(cache=True)
def _augment(f, px, py, gx, gy, x, y, v, pred, cols, qx, qy, qv, qd, qp, qr):
    """Dijkstra on reduced costs from free robot f to the nearest free goal, then the prices
    of the goals reached update and the path flips (JV's augmentation step).

    The goals are kept in scan order: slot k holds goal cols[k] with its position (qx, qy),
    price qv, distance label qd, predecessor robot qp and robot qr (-1: free), so that every
    row scan reads contiguous memory; slots [:low] are done, [low:up] at the current least
    distance dmin, [up:] the rest. Returns the rows scanned."""
    n = px.shape[0]
    pxf = px[f]
    pyf = py[f]
    for j in range(n):
        dx = pxf - gx[j]
        dy = pyf - gy[j]
        qd[j] = dx * dx + dy * dy - v[j]
        qp[j] = f
        cols[j] = j
        qx[j] = gx[j]
        qy[j] = gy[j]
        qv[j] = v[j]
        qr[j] = y[j]
    low = 0
    up = 0
    last = 0
    dmin = 0.0
    end = -1
    while end < 0:
        if up == low:
            last = low
            dmin = qd[up]
            up += 1
            for k in range(up, n):
                h = qd[k]
                if h <= dmin:
                    if h < dmin:
                        up = low
                        dmin = h
                    _swap(cols, qx, qy, qv, qd, qp, qr, k, up)
                    up += 1
            for k in range(low, up):
                if qr[k] < 0:
                    end = k
                    break
            if end >= 0:
                break
        i = qr[low]
        dx = px[i] - qx[low]
        dy = py[i] - qy[low]
        u1 = dx * dx + dy * dy - qv[low] - dmin
        low += 1
        pxi = px[i]
        pyi = py[i]
        for k in range(up, n):
            dx = pxi - qx[k]
            dy = pyi - qy[k]
            h = dx * dx + dy * dy - qv[k] - u1
            if h < qd[k]:
                qp[k] = i
                qd[k] = h
                if h == dmin:
                    if qr[k] < 0:
                        end = k
                        break
                    _swap(cols, qx, qy, qv, qd, qp, qr, k, up)
                    up += 1
    for k in range(last):
        v[cols[k]] += qd[k] - dmin
    for k in range(n):
        pred[cols[k]] = qp[k]
    j = cols[end]
    while True:
        i = pred[j]
        y[j] = i
        j1 = j
        j = x[i]
        x[i] = j1
        if i == f:
            break
    return low


@numba.njit(cache=True)
def _margins(px, py, gx, gy, x, v, second):
    """The certificate: one dense pass over the reduced costs r(i, j) = c(i, j) - v_j -
    (c(i, x_i) - v(x_i)) of every robot i and every goal j. Fills second (n,) with each
    robot's least r over all goals (~0, its own goal, when no other is better; < 0 when it
    prefers another goal; inf for a free robot) and returns the largest violation
    max(0, -second), m^2: 0 for an optimal assignment with its prices (dual feasibility and
    complementary slackness over the full dense cost).

    Written for speed, as r = a_i + b_j - 2 p_i . g_j with a_i = |p_i|^2 - u_i and
    b_j = |g_j|^2 - v_j (coordinates centred by the caller, so no digits are lost), four goals
    per pass over the robots, the running minima elementwise (vectorises)."""
    n = px.shape[0]
    a = np.empty(n)
    qx = np.empty(n)
    qy = np.empty(n)
    for i in range(n):
        k = x[i]
        if k < 0:
            a[i] = np.inf
        else:
            u = _c(px, py, gx, gy, i, k) - v[k]
            a[i] = px[i] * px[i] + py[i] * py[i] - u
        qx[i] = -2.0 * px[i]
        qy[i] = -2.0 * py[i]
        second[i] = np.inf
    b = np.empty(n)
    for j in range(n):
        b[j] = gx[j] * gx[j] + gy[j] * gy[j] - v[j]
    j = 0
    while j + 4 <= n:
        b0, b1, b2, b3 = b[j], b[j + 1], b[j + 2], b[j + 3]
        x0, x1, x2, x3 = gx[j], gx[j + 1], gx[j + 2], gx[j + 3]
        y0, y1, y2, y3 = gy[j], gy[j + 1], gy[j + 2], gy[j + 3]
        for i in range(n):
            ai = a[i]
            ex = qx[i]
            ey = qy[i]
            h0 = ai + b0 + ex * x0 + ey * y0
            h1 = ai + b1 + ex * x1 + ey * y1
            h2 = ai + b2 + ex * x2 + ey * y2
            h3 = ai + b3 + ex * x3 + ey * y3
            second[i] = min(second[i], min(min(h0, h1), min(h2, h3)))
        j += 4
    while j < n:
        for i in range(n):
            h = a[i] + b[j] + qx[i] * gx[j] + qy[i] * gy[j]
            second[i] = min(second[i], h)
        j += 1
    worst = 0.0
    for i in range(n):
        if -second[i] > worst:
            worst = -second[i]
    return worst


@numba.njit(cache=True)
def _cost_scale(px, py, gx, gy, x, v):
    """The magnitude of the terms of the reduced costs, m^2, for the certificate's round-off
    tolerance (the expanded form of :func:`_margins` adds |p|^2 and |g|^2)."""
    n = px.shape[0]
    big = 1e-300
    for i in range(n):
        k = x[i]
        if k < 0:
            continue
        h = abs(_c(px, py, gx, gy, i, k)) + abs(v[k])
        h += px[i] * px[i] + py[i] * py[i] + gx[k] * gx[k] + gy[k] * gy[k]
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
