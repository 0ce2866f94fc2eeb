"""Goal assignment (seed paper eq. 4): the robots -> goals bijection of least squared distance.

Two entry points:

- :func:`assign_goals` (stateless): scipy's ``linear_sum_assignment`` on the dense cost matrix,
  the reference optimum.
- :class:`WarmAssignment` (stateful, what the planner calls every tick): an exact
  Jonker-Volgenant shortest-augmenting-path solver (Jonker & Volgenant, Computing 38, 1987) on a
  sparse candidate graph, with a certificate over all n^2 pairs in O(n log n)
  (:mod:`planner.sparse_lap`), that keeps its goal prices (dual variables) and its assignment
  from one call to the next. None of scipy (``linear_sum_assignment``,
  ``min_weight_full_bipartite_matching``), ``lap`` or ``lapjv`` accepts a starting solution or
  starting duals, so the solver is written here, compiled with numba (cached on disk).

Exactness. The solver keeps one price v_j per goal; robot i may hold goal j only while j
minimises c_ij - v_j over all goals (c_ij the squared distance), which with u_i = min_j (c_ij -
v_j) is dual feasibility plus complementary slackness: an assignment that every robot holds this
way is optimal (linear-programming duality). The augmenting paths only look at each robot's
candidate goals; every call ends with the certificate over *all* goals (a power-distance
nearest-goal search per robot, :class:`planner.sparse_lap.PowerIndex`; a plain scan below
_DENSE_MAX robots). A robot that prefers a goal outside its candidates gets its best goals as
candidates and is re-inserted, until the certificate holds (pricing rounds, usually 1-3); should
that fail (it cannot: the candidates always hold a perfect matching) the call falls back to
scipy. :func:`dense_violation` checks the same certificate over the dense n^2 cost (a reference
for tests and benchmarks).

Warm start. When the goals are those of the previous call (same count, same positions), the
previous prices and assignment are kept. Between ticks the robots move ~1 cm: the previous
assignment usually stays optimal, but its prices do not (a price vector of JV is a vertex of the
dual polytope, tight on ~n edges, and the crowd's motion shifts the whole dual a little every
tick: a third of the robots violate it after one tick). So the prices start from the previous
ones plus 0.9 times their last change (the dual drifts steadily), and are then repaired on the
goal graph (each goal's K nearest goals, fixed while the goals are): a label-correcting
shortest-path pass, O(K) per goal scanned, that lowers prices as little as possible and frees
the robots on the negative cycles it finds (where the previous assignment stopped being
optimal). The candidates of robot i are its previous goal and that goal's K neighbours; then the
pricing rounds.

Cold start (new goals or a new count; the first tick of a step). Multiscale: the robots and the
goals are cut into groups of four along a Hilbert curve, the groups' centroids assigned first
(recursively, down to _COARSE_MIN), and every goal's starting price is the c-transform of the
coarse robots' duals; each robot's candidates are goal i (the identity: a perfect matching) and
its _COLD_CANDIDATES best goals at those prices; a greedy pass, the augmenting paths, the
rounds. At 10,000 robots a cold solve takes ~1 s CPU (the dense LAPJV it replaces: ~190 s).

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

from planner import sparse_lap

# the squared distance and the binary heap of the augmenting-path kernels, one copy for both
from planner.sparse_lap import _c, _heap_pop, _heap_push, _least_reduced

# Relative round-off allowed in the optimality certificate (against the largest |c - v|) and
# in the tie-keeping cycle test (against the cycle's cost).
_CERTIFICATE_TOL = 1e-13
_TIE_TOL = 1e-12
_CANDIDATES = 16  # goals a warm repricing considers per robot: its goal's nearest goals
_COLD_CANDIDATES = 16  # a cold solve's first candidates per robot: its best at the start prices
_ADD = 8  # candidates a pricing round adds to a robot the certificate finds preferring another
_ROOM = 16  # spare candidate slots per robot before the candidate table grows
_MAX_ROUNDS = 200  # pricing rounds before falling back to scipy (a few suffice)
_DENSE_MAX = 1500  # up to this many robots the certificate scans every goal (no quadtree)
_COARSE_MIN = 1000  # a cold solve of more robots starts from a coarser problem's prices ...
_COARSE_FACTOR = 4  # ... with this many times fewer robots and goals
# A warm solve starts from the previous prices plus this multiple of their last change: the
# crowd moves steadily, so its dual drifts steadily. The repricing only lowers prices, so a
# factor >= 1 feeds back (an over-predicted fall is never undone) and < 1 lets the drift die
# out when the crowd stops. Bench transition at n = 1000, goals scanned per warm tick (median):
# 2630 (0), 1660 (0.8), 780 (0.9), 420 (1.0), 2560 (1.5); robots at rest afterwards: 245 (0),
# 13 (0.9), 208 (1.0, the drift never decays).
_PRICE_EXTRAPOLATION = 0.9
# The warm repricing's negative-cycle search walks at most this many predecessors up from a
# goal, and frees the robot of a goal scanned more than _RESCANS times (either is only a
# matter of speed: a freed robot is re-inserted by an augmenting path)
_CYCLE_WALK = 24
_RESCANS = 2
# The next warm start does not take the certified prices as they are (a vertex of the dual
# polytope: most robots are tight against a second goal, so the smallest move breaks them) but
# moves every price to the middle of the range where its goal graph's reduced costs stay >= 0,
# this many Gauss-Seidel passes (_centred_prices). Bench crowd, n = 10,000, per warm tick
# (median; scripts/centre_passes.py 10000 --passes 0 2 3 4, one run): passes 0 / 2 / 3 / 4:
# robots freed 652 / 271 / 208 / 178, augmenting-path scans 22,600 / 14,500 / 11,100 / 10,400,
# repricing scans 14,900 / 10,900 / 10,300 / 10,400, solve CPU 43.7 / 36.2 / 34.5 / 35.1 ms.
_CENTRE_PASSES = 3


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


def dense_violation(
    positions: np.ndarray, goals: np.ndarray, goal_index: np.ndarray, prices: np.ndarray
) -> float:
    """The optimality certificate checked over all n^2 pairs, O(n^2) (a reference for the
    solver's own O(n log n) one): the largest violation, m^2, of dual feasibility with
    complementary slackness, max over i, j of (c(i, x_i) - v(x_i)) - (c_ij - v_j). 0 (to
    round-off) proves the assignment optimal: its cost is within n times the violation of the
    least. positions, goals (n, 2) m; goal_index (n,) a permutation; prices (n,) m^2."""
    p, g = _checked(positions, goals)
    origin = g.mean(axis=0)
    second = np.empty(p.shape[0])
    return float(
        _margins(
            np.ascontiguousarray(p[:, 0] - origin[0]),
            np.ascontiguousarray(p[:, 1] - origin[1]),
            np.ascontiguousarray(g[:, 0] - origin[0]),
            np.ascontiguousarray(g[:, 1] - origin[1]),
            np.ascontiguousarray(goal_index, np.int64),
            np.ascontiguousarray(prices, np.float64),
            second,
        )
    )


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
    rounds:    pricing rounds (augment, certify over all pairs; 1 when the first holds)
    edges:     candidate pairs (robot, goal) at the end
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
    rounds: int = 0
    edges: int = 0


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
        self._start: np.ndarray | None = None  # (n,) the next warm start's prices, m^2
        self.stats: SolveStats | None = None

    @property
    def prices(self) -> np.ndarray | None:
        """(n,) float64 the last solve's goal prices (dual variables), m^2, or None: the
        certificate's v (:func:`dense_violation`)."""
        return None if self._v is None else self._v.copy()

    def reset(self) -> None:
        """Forget the previous solution: the next solve is cold."""
        self._goals = self._x = self._v = self._nbr = self._drift = self._start = None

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
        # lifted distances |p|^2 + |g|^2 + ... of the certificate lose no digits
        origin = g.mean(axis=0)
        px = np.ascontiguousarray(p[:, 0] - origin[0])
        py = np.ascontiguousarray(p[:, 1] - origin[1])
        gx = np.ascontiguousarray(g[:, 0] - origin[0])
        gy = np.ascontiguousarray(g[:, 1] - origin[1])
        warm = (
            self._goals is not None
            and self._goals.shape == g.shape
            and np.array_equal(self._goals, g)
        )
        kept = changed = reprice = 0
        if warm:
            assert self._x is not None and self._v is not None and self._nbr is not None
            prev = self._x
            x, v0 = prev.copy(), self._v.copy()
            v = v0.copy() if self._start is None else self._start.copy()
            if self._drift is not None and self._drift.shape == v.shape:
                v += _PRICE_EXTRAPOLATION * self._drift
            y = np.empty(n, np.int64)
            y[x] = np.arange(n, dtype=np.int64)
            # candidates: the previous goal (a perfect matching) and its goal's neighbours
            k = self._nbr.shape[1]
            adj = np.empty((n, _ROOM + 1 + k), np.int64)
            adj[:, 0] = prev
            adj[:, 1 : 1 + k] = self._nbr[prev]
            deg = np.full(n, 1 + k, np.int64)
            reprice = _sparse_reprice(px, py, gx, gy, x, y, v, self._nbr)
            run = _sparse_solve(px, py, gx, gy, x, y, v, adj, deg)
        else:
            prev = None
            x, y, v, run = _cold_solve(px, py, gx, gy)
        freed, paths, scans, rounds, edges, violation, tol, stuck = run
        fallback = stuck > 0 or not violation <= tol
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
            self._drift = v - (v0 - v0.mean()) if warm else None
            self._goals = g.copy()
            self._x = x
            self._v = v
            self._start = _centred_prices(px, py, gx, gy, y, v, self._nbr, _CENTRE_PASSES)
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
            rounds,
            edges,
        )
        return x.copy()


