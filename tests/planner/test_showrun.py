import numpy as np
import pytest

from planner import patterns as P
from planner.show import Show, Step
from planner.showrun import ShowRunner


def _show():
    d = P.disk((0, 0), 0.3, (255, 0, 0))
    return Show("t", 10, (Step("a", 1.0, (d,)), Step("b", 0.5, (d,))))


def test_progression_with_hold_and_hysteresis():
    r = ShowRunner(_show())
    assert r.state == "idle" and r.patterns() == ()
    r.start(0.0)
    assert (r.state, r.step, r.step_name) == ("moving", 0, "a")
    has = np.ones(3, bool)
    assert r.update(0.1, np.array([0.05, 0.0, 0.0]), has) is None
    assert r.update(0.2, np.array([0.009, 0.0, 0.0]), has) is None
    assert r.state == "holding" and r.first_converged == pytest.approx(0.2)
    # 0.015 m is inside the hysteresis band: still holding
    assert r.update(0.7, np.array([0.015, 0.0, 0.0]), has) is None
    assert r.state == "holding"
    # a perturbation beyond 0.02 m restarts the hold
    assert r.update(0.8, np.array([0.3, 0.0, 0.0]), has) is None
    assert r.state == "moving"
    assert r.update(0.9, np.zeros(3), has) is None
    assert r.update(1.85, np.zeros(3), has) is None
    change = r.update(1.9, np.zeros(3), has)
    assert change.step == 1 and change.reason == "converged" and r.step_name == "b"
    assert r.first_converged is None
    r.update(2.0, np.zeros(3), has)
    change = r.update(2.5, np.zeros(3), has)
    assert change.reason == "finished" and r.state == "finished" and r.patterns() == ()


def test_operator_commands():
    r = ShowRunner(_show())
    r.start(0.0)
    r.stop()
    assert r.state == "stopped" and r.patterns() == ()
    assert r.update(1.0, np.zeros(2), np.ones(2, bool)) is None
    r.goto(1, 2.0)
    assert (r.state, r.step) == ("moving", 1)
    with pytest.raises(ValueError, match="no step 5"):
        r.goto(5, 2.0)
    assert r.next(3.0).reason == "finished"
    r.load(_show(), 4.0)
    assert (r.state, r.step) == ("moving", 0)


def test_a_step_times_out_after_factor_times_bound_plus_pad():
    # bound = 0.5 m / 0.1 m/s = 5 s at the step's first tick with goals; timeout 2 x 5 + 1 s
    r = ShowRunner(_show(), max_speed=0.1, timeout_factor=2.0, timeout_pad=1.0)
    r.start(10.0)
    has = np.ones(2, bool)
    far = np.array([0.5, 0.2])
    assert r.update(10.0, far, has) is None
    assert r.bound == pytest.approx(5.0) and r.timeout == pytest.approx(11.0)
    assert r.update(21.0, far, has) is None  # not beyond the timeout yet
    change = r.update(21.1, far, has)
    assert (change.step, change.reason) == (1, "timeout") and r.timed_out == [0]
    # the next step's bound is its own, measured at its first tick: 0.3 m -> 3 s, timeout 7 s
    assert r.bound is None
    assert r.update(21.2, np.array([0.3, 0.1]), has) is None
    assert r.timeout == pytest.approx(7.0)
    change = r.update(28.3, np.array([0.3, 0.1]), has)
    # the last step timing out ends the show with that reason
    assert (change.step, change.reason) == (-1, "timeout") and r.state == "finished"
    assert r.timed_out == [0, 1]


def test_no_timeout_without_a_speed_or_while_stopped():
    r = ShowRunner(_show())
    r.start(0.0)
    assert r.update(1e6, np.ones(2), np.ones(2, bool)) is None and r.timeout is None
    r = ShowRunner(_show(), max_speed=0.1, timeout_factor=1.0, timeout_pad=0.0)
    r.start(0.0)
    r.update(0.0, np.ones(2), np.ones(2, bool))
    r.stop()
    assert r.update(100.0, np.ones(2), np.ones(2, bool)) is None and r.timed_out == []
    with pytest.raises(ValueError, match="max_speed"):
        ShowRunner(_show(), max_speed=0.0)


