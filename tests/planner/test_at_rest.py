"""Robots at rest on their goals (docs/control.md, "At rest"): the goal hold (v_pref = 0 with
hysteresis, NH-ORCA still running) and the settling turn law (the turn slowed down until the
tracking error is the bound eps_i). Closed loops here integrate the exact unicycle over each
0.1 s tick and feed the planner core poses with tracker-like noise."""

from __future__ import annotations

import numpy as np
import pytest

from planner.control import (
    HOLD_ENTER_DISTANCE,
    HOLD_EXIT_DISTANCE,
    HOLD_RELEASE_TICKS,
    SETTLE_DIRECTION_HYSTERESIS,
    SETTLE_DISTANCE,
    GoalHold,
    preferred_velocity,
    settle_controls,
)
from planner.nhorca import nh_orca
from planner.tracking import angular_limit, tracking_error, wrap_angle

POS_NOISE = 0.002  # m, 1-sigma: the tracker's position noise on realistic frames (<= 3 mm RMS)
HEADING_NOISE = np.radians(2.0)  # rad, 1-sigma (<= 3 deg RMS)


def _laws(robot):
    return dict(
        orientation_time=robot.orientation_time,
        angular_limit=angular_limit(robot),
        speed_limit=robot.linear_speed_limit,
        wheel_base=robot.wheel_base,
    )


def _drive(pose: np.ndarray, v: np.ndarray, w: np.ndarray, dt: float, sub: int = 10) -> None:
    """Exact-enough unicycle integration over dt (sub-steps), in place."""
    h = dt / sub
    for _ in range(sub):
        pose[:, 0] += v * np.cos(pose[:, 2] + 0.5 * w * h) * h
        pose[:, 1] += v * np.sin(pose[:, 2] + 0.5 * w * h) * h
        pose[:, 2] = wrap_angle(pose[:, 2] + w * h)


def _loop(epuck, start, goals, ticks, *, hold=True, moving=None, seed=0):
    """The planner core's tick on noisy poses: eq. 5, the hold, NH-ORCA with settling.
    moving: callable tick -> (positions, velocities, radii) of non-reacting discs, or None.
    Returns per tick (true poses, v, w, holonomic, holding)."""
    rng = np.random.default_rng(seed)
    pose = np.array(start, np.float64)
    n = pose.shape[0]
    gate = GoalHold()
    vel = np.zeros((n, 2))
    back = np.zeros(n, bool)
    out = {k: [] for k in ("pose", "v", "w", "vcf", "hold", "dist")}
    for k in range(ticks):
        seen = pose.copy()
        seen[:, :2] += rng.normal(0.0, POS_NOISE, (n, 2))
        seen[:, 2] += rng.normal(0.0, HEADING_NOISE, n)
        d = np.linalg.norm(goals - seen[:, :2], axis=1)
        pref = preferred_velocity(
            seen[:, :2], goals, vp=epuck.preferred_speed, ka=epuck.slowdown_distance
        )
        held = gate.update(d, np.arange(n)) if hold else np.zeros(n, bool)
        pref[held] = 0.0
        res = nh_orca(
            seen,
            vel,
            pref,
            epuck,
            dt=epuck.control_period,
            moving=None if moving is None else moving(k),
            settle=(d < SETTLE_DISTANCE) if hold else None,
            backward=back,
        )
        vel, back = res.holonomic, res.backward
        for key, val in (
            ("pose", pose.copy()),
            ("v", res.v),
            ("w", res.w),
            ("vcf", res.holonomic),
            ("hold", held),
            ("dist", np.linalg.norm(goals - pose[:, :2], axis=1)),
        ):
            out[key].append(val)
        _drive(pose, res.v, res.w, epuck.control_period)
    return {k: np.asarray(v) for k, v in out.items()}


