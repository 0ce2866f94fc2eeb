"""Goal assignment (eq. 4) against brute force, plus shapes, errors and the n = 1000 time."""

from __future__ import annotations

import itertools
import time

import numpy as np
import pytest

from planner.assign import WarmAssignment, assign_goals, assignment_cost


@pytest.mark.parametrize("seed", range(5))
def test_optimal_against_brute_force(seed):
    rng = np.random.default_rng(seed)
    n = 7
    p = rng.uniform(-0.7, 0.7, (n, 2))
    g = rng.uniform(-0.7, 0.7, (n, 2))
    idx = assign_goals(p, g)
    assert sorted(idx.tolist()) == list(range(n))
    best = min(float(((g[list(perm)] - p) ** 2).sum()) for perm in itertools.permutations(range(n)))
    assert assignment_cost(p, g, idx) == pytest.approx(best, rel=1e-12)


def test_identity_when_robots_sit_on_goals():
    rng = np.random.default_rng(7)
    g = rng.uniform(-0.7, 0.7, (50, 2))
    perm = rng.permutation(50)
    idx = assign_goals(g[perm] + 1e-4, g)
    assert np.array_equal(idx, perm)
    assert idx.dtype == np.int64


def test_bad_input():
    with pytest.raises(ValueError, match="as many goals"):
        assign_goals(np.zeros((3, 2)), np.zeros((4, 2)))
    with pytest.raises(ValueError, match=r"\(n, 2\)"):
        assign_goals(np.zeros((3, 3)), np.zeros((3, 3)))
    with pytest.raises(ValueError, match="finite"):
        assign_goals(np.array([[np.nan, 0.0]]), np.zeros((1, 2)))
    assert assign_goals(np.zeros((0, 2)), np.zeros((0, 2))).shape == (0,)


def test_thousand_robots_in_time():
    rng = np.random.default_rng(8)
    p = rng.uniform(-0.75, 0.75, (1000, 2))
    g = rng.uniform(-0.75, 0.75, (1000, 2))
    t0 = time.perf_counter()
    idx = assign_goals(p, g)
    elapsed = time.perf_counter() - t0
    assert np.array_equal(np.sort(idx), np.arange(1000))
    # any swap of two robots' goals can only cost more (2-opt optimality, sampled)
    base = assignment_cost(p, g, idx)
    for _ in range(200):
        i, j = rng.choice(1000, 2, replace=False)
        alt = idx.copy()
        alt[[i, j]] = alt[[j, i]]
        assert assignment_cost(p, g, alt) >= base - 1e-12
    assert elapsed < 5.0  # ~0.1 s on the lab PC; generous for a loaded CI box


# ------------------------------------------------------------------------------------------
# WarmAssignment: the same optimum as scipy, started from the previous tick


def _scipy_cost(p, g):
    from scipy.optimize import linear_sum_assignment
    from scipy.spatial.distance import cdist

    c = cdist(p, g, "sqeuclidean")
    rows, cols = linear_sum_assignment(c)
    return float(c[rows, cols].sum())


def _assert_optimal(p, g, idx):
    n = len(p)
    assert idx.dtype == np.int64 and idx.shape == (n,)
    assert np.array_equal(np.sort(idx), np.arange(n))
    best = _scipy_cost(p, g)
    assert assignment_cost(p, g, idx) == pytest.approx(best, rel=1e-9, abs=1e-300)


def _grid(n, spacing, rng, jitter=0.0):
    k = int(np.ceil(np.sqrt(n)))
    gx, gy = np.meshgrid(np.arange(k), np.arange(k))
    pts = np.column_stack([gx.ravel(), gy.ravel()])[:n] * spacing
    return pts - pts.mean(axis=0) + rng.normal(0.0, jitter, pts.shape)


def _disk(n, radius, rng):
    r = radius * np.sqrt(rng.uniform(0, 1, n))
    t = rng.uniform(0, 2 * np.pi, n)
    return np.column_stack([r * np.cos(t), r * np.sin(t)])


def _instances():
    rng = np.random.default_rng(11)
    out = {}
    for n in (1, 2, 3, 7, 50, 300):
        out[f"random {n}"] = (rng.uniform(-0.7, 0.7, (n, 2)), rng.uniform(-0.7, 0.7, (n, 2)))
    grid = _grid(300, 0.16, rng, jitter=0.005)
    out["grid to disk"] = (grid, _disk(300, 1.2, rng))
    exact = _grid(300, 0.16, rng)
    out["grid to shifted grid (ties)"] = (exact, exact[::-1] + [0.32, 0.0])
    t = np.linspace(-1.0, 1.0, 300)
    out["line to line"] = (np.column_stack([t, 0 * t]), np.column_stack([0 * t, t]))
    disk = _disk(75, 1.0, rng)
    out["duplicate goals"] = (grid, np.repeat(disk, 4, axis=0))
    out["all on one point"] = (grid, np.zeros((300, 2)))
    out["robots on one point"] = (np.zeros((300, 2)), grid)
    return out


INSTANCES = _instances()


@pytest.mark.parametrize("name", list(INSTANCES))
def test_warm_assignment_equals_scipy_cold_and_warm(name):
    p, g = INSTANCES[name]
    solver = WarmAssignment()
    _assert_optimal(p, g, solver.solve(p, g))
    assert solver.stats.cold and not solver.stats.fallback
    assert solver.stats.violation <= 1e-12
    # warm: the same goals, the robots moved a little (and once a lot)
    rng = np.random.default_rng(5)
    for scale in (0.003, 0.003, 0.2):
        p = p + rng.normal(0.0, scale, p.shape)
        _assert_optimal(p, g, solver.solve(p, g))
        assert not solver.stats.cold and not solver.stats.fallback
        assert solver.stats.violation <= 1e-12


