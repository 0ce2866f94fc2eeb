"""Keyframed motion: interpolation, looping, the transform and its velocity, peak goal speed,
minimum scale and the load-time refusals."""

from __future__ import annotations

import math

import numpy as np
import pytest

from planner import patterns as P
from planner.animation import (
    Animation,
    AnimationError,
    Key,
    check_goal_spacing,
    check_goal_speed,
    default_max_goal_speed,
    hull_points,
    make_animation,
)
from planner.goals import generate_goals

YELLOW = (255, 200, 0)


def three_keys(**kw) -> Animation:
    keys = (
        Key(0.0),
        Key(2.0, translate=(0.2, -0.1), rotate=1.0, scale=2.0),
        Key(6.0, translate=(0.2, 0.3), rotate=-1.0, scale=0.5),
    )
    return make_animation(keys, pivot=(0.1, 0.0), **kw)


def test_transform_at_and_between_keys():
    a = three_keys()
    assert a.duration == 6.0 and a.end == 6.0 and not a.loop
    for t, (tr, rot, sc) in {
        0.0: ((0.0, 0.0), 0.0, 1.0),
        2.0: ((0.2, -0.1), 1.0, 2.0),
        6.0: ((0.2, 0.3), -1.0, 0.5),
        0.5: ((0.05, -0.025), 0.25, 1.25),
        3.0: ((0.2, 0.0), 0.5, 1.625),
        5.0: ((0.2, 0.2), -0.5, 0.875),
    }.items():
        got = a.transform_at(t)
        assert got[0] == pytest.approx(tr, abs=1e-12), t
        assert got[1] == pytest.approx(rot, abs=1e-12) and got[2] == pytest.approx(sc), t


def test_holds_before_the_first_key_after_the_last_and_after_the_duration():
    a = make_animation(
        (Key(1.0, translate=(0.1, 0.0)), Key(3.0, translate=(0.3, 0.0))), pivot=(0, 0)
    )
    assert a.duration == 3.0
    assert a.transform_at(0.0)[0] == pytest.approx((0.1, 0.0))  # held at the first key
    assert a.transform_at(-5.0)[0] == pytest.approx((0.1, 0.0))
    assert a.transform_at(2.0)[0] == pytest.approx((0.2, 0.0))
    assert a.transform_at(99.0)[0] == pytest.approx((0.3, 0.0))  # held at the last key
    pts = np.array([[0.0, 0.0]])
    assert a.velocity(pts, 0.5) == pytest.approx(np.array([[0.0, 0.0]]))
    assert a.velocity(pts, 1.0) == pytest.approx(np.array([[0.1, 0.0]]))  # right-hand derivative
    assert a.velocity(pts, 3.0) == pytest.approx(np.array([[0.0, 0.0]]))
    # a duration shorter than the keys cuts the animation and holds where it got to
    cut = make_animation(a.keys, pivot=(0, 0), duration=2.5)
    assert cut.end == 2.5
    assert cut.transform_at(10.0)[0] == pytest.approx((0.25, 0.0))
    assert cut.velocity(pts, 2.5) == pytest.approx(np.array([[0.0, 0.0]]))
    assert cut.velocity(pts, 2.4) == pytest.approx(np.array([[0.1, 0.0]]))


def test_loop_wraps_at_the_last_key():
    keys = (Key(0.0), Key(1.0, translate=(0.1, 0.0)), Key(2.0, rotate=2 * math.pi))
    a = make_animation(keys, pivot=(0, 0), duration=5.6, loop=True)
    assert a.period == 2.0 and a.end == 5.6
    for t in (0.25, 0.5, 1.5):
        for cycle in (1, 2):
            want = a.transform_at(t)
            got = a.transform_at(t + 2.0 * cycle)
            assert got[0] == pytest.approx(want[0], abs=1e-12)
            assert got[1] == pytest.approx(want[1], abs=1e-12) and got[2] == want[2]
    assert a.transform_at(4.5)[0] == pytest.approx((0.05, 0.0))
    assert a.transform_at(7.0)[0] == pytest.approx((0.04, 0.0))  # held at 5.6 s
    # the goals are continuous across the wrap (rotate 2 pi == 0)
    pts = np.array([[0.3, 0.1], [-0.2, 0.4]])
    assert a.apply(pts, 2.0 - 1e-9) == pytest.approx(a.apply(pts, 2.0 + 1e-9), abs=1e-8)
    assert a.velocity(pts, 2.25) == pytest.approx(a.velocity(pts, 0.25))
    assert a.velocity(pts, 5.6) == pytest.approx(np.zeros((2, 2)))


