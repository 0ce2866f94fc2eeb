"""The at-rest figures (swarmstage.measure.AtRest): in the meter's transitions and summary, and
per tick on the rerun timeline from what the monitor node hears on the bus."""

from __future__ import annotations

import numpy as np
import pytest

from swarmstage.measure import AtRest, Meter

NEAR = 0.005  # m: within AT_REST_DISTANCE (0.01 m)


def test_at_rest_counts_spins_and_reversals():
    rest = AtRest(3)
    # robot 0 at rest, spinning on 1 of 4 ticks; robot 1 driving (d = 0.2 m): + . + - + is two
    # reversals (0.01 rad/s is no turn); robot 2 has no goal
    d = np.array([NEAR, 0.2, np.nan])
    for w0, w1 in ((0.6, 0.3), (0.1, 0.01), (-0.2, 0.3), (0.0, -0.3), (np.nan, 0.3)):
        if np.isnan(w0):
            rest.tick(np.array([0.5, 0.2, np.nan]), np.array([0.0, w1, 0.0]))
        else:
            rest.tick(d, np.array([w0, w1, 4.0]))
    assert rest.at_rest_ticks == 4 and rest.spinning_ticks == 1
    assert rest.spin_fraction == pytest.approx(0.25)
    np.testing.assert_array_equal(rest.step_reversals(), [1, 2])  # robot 0: + then -
    assert rest.reversals_median == pytest.approx(1.5)
    assert rest.tick_at_rest == 0 and rest.tick_spin_fraction == 0.0
    rest.start()
    assert rest.at_rest_ticks == 0 and rest.reversals_median == 0.0


def test_meter_reports_at_rest_per_step_and_for_the_run(epuck):
    meter = Meter(epuck, np.full(2, epuck.radius))
    pos = np.array([[0.0, 0.0], [0.5, 0.0]])
    goal = pos + [[NEAR, 0.0], [NEAR, 0.0]]
    t = 0.0
    for step, ws in ((0, [(0.6, 0.0), (0.0, 0.0), (-0.6, 0.0), (0.0, 0.0)]), (1, [(0.0, 0.0)] * 4)):
        for w in ws:
            meter.tick(t, pos, goal, step, f"s{step}", np.zeros(2), np.array(w))
            t += 0.1
    meter.close()
    a, b = meter.transitions
    assert (a.at_rest_ticks, a.spinning_ticks) == (8, 2)
    assert a.spin_fraction == pytest.approx(0.25)
    assert a.reversals_median == pytest.approx(0.5) and a.reversals_max == 1
    assert b.spin_fraction == 0.0 and b.reversals_median == 0.0
    run = meter.at_rest()
    assert run["spin_fraction"] == pytest.approx(2 / 16)
    assert run["reversals_median"] == 0.0 and run["reversals_max"] == 1
    assert (run["at_rest_ticks"], run["spinning_ticks"]) == (16, 2)


def test_summary_carries_at_rest(epuck):
    from swarmstage.measure import TraceRecorder, build_result

    meter = Meter(epuck, np.full(1, epuck.radius))
    trace = TraceRecorder(np.array([1]), np.full(1, epuck.radius))
    meter.tick(0.0, np.zeros((1, 2)), np.full((1, 2), 0.001), 0, "a", np.zeros(1), np.ones(1))
    meter.close()
    summary = build_result(
        meter, trace, sim_time=0.1, wall_time=0.1, finished=True, extra={}
    ).summary()
    assert summary["at_rest"]["spin_fraction"] == 1.0
    assert summary["transitions"][0]["at_rest"] == {"spin_fraction": 1.0, "reversals_median": 0.0}


def test_monitor_node_logs_at_rest_scalars(tmp_path):
    """Goals, tracked poses and commands on the bus: the monitor logs, per commands message, the
    share of arrived robots spinning and the running median of reversals."""
    from swarmstage.bus import keys, loopback_endpoint, open_session
    from swarmstage.config import BusConfig
    from swarmstage.messages import CommandsMsg, GoalsMsg, PosesMsg
    from swarmstage.monitor import Monitor, MonitorNode, open_recording
    from swarmstage.node import Node
    from tests.swarmstage.test_monitor import read_rrd

    k = keys("arena0")
    ep = loopback_endpoint()
    path = tmp_path / "rest.rrd"
    rec, _ = open_recording(record=path)
    n = 2
    leds = np.zeros((n, 3, 3, 3), np.uint8)
    goals = GoalsMsg(3, 0.3, 0, [[0.0, 0.0], [0.5, 0.0]], [[9, 9, 9]] * 2, [0, 0], [1, 2], [0, 1])
    pose = np.array([[NEAR, 0.0, 0.0], [0.3, 0.0, 0.0]])  # robot 1 at rest, robot 2 driving
    ok = np.ones(n, bool)
    with (
        open_session(BusConfig(), "listen", ep) as a,
        open_session(BusConfig(), "connect", ep) as b,
        Node("monitor", a, k) as mnode,
        Node("sim", b, k) as pub,
    ):
        mon = MonitorNode(mnode, Monitor(rec))
        for key in (k.poses, k.cmd, k.goals):
            assert pub.wait_matched(key)

        def settle(key, count):
            assert mnode.spin_until(lambda: mnode.counter(key).handled >= count, 5.0)

        pub.publish(k.goals, goals)
        settle(k.goals, 1)
        pub.publish(k.poses, PosesMsg(3, 0.3, [1, 2], pose, np.zeros(n), ok, ok))
        settle(k.poses, 1)
        for i, w in enumerate(([0.7, 0.2], [0.0, -0.2], [0.1, 0.2])):
            pub.publish(k.cmd, CommandsMsg(3 + i, 0.3, [1, 2], np.zeros(n), np.array(w), leds))
            settle(k.cmd, i + 1)
        mon.monitor.close()
    data = read_rrd(path)
    spin = [r["Scalars:scalars"][0] for r in data["/at_rest/spin_fraction"]]
    rev = [r["Scalars:scalars"][0] for r in data["/at_rest/reversals_median"]]
    assert spin == [1.0, 0.0, 0.0]
    assert rev == [0.0, 0.5, 1.0]  # robot 2: + - + (two), robot 1: + + (none)