def test_a_step_waits_for_an_awaited_robot_neither_converging_nor_timing_out():
    # timeout 2 x 5 + 1 = 11 s; robot 2 lost (no goal), awaited from 12 s to 17 s
    r = ShowRunner(_show(), max_speed=0.1, timeout_factor=2.0, timeout_pad=1.0)
    r.start(10.0)
    has = np.array([True, True, False])
    none = np.zeros(3, bool)
    lost = np.array([False, False, True])
    far = np.array([0.5, 0.2, np.nan])
    assert r.update(10.0, far, has, none) is None and r.timeout == pytest.approx(11.0)
    # the others converged, but the step waits: no hold, no step change
    at = np.array([0.0, 0.0, np.nan])
    for k in range(51):
        assert r.update(12.0 + 0.1 * k, at, has, lost) is None
        assert r.state == "moving"
    assert r.waited == pytest.approx(5.0)
    assert r.timeout == pytest.approx(16.0)  # the clock stood still while it waited
    # found (no longer awaited) just past the old timeout: the step converges and holds
    back = np.array([True, True, True])
    assert r.update(21.5, np.zeros(3), back, none) is None
    assert r.state == "holding" and r.timed_out == []
    change = r.update(22.5, np.zeros(3), back, none)
    assert (change.step, change.reason) == (1, "converged") and r.waited == 0.0


def test_a_step_does_not_time_out_while_robots_clear_the_way():
    """Robots clearing the way for a moving obstacle (planner.clearing) stop the step's timeout
    clock (campaign episode 140: a person walking along a bar at 0.04 m/s held its robots aside
    for half a minute, and the step timed out); without them it runs, and times out."""
    r = ShowRunner(_show(), max_speed=0.1, timeout_factor=2.0, timeout_pad=1.0)
    r.start(10.0)
    has = np.ones(2, bool)
    far = np.array([0.5, 0.3])
    assert r.update(10.0, far, has) is None and r.timeout == pytest.approx(11.0)
    aside = np.array([False, True])
    for k in range(101):  # 10 s of one robot held aside, 0.3 m from its goal
        assert r.update(10.1 + 0.1 * k, np.array([0.0, 0.3]), has, clearing=aside) is None
    assert r.waited == pytest.approx(10.0) and r.timeout == pytest.approx(21.0)
    assert r.timed_out == []
    # the obstacle has passed (the tick after the last one held counts as waited): the clock
    # runs again, and the robot never arrives
    none = np.zeros(2, bool)
    assert r.update(20.2, np.array([0.0, 0.3]), has, clearing=none) is None
    assert r.waited == pytest.approx(10.1)
    assert r.update(31.0, np.array([0.0, 0.3]), has, clearing=none) is None
    change = r.update(31.2, np.array([0.0, 0.3]), has, clearing=none)
    assert (change.step, change.reason) == (1, "timeout") and r.timed_out == [0]


def test_an_awaited_robot_sends_a_holding_step_back_to_moving_until_the_search_ends():
    r = ShowRunner(_show(), max_speed=0.1, timeout_factor=2.0, timeout_pad=1.0)
    r.start(0.0)
    has = np.ones(2, bool)
    assert r.update(0.0, np.array([0.5, 0.0]), has) is None
    assert r.update(0.1, np.zeros(2), has) is None and r.state == "holding"
    # robot 1 lost from 0.2 s, its goal dropped, awaited (searched for) until 2.0 s
    lost, one = np.array([False, True]), np.array([True, False])
    d = np.array([0.0, np.nan])
    for k in range(2, 21):
        assert r.update(0.1 * k, d, one, lost) is None
        assert r.state == "moving" and r.converged_since is None
    # the search has ended, the robot never came back: the step goes on without it
    assert r.update(2.1, d, one, np.zeros(2, bool)) is None and r.state == "holding"
    assert r.waited == pytest.approx(1.9)
    change = r.update(3.1, d, one, np.zeros(2, bool))
    assert (change.step, change.reason) == (1, "converged") and r.timed_out == []
