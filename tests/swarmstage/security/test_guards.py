"""What the nodes refuse (swarmstage/security/guards.py): clocks no honest simulator sends,
poses far from physics."""

from __future__ import annotations

import logging

import numpy as np

from swarmstage.messages import PosesMsg
from swarmstage.security.guards import ClockGuard, PoseGuard


def test_the_clock_guard_refuses_backwards_jumps_and_impossible_times(caplog):
    g = ClockGuard("test clock")
    assert all(g.check(k, k * 0.1, 0.1) for k in range(5))
    assert not g.check(4, 0.4, 0.1)  # the same tick again: ignored, not a lie
    assert g.refused.total == 0
    caplog.set_level(logging.WARNING, "swarmstage.bus.guards")
    for lie in ((10**9, 1e8, 0.1), (5, 1e300, 0.1), (5, -5.0, 0.1), (3, 0.3, 0.1), (5, 0.5, 0.2)):
        assert not g.check(*lie)
    assert not g.check(5, float("nan"), 0.1)
    assert g.refused.counts == {
        "a clock jumping ahead": 1,
        "a clock time no clock has": 2,  # 1e300 and -5 s
        "a clock going backwards": 1,
        "a clock with another period": 1,
        "a clock with a non-finite time or period": 1,
    }
    for _ in range(10):
        g.check(10**9, 1e8, 0.1)
    assert g.refused.counts["a clock jumping ahead"] == 11
    jumps = [r for r in caplog.records if "jumping ahead" in r.getMessage()]
    assert len(jumps) == 1  # logged once
    assert g.check(5, 0.5, 0.1) and g.check(10, 1.0, 0.1)  # up to 5 periods on: honest


def test_the_clock_guard_refuses_a_first_time_no_clock_has():
    assert not ClockGuard().check(3, 1e300, 0.1)
    assert not ClockGuard().check(3, -5.0, 0.1)
    assert ClockGuard().check(12, 1.2, 0.1)


def test_a_forged_first_tick_does_not_wedge_the_clock():
    """A forged tick far ahead that came before the simulator's first: the honest ticks, a
    consistent sequence, take over once nothing was accepted for `stale` s."""
    g = ClockGuard(confirm=5, stale=0.0)
    assert g.check(10**8, 1e7, 0.1)  # the forger was first
    honest = [g.check(k, k * 0.1, 0.1) for k in range(8)]
    assert honest == [False] * 4 + [True] * 4
    assert not g.check(10**8 + 1, 1e7 + 0.1, 0.1)  # and the forger is refused from then on


def _poses(frame, stamp, xy, valid=None):
    n = len(xy)
    xy = np.asarray(xy, float)
    v = np.ones(n, bool) if valid is None else np.asarray(valid)
    return PosesMsg(frame, stamp, np.arange(1, n + 1), np.column_stack([xy, np.zeros(n)]),
                    np.zeros(n), v, np.ones(n, bool))  # fmt: skip


def test_the_pose_guard_refuses_poses_far_from_physics():
    g = PoseGuard(0.13, "test poses")
    xy = np.array([[0.0, 0.0], [0.2, 0.0], [0.4, 0.0], [0.6, 0.0]])
    assert g.check(_poses(1, 0.1, xy)) is not None
    assert g.check(_poses(2, 0.2, xy + 0.005)) is not None  # 7 mm in 0.1 s: fine
    rng = np.random.default_rng(0)
    forged = rng.uniform(-0.7, 0.7, (4, 2))
    assert g.check(_poses(3, 0.3, forged)) is None
    assert g.refused.counts == {"poses far from physics": 1}
    assert g.check(_poses(3, 0.3, xy)) is not None  # the honest one of that frame
    assert g.check(_poses(3, 0.3, xy)) is None  # the frame again
    assert g.check(_poses(10**6, 0.4, xy)) is None  # a frame number leaping
    assert g.check(_poses(4, 1e300, xy)) is None  # a stamp leaping
    assert g.check(_poses(4, 0.4, xy + 0.01)) is not None  # the honest next one
    # one robot far (re-found elsewhere by the tracker): the message is used as it is
    moved = xy.copy()
    moved[0] = [-0.5, 0.5]
    assert g.check(_poses(5, 0.5, moved)) is not None


def test_robots_really_moved_are_accepted_once_three_messages_agree():
    g = PoseGuard(0.13)
    xy = np.array([[0.0, 0.0], [0.2, 0.0], [0.4, 0.0], [0.6, 0.0]])
    assert g.check(_poses(1, 0.1, xy)) is not None
    picked_up = xy + [0.0, 0.5]  # every robot carried 0.5 m (a perturbation)
    got = [g.check(_poses(2 + k, 0.2 + 0.1 * k, picked_up)) for k in range(4)]
    assert [m is None for m in got] == [True, True, False, False]
