"""The Meter: docs/architecture.md section 10's figures from poses, goals and commands, on
hand-made ticks whose answers are known."""

from __future__ import annotations

import math

import numpy as np
import pytest

from swarmstage.measure import NO_STEP, Meter, TraceRecorder, build_result

R = 0.045  # m, e-puck radius


def _meter(epuck, n=2):
    return Meter(epuck, np.full(n, R))


def _straight_run(epuck, meter, *, speed=0.1, ticks=11, step=0, w=None):
    """Robot 0 drives from x = 0 to x = speed * 0.1 * (ticks - 1) towards a goal at 0.1 m;
    robot 1 stands on its goal at (0.5, 0)."""
    goal = np.array([[0.1, 0.0], [0.5, 0.0]])
    for k in range(ticks):
        x = min(0.1, speed * 0.1 * k)
        pos = np.array([[x, 0.0], [0.5, 0.0]])
        wk = np.zeros(2) if w is None else np.array([w[k], 0.0])
        meter.tick(0.1 * k, pos, goal, step, "line", np.array([speed, 0.0]), wk)


def test_transition_time_bound_and_path(epuck):
    m = _meter(epuck)
    _straight_run(epuck, m)
    m.close()
    (tr,) = m.transitions
    # converged at the tick where robot 0 reached x = 0.1 (within 1 cm: x >= 0.09 at t = 0.9)
    assert tr.time == pytest.approx(0.9)
    assert tr.bound == pytest.approx(0.1 / epuck.max_speed)
    assert tr.robots == 2 and not tr.stuck and tr.reassignments == 0
    assert tr.path_ratio_mean == pytest.approx(1.0)  # robot 0 only (robot 1 did not move)
    # min separation: 0.5 - 0.09 - 0.09 at the closest tick
    assert tr.min_separation == pytest.approx(0.5 - 0.09 - 2 * R)
    assert m.contacts == 0 and m.wheel_limit_breaches == 0
    assert m.converged_at[0] == pytest.approx(0.9)


def test_contacts_are_counted_once_per_touch_and_unseen_robots_are_skipped(epuck):
    m = _meter(epuck, 3)
    goal = np.full((3, 2), np.nan)
    apart = np.array([[0.0, 0.0], [0.2, 0.0], [np.nan, np.nan]])
    touch = np.array([[0.0, 0.0], [0.08, 0.0], [0.01, 0.0]])  # robot 2 unseen in the next
    touch[2] = np.nan
    for pos in (apart, touch, touch, apart, touch):
        m.tick(0.0, pos, goal, NO_STEP, "", np.zeros(3), np.zeros(3))
    assert m.contacts == 2  # two touches, each lasting one or two ticks
    assert m.min_separation == pytest.approx(0.08 - 2 * R)
    assert m.transitions == []  # no step: safety figures only


def test_w_sign_changes_and_wheel_limit(epuck):
    m = _meter(epuck)
    w = [0.5, -0.5, 0.05, -0.05, 0.5, 0.5, -0.5, 0.0, 0.0, 0.0, 0.0]
    _straight_run(epuck, m, w=w)
    # a command beyond the wheels' limit (v = 0.2 m/s > 0.1288 m/s)
    m.tick(1.1, np.array([[0.1, 0.0], [0.5, 0.0]]), np.full((2, 2), np.nan), NO_STEP, "",
           np.array([0.2, 0.0]), np.zeros(2))  # fmt: skip
    m.close()
    (tr,) = m.transitions
    # 0.5 -> -0.5, -0.5 -> 0.5 (small ones ignored), 0.5 -> -0.5: three, over the 0.09 m
    # driven until the step converged (x = 0.09, within 1 cm of the goal)
    assert tr.w_sign_changes_per_m == pytest.approx(3 / 0.09)
    assert m.wheel_limit_breaches == 2  # both wheels of robot 0