def _reversals(w: np.ndarray, threshold: float = 0.05) -> np.ndarray:
    """Sign changes of w (ticks, n) per robot, |w| below threshold ignored."""
    out = []
    for x in w.T:
        x = x[np.abs(x) > threshold]
        out.append(int(np.count_nonzero(np.sign(x[1:]) != np.sign(x[:-1]))))
    return np.asarray(out)


# ----------------------------------------------------------------------------- GoalHold


def test_goal_hold_hysteresis_and_release():
    gate = GoalHold()
    g = np.zeros(3, np.int64)
    d = np.array([0.5 * HOLD_ENTER_DISTANCE, 1.5 * HOLD_ENTER_DISTANCE, np.nan])
    np.testing.assert_array_equal(gate.update(d, g), [True, False, False])
    # between the radii: the held one stays, the other does not start
    mid = 0.5 * (HOLD_ENTER_DISTANCE + HOLD_EXIT_DISTANCE)
    np.testing.assert_array_equal(gate.update(np.array([mid, mid, mid]), g), [True, False, False])
    # beyond the exit radius: released after HOLD_RELEASE_TICKS in a row (one noisy pose is
    # not a push); a changed goal or no goal releases at once
    out = gate.update(np.array([1.01 * HOLD_EXIT_DISTANCE, 0.001, 0.001]), np.array([0, 0, -1]))
    np.testing.assert_array_equal(out, [True, True, False])
    gate.update(np.array([0.0, 0.0, 0.0]), g)  # back: the count restarts
    for _ in range(HOLD_RELEASE_TICKS - 1):
        out = gate.update(np.array([1.01 * HOLD_EXIT_DISTANCE, 0.001, 0.001]), g)
        np.testing.assert_array_equal(out, [True, True, True])
    out = gate.update(np.array([1.01 * HOLD_EXIT_DISTANCE, 0.001, 0.001]), g)
    np.testing.assert_array_equal(out, [False, True, True])
    np.testing.assert_array_equal(
        gate.update(np.array([0.0, mid, 0.0]), np.array([0, 1, 0])), [True, False, True]
    )
    gate.reset()
    np.testing.assert_array_equal(gate.update(np.full(3, mid), g), [False, False, False])
    with pytest.raises(ValueError, match="enter"):
        GoalHold(enter=0.01, exit=0.005)


# ----------------------------------------------------------------------------- turn law


def test_settling_law_keeps_the_tracking_error_within_eps(epuck):
    """Whatever the v_cf, heading error, eps and last direction, the settled controls track
    within eps_i (the bound NH-ORCA's collision-freedom assumes; backwards measured from the
    tail) and are wheel-feasible."""
    from planner.tracking import controls

    rng = np.random.default_rng(3)
    m = 20000
    speed = rng.uniform(0.0, 0.04, m) * rng.choice([1.0, 0.1, 0.01], m)
    theta = rng.uniform(-np.pi, np.pi, m)
    eps = rng.uniform(0.0005, epuck.max_tracking_error, m)
    vh = speed[:, None] * np.column_stack([np.cos(theta), np.sin(theta)])
    heading = np.zeros(m)
    v0, w0 = controls(vh, heading, epuck)
    nominal = tracking_error(speed, theta, v0, w0, epuck.orientation_time)
    ok = nominal <= eps  # inside P_AHV(eps): what NH-ORCA hands over
    last = rng.random(m) < 0.5
    v, w, back = settle_controls(
        vh, heading, eps, v0, w0, np.ones(m, bool), backward=last, **_laws(epuck)
    )
    rel = np.where(back, wrap_angle(theta - np.pi), theta)
    err = tracking_error(speed, rel, np.abs(v), w, epuck.orientation_time)
    assert np.all(err[ok] <= eps[ok] * (1 + 1e-9) + 1e-12)
    assert np.all(np.abs(w) <= angular_limit(epuck) + 1e-12)
    assert np.all((v >= 0) | back) and np.all((v <= 0) | ~back)
    half = 0.5 * epuck.wheel_base
    assert np.all(np.abs(v) + np.abs(w) * half <= epuck.max_wheel_speed + 1e-12)
    # backwards only where the tail faces v_cf (better by the hysteresis, or kept within it)
    assert np.all(np.abs(rel[back]) <= np.radians(105.0) + 1e-9)
    fresh = back & ~last
    assert np.all(np.abs(rel[fresh]) < np.radians(75.0))
    assert back.mean() > 0.3  # it is used: about half of the directions are behind
    # robots not selected keep their controls
    v2, w2, b2 = settle_controls(vh, heading, eps, v0, w0, np.zeros(m, bool), **_laws(epuck))
    np.testing.assert_array_equal(v2, v0)
    np.testing.assert_array_equal(w2, w0)
    assert not b2.any()