def _transition(p, g, solver, ticks, rng, step=0.012, noise=0.002):
    """Robots move straight toward their goals (at most ``step`` per tick, plus noise), the
    assignment recomputed every tick: yields (positions, assignment) per tick."""
    for _ in range(ticks):
        idx = solver.solve(p, g)
        yield p, idx
        d = g[idx] - p
        dist = np.linalg.norm(d, axis=1, keepdims=True)
        p = p + d / np.maximum(dist, 1e-12) * np.minimum(dist, step)
        p = p + rng.normal(0.0, noise, p.shape)


def test_warm_assignment_over_a_transition():
    rng = np.random.default_rng(3)
    p = _grid(400, 0.16, rng, jitter=0.005)
    g = _disk(400, 1.6, rng)
    solver = WarmAssignment()
    changes = colds = 0
    for tick, (pos, idx) in enumerate(_transition(p, g, solver, 60, rng)):
        _assert_optimal(pos, g, idx)
        assert not solver.stats.fallback and solver.stats.violation <= 1e-12
        colds += solver.stats.cold
        changes += solver.stats.changed
        if tick > 0:
            # the warm start repairs locally: far fewer robots re-routed than there are
            assert solver.stats.freed < 400 / 2
    assert colds == 1
    assert changes < 0.5 * 400  # goal changes of the same robot stay rare over the transition


def test_ties_keep_the_previous_assignment():
    rng = np.random.default_rng(4)
    goals = np.repeat(rng.uniform(-0.5, 0.5, (20, 2)), 5, axis=0)  # 5 robots per goal spot
    p = goals[rng.permutation(100)] + rng.normal(0, 0.05, (100, 2))
    solver = WarmAssignment()
    first = solver.solve(p, goals)
    # every permutation among the 5 copies of a goal costs the same: a fresh solve may pick
    # any of them, the warm one keeps the previous
    for _ in range(5):
        again = solver.solve(p, goals)
        assert np.array_equal(again, first)
        assert solver.stats.changed == 0
    # robots that move a little along their own goal's line keep it too
    p2 = p + 0.5 * (goals[first] - p)
    assert np.array_equal(solver.solve(p2, goals), first)


def test_exact_symmetric_tie_keeps_previous():
    # two robots on the y axis, two goals mirrored on x: both assignments cost the same
    g = np.array([[-1.0, 0.0], [1.0, 0.0]])
    p = np.array([[0.0, 0.5], [0.0, -0.5]])
    solver = WarmAssignment()
    a = solver.solve(p, g)
    flipped = a[::-1].copy()
    solver._x = flipped.copy()  # as if the previous tick had chosen the other optimum
    assert np.array_equal(solver.solve(p, g), flipped)
    assert solver.stats.changed == 0


def test_resets_on_new_goals_or_count():
    rng = np.random.default_rng(6)
    p, g = rng.uniform(-1, 1, (30, 2)), rng.uniform(-1, 1, (30, 2))
    solver = WarmAssignment()
    solver.solve(p, g)
    solver.solve(p, g)
    assert not solver.stats.cold
    g2 = g.copy()
    g2[3] += 0.01
    _assert_optimal(p, g2, solver.solve(p, g2))
    assert solver.stats.cold
    _assert_optimal(p[:20], g[:20], solver.solve(p[:20], g[:20]))
    assert solver.stats.cold
    solver.reset()
    solver.solve(p[:20], g[:20])
    assert solver.stats.cold
    assert solver.solve(np.zeros((0, 2)), np.zeros((0, 2))).shape == (0,)
    with pytest.raises(ValueError, match="as many goals"):
        solver.solve(p, g[:5])
    with pytest.raises(ValueError, match="finite"):
        solver.solve(np.full((30, 2), np.inf), g)


def test_certificate_sees_a_suboptimal_assignment():
    from planner.assign import _margins

    rng = np.random.default_rng(9)
    p, g = rng.uniform(-1, 1, (40, 2)), rng.uniform(-1, 1, (40, 2))
    solver = WarmAssignment()
    best = solver.solve(p, g)
    v = solver._v.copy()
    args = (p[:, 0].copy(), p[:, 1].copy(), g[:, 0].copy(), g[:, 1].copy())
    second = np.empty(40)
    assert _margins(*args, best, v, second) <= 1e-12
    worse = best.copy()
    worse[[0, 1]] = worse[[1, 0]]
    assert assignment_cost(p, g, worse) > assignment_cost(p, g, best)
    assert _margins(*args, worse, v, second) > 1e-6


def test_warm_solver_survives_stale_prices():
    # any price vector is a valid start: garbage prices only cost time
    rng = np.random.default_rng(10)
    p, g = rng.uniform(-1, 1, (120, 2)), rng.uniform(-1, 1, (120, 2))
    solver = WarmAssignment()
    solver.solve(p, g)
    solver._v = rng.normal(0.0, 3.0, 120)
    solver._start = rng.normal(0.0, 3.0, 120)  # the prices a warm solve starts from
    solver._x = rng.permutation(120)
    _assert_optimal(p, g, solver.solve(p, g))
    assert not solver.stats.cold and not solver.stats.fallback