# --------------------------------------------------------------------------------------------
# The sparse solve (planner.sparse_lap) and its multiscale cold start

_Run = tuple[int, int, int, int, int, float, float, int]


def _cold_solve(
    px: np.ndarray, py: np.ndarray, gx: np.ndarray, gy: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, _Run]:
    """A solve from scratch: (x, y, v, run figures of :func:`_sparse_solve`).

    The starting prices come from a coarser problem (multiscale): above _COARSE_MIN robots,
    the robots and the goals are each cut into groups of _COARSE_FACTOR consecutive ones along a
    Hilbert curve (compact clusters of equal mass), the groups' centroids are assigned first (by
    this same function), and every goal's price is then the c-transform of the coarse robots'
    duals u, v_j = min_C (|g_j - P_C|^2 - u_C) over the robot groups (a power-distance query):
    the coarse problem has the fine one's large-scale shape and density (where the crowd must
    travel, and the random fluctuations of where the goals are), so these prices carry it, and
    the fine solve only repairs the local detail. At the coarsest level, the
    Gaussian map's prices (:func:`planner.sparse_lap.affine_prices`). The candidates: goal i
    (the identity: a perfect matching) and the _COLD_CANDIDATES best goals at those prices."""
    n = px.shape[0]
    if n > _COARSE_MIN:
        f = _COARSE_FACTOR
        m = n // f
        ro = sparse_lap.hilbert_order(px, py)[: m * f]
        go = sparse_lap.hilbert_order(gx, gy)[: m * f]
        cx, cy = px[ro].reshape(m, f).mean(axis=1), py[ro].reshape(m, f).mean(axis=1)
        dx, dy = gx[go].reshape(m, f).mean(axis=1), gy[go].reshape(m, f).mean(axis=1)
        xs, _, vs, _ = _cold_solve(cx, cy, dx, dy)
        u = (cx - dx[xs]) ** 2 + (cy - dy[xs]) ** 2 - vs[xs]
        # the c-transform: every goal's price from the coarse robots' duals
        near = sparse_lap.power_nearest(gx, gy, cx, cy, u, 1)[:, 0]
        v = (gx - cx[near]) ** 2 + (gy - cy[near]) ** 2 - u[near]
    else:
        v = sparse_lap.affine_prices(np.column_stack([px, py]), np.column_stack([gx, gy]))
    x = np.full(n, -1, np.int64)
    y = np.full(n, -1, np.int64)
    k = min(_COLD_CANDIDATES, n)
    adj = np.empty((n, _ROOM + 1 + k), np.int64)
    adj[:, 0] = np.arange(n)
    adj[:, 1 : 1 + k] = sparse_lap.power_nearest(px, py, gx, gy, v, k)
    deg = np.full(n, 1 + k, np.int64)
    sparse_lap.greedy(px, py, gx, gy, x, y, v, adj, deg)
    run = _sparse_solve(px, py, gx, gy, x, y, v, adj, deg)
    return x, y, v, run