def _settle_arrays(vh, heading, eps, v, w, settle, *, backward, budget, reverse, **laws):
    """The settling law written over arrays with planner.tracking's functions (the planner's
    version before its numba kernel): the oracle the kernel is held to."""
    t_o, w_lim = laws["orientation_time"], laws["angular_limit"]
    n = vh.shape[0]
    v_out, w_out, back_out = v.copy(), w.copy(), np.zeros(n, bool)
    sel = np.flatnonzero(settle)
    speed = np.hypot(vh[sel, 0], vh[sel, 1])
    moving = speed > 1e-12
    ahead = np.where(moving, wrap_angle(np.arctan2(vh[sel, 1], vh[sel, 0]) - heading[sel]), 0.0)
    behind = wrap_angle(ahead - np.pi)
    margin = SETTLE_DIRECTION_HYSTERESIS
    back = np.where(
        backward[sel],
        np.abs(behind) <= np.abs(ahead) + margin,
        np.abs(behind) + margin < np.abs(ahead),
    )
    back &= moving & reverse[sel]
    theta = np.where(back, behind, ahead)
    w0 = np.sign(theta) * np.minimum(np.abs(theta) / t_o, w_lim)
    e0 = speed * np.maximum(t_o, np.abs(theta) / w_lim) * np.abs(np.sin(0.5 * theta))
    bound = eps[sel]
    spend = np.minimum(budget[sel], bound)
    k = np.minimum(np.where(spend > 0.0, e0 / np.where(spend > 0.0, spend, 1.0), 1.0), 1.0)
    w_new = k * w0
    h = 0.5 * np.abs(theta)
    ratio = np.where(h < 1e-6, 1.0, h / np.tan(np.where(h < 1e-6, 1.0, h)))
    v_cap = np.maximum(laws["speed_limit"] - np.abs(w_new) * 0.5 * laws["wheel_base"], 0.0)
    v_new = np.minimum(speed * np.maximum(ratio, 0.0), v_cap)
    err = tracking_error(speed, theta, v_new, w_new, t_o)
    ok = (bound > 0.0) & (err <= bound * (1.0 + 1e-9))
    v_out[sel[ok]] = np.where(back[ok], -v_new[ok], v_new[ok])
    w_out[sel[ok]] = w_new[ok]
    back_out[sel[ok]] = back[ok]
    return v_out, w_out, back_out


