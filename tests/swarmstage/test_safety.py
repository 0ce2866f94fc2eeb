"""The safety path on real parts: the stop gate in front of SSR1 over a pty to the robots'
firmware, the stop tap on a loopback zenoh session, the all-stop."""

from __future__ import annotations

import os
import time
import tty

import numpy as np
import pytest

from radio.adapters import Ssr1Sink, TickCommands
from radio.link import SerialLink
from simrobots.firmware import FirmwareBank, StreamHost
from swarmstage.bus import keys, loopback_endpoint, open_session
from swarmstage.config import BusConfig
from swarmstage.messages import ShowReply, ShowRequest
from swarmstage.node import Node, request
from swarmstage.safety import SafeRadio, StopGate, StopTap, all_stop, stop_commands

ADDRESSES = np.arange(1, 9)  # 8 robots: two SSR1 frames per tick


@pytest.fixture
def robots():
    """The firmware of 8 robots behind a pty; a gate whose sink writes SSR1 to it."""
    master, slave = os.openpty()
    tty.setraw(slave)
    bank = FirmwareBank(ADDRESSES, watchdog=5.0)
    host = StreamHost(bank, poll=0.002).start(master)
    link = SerialLink(os.ttyname(slave), write_timeout=0.03)
    assert link.wait_connected(5.0)
    gate = StopGate(Ssr1Sink(link, max_wheel_steps=1000), ADDRESSES)
    yield bank, gate
    gate.close()
    host.stop()
    os.close(master)
    os.close(slave)


def _wheels(bank, want, timeout=5.0) -> np.ndarray:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        w = bank.wheel_steps(ADDRESSES.tolist())
        if want(w):
            return w
        time.sleep(0.002)
    raise AssertionError(f"wheels never as wanted: {bank.wheel_steps(ADDRESSES.tolist())}")


def _until(predicate, timeout: float = 5.0) -> bool:
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            return False
        time.sleep(0.002)
    return True


def _drive(n: int = 8, speed: int = 300) -> TickCommands:
    s = np.full(n, speed)
    return TickCommands(ADDRESSES, s, s, np.zeros((n, 3, 3, 3), np.uint8), np.zeros(n, bool))


def test_the_gate_halts_at_once_and_holds_until_released(robots):
    bank, gate = robots
    gate.send(_drive())
    _wheels(bank, lambda w: np.all(w == 300))
    gate.halt()
    _wheels(bank, lambda w: np.all(w == 0))
    assert gate.closed and gate.halts == 1 and gate.halted_at is not None
    gate.send(_drive())  # a tick computed before the stop: goes out as a stop
    time.sleep(0.05)
    assert np.all(bank.wheel_steps(ADDRESSES.tolist()) == 0) and gate.zeroed == 1
    gate.send(stop_commands(ADDRESSES))  # stops are not counted as zeroed motion
    assert gate.zeroed == 1
    gate.release()
    gate.send(_drive(speed=-200))
    _wheels(bank, lambda w: np.all(w == -200))


def test_the_tap_halts_on_stop_and_releases_on_next(robots):
    bank, gate = robots
    ep, k = loopback_endpoint(), keys("safetytest")
    with (
        open_session(BusConfig(), "listen", ep) as s1,
        open_session(BusConfig(), "connect", ep) as s2,
    ):
        tap = StopTap(s1, k.show, gate)
        gate.send(_drive())
        _wheels(bank, lambda w: np.all(w == 300))
        # nobody answers (the planner would): the request times out, the robots are halted
        with pytest.raises(TimeoutError):
            request(s2, k.show, ShowRequest("stop"), ShowReply, timeout=1.0)
        _wheels(bank, lambda w: np.all(w == 0))
        assert _until(lambda: tap.stops == 1) and gate.closed  # counted on zenoh's thread
        with pytest.raises(TimeoutError):
            request(s2, k.show, ShowRequest("status"), ShowReply, timeout=0.5)
        assert gate.closed  # a status request changes nothing
        with pytest.raises(TimeoutError):
            request(s2, k.show, ShowRequest("next"), ShowReply, timeout=1.0)
        assert _until(lambda: tap.releases == 1) and not gate.closed
        tap.close()


