"""The measurement listener on a real bus (zenoh on loopback): ticks assembled from truth,
goals and commands in tick order whatever the arrival order, a tick without goals measured
after the lag, timeouts from the planner's show state, tracked poses in the lab's mode."""

from __future__ import annotations

import time

import numpy as np
import pytest

from swarmstage.bus import keys, loopback_endpoint, open_session
from swarmstage.config import BusConfig
from swarmstage.messages import CommandsMsg, GoalsMsg, PosesMsg, ShowReply
from swarmstage.node import Node
from swarmstage.nodes.measure_node import MeasureNode

IDS = np.array([1, 2])


def poses(k: int, x: float, *, valid=(True, True)) -> PosesMsg:
    xy = np.array([[x, 0.0, 0.0], [0.5, 0.0, 0.0]])
    return PosesMsg(k, 0.1 * k, IDS, xy, np.zeros(2), np.array(valid), np.ones(2, bool))


def goals(k: int, step: int) -> GoalsMsg:
    g = np.array([[0.1, 0.0], [0.5, 0.0]])
    return GoalsMsg(
        k, 0.1 * k, step, g, np.zeros((2, 3), np.uint8), np.zeros(2, int), IDS, np.array([0, 1])
    )


def cmd(k: int, w: float = 0.0) -> CommandsMsg:
    return CommandsMsg(
        k, 0.1 * k, IDS, np.array([0.1, 0.0]), np.array([w, 0.0]), np.zeros((2, 3, 3, 3), np.uint8)
    )


@pytest.fixture
def bus():
    """A publisher node and a listener's node on two sessions of one loopback bus."""
    ep, k = loopback_endpoint(), keys("measuretest")
    with (
        open_session(BusConfig(), "listen", ep) as s1,
        open_session(BusConfig(), "connect", ep) as s2,
    ):
        with Node("planner", s1, k) as pub, Node("measure", s2, k) as sub:
            yield pub, sub, k


def _deliver(pub, sub, core, msgs, until) -> None:
    """Publish msgs, run the listener's loop until ``until()``."""
    for key, msg in msgs:
        pub.publish(key, msg)
    deadline = time.monotonic() + 10.0
    while not until():
        assert time.monotonic() < deadline
        sub.spin_once(0.02)
        core.measure_due()


def test_truth_ticks_in_order_lagging_ticks_and_timeouts(epuck, bus):
    pub, sub, k = bus
    core = MeasureNode(sub, epuck, IDS, steps=("a", "b"), truth=True, lag=3, patience=1.0)
    for key in (k.truth, k.goals, k.cmd, k.show_state):
        assert pub.wait_matched(key, 5.0)
    # tick 0: commands and goals before the truth; tick 1 complete; ticks 2..5 without goals
    # (the planner was down): tick 2 is measured once the truth of tick 5 is in
    msgs = [(k.cmd, cmd(0, 0.5)), (k.goals, goals(0, 0)), (k.truth, poses(0, 0.0))]
    msgs += [(k.truth, poses(1, 0.02)), (k.goals, goals(1, 0)), (k.cmd, cmd(1, -0.5))]
    msgs += [(k.truth, poses(j, 0.04)) for j in (2, 3, 4)]
    _deliver(pub, sub, core, msgs, lambda: core.done_below == 2)
    assert core.measured == 2 and core.step == 0
    time.sleep(1.1)  # tick 2 is overdue by wall time, not yet by truth (needs tick 5)
    core.measure_due()
    assert core.done_below == 2
    _deliver(pub, sub, core, [(k.truth, poses(5, 0.04))], lambda: core.done_below == 3)
    core.measure_due()
    assert core.done_below == 3  # ticks 3 and 4 wait for their goals (truth 6 and 7)
    # the show runner timed step 0 out and moved on to step 1 ("b"), which converges
    timeout = ShowReply(True, "moving", "t", 1, 2, "b", "timeout")
    _deliver(pub, sub, core, [(k.show_state, timeout)], lambda: core._timeouts == [0])
    msgs = [(k.goals, goals(j, 1)) for j in (3, 4, 5)] + [(k.cmd, cmd(j)) for j in (3, 4, 5)]
    _deliver(pub, sub, core, msgs, lambda: core.done_below == 6)
    msgs = [(k.truth, poses(6, 0.1)), (k.goals, goals(6, 1)), (k.cmd, cmd(6))]
    msgs += [(k.show_state, ShowReply(True, "finished", "t", -1, 2, "", "finished"))]
    _deliver(pub, sub, core, msgs, lambda: core.done_below == 7 and core.finished)
    core.finish()
    a, b = core.meter.transitions
    assert (a.name, a.stuck, a.time) == ("a", True, None)
    # step b from tick 3 (t = 0.3 s), converged at tick 6
    assert (b.name, b.stuck) == ("b", False) and b.time == pytest.approx(0.3)
    assert a.w_sign_changes_per_m > 0  # 0.5 -> -0.5 rad/s over the 4 cm driven
    tr = core.trace.arrays()
    np.testing.assert_allclose(tr["t"], 0.1 * np.arange(7))  # every tick, in order
    assert tr["step"].tolist() == [0, 0, 0, 1, 1, 1, 1]
    assert np.isnan(tr["goal"][2]).all() and tr["cmd"][2].tolist() == [[0, 0], [0, 0]]
    np.testing.assert_allclose(tr["cmd"][1, 0], [0.1, -0.5], atol=1e-7)  # f32 on the wire
    result = core.result(wall_time=1.0, extra={"loop": "test"})
    assert result.completed is False  # step "a" timed out
    assert result.summary()["transitions"][0]["stuck"]