def test_apply_the_documented_formula():
    a = make_animation(
        (Key(0.0, translate=(0.0, 1.0), rotate=math.pi / 2, scale=2.0),), pivot=(1.0, 0.0)
    )
    # q = p - pivot = (1, 0); R q = (0, 1); 2 R q = (0, 2); + pivot + translate = (1, 3)
    assert a.apply(np.array([[2.0, 0.0]]), 0.0) == pytest.approx(np.array([[1.0, 3.0]]))
    assert a.apply(np.array([[1.0, 0.0]]), 0.0) == pytest.approx(
        np.array([[1.0, 1.0]])
    )  # the pivot
    star = P.star((0.3, 0.1), 0.5, 0.22, 5, YELLOW)
    b = three_keys()
    for t in (0.0, 1.3, 4.0):
        moved = b.apply_geometry(star.geometry, t)
        want = b.apply(np.asarray(star.geometry.exterior.coords), t)
        assert np.asarray(moved.exterior.coords) == pytest.approx(want, abs=1e-12)
        assert moved.area == pytest.approx(star.area * b.transform_at(t)[2] ** 2)


def test_pivot_defaults_to_the_centroid():
    star = P.star((0.3, 0.1), 0.5, 0.22, 5, YELLOW)
    c = star.geometry.centroid
    a = make_animation((Key(0.0), Key(1.0, rotate=1.0)), centroid=(c.x, c.y))
    assert a.pivot == pytest.approx((0.3, 0.1))
    moved = a.apply_geometry(star.geometry, 1.0)
    assert (moved.centroid.x, moved.centroid.y) == pytest.approx((0.3, 0.1))


CASES = {
    "translate and scale": (Key(0.0), Key(4.0, translate=(0.3, -0.2), scale=1.6)),
    "translate and rotate": (Key(0.0), Key(4.0, translate=(0.2, 0.1), rotate=5.0)),
    "rotate and scale": (Key(0.0, scale=0.8), Key(4.0, rotate=-3.0, scale=1.7)),
    "all three": (Key(0.0), Key(4.0, translate=(0.4, 0.1), rotate=4.0, scale=1.5)),
    "three keys": three_keys().keys[:2] + (Key(6.0, translate=(0.5, 0.3), rotate=6.0),),
}


@pytest.mark.parametrize("name", list(CASES))
def test_velocity_is_the_derivative(name):
    a = make_animation(CASES[name], pivot=(0.1, -0.05))
    pts = np.random.default_rng(3).uniform(-0.6, 0.6, (40, 2))
    h = 1e-6
    for t in np.random.default_rng(4).uniform(0.01, a.end - 0.01, 12):
        fd = (a.apply(pts, t + h) - a.apply(pts, t - h)) / (2 * h)
        assert np.max(np.abs(a.velocity(pts, t) - fd)) < 1e-7, t


@pytest.mark.parametrize("name", list(CASES))
def test_peak_speed_against_dense_sampling(name):
    a = make_animation(CASES[name], pivot=(0.1, -0.05))
    pts = np.random.default_rng(5).uniform(-0.6, 0.6, (30, 2))
    ts = np.linspace(0.0, a.end, 4001)
    dense = np.array([np.hypot(*a.velocity(pts, t).T) for t in ts[:-1]])  # (t, n)
    # the last segment's speed at its end, as the right-hand derivative does not reach it
    last = a.velocity(pts, np.nextafter(a.end, 0.0))
    dense_max = max(float(dense.max()), float(np.hypot(*last.T).max()))
    peak = a.peak_speed(pts)
    assert peak.speed >= dense_max - 1e-9
    # samples 1 to 1.5 ms apart miss at most |dv/dt| * 0.75 ms of the peak (measured: 0 to
    # 1.5e-4 m/s)
    assert peak.speed - dense_max < 5e-4
    # and the reported time and point really reach it
    at = min(peak.time, np.nextafter(a.end, 0.0))
    got = float(np.hypot(*a.velocity(pts[peak.index : peak.index + 1], at)[0]))
    assert got == pytest.approx(peak.speed, rel=1e-6)