def test_settling_kernel_equals_the_array_law(epuck):
    """The numba kernel gives the array law's controls on 50,000 random robots (speeds from
    0 to 4 cm/s over three decades, every heading error, exact zeros, eps 0 to eps_max, half
    of them may reverse): the same directions and the same v, w to round-off."""
    from planner.tracking import controls

    rng = np.random.default_rng(11)
    m = 50000
    speed = rng.uniform(0.0, 0.04, m) * rng.choice([1.0, 0.1, 0.01, 0.0], m)
    ang = rng.uniform(-np.pi, np.pi, m)
    vh = speed[:, None] * np.column_stack([np.cos(ang), np.sin(ang)])
    heading = np.where(rng.random(m) < 0.05, ang, rng.uniform(-4.0, 4.0, m))  # 5 %: aligned
    eps = rng.uniform(0.0, epuck.max_tracking_error, m) * (rng.random(m) > 0.02)
    v0, w0 = controls(vh, heading, epuck)
    settle = rng.random(m) < 0.9
    args = dict(
        backward=rng.random(m) < 0.5,
        budget=np.minimum(eps, rng.choice([0.002, 0.01], m)),
        reverse=rng.random(m) < 0.5,
        **_laws(epuck),
    )
    v, w, back = settle_controls(vh, heading, eps, v0, w0, settle, **args)
    v_ref, w_ref, back_ref = _settle_arrays(vh, heading, eps, v0, w0, settle, **args)
    np.testing.assert_array_equal(back, back_ref)
    np.testing.assert_allclose(v, v_ref, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(w, w_ref, rtol=1e-12, atol=1e-15)
    changed = (v != v0) | (w != w0)
    assert 0.3 < changed.mean() < 0.9  # the law acts on most robots, not all (eps 0, unsettled)
    assert back.sum() > 0.1 * m


def test_settling_small_velocity_behind_backs_up_without_turning(epuck):
    """2 mm/s straight behind, eps 1 cm: nominal turn on the spot at 4.9 rad/s; settled the
    robot backs up at 2 mm/s with no turn. 2 mm/s sideways-behind (120 deg): backwards, turning
    at 60 deg |sin 30 deg| 0.2 = 0.105 rad/s, not 4.9."""
    from planner.tracking import controls

    vh = 0.002 * np.array([[-1.0, 0.0], [np.cos(2.1), np.sin(2.1)]])
    v0, w0 = controls(vh, np.zeros(2), epuck)
    assert np.abs(w0).min() > 4.0
    v, w, back = settle_controls(
        vh, np.zeros(2), np.full(2, 0.01), v0, w0, np.ones(2, bool), **_laws(epuck)
    )
    assert back.all()
    assert v[0] == pytest.approx(-0.002) and w[0] == pytest.approx(0.0, abs=1e-12)
    rel = 2.1 - np.pi
    assert w[1] == pytest.approx(rel * abs(np.sin(rel / 2)) * 0.002 / 0.01, rel=1e-9)
    assert abs(w[1]) < 0.11


def test_settling_law_zero_eps_keeps_nominal(epuck):
    vh = np.array([[0.0, 0.0], [-0.003, 0.0]])
    v0, w0 = np.array([0.0, 0.0]), np.array([0.0, 4.9])
    v, w, back = settle_controls(
        vh, np.zeros(2), np.zeros(2), v0, w0, np.ones(2, bool), **_laws(epuck)
    )
    np.testing.assert_array_equal(w, [0.0, 4.9])  # eps = 0: P_AHV is {0}, nothing to spend
    assert not back.any()


# ----------------------------------------------------------------------------- closed loops


def _home(n: int) -> np.ndarray:
    """n goals on a 0.2 m grid (well apart: no neighbour constraint at rest)."""
    side = int(np.ceil(np.sqrt(n)))
    gx, gy = np.meshgrid(np.arange(side), np.arange(side))
    return (np.column_stack([gx.ravel(), gy.ravel()])[:n] * 0.2).astype(np.float64)


def test_robots_on_their_goals_do_not_spin_on_pose_noise(epuck):
    """Robots on their goals (1-3 mm off, any heading) under 2 mm / 2 deg pose noise for
    30 s: never faster than 0.5 rad/s, at most one reversal each, still within 1 cm. Without
    the hold the same loop spins (what the test guards against)."""
    n = 9
    goals = _home(n)
    rng = np.random.default_rng(1)
    start = np.column_stack(
        [goals + rng.uniform(-0.002, 0.002, (n, 2)), rng.uniform(-np.pi, np.pi, n)]
    )
    run = _loop(epuck, start, goals, 300)
    # from the second tick: on the first no robot holds yet, and one that sees itself 5 mm
    # off (2 mm + noise) rightly heads for its goal
    assert np.abs(run["w"][1:]).max() <= 0.5
    assert np.median(_reversals(run["w"])) <= 1
    assert run["dist"].max() < 0.01
    assert run["hold"][50:].mean() > 0.9  # they hold, the noise alone rarely releases them
    free = _loop(epuck, start, goals, 300, hold=False)
    assert np.mean(np.abs(free["w"]) > 0.5) > 0.1
    assert np.median(_reversals(free["w"])) > 10


def test_robots_arrive_and_settle(epuck):
    """From 0.3 m away: arrival within 1 cm as fast as the plain controller (+1 s); of the
    ticks within 1 cm at most 1 % turn faster than 0.5 rad/s (arrivals that miss the goal
    by a few mm), none once a robot holds."""
    n = 4
    goals = _home(n)
    rng = np.random.default_rng(2)
    ang = rng.uniform(-np.pi, np.pi, n)
    start = np.column_stack(
        [goals + 0.3 * np.column_stack([np.cos(ang), np.sin(ang)]), rng.uniform(-np.pi, np.pi, n)]
    )
    run = _loop(epuck, start, goals, 150)
    free = _loop(epuck, start, goals, 150, hold=False)

    def arrival(r):
        inside = np.all(r["dist"] < 0.01, axis=1)
        return int(np.argmax(inside)) if inside.any() else None

    assert arrival(run) is not None
    assert arrival(run) <= arrival(free) + 10
    rest = run["dist"] < 0.01
    assert np.mean(np.abs(run["w"][rest]) > 0.5) <= 0.01
    assert np.abs(run["w"][run["hold"]]).max() <= 0.5
    assert np.mean(np.abs(free["w"][free["dist"] < 0.01]) > 0.5) > 0.05  # the plain law spins


def test_held_robot_yields_to_a_reciprocal_neighbour(epuck):
    """Robot 0 sits on its goal; robot 1 crosses from 0.4 m on one side to its goal 0.4 m on
    the other, straight through. Robot 0 leaves its goal to make way (v_cf non-zero, moves
    > 1 cm), nobody touches, and robot 0 is home and holding again at the end."""
    goals = np.array([[0.0, 0.0], [0.4, 0.005]])
    start = np.array([[0.001, 0.0, 1.0], [-0.4, 0.0, 0.0]])
    run = _loop(epuck, start, goals, 250)
    gap = np.linalg.norm(run["pose"][:, 0, :2] - run["pose"][:, 1, :2], axis=1)
    assert gap.min() > epuck.diameter  # no contact
    assert np.linalg.norm(run["vcf"][:, 0], axis=1).max() > 0.01
    assert run["dist"][:, 0].max() > 0.01  # it moved out of the way
    assert run["dist"][-1, 0] < 0.01 and run["hold"][-1, 0]
    assert run["dist"][-1, 1] < 0.01


def test_held_robot_yields_to_a_disc_that_does_not_react(epuck):
    """A non-reacting disc of robot size drives straight through robot 0's goal at 0.1 m/s:
    robot 0 takes the whole avoidance, leaves its goal and comes back, no contact."""
    goals = np.array([[0.0, 0.0]])
    start = np.array([[0.0, 0.001, -2.0]])
    speed = 0.1

    def disc(k):
        x = -0.5 + speed * epuck.control_period * k
        return np.array([[x, 0.01]]), np.array([[speed, 0.0]]), np.array([epuck.radius])

    run = _loop(epuck, start, goals, 200, moving=disc)
    xs = -0.5 + speed * epuck.control_period * np.arange(200)
    gap = np.hypot(run["pose"][:, 0, 0] - xs, run["pose"][:, 0, 1] - 0.01)
    assert gap.min() > epuck.diameter
    assert run["dist"][:, 0].max() > 0.03
    assert run["dist"][-1, 0] < 0.01
