"""The two-segment tracking model, the controls, the closed-form trackable speed and P_AHV,
each checked against a brute-force numerical simulation of the trajectories."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from planner.tracking import (
    angular_limit,
    arc_speed,
    controls,
    max_trackable_speed,
    polygon_lines,
    trackable_polygon,
    trackable_polygon_local,
    tracking_error,
)

T_O = 0.35  # the e-puck's orientation time (fixture value), s


def simulate_deviation(speed_h, theta, v, w, t_end, steps=4000):
    """Numerically integrate the robot (arc at (v, w) until aligned with v_H, then straight
    at |v_H|) and the holonomic point from the origin, heading +x; return the largest
    distance between them over [0, t_end] and the final one (constant once aligned)."""
    t_a = abs(theta) / abs(w) if w != 0 else 0.0
    if theta == 0.0:
        t_a = 0.0
    # grid nodes on t_a so the switch of segment is exact; midpoint rule inside each segment
    n1 = max(int(steps * t_a / t_end), 1) if t_a > 0 else 0
    t = np.concatenate(
        [np.linspace(0.0, t_a, n1 + 1)[:-1], np.linspace(t_a, t_end, steps - n1 + 1)]
    )
    dt = np.diff(t)
    mid = t[:-1] + 0.5 * dt
    heading = np.where(mid < t_a, w * mid, theta)
    speed = np.where(mid < t_a, v, speed_h)
    x = np.concatenate([[0.0], np.cumsum(speed * np.cos(heading) * dt)])
    y = np.concatenate([[0.0], np.cumsum(speed * np.sin(heading) * dt)])
    hx, hy = speed_h * t * np.cos(theta), speed_h * t * np.sin(theta)
    dist = np.hypot(hx - x, hy - y)
    return float(dist.max()), float(dist[-1])


def test_wheel_and_turn_limits(epuck):
    assert epuck.linear_speed_limit == pytest.approx(0.12881, abs=1e-5)
    w_lim = angular_limit(epuck)
    assert w_lim == pytest.approx(2 * epuck.max_wheel_speed / epuck.wheel_base)
    assert w_lim < epuck.max_angular_speed  # 4.907 < 4.96: the raw w_max would clip a wheel


def test_arc_speed():
    th = np.array([0.0, 1e-9, np.pi / 2, np.pi, -np.pi / 2])
    np.testing.assert_allclose(
        arc_speed(0.1, th), [0.1, 0.1, 0.1 * (np.pi / 4), 0.0, 0.1 * (np.pi / 4)], atol=1e-15
    )


def test_unclamped_error_is_closed_form(epuck):
    rng = np.random.default_rng(1)
    th = rng.uniform(-np.pi, np.pi, 200)
    V = rng.uniform(0.0, 0.13, 200)
    T_o = epuck.orientation_time
    err = tracking_error(V, th, arc_speed(V, th), th / T_o, T_o)
    np.testing.assert_allclose(err, V * T_o * np.abs(np.sin(th / 2)), atol=1e-15)


@pytest.mark.parametrize("seed", range(3))
def test_tracking_error_against_simulation(epuck, seed):
    """The closed form equals the simulated deviation once aligned; for the controls of
    `controls` (saturated or not) that is also the largest deviation of the trajectory."""
    rng = np.random.default_rng(seed)
    T_o = epuck.orientation_time
    for _ in range(40):
        V = rng.uniform(0.0, 0.13)
        th = rng.uniform(-np.pi, np.pi)
        v, w = controls(np.array([[V * np.cos(th), V * np.sin(th)]]), np.zeros(1), epuck)
        v, w = float(v[0]), float(w[0])
        t_a = abs(th) / abs(w) if w else T_o
        worst, final = simulate_deviation(V, th, v, w, t_a + 1.0)
        assert tracking_error(V, th, v, w, T_o) == pytest.approx(worst, abs=2e-6)
        assert final == pytest.approx(worst, abs=2e-6)
        v2, w2 = rng.uniform(0, 0.13), np.sign(th) * rng.uniform(0.5, 4.9)
        _, final2 = simulate_deviation(V, th, v2, w2, abs(th) / abs(w2) + 1.0)
        assert tracking_error(V, th, v2, w2, T_o) == pytest.approx(final2, abs=2e-6)
    assert tracking_error(0.1, 0.5, 0.1, 0.0, T_o) == np.inf  # never aligns
    assert tracking_error(0.1, 0.5, 0.1, -1.0, T_o) == np.inf


@settings(max_examples=300, deadline=None)
@given(
    vx=st.floats(-1.0, 1.0),
    vy=st.floats(-1.0, 1.0),
    heading=st.floats(-10.0, 10.0),
)
def test_controls_respect_wheel_limits(epuck, vx, vy, heading):
    v, w = controls(np.array([[vx, vy]]), np.array([heading]), epuck)
    half = 0.5 * epuck.wheel_base
    assert v[0] >= 0.0
    assert abs(w[0]) <= angular_limit(epuck) + 1e-12
    for rim in (v[0] - w[0] * half, v[0] + w[0] * half):
        assert abs(rim) <= epuck.max_wheel_speed + 1e-12


def test_controls_values(epuck):
    T_o = epuck.orientation_time
    v_h = np.array([[0.05, 0.0], [0.0, 0.05], [-0.05, 0.0], [0.0, 0.0], [0.3, 0.0]])
    v, w = controls(v_h, np.zeros(5), epuck)
    assert w[0] == 0 and v[0] == pytest.approx(0.05)
    assert w[1] == pytest.approx((np.pi / 2) / T_o)
    assert v[1] == pytest.approx(
        min(0.05 * np.pi / 4, epuck.linear_speed_limit - w[1] * epuck.wheel_base / 2)
    )
    assert w[2] == pytest.approx(angular_limit(epuck)) and v[2] == 0.0  # turn on the spot
    assert v[3] == 0.0 and w[3] == 0.0
    assert v[4] == pytest.approx(epuck.linear_speed_limit)


def test_max_trackable_speed_design_numbers(epuck):
    deg = np.radians([0.0, 5.0, 10.0, 45.0, 90.0])
    s = max_trackable_speed(deg, 0.01, epuck)
    np.testing.assert_allclose(s[:3], epuck.linear_speed_limit)  # ~0.13 up to ~10 deg
    assert s[3] == pytest.approx(0.075, abs=1e-3)
    assert s[4] == pytest.approx(0.035, abs=1e-3)
    assert max_trackable_speed(np.radians(15.0), 0.01, epuck) < epuck.linear_speed_limit + 1e-12
    assert np.all(np.diff(max_trackable_speed(np.linspace(0, np.pi, 50), 0.01, epuck)) <= 1e-15)


def brute_max_speed(theta, eps, robot):
    """Bisection on |v_H| with the simulated deviation of the actual controls."""
    lo, hi = 0.0, robot.linear_speed_limit

    def ok(V):
        v, w = controls(np.array([[V * np.cos(theta), V * np.sin(theta)]]), np.zeros(1), robot)
        t_a = abs(theta) / abs(w[0]) if w[0] else robot.orientation_time
        return simulate_deviation(V, theta, float(v[0]), float(w[0]), t_a + 0.5, 2000)[0] <= eps

    if ok(hi):
        return hi
    for _ in range(30):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if ok(mid) else (lo, mid)
    return 0.5 * (lo + hi)


@pytest.mark.parametrize("eps", [0.01, 0.004])
def test_max_trackable_speed_against_brute_force(epuck, eps):
    for th in np.radians([3.0, 20.0, 45.0, 70.0, 90.0, 120.0, 150.0, 180.0]):
        assert max_trackable_speed(th, eps, epuck) == pytest.approx(
            brute_max_speed(th, eps, epuck), abs=2e-5
        )


def test_trackable_set_star_scaling(epuck):
    """S(lambda eps) contains lambda S(eps): what lets P_AHV be scaled below the grid."""
    th = np.linspace(-np.pi, np.pi, 2001)
    for e in (1e-5, 2.5e-4, 0.003, 0.01):
        for lam in (0.1, 0.5, 0.9):
            assert np.all(
                max_trackable_speed(th, lam * e, epuck)
                >= lam * max_trackable_speed(th, e, epuck) - 1e-15
            )


def polygon_area(p):
    return 0.5 * np.sum(p[:, 0] * np.roll(p[:, 1], -1) - p[:, 1] * np.roll(p[:, 0], -1))


@pytest.mark.parametrize("eps", [0.01, 0.0063, 0.002, 0.0001, 0.0])
def test_polygon_convex_contains_origin_inside_trackable_set(epuck, eps):
    poly = trackable_polygon_local(np.array([eps]), epuck)[0]
    if eps == 0.0:
        assert np.all(poly == 0.0)
        return
    e = np.roll(poly, -1, axis=0) - poly
    cross = e[:, 0] * np.roll(e[:, 1], -1) - e[:, 1] * np.roll(e[:, 0], -1)
    assert np.all(cross >= -1e-15)  # convex, counter-clockwise
    point, direction, valid = polygon_lines(poly[None])
    inside0 = direction[..., 0] * point[..., 1] - direction[..., 1] * point[..., 0]
    assert np.all(inside0[valid] < 0)  # origin strictly inside
    # dense boundary and interior samples are trackable within eps
    rng = np.random.default_rng(2)
    t = rng.random((4000, 1))
    k = rng.integers(0, poly.shape[0], 4000)
    edge_pts = poly[k] * (1 - t) + np.roll(poly, -1, axis=0)[k] * t
    pts = np.vstack([edge_pts, edge_pts * rng.random((4000, 1)), poly])
    speed = np.hypot(pts[:, 0], pts[:, 1])
    theta = np.arctan2(pts[:, 1], pts[:, 0])
    assert np.all(speed <= max_trackable_speed(theta, eps, epuck) + 1e-12)
    # and large: at least 85 % of the area of the (star-shaped) trackable set
    psi = np.linspace(-np.pi, np.pi, 20000, endpoint=False)
    area_s = 0.5 * np.sum(max_trackable_speed(psi, eps, epuck) ** 2) * (2 * np.pi / psi.size)
    if eps >= 0.002:  # (for tiny eps the set is a thin forward spike, far from convex)
        assert polygon_area(poly) >= 0.85 * area_s
        assert poly[:, 0].max() >= 0.97 * epuck.linear_speed_limit


def test_polygon_tracking_error_by_simulation(epuck):
    """Random velocities in P_AHV, the chosen controls, simulated: deviation <= eps."""
    rng = np.random.default_rng(3)
    worst = 0.0
    for eps in (0.01, 0.005, 0.001):
        poly = trackable_polygon_local(np.array([eps]), epuck)[0]
        for _ in range(40):
            wts = rng.dirichlet(np.ones(poly.shape[0]))
            vh = wts @ poly * rng.uniform(0.5, 1.0)
            if rng.random() < 0.5:  # a boundary point
                k = rng.integers(poly.shape[0])
                t = rng.random()
                vh = poly[k] * (1 - t) + poly[(k + 1) % poly.shape[0]] * t
            v, w = controls(vh[None], np.zeros(1), epuck)
            V, th = np.hypot(*vh), float(np.arctan2(vh[1], vh[0]))
            t_a = abs(th) / abs(w[0]) if w[0] else epuck.orientation_time
            dev = simulate_deviation(V, th, float(v[0]), float(w[0]), t_a + 0.5, 2000)[0]
            worst = max(worst, dev - eps)
    assert worst <= 1e-7


def test_polygon_rotates_with_heading(epuck):
    heading = np.array([0.0, np.pi / 2, -2.0])
    poly = trackable_polygon(heading, np.full(3, 0.01), epuck)
    local = trackable_polygon_local(np.full(3, 0.01), epuck)
    np.testing.assert_allclose(poly[0], local[0], atol=1e-15)
    np.testing.assert_allclose(
        poly[1], np.stack([-local[1][:, 1], local[1][:, 0]], axis=1), atol=1e-15
    )
    c, s = np.cos(-2.0), np.sin(-2.0)
    rot = np.stack(
        [c * local[2][:, 0] - s * local[2][:, 1], s * local[2][:, 0] + c * local[2][:, 1]], 1
    )
    np.testing.assert_allclose(poly[2], rot, atol=1e-15)
    ahead = poly[2] @ np.array([c, s])
    assert ahead.max() > 0.12 and ahead.min() > -0.02  # reaches far ahead, barely backwards


def test_polygon_for_any_eps_is_inside(epuck):
    """Between grid values (floor) and below the first one (scaled): still inside S(eps)."""
    rng = np.random.default_rng(4)
    eps = np.concatenate([rng.uniform(0.0, 0.01, 60), rng.uniform(0.0, 3e-4, 20)])
    polys = trackable_polygon_local(eps, epuck)
    t = np.linspace(0.0, 1.0, 50)[None, :, None]
    for e, poly in zip(eps, polys, strict=True):
        pts = (poly[:, None] * (1 - t) + np.roll(poly, -1, axis=0)[:, None] * t).reshape(-1, 2)
        speed = np.hypot(pts[:, 0], pts[:, 1])
        theta = np.arctan2(pts[:, 1], pts[:, 0])
        assert np.all(speed <= max_trackable_speed(theta, e, epuck) + 1e-12)


def test_polygon_table_kept_on_disk(epuck, tmp_path, monkeypatch):
    """The P_AHV table is computed once and then read back bit for bit; a damaged file is
    recomputed; the compiled kernel's table (unit edge directions, lengths) matches it."""
    from planner import tracking as T

    key = T._key(epuck)
    path = tmp_path / "table.npy"
    monkeypatch.setattr(T, "_table_file", lambda *_: path)
    T._table.cache_clear()
    try:
        grid, polys = T._table(key, 16)
        assert path.exists()
        T._table.cache_clear()
        grid2, polys2 = T._table(key, 16)
        np.testing.assert_array_equal(grid2, grid)
        np.testing.assert_array_equal(polys2, polys)
        path.write_bytes(b"not a table")
        T._table.cache_clear()
        np.testing.assert_array_equal(T._table(key, 16)[1], polys)
    finally:
        T._table.cache_clear()
    table = T.polygon_table(epuck)
    e = np.roll(table.vertices, -1, axis=1) - table.vertices
    np.testing.assert_allclose(table.edge_len, np.hypot(e[..., 0], e[..., 1]), atol=1e-15)
    ok = table.edge_len > 0
    np.testing.assert_allclose(table.edge_dir[ok], e[ok] / table.edge_len[ok][:, None], atol=1e-15)