def test_peak_speed_interior_maximum_of_translate_and_rotate():
    # c = (0.05, 0) m/s, q = (0.2, 0) m, omega = 3 pi / 4 rad/s: R(theta) J q = 0.2 (-sin theta,
    # cos theta) lines up with c at theta = 3 pi / 2, i.e. t = 2 s, mid-segment, where the speed
    # is |c| + omega |q| = 0.05 + 0.15 pi; at both ends it is |(0.05, +-0.15 pi)| only
    a = make_animation((Key(0.0), Key(4.0, translate=(0.2, 0.0), rotate=3 * math.pi)), pivot=(0, 0))
    pts = np.array([[0.2, 0.0]])
    peak = a.peak_speed(pts)
    assert peak.speed == pytest.approx(0.05 + 0.15 * math.pi, abs=1e-12)
    assert peak.time == pytest.approx(2.0, abs=1e-12)
    ends = [float(np.hypot(*a.velocity(pts, t)[0])) for t in (0.0, np.nextafter(4.0, 0))]
    assert ends == pytest.approx([math.hypot(0.05, 0.15 * math.pi)] * 2)


def test_hull_bounds_every_goal_of_the_pattern():
    star = P.star((0.0, 0.0), 0.5, 0.22, 5, YELLOW)
    a = make_animation(CASES["all three"], pivot=(0.1, -0.05))
    goals = generate_goals([star], 40, seed=0).positions
    hull = hull_points(star.geometry)
    assert len(hull) == 6  # the 5 tips, closed
    assert a.max_speed(goals) <= a.max_speed(hull) + 1e-12
    assert a.max_speed(goals) > 0.8 * a.max_speed(hull)


def test_the_design_example_spinning_star_is_refused_at_half_vmax(epuck):
    # docs/architecture.md section 12's example: r_outer 0.5 m turned by pi in 24 s moves its
    # tips at 0.5 pi / 24 = 0.0654 m/s, just above 0.5 vmax = 0.065 m/s
    star = P.star((0.0, 0.0), 0.5, 0.22, 5, YELLOW)
    a = make_animation((Key(0.0), Key(24.0, rotate=3.14159)), pivot=(0.0, 0.0))
    limit = default_max_goal_speed(epuck.max_speed)
    assert limit == pytest.approx(0.065)
    peak = a.peak_speed(hull_points(star.geometry))
    assert peak.speed == pytest.approx(0.5 * 3.14159 / 24, rel=1e-9)
    with pytest.raises(AnimationError) as e:
        check_goal_speed(a, hull_points(star.geometry), limit, step="spinning star", pattern=0)
    assert str(e.value) == (
        "step 'spinning star' pattern[0]: goals move at up to 0.0654 m/s (animation time "
        "0.00 s), faster than max_goal_speed 0.065 m/s; give the keys more time"
    )
    slower = make_animation((Key(0.0), Key(30.0, rotate=3.14159)), pivot=(0.0, 0.0))
    ok = check_goal_speed(slower, hull_points(star.geometry), limit, step="s", pattern=0)
    assert ok.speed == pytest.approx(0.5 * 3.14159 / 30, rel=1e-9)


