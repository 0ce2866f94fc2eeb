"""Goal generation: split, Lloyd quality, lines, determinism, capacity errors."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.spatial import cKDTree

from planner import patterns as P
from planner.goals import (
    BAND_MARGIN,
    HEX,
    CapacityError,
    band_width,
    clear_cache,
    fit_lines,
    generate_goals,
    goal_spacing,
    minimum_counts,
    split_counts,
    thicken_lines,
)
from planner.quality import all_inside, covering_radius_ratio, cvt_energy, min_distance_ratio

RED, BLUE = (255, 0, 0), (0, 0, 255)

SHAPES = {
    "disk": P.disk((0.0, 0.0), 0.45, RED),
    "ring": P.ring((0.0, 0.0), 0.3, 0.5, RED),
    "star": P.star((0.0, 0.0), 0.6, 0.3, 5, RED),
    "polygon with hole": P.polygon(
        [(-0.5, -0.5), (0.5, -0.5), (0.5, 0.5), (-0.5, 0.5)],
        RED,
        holes=[[(-0.2, -0.2), (0.2, -0.2), (0.2, 0.2), (-0.2, 0.2)]],
    ),
    "triangle": P.polygon([(0.0, 0.55), (-0.4763, -0.275), (0.4763, -0.275)], RED),
}
# (G max, d_min/d_hex min, covering ratio max) for 50 goals; measured over seeds 0..9:
# disk 0.0854 / 0.808 / 0.810, ring 0.0856 / 0.740 / 0.785, star 0.0865 / 0.813 / 0.843,
# polygon with hole 0.0875 / 0.805 / 0.817, triangle 0.0856 / 0.797 / 0.805
BOUNDS = {
    "disk": (0.090, 0.75, 1.05),
    "ring": (0.090, 0.72, 1.05),
    "star": (0.090, 0.75, 1.05),
    "polygon with hole": (0.090, 0.75, 1.05),
    "triangle": (0.090, 0.75, 1.05),
}


@pytest.mark.parametrize("name", list(SHAPES))
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_fifty_goals_represent_the_shape(name, seed):
    p = SHAPES[name]
    g = generate_goals([p], 50, seed=seed)
    assert g.positions.shape == (50, 2) and g.positions.dtype == np.float64
    g_max, d_min, cover_max = BOUNDS[name]
    assert cvt_energy(g.positions, p) <= g_max
    assert min_distance_ratio(g.positions, p) >= d_min
    assert covering_radius_ratio(g.positions, p) <= cover_max
    assert all_inside(g.positions, p)


def test_one_goal_sits_at_the_centroid():
    p = P.disk((0.2, -0.1), 0.3, RED)
    g = generate_goals([p], 1)
    assert g.positions[0] == pytest.approx([0.2, -0.1], abs=2e-3)


def test_open_line_goals_are_midpoints_of_equal_arcs():
    line = P.polyline([(0.0, 0.0), (1.0, 0.0), (1.0, 0.5)], BLUE)  # length 1.5
    g = generate_goals([line], 6)
    t = (np.arange(6) + 0.5) * 0.25
    expected = np.where(t[:, None] <= 1.0, np.column_stack([t, 0 * t]), [[1.0, 0.0]])
    expected[t > 1.0, 1] = t[t > 1.0] - 1.0
    assert g.positions == pytest.approx(expected, abs=1e-12)
    # the closest pair straddles the right-angle corner: chord 0.125 sqrt(2) for arc 0.25
    assert min_distance_ratio(g.positions, line) == pytest.approx(math.sqrt(0.5), abs=1e-9)
    assert covering_radius_ratio(g.positions, line) == pytest.approx(0.5, abs=1e-3)


def test_closed_line_goals_are_equally_spaced():
    square = P.polyline([(0, 0), (1, 0), (1, 1), (0, 1)], BLUE, closed=True)  # length 4
    g = generate_goals([square], 8)
    expected = [[0, 0], [0.5, 0], [1, 0], [1, 0.5], [1, 1], [0.5, 1], [0, 1], [0, 0.5]]
    assert g.positions == pytest.approx(np.array(expected, dtype=float), abs=1e-12)
    arc = np.diff(np.concatenate([g.positions, g.positions[:1]]), axis=0)
    assert np.linalg.norm(arc, axis=1) == pytest.approx(np.full(8, 0.5))


def test_split_is_by_effective_area_with_minimums():
    big = P.disk((-0.4, 0), 0.3, RED)
    small = P.disk((0.4, 0), 0.3 / math.sqrt(3), BLUE)  # a third of the area
    assert split_counts([big, small], 40).tolist() == [30, 10]
    line = P.polyline([(-0.5, -0.6), (0.5, -0.6)], BLUE)  # 1 m
    counts = split_counts([big, line], 30)
    s = goal_spacing([big, line], 30)
    # the spacing solves A + HEX s L = n HEX s^2, the line gets L / s goals
    assert big.area + HEX * s * 1.0 == pytest.approx(30 * HEX * s * s)
    assert counts.sum() == 30 and abs(counts[1] - 1.0 / s) <= 1.0
    # minimums: 3 for a ring, 2 for a line, 1 for a pattern, however small
    tiny_ring = P.ring((0.4, 0.4), 0.01, 0.02, RED)
    tiny_line = P.polyline([(0.0, 0.7), (0.01, 0.7)], RED)
    tiny_disk = P.disk((-0.5, 0.5), 0.01, RED)
    pats = [big, tiny_ring, tiny_line, tiny_disk]
    assert minimum_counts(pats).tolist() == [1, 3, 2, 1]
    assert split_counts(pats, 20).tolist() == [14, 3, 2, 1]
    with pytest.raises(CapacityError, match="at least 7"):
        split_counts(pats, 6)


def test_goals_carry_pattern_index_and_colour():
    pats = [P.disk((-0.4, 0), 0.25, RED), P.polyline([(0.3, -0.4), (0.3, 0.4)], BLUE)]
    g = generate_goals(pats, 12)
    counts = split_counts(pats, 12)
    assert g.pattern.dtype == np.int64 and g.colors.dtype == np.uint8
    assert np.bincount(g.pattern).tolist() == counts.tolist()
    assert g.colors[g.pattern == 0].tolist() == [list(RED)] * counts[0]
    assert g.colors[g.pattern == 1].tolist() == [list(BLUE)] * counts[1]
    for k, p in enumerate(pats):
        assert all_inside(g.positions[g.pattern == k], p)
    assert len(generate_goals(pats, 0)) == 0


def test_deterministic_per_seed():
    p = SHAPES["star"]
    a = generate_goals([p], 30, seed=7)
    clear_cache()  # recompute, not a cache hit
    b = generate_goals([p], 30, seed=7)
    c = generate_goals([p], 30, seed=8)
    assert np.array_equal(a.positions, b.positions)
    assert not np.allclose(a.positions, c.positions)
    a.positions[:] = 0  # callers get their own arrays, not the cached ones
    assert not np.allclose(generate_goals([p], 30, seed=7).positions, 0)


def test_too_many_robots_says_how_many_fit():
    p = P.disk((0, 0), 0.3, RED)
    with pytest.raises(CapacityError) as e:
        generate_goals([p], 40, min_spacing=0.11)
    msg = str(e.value)
    assert "pattern[0] (disk)" in msg and "0.110 m" in msg
    fit = e.value.fit
    assert f"at most {fit} robots fit" in msg
    # nominal: pi 0.09 / (HEX 0.11^2) = 26.98 goals; the generated goals must keep the spacing
    assert 18 <= fit <= 26
    g = generate_goals([p], fit, min_spacing=0.11)
    gaps = cKDTree(g.positions).query(g.positions, k=2)[0][:, 1]
    assert gaps.min() >= 0.11


def test_too_many_on_a_line():
    line = P.polyline([(0, 0), (1, 0)], RED)
    with pytest.raises(CapacityError, match=r"pattern\[0\] \(polyline\).*at most 9 robots fit"):
        generate_goals([line], 10, min_spacing=0.11)
    assert len(generate_goals([line], 9, min_spacing=0.11)) == 9


def test_patterns_too_close_for_their_goals():
    a = P.polyline([(-0.5, 0.0), (0.5, 0.0)], RED)
    b = P.polyline([(-0.5, 0.05), (0.5, 0.05)], BLUE)
    with pytest.raises(CapacityError, match="0.050 m apart.*further apart"):
        generate_goals([a, b], 6, min_spacing=0.11)


@pytest.mark.parametrize("n", [200, 1000])
def test_large_counts_are_fast_and_good(n):
    # a disk sized for a 0.16 m spacing, as a scaled show would be
    p = P.disk((0, 0), math.sqrt(n * 0.16**2 * HEX / math.pi), RED)
    g = generate_goals([p], n, seed=3)  # its time is `swarmstage bench`'s (planner section)
    assert cvt_energy(g.positions, p) <= 0.086
    assert min_distance_ratio(g.positions, p) >= 0.65
    assert all_inside(g.positions, p)


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    kind=st.sampled_from(["star", "ring", "rectangle", "polyline"]),
    size=st.floats(0.2, 0.6),
    ratio=st.floats(0.2, 0.8),
    angle=st.floats(-math.pi, math.pi),
    n=st.integers(1, 40),
    seed=st.integers(0, 2**16),
)
def test_any_shape_gets_n_goals_inside(kind, size, ratio, angle, n, seed):
    if kind == "star":
        p = P.star((0.1, -0.1), size, size * ratio, 5, RED, angle=angle)
    elif kind == "ring":
        p = P.ring((0.1, -0.1), size * ratio, size, RED)
    elif kind == "rectangle":
        p = P.rectangle((0.1, -0.1), (size, size * ratio), RED, angle=angle)
    else:
        t = np.linspace(0, 1, 5)
        pts = np.column_stack([size * t, ratio * size * np.sin(4 * t)])
        p = P.polyline(pts, RED)
    if n < minimum_counts([p])[0]:
        with pytest.raises(CapacityError):
            generate_goals([p], n, seed=seed)
        return
    g = generate_goals([p], n, seed=seed)
    assert g.positions.shape == (n, 2)
    assert all_inside(g.positions, p)
    clear_cache()
    assert np.array_equal(g.positions, generate_goals([p], n, seed=seed).positions)


def test_crowded_lines_become_bands():
    line = P.polyline([(-3.0, 0.0), (3.0, 0.0)], BLUE)  # 6 m: 54 goals fit 0.11 m apart
    assert band_width([line], 54, 0.11) == 0.0
    assert fit_lines([line], 54, 0.11) == (line,)
    width = band_width([line], 200, 0.11)
    # the width at which 200 goals on the band's area (6 m x width) are BAND_MARGIN 0.11 apart
    s = BAND_MARGIN * 0.11
    assert 6.0 * width == pytest.approx(200 * HEX * s * s)
    (band,) = thicken_lines([line], width)
    assert not band.is_line and band.color == BLUE
    assert band.area == pytest.approx(6.0 * width, rel=1e-9)
    (fitted,) = fit_lines([line], 200, 0.11)
    assert fitted.area >= band.area - 1e-9
    g = generate_goals([fitted], 200, min_spacing=0.11)  # a band holds what the line could not
    assert all_inside(g.positions, fitted)
    assert cKDTree(g.positions).query(g.positions, k=2)[0][:, 1].min() >= 0.11
    assert cvt_energy(g.positions, fitted) <= 0.090
    # parallel rows: the goals spread across the band's width
    y = np.sort(g.positions[:, 1])
    assert y[-1] - y[0] >= 0.5 * width
    # without fitting, the line still refuses and says how many fit
    with pytest.raises(CapacityError, match="at most 54 robots fit"):
        generate_goals([line], 200, min_spacing=0.11)


def test_bands_share_the_step_with_filled_patterns():
    disk = P.disk((0.0, 2.0), 1.0, RED)
    wave = P.polyline([(-3.0, -1.0), (0.0, -1.5), (3.0, -1.0)], BLUE)
    fitted = fit_lines([disk, wave], 400, 0.11)
    assert fitted[0] is disk and not fitted[1].is_line
    g = generate_goals(fitted, 400, min_spacing=0.11)
    counts = np.bincount(g.pattern)
    assert counts.sum() == 400 and counts.min() > 100
    assert fit_lines([disk], 30, 0.11) == (disk,)  # no line, nothing to do