def _sparse_solve(
    px: np.ndarray,
    py: np.ndarray,
    gx: np.ndarray,
    gy: np.ndarray,
    x: np.ndarray,
    y: np.ndarray,
    v: np.ndarray,
    adj: np.ndarray,
    deg: np.ndarray,
) -> _Run:
    """Pricing rounds (planner.sparse_lap) from a partial assignment x / y (n,), prices v and
    candidates adj / deg, all updated in place: free the robots whose goal is not their best
    candidate, insert the free robots by sparse augmenting paths, certify over all goals; a
    robot the certificate finds preferring another goal gets its _ADD best goals as candidates
    and is freed; repeat. The first certificate checks every robot; later ones only the robots
    whose goal or its price changed (prices only fall during the augmentations, so no other
    robot can have lost its certificate). Returns (freed, paths, scans, rounds, edges,
    violation m^2, tolerance m^2, robots without a path)."""
    n = px.shape[0]
    tol = _CERTIFICATE_TOL * sparse_lap.certificate_scale(px, py, gx, gy, x, v)
    freed = int(np.count_nonzero(x < 0))
    freed += sparse_lap.free_infeasible(px, py, gx, gy, x, y, v, adj, deg, tol)
    paths = scans = rounds = stuck = 0
    violators = np.empty(n, np.int64)
    violation = 0.0  # the largest reduced-cost violation of the robots certified
    rows = np.arange(n)  # robots to certify
    built: sparse_lap.PowerIndex | sparse_lap.DenseIndex | None = None
    built_v = v
    while rounds < _MAX_ROUNDS:
        rounds += 1
        paths += int(np.count_nonzero(x < 0))
        x0, v0 = x.copy(), v.copy()
        s, stuck = sparse_lap.augment_all(px, py, gx, gy, x, y, v, adj, deg)
        scans += s
        if stuck:
            break  # cannot happen (the candidates hold a perfect matching): the caller falls back
        if rounds > 1:
            rows = np.flatnonzero((x != x0) | (v[x] != v0[x]) | (x0 < 0))
        tol = _CERTIFICATE_TOL * sparse_lap.certificate_scale(px, py, gx, gy, x, v)
        # later rounds reuse the first round's index: the prices have only fallen since
        index = None if rounds == 1 or built is None else built.lowered(v, built_v)
        if index is None:
            index = (sparse_lap.DenseIndex if n <= _DENSE_MAX else sparse_lap.PowerIndex)(
                px, py, gx, gy, v
            )
            built, built_v = index, v.copy()
        best = index.query(rows, 1, x[rows])[:, 0]
        count, worst = sparse_lap.check(
            px[rows], py[rows], gx, gy, x[rows], v, best, tol, violators
        )
        violation = max(violation, worst)
        if count == 0:
            break
        bad = rows[violators[:count]]
        # the violators' few best goals at the current prices become candidates
        more = index.query(bad, min(_ADD, gx.shape[0]))
        if int(deg.max()) + more.shape[1] > adj.shape[1]:
            adj = np.concatenate([adj, np.empty((n, adj.shape[1]), np.int64)], axis=1)
        sparse_lap.add_candidates(adj, deg, bad, more)
        sparse_lap.free_rows(x, y, bad)
        freed += count
    if stuck or count:
        violation = np.inf
    return freed, paths, scans, rounds, int(deg.sum()), float(violation), float(tol), int(stuck)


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
    the certificate finds. Returns the goals scanned."""
    n = px.shape[0]
    k_nb = nbr.shape[1]
    d = np.zeros(n)
    pred = np.full(n, -1, np.int64)
    scanned = np.zeros(n, np.bool_)
    times = np.zeros(n, np.int64)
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
        times[j] += 1
        if times[j] > _RESCANS:
            # lowered again and again: on a negative cycle too long to walk, or behind one;
            # freeing its robot is always safe (the augmenting paths re-insert it)
            x[k] = -1
            y[j] = -1
            continue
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
                    while p >= 0 and p != l and steps < _CYCLE_WALK:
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
def _centred_prices(px, py, gx, gy, y, v, nbr, passes):
    """(n,) start prices for the next warm solve, m^2: v (n,) moved, ``passes`` Gauss-Seidel
    sweeps over the goals, to the middle of the range in which goal j's price keeps its
    holder y_j from preferring a goal of nbr[j] (its price may fall by ``down`` at most) and
    the holders of nbr[j] from preferring j (it may rise by ``up``): v_j += (up - down) / 2.
    A robust start, not a certified one (any prices are a valid start: the repricing and the
    certificate restore exactness)."""
    n = gx.shape[0]
    k_nb = nbr.shape[1]
    out = v.copy()
    if k_nb == 0:
        return out
    # own[j] = c(y_j, j) - out[j], the holder's reduced value, kept up to date as out moves
    own = np.empty(n)
    for j in range(n):
        own[j] = _c(px, py, gx, gy, y[j], j) - out[j]
    for _ in range(passes):
        for j in range(n):
            k = y[j]
            down = np.inf
            up = np.inf
            for t in range(k_nb):
                l = nbr[j, t]
                down = min(down, _c(px, py, gx, gy, k, l) - out[l] - own[j])
                up = min(up, _c(px, py, gx, gy, y[l], j) - out[j] - own[l])
            step = 0.5 * (max(up, 0.0) - max(down, 0.0))
            out[j] += step
            own[j] -= step
    return out


@numba.njit(cache=True)
def _margins(px, py, gx, gy, x, v, second):
    """The certificate: one dense pass over the reduced costs r(i, j) = c(i, j) - v_j -
    (c(i, x_i) - v(x_i)) of every robot i and every goal j. Fills second (n,) with each
    robot's least r over all goals (~0, its own goal, when no other is better; < 0 when it
    prefers another goal; inf for a free robot) and returns the largest violation
    max(0, -second), m^2: 0 for an optimal assignment with its prices (dual feasibility and
    complementary slackness over the full dense cost).

    The pass is :func:`planner.sparse_lap._least_reduced` (square here: n goals)."""
    _least_reduced(px, py, gx, gy, x, v, second)
    n = px.shape[0]
    worst = 0.0
    for i in range(n):
        if -second[i] > worst:
            worst = -second[i]
    return worst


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
