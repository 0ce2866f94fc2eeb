"""The sparse assignment machinery (planner.sparse_lap) against brute force, and the exact
solver (planner.assign.WarmAssignment) against scipy at n = 2000 and on adversarial instances."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import linear_sum_assignment
from scipy.spatial.distance import cdist

from planner import sparse_lap
from planner.assign import WarmAssignment, assignment_cost, dense_violation


def _reduced(px, py, gx, gy, v):
    return (px[:, None] - gx[None]) ** 2 + (py[:, None] - gy[None]) ** 2 - v[None]


def _price_cases(rng, gx, gy):
    m = gx.shape[0]
    return {
        "zero": np.zeros(m),
        "noise": rng.normal(0.0, 0.5, m),
        "smooth, metres of span": 3.0 * gx - 2.0 * gy + 0.4 * gx * gy + 0.5 * np.sin(gy),
        "smooth plus noise": 2.0 * gx + 0.05 * rng.normal(0.0, 1.0, m),
        "one spike": np.where(np.arange(m) == 7, 5.0, 0.0),
    }


@pytest.mark.parametrize("index", [sparse_lap.PowerIndex, sparse_lap.DenseIndex])
@pytest.mark.parametrize("layout", ["overlapping", "far apart", "duplicates", "on a line"])
def test_power_queries_equal_brute_force(index, layout):
    rng = np.random.default_rng(1)
    n, m = 700, 900
    px, py = rng.uniform(-3, 3, n), rng.uniform(-3, 3, n)
    gx, gy = rng.uniform(-3, 3, m), rng.uniform(-2, 2, m)
    if layout == "far apart":
        px = px + 40.0
    elif layout == "duplicates":
        gx, gy = np.repeat(gx[: m // 3], 3), np.repeat(gy[: m // 3], 3)
    elif layout == "on a line":
        gy = np.zeros(m)
    for name, v in _price_cases(rng, gx, gy).items():
        red = _reduced(px, py, gx, gy, v)
        best = np.sort(red, axis=1)
        rows = np.arange(n)
        got = index(px, py, gx, gy, v).query(rows, 5)
        assert got.shape == (n, 5)
        np.testing.assert_allclose(
            np.take_along_axis(red, got, 1), best[:, :5], atol=1e-12, err_msg=name
        )
        # own mode: the robot's goal back unless another one is strictly better
        own = rng.integers(0, gx.shape[0], n)
        one = index(px, py, gx, gy, v).query(rows, 1, own)[:, 0]
        np.testing.assert_allclose(red[rows, one], best[:, 0], atol=1e-12, err_msg=name)
        keep = red[rows, own] <= best[:, 0]
        assert np.all(one[keep] == own[keep])
        # a subset of the rows
        sub = rows[::7]
        part = index(px, py, gx, gy, v).query(sub, 2)
        np.testing.assert_allclose(np.take_along_axis(red[sub], part, 1), best[sub, :2], atol=1e-12)


def test_hilbert_order_is_a_local_permutation():
    rng = np.random.default_rng(2)
    x, y = rng.uniform(0, 10, 4000), rng.uniform(0, 10, 4000)
    order = sparse_lap.hilbert_order(x, y)
    assert np.array_equal(np.sort(order), np.arange(4000))
    steps = np.hypot(np.diff(x[order]), np.diff(y[order]))
    # consecutive points are neighbours: the mean spacing of 4000 points in 100 m^2 is 0.16 m
    assert np.median(steps) < 0.3
    assert np.mean(steps) < 0.4


def test_affine_prices_send_each_robot_to_its_affine_image():
    rng = np.random.default_rng(3)
    p = rng.normal(0.0, 1.0, (500, 2)) * [2.0, 0.5]
    a = np.array([[1.5, 0.3], [0.3, 0.8]])
    g = p @ a.T + [4.0, -1.0]
    v = sparse_lap.affine_prices(p, g)
    best = sparse_lap.DenseIndex(p[:, 0], p[:, 1], g[:, 0], g[:, 1], v).query(np.arange(500), 1)
    assert np.mean(best[:, 0] == np.arange(500)) > 0.99


def _scipy_cost(p, g):
    c = cdist(p, g, "sqeuclidean")
    rows, cols = linear_sum_assignment(c)
    return float(c[rows, cols].sum())


def _adversarial(n, rng):
    side = int(np.ceil(np.sqrt(n)))
    gx, gy = np.meshgrid(np.arange(side), np.arange(side))
    grid = np.column_stack([gx.ravel(), gy.ravel()])[:n] * 0.15
    grid = grid - grid.mean(axis=0)
    r = 5.0 * np.sqrt(rng.uniform(0, 1, n))
    t = rng.uniform(0, 2 * np.pi, n)
    disk = np.column_stack([r * np.cos(t), r * np.sin(t)])
    return {
        "grid to disk": (grid + rng.uniform(-0.02, 0.02, grid.shape), disk),
        "uniform to uniform": (rng.uniform(-4, 4, (n, 2)), rng.uniform(-4, 4, (n, 2))),
        "crowd 30 m away": (grid + [30.0, -12.0], disk),
        "two clusters to a ring": (
            np.vstack([rng.normal(-3, 0.3, (n // 2, 2)), rng.normal(3, 0.3, (n - n // 2, 2))]),
            np.column_stack([4 * np.cos(t), 4 * np.sin(t)]),
        ),
        "exact grid ties": (grid, grid[::-1] + [0.15, 0.0]),
        "goals on a line": (grid, np.column_stack([np.linspace(-6, 6, n), np.zeros(n)])),
        "stacked goals": (grid, np.repeat(disk[: n // 8], 8, axis=0)[:n]),
    }


@pytest.mark.parametrize("name", list(_adversarial(2000, np.random.default_rng(0))))
def test_exact_at_2000_cold_and_warm(name):
    rng = np.random.default_rng(4)
    p, g = _adversarial(2000, np.random.default_rng(0))[name]
    solver = WarmAssignment()
    for tick in range(2):
        x = solver.solve(p, g)
        assert np.array_equal(np.sort(x), np.arange(2000))
        assert not solver.stats.fallback
        assert solver.stats.cold == (tick == 0)
        assert assignment_cost(p, g, x) == pytest.approx(_scipy_cost(p, g), rel=1e-12, abs=1e-12)
        assert dense_violation(p, g, x, solver.prices) <= 1e-12
        p = p + rng.normal(0.0, 0.01, p.shape)


def test_dense_violation_sees_a_worse_assignment():
    rng = np.random.default_rng(5)
    p, g = rng.uniform(-1, 1, (300, 2)), rng.uniform(-1, 1, (300, 2))
    solver = WarmAssignment()
    x = solver.solve(p, g)
    assert dense_violation(p, g, x, solver.prices) <= 1e-13
    worse = x.copy()
    worse[[0, 1]] = worse[[1, 0]]
    assert assignment_cost(p, g, worse) > assignment_cost(p, g, x)
    assert dense_violation(p, g, worse, solver.prices) > 1e-6


def test_large_cold_solve_is_certified_and_uses_few_rounds():
    # n = 4000: the quadtree certificate and the multiscale start (no scipy reference here,
    # the certificate over all pairs is checked by dense_violation, O(n^2))
    rng = np.random.default_rng(6)
    p, g = _adversarial(4000, rng)["grid to disk"]
    solver = WarmAssignment()
    x = solver.solve(p, g)
    assert not solver.stats.fallback
    assert dense_violation(p, g, x, solver.prices) <= 1e-12
    assert solver.stats.rounds <= 4
    p = p + rng.normal(0.0, 0.01, p.shape)
    x = solver.solve(p, g)
    assert not solver.stats.cold and not solver.stats.fallback
    assert dense_violation(p, g, x, solver.prices) <= 1e-12