def test_stuck_only_before_convergence_and_recoveries(epuck):
    m = _meter(epuck)
    goal = np.array([[1.0, 0.0], [0.5, 0.0]])
    far = np.array([[0.0, 0.0], [0.5, 0.0]])
    m.tick(0.0, far, goal, 0, "a", np.zeros(2), np.zeros(2))
    m.stuck()  # never converged: stuck
    m.tick(1.0, far, far, 1, "b", np.zeros(2), np.zeros(2))  # on its goals: converged
    m.stuck()  # converged already: not stuck
    assert m.stuck_after(0) and not m.stuck_after(7)  # told late: a is stuck already
    m.tick(1.1, far, far, 2, "c", np.zeros(2), np.zeros(2))  # b closes, converged
    assert m.stuck_after(1) and not m.transitions[-1].stuck  # converged: never stuck
    rec = m.event("perturb", 0.5, [1])  # resolved from the history: converged at t = 1
    m.close()
    assert [(t.name, t.stuck, t.time) for t in m.transitions] == [
        ("a", True, None),
        ("b", False, 0.0),
        ("c", False, 0.0),
    ]
    assert rec.recovered_after == pytest.approx(0.5)
    late = m.event("fail", 2.0, [2])
    assert late.recovered_after is None


def test_reassignments_and_result(epuck):
    m = _meter(epuck)
    pos = np.array([[0.0, 0.0], [0.5, 0.0]])
    g1 = np.array([[0.3, 0.0], [0.0, 0.3]])
    m.tick(0.0, pos, g1, 0, "a", np.zeros(2), np.zeros(2))
    m.tick(0.1, pos, g1[::-1], 0, "a", np.zeros(2), np.zeros(2))  # both swapped goals
    m.close()
    assert m.transitions[0].reassignments == 2
    trace = TraceRecorder(np.array([1, 2]), np.full(2, R))
    result = build_result(m, trace, sim_time=0.2, wall_time=0.1, finished=True, extra={})
    s = result.summary()
    assert s["completed"] and s["contacts"] == 0 and s["robots"] == 2
    assert s["transitions"][0]["ratio"] is None  # never converged
    assert math.isclose(s["min_separation"], 0.5 - 2 * R)
    assert s["speedup"] == pytest.approx(2.0)


def test_a_live_robot_without_a_goal_keeps_the_step_open_and_is_out_of_the_pattern(epuck):
    # robot 1 (id 8) reaches its goal; robot 2 (id 9) is alive but has no goal (lost by the
    # tracker, its goal dropped): the step never converges and ends with id 9 out of it; a
    # failed robot (not alive) without a goal does not count
    m = Meter(epuck, np.full(3, R), np.array([7, 8, 9]))
    goal = np.array([[0.1, 0.0], [0.5, 0.0], [np.nan, np.nan]])
    pos = np.array([[0.1, 0.0], [0.5, 0.0], [-0.5, 0.0]])
    for k in range(5):
        m.tick(0.1 * k, pos, goal, 0, "a", np.zeros(3), np.zeros(3))
    # next step: the robot without a goal has failed (not alive): converged at once
    alive = np.array([True, True, False])
    m.tick(0.5, pos, goal, 1, "b", np.zeros(3), np.zeros(3), alive=alive)
    m.close()
    a, b = m.transitions
    assert a.time is None and a.out_of_pattern == [9] and not a.stuck
    assert b.time == pytest.approx(0.0) and b.out_of_pattern == []
    assert m.converged_at == [pytest.approx(0.5)]
    trace = TraceRecorder(np.array([7, 8, 9]), np.full(3, R))
    result = build_result(m, trace, sim_time=0.6, wall_time=0.1, finished=True, extra={})
    s = result.summary()
    assert not result.completed and not s["completed"]  # finished, nothing stuck, one stranded
    assert s["out_of_pattern_steps"] == 1
    assert [t["out_of_pattern"] for t in s["transitions"]] == [[9], []]


def test_a_robot_back_on_a_goal_at_the_step_end_is_in_the_pattern(epuck):
    # id 2 has no goal for a while (its goal dropped), then gets one back and converges:
    # the step converges then, and nothing is out of the pattern at its end
    m = Meter(epuck, np.full(2, R), np.array([1, 2]))
    pos = np.array([[0.0, 0.0], [0.5, 0.0]])
    none = np.array([[0.0, 0.0], [np.nan, np.nan]])
    for k in range(3):
        m.tick(0.1 * k, pos, none, 0, "a", np.zeros(2), np.zeros(2))
    m.tick(0.3, pos, pos, 0, "a", np.zeros(2), np.zeros(2))
    m.close()
    (a,) = m.transitions
    assert a.time == pytest.approx(0.3) and a.out_of_pattern == []
