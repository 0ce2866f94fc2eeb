"""Preferred velocity (eq. 5) and the gain condition Ka >= Vp dt."""

from __future__ import annotations

import numpy as np
import pytest

from planner.control import check_gain, preferred_velocity

VP, KA, DT = 0.12, 0.1, 0.1


def test_values():
    p = np.zeros((4, 2))
    g = np.array([[1.0, 0.0], [0.0, -0.05], [0.03, 0.04], [0.0, 0.0]])
    v = preferred_velocity(p, g, vp=VP, ka=KA)
    np.testing.assert_allclose(v[0], [VP, 0.0])  # far: full speed towards the goal
    np.testing.assert_allclose(v[1], [0.0, -VP * 0.5])  # d = Ka/2: half speed
    np.testing.assert_allclose(v[2], [VP * 0.3, VP * 0.4])  # d = 0.05: (g - p) Vp / Ka
    np.testing.assert_array_equal(v[3], [0.0, 0.0])  # on the goal: exactly zero, no NaN
    np.testing.assert_allclose(
        preferred_velocity(p[:1], np.array([[KA, 0.0]]), vp=VP, ka=KA), [[VP, 0.0]]
    )


def test_speed_profile_continuous_and_bounded():
    d = np.linspace(0.0, 0.5, 2001)
    p = np.zeros((d.size, 2))
    g = np.column_stack([d * np.cos(1.0), d * np.sin(1.0)])
    s = np.hypot(*preferred_velocity(p, g, vp=VP, ka=KA).T)
    np.testing.assert_allclose(s, VP * np.minimum(1.0, d / KA), atol=1e-15)
    assert np.all(np.isfinite(s))


def test_check_gain():
    check_gain(VP, KA, DT)
    check_gain(0.12, 0.012, 0.1)  # equality is fine
    with pytest.raises(ValueError, match="Ka"):
        check_gain(0.12, 0.011, 0.1)
    with pytest.raises(ValueError):
        check_gain(-1.0, 0.1, 0.1)


def simulate(ka, steps=100):
    p = np.array([[0.5, 0.0]])
    g = np.zeros((1, 2))
    xs = []
    for _ in range(steps):
        p = p + DT * preferred_velocity(p, g, vp=VP, ka=ka)
        xs.append(p[0, 0])
    return np.array(xs)


def test_gain_condition_means_no_overshoot():
    good = simulate(KA)  # Ka >= Vp dt: monotone approach, never past the goal
    assert np.all(good >= 0.0) and np.all(np.diff(good) <= 0.0) and good[-1] < 1e-3
    bad = simulate(0.3 * VP * DT)  # Ka < Vp dt: the last full step jumps past the goal
    assert bad.min() < -1e-3


def test_shape_errors():
    with pytest.raises(ValueError):
        preferred_velocity(np.zeros((2, 2)), np.zeros((3, 2)), vp=VP, ka=KA)


def test_perturb_preferred():
    from planner.control import V_PREF_PERTURBATION, perturb_preferred

    pref = np.array([[VP, 0.0], [0.0, 0.5 * VP], [0.0, 0.0], [3.0 * VP, 0.0]] * 500)
    out = perturb_preferred(pref, np.random.default_rng(1), vp=VP)
    delta = np.hypot(*(out - pref).T).reshape(-1, 4)
    # uniform magnitude up to V_PREF_PERTURBATION at full speed, half at half speed, none at rest
    assert (
        delta[:, 0].max() <= V_PREF_PERTURBATION and delta[:, 0].max() > 0.95 * V_PREF_PERTURBATION
    )
    assert np.mean(delta[:, 0]) == pytest.approx(0.5 * V_PREF_PERTURBATION, rel=0.1)
    assert delta[:, 1].max() <= 0.5 * V_PREF_PERTURBATION + 1e-15
    assert np.all(delta[:, 2] == 0.0) and delta[:, 3].max() <= V_PREF_PERTURBATION
    angle = np.arctan2(*(out - pref)[::4][:, ::-1].T)
    assert np.histogram(angle, bins=4, range=(-np.pi, np.pi))[0].min() > 90  # any direction
    # deterministic for a seed, 2 n draws per call whatever the values
    again = perturb_preferred(pref, np.random.default_rng(1), vp=VP)
    np.testing.assert_array_equal(out, again)
    rng = np.random.default_rng(1)
    perturb_preferred(np.zeros((2000, 2)), rng, vp=VP)
    np.testing.assert_array_equal(rng.random(3), np.random.default_rng(1).random(4003)[4000:])
    np.testing.assert_array_equal(perturb_preferred(pref, rng, vp=VP, magnitude=0.0), pref)
    with pytest.raises(ValueError):
        perturb_preferred(pref, rng, vp=0.0)