def test_tracked_poses_each_goals_message_is_a_tick(epuck, bus):
    pub, sub, k = bus
    core = MeasureNode(sub, epuck, IDS, steps=("a",), truth=False)
    for key in (k.poses, k.goals, k.cmd):
        assert pub.wait_matched(key, 5.0)

    # each input delivered before the next is sent (zenoh keeps the order of a key, not across
    # keys; on the lab PC poses stream in continuously)
    def tick(k_poses, k_tick, x, *, valid=(True, True), commands=True):
        _deliver(pub, sub, core, [(k.poses, poses(k_poses, x, valid=valid))],
                 lambda: core._latest is not None and core._latest.frame == k_poses)  # fmt: skip
        if commands:
            _deliver(pub, sub, core, [(k.cmd, cmd(k_tick))], lambda: k_tick in core._cmds)
        done = core.measured + 1
        _deliver(pub, sub, core, [(k.goals, goals(k_tick, 0))], lambda: core.measured == done)

    tick(0, 0, 0.0)
    tick(3, 1, 0.1, valid=(False, True))  # robot 1 lost by the tracker: no position for it
    tick(6, 2, 0.1, commands=False)  # its commands never came
    core.finish()
    tr = core.trace.arrays()
    assert tr["alive"].tolist() == [[True, True], [False, True], [True, True]]
    assert np.isnan(tr["pose"][1, 0]).all() and tr["cmd"][2].tolist() == [[0, 0], [0, 0]]
    (t,) = core.meter.transitions
    assert t.time == pytest.approx(0.2)  # converged at the third tick (stamp 0.2 s)
    result = core.result(wall_time=1.0, extra={})
    assert result.sim_time == pytest.approx(0.3)  # three ticks of 0.1 s
    assert result.min_separation == pytest.approx(0.4 - 2 * epuck.radius)


def test_a_timeout_heard_after_the_next_step_began(epuck, bus):
    """The show state comes on a key of its own: a timeout may arrive after the next step's
    first goals; the step that timed out is marked stuck all the same."""
    _, sub, _ = bus
    core = MeasureNode(sub, epuck, IDS, steps=("a", "b"), truth=True)
    for tick, step in ((0, 0), (1, 0), (2, 1)):  # handlers called directly: a fixed order
        core.on_truth(poses(tick, 0.0))
        core.on_commands(cmd(tick))
        core.on_goals(goals(tick, step))
    assert core.meter.step == 1 and core.done_below == 3
    core.on_state(ShowReply(True, "moving", "t", 1, 2, "b", "timeout"))
    core.finish()
    a, b = core.meter.transitions
    assert a.stuck and a.time is None and not b.stuck