def test_min_scale_and_the_spacing_refusal():
    keys = (Key(0.0), Key(2.0, scale=0.8), Key(4.0, scale=1.3), Key(6.0, scale=0.4))
    a = make_animation(keys, pivot=(0, 0))
    assert a.min_scale() == (0.4, 6.0)
    assert a.max_scale() == (1.3, 4.0)
    cut = make_animation(keys, pivot=(0, 0), duration=5.0)  # stops at scale 0.85
    assert cut.min_scale() == pytest.approx((0.8, 2.0))
    cut = make_animation(keys, pivot=(0, 0), duration=1.0)  # stops at scale 0.9
    assert cut.min_scale() == pytest.approx((0.9, 1.0))
    assert check_goal_spacing(cut, 0.2, 0.11, step="beat", pattern=1) == pytest.approx(0.18)
    with pytest.raises(AnimationError) as e:
        check_goal_spacing(a, 0.2, 0.11, step="beat", pattern=1)
    assert str(e.value) == (
        "step 'beat' pattern[1]: scale 0.4 (animation time 6.00 s) brings goals 0.080 m "
        "apart, below the minimum goal spacing 0.110 m; use a scale of at least 0.55 or "
        "fewer robots"
    )


def test_sample_times_limit_the_rotation_between_samples():
    a = make_animation((Key(0.0), Key(1.0, translate=(0.1, 0)), Key(3.0, rotate=1.0)), pivot=(0, 0))
    ts = a.sample_times(math.radians(5))
    assert ts[0] == 0.0 and ts[-1] == 3.0 and 1.0 in ts
    rot = np.array([a.transform_at(t)[1] for t in ts])
    assert np.max(np.abs(np.diff(rot))) <= math.radians(5) + 1e-12
    assert len(ts) == 2 + math.ceil(1.0 / math.radians(5))


@pytest.mark.parametrize(
    ("build", "message"),
    [
        (lambda: Animation((Key(1.0), Key(0.5)), (0, 0), 1.0), r"key\[1\] t = 0.5 s comes before"),
        (lambda: Animation((Key(1.0), Key(1.0)), (0, 0), 1.0), r"key\[1\] repeats t = 1 s"),
        (
            lambda: make_animation((Key(0.0), Key(1.0)), pivot=(0, 0), loop=True),
            "loop needs a duration",
        ),
        (lambda: Key(1.0, scale=-0.5), "key scale must be > 0, got -0.5"),
        (lambda: Key(1.0, scale=0.0), "key scale must be > 0, got 0"),
        (lambda: Key(math.inf), "key t must be finite"),
        (lambda: Key(-1.0), "key t must be >= 0 s"),
        (lambda: Key(1.0, translate=(0.0, math.nan)), "translate must be two finite numbers"),
        (lambda: Key(1.0, rotate=math.nan), "key rotate must be finite"),
        (lambda: Key(1.0, translate=(1.0, 2.0, 3.0)), "translate must be two finite numbers"),
        (lambda: Animation((Key(0.0),), (0, math.inf), 1.0), "pivot must be two finite"),
        (lambda: Animation((Key(0.0),), (0, 0), -1.0), "duration must be >= 0 s"),
        (lambda: Animation((Key(0.0),), (0, 0), math.nan), "duration must be finite"),
        (lambda: Animation((), (0, 0), 1.0), "at least one key"),
        (lambda: Animation((Key(0.0),), (0, 0), 1.0, loop=True), "last key at t > 0"),
        (
            lambda: Animation((Key(0.0), Key(2.0, rotate=3.0)), (0, 0), 4.0, loop=True),
            r"loop: the last key \(t = 2 s\) must repeat the first key's",
        ),
        (lambda: make_animation((Key(0.0), Key(1.0))), "pivot missing"),
    ],
)
def test_refusals(build, message):
    with pytest.raises(AnimationError, match=message):
        build()


def test_loop_error_names_the_key_and_whole_turns_are_fine():
    with pytest.raises(AnimationError) as e:
        Animation((Key(0.0), Key(1.0), Key(2.0, translate=(0.1, 0))), (0, 0), 4.0, loop=True)
    assert e.value.key == 2
    a = Animation((Key(0.0, rotate=0.5), Key(2.0, rotate=0.5 - 4 * math.pi)), (0, 0), 4, True)
    assert a.transform_at(3.0)[1] == pytest.approx(0.5 - 2 * math.pi)