def test_all_stop_reaches_every_robot(robots):
    bank, gate = robots
    gate.send(_drive())
    _wheels(bank, lambda w: np.all(w == 300))
    with open_session(BusConfig(), "listen", loopback_endpoint()) as s:
        node = Node("radio", s, keys("safetytest"))
        radio = SafeRadio(None, gate, StopTap(s, node.keys.show, gate))
        assert all_stop(radio, repeats=3)
        radio.tap.close()
        node.close()
    _wheels(bank, lambda w: np.all(w == 0))
    assert all(bank.robots[int(a)].leds.max() == 0 for a in ADDRESSES)  # LEDs off too


def _tap_and_planner(tap_session, planner_session, k, gate):
    """A StopTap for ``gate`` on ``tap_session`` and the planner's Node on
    ``planner_session``, whose session answers the show queryable ("moving"), once the tap
    has learnt the planner session's zenoh id from the answer: (tap, planner, the
    queryable)."""
    tap = StopTap(tap_session, k.show, gate, k.show_state)
    planner = Node("planner", planner_session, k)
    answer = planner_session.declare_queryable(
        k.show, lambda q: q.reply(k.show, ShowReply(True, "moving").encode())
    )
    planner.mark_ready()
    assert _until(lambda: tap._planner == str(planner_session.zid()))
    return tap, planner, answer


def test_the_tap_follows_the_planners_show_state(robots):
    """A stop or goto query that missed the tap: the planner's published show state halts an
    open gate and releases a closed one; a step the show itself moved on to releases nothing."""
    bank, gate = robots
    ep, k = loopback_endpoint(), keys("safetytest")
    with (
        open_session(BusConfig(), "listen", ep) as s1,
        open_session(BusConfig(), "connect", ep) as s2,
    ):
        tap, planner, answer = _tap_and_planner(s1, s2, k, gate)
        assert planner.wait_matched(k.show_state)
        gate.send(_drive())
        _wheels(bank, lambda w: np.all(w == 300))
        planner.publish(k.show_state, ShowReply(True, "stopped", message="stop"))
        _wheels(bank, lambda w: np.all(w == 0))
        assert _until(lambda: tap.state_halts == 1) and gate.closed and tap.stops == 0
        planner.publish(k.show_state, ShowReply(True, "moving", step=1, message="timeout"))
        time.sleep(0.2)
        assert gate.closed and tap.state_releases == 0  # the operator did not start it
        planner.publish(k.show_state, ShowReply(True, "moving", step=2, message="goto"))
        assert _until(lambda: tap.state_releases == 1) and not gate.closed
        gate.send(_drive(speed=-200))
        _wheels(bank, lambda w: np.all(w == -200))
        planner.publish(k.show_state, ShowReply(True, "moving", step=2, message="next"))
        time.sleep(0.2)
        assert tap.state_releases == 1 and tap.state_halts == 1  # an open gate stays as it is
        assert tap.foreign_states == 0
        tap.close()
        answer.undeclare()
        planner.close()


def test_the_tap_refuses_show_states_not_from_the_planner(robots):
    """A forged "stopped" (right layout, from a session that is not the planner's: issue 19's
    well-formed lie) halts nothing and is counted; the planner's own still halts."""
    bank, gate = robots
    ep, k = loopback_endpoint(), keys("safetyforge")
    with (
        open_session(BusConfig(), "listen", ep) as s1,
        open_session(BusConfig(), "connect", ep) as s2,
        open_session(BusConfig(), "connect", ep) as s3,
    ):
        tap, planner, answer = _tap_and_planner(s1, s2, k, gate)
        forger = Node("planner", s3, k)  # claims the name, but it is another session
        assert forger.wait_matched(k.show_state)
        gate.send(_drive())
        _wheels(bank, lambda w: np.all(w == 300))
        for _ in range(20):
            forger.publish(k.show_state, ShowReply(True, "stopped", message="stop"))
            s3.put(k.show_state, ShowReply(True, "stopped", message="stop").encode())
        assert _until(lambda: tap.foreign_states == 40)
        assert not gate.closed and tap.state_halts == 0 and gate.halts == 0
        assert planner.wait_matched(k.show_state)
        planner.publish(k.show_state, ShowReply(True, "stopped", message="stop"))
        assert _until(lambda: tap.state_halts == 1) and gate.closed
        tap.close()
        answer.undeclare()
        forger.close()
        planner.close()
