"""The node framework on real zenoh (loopback): delivery on the node's thread, counted bad
payloads, handler errors, latest-only coalescing, the show queryable, liveliness."""

from __future__ import annotations

import logging
import threading
import time

import numpy as np
import pytest

from swarmstage.bus import BusError, keys, loopback_endpoint, open_session
from swarmstage.config import BusConfig
from swarmstage.messages import (
    ClockMsg,
    CommandsMsg,
    FrameMsg,
    PosesMsg,
    ShowReply,
    ShowRequest,
)
from swarmstage.node import Node, RateLimitedLog, request

BUS = BusConfig()
K = keys("arena0")


@pytest.fixture
def sessions():
    ep = loopback_endpoint()
    with open_session(BUS, "listen", ep) as a, open_session(BUS, "connect", ep) as b:
        yield a, b


def poses(frame: int, n: int = 3) -> PosesMsg:
    return PosesMsg(
        frame, frame * 0.1, np.arange(n), np.zeros((n, 3)), np.zeros(n), np.ones(n), np.ones(n)
    )


def wait_matched(pub_node: Node, sub_node: Node, key: str, msg, timeout=5.0) -> None:
    """Publish until the subscriber has seen one message (subscriptions propagate
    asynchronously between sessions)."""
    deadline = time.monotonic() + timeout
    while sub_node.counter(key).received == 0:
        assert time.monotonic() < deadline, "subscription never matched"
        pub_node.publish(key, msg)
        time.sleep(0.02)


def settle_inbox(node: Node, key: str, quiet: float = 0.3, timeout: float = 10.0) -> None:
    """Drain until no message on `key` has arrived for `quiet` seconds."""
    deadline = time.monotonic() + timeout
    last, since = node.counter(key).received, time.monotonic()
    while time.monotonic() - since < quiet and time.monotonic() < deadline:
        time.sleep(0.02)
        node.drain()
        now = node.counter(key).received
        if now != last:
            last, since = now, time.monotonic()
    node.drain()


def test_messages_are_handled_on_the_spinning_thread(sessions):
    a, b = sessions
    got, threads = [], set()
    with Node("tracker", a, K) as tracker, Node("planner", b, K) as planner:

        def on_poses(msg: PosesMsg) -> None:
            got.append(msg.frame)
            threads.add(threading.get_ident())

        planner.subscribe(K.poses, PosesMsg, on_poses)
        wait_matched(tracker, planner, K.poses, poses(0))
        for f in range(1, 51):
            tracker.publish(K.poses, poses(f))
        assert planner.spin_until(lambda: len(got) and got[-1] == 50, 5.0)
        c = planner.counter(K.poses)
        assert c.handled == len(got) and c.rejected == 0 and c.dropped == 0
        assert got[-50:] == list(range(1, 51))  # in order, none lost
        assert threads == {threading.get_ident()}
        # warm-up puts sent before the subscription reached the publisher are lost; none after
        assert tracker.counter(K.poses).published >= c.received >= 51


def test_bad_payloads_are_counted_and_logged_never_raised(sessions, caplog):
    a, b = sessions
    got = []
    with Node("planner", b, K, log_period=60.0) as planner:
        planner.subscribe(K.cmd, CommandsMsg, got.append)
        good = CommandsMsg(1, 0.1, [1], [0.1], [0.0], np.zeros((1, 3, 3, 3)))
        deadline = time.monotonic() + 5
        while planner.counter(K.cmd).received == 0 and time.monotonic() < deadline:
            a.put(K.cmd, good.encode())
            time.sleep(0.02)
        with caplog.at_level(logging.WARNING, logger="swarmstage.node"):
            before = planner.counter(K.cmd).received
            bad = [b"", b"SSCM", b"XXXX\x01\x00" + bytes(16), good.encode()[:-3], b"\xff" * 100]
            for payload in bad:
                a.put(K.cmd, payload)
            a.put(K.cmd, good.encode())
            assert planner.spin_until(lambda: planner.counter(K.cmd).rejected == 5, 5)
            assert planner.spin_until(lambda: planner.counter(K.cmd).received > before, 5)
            planner.drain()
        assert len(got) == planner.counter(K.cmd).received
        # rate-limited: one warning for five bad payloads, naming the key and the reason
        warnings = [r for r in caplog.records if K.cmd in r.getMessage()]
        assert len(warnings) == 1
        assert "commands" in warnings[0].getMessage()


def test_a_raising_handler_is_counted_and_the_node_goes_on(sessions):
    a, b = sessions
    seen = []

    def flaky(msg: ClockMsg) -> None:
        seen.append(msg.tick)
        if msg.tick % 2:
            raise RuntimeError("boom")

    with Node("sim", a, K) as sim, Node("planner", b, K) as planner:
        planner.subscribe(K.clock, ClockMsg, flaky)
        wait_matched(sim, planner, K.clock, ClockMsg(0, 0.0, 0.1))
        for t in range(1, 11):
            sim.publish(K.clock, ClockMsg(t, t * 0.1, 0.1))
        assert planner.spin_until(lambda: seen and seen[-1] == 10, 5)
        c = planner.counter(K.clock)
        assert c.errors == 5 and c.handled == len(seen) - 5


def test_latest_only_keeps_one_pending_frame(sessions):
    a, b = sessions
    got = []
    image = np.zeros((64, 80), np.uint8)
    with Node("camera", a, K) as camera, Node("tracker", b, K) as tracker:
        tracker.subscribe(K.frame, FrameMsg, lambda m: got.append(m.frame), latest_only=True)
        wait_matched(camera, tracker, K.frame, FrameMsg(0, 0.0, image))
        # wait_matched may have sent more probes than the one it saw arrive (on a loaded machine
        # several are in flight): count from when they have all landed
        settle_inbox(tracker, K.frame)
        got.clear()
        c = tracker.counter(K.frame)
        received, superseded = c.received, c.superseded
        for f in range(1, 21):
            camera.publish(K.frame, FrameMsg(f, f / 30, image))
        # nobody spins meanwhile: all but the newest are superseded
        deadline = time.monotonic() + 10
        while tracker.counter(K.frame).received < received + 20 and time.monotonic() < deadline:
            time.sleep(0.01)
        tracker.drain()
        assert got == [20]
        assert tracker.counter(K.frame).superseded - superseded == 19


def test_full_inbox_drops_and_counts(sessions):
    a, b = sessions
    with Node("sim", a, K) as sim, Node("planner", b, K, inbox_size=4) as planner:
        planner.subscribe(K.clock, ClockMsg, lambda m: None)
        wait_matched(sim, planner, K.clock, ClockMsg(0, 0.0, 0.1))
        settle_inbox(planner, K.clock)
        received, dropped = planner.counter(K.clock).received, planner.counter(K.clock).dropped
        for t in range(1, 11):
            sim.publish(K.clock, ClockMsg(t, t * 0.1, 0.1))
        deadline = time.monotonic() + 10
        while planner.counter(K.clock).received < received + 10 and time.monotonic() < deadline:
            time.sleep(0.01)
        assert planner.drain() == 4
        assert planner.counter(K.clock).dropped - dropped == 6


def test_show_queryable_round_trip_and_errors(sessions):
    a, b = sessions
    state = {"step": 0}

    def on_show(req: ShowRequest) -> ShowReply:
        if req.command == "next":
            state["step"] += 1
        elif req.command == "goto":
            if req.step >= 7:
                return ShowReply(False, "moving", "paper", state["step"], 7, "", "no such step")
            state["step"] = req.step
        elif req.command == "load":
            raise ValueError(f"unknown show {req.text!r}")
        return ShowReply(True, "moving", "paper", state["step"], 7, f"step{state['step']}")

    with Node("planner", a, K) as planner:
        planner.serve(K.show, ShowRequest, on_show)
        stop = threading.Event()
        spinner = threading.Thread(target=planner.spin, args=(stop,))
        spinner.start()
        try:
            deadline = time.monotonic() + 5
            while True:  # the queryable declaration reaches b asynchronously
                try:
                    reply = request(b, K.show, ShowRequest("status"), ShowReply, timeout=0.5)
                    break
                except TimeoutError:
                    assert time.monotonic() < deadline
            assert reply == ShowReply(True, "moving", "paper", 0, 7, "step0")
            reply = request(b, K.show, ShowRequest("next"), ShowReply)
            assert (reply.step, reply.step_name) == (1, "step1")
            reply = request(b, K.show, ShowRequest("goto", step=9), ShowReply)
            assert not reply.ok and reply.message == "no such step" and reply.step == 1
            with pytest.raises(BusError, match="unknown show 'dance'"):
                request(b, K.show, ShowRequest("load", text="dance"), ShowReply)
            # a request that does not parse gets an error reply and is counted
            replies = list(b.get(K.show, payload=b"SSSC\x09\x00", timeout=2))
            assert replies and replies[0].err is not None
            assert "version 9" in replies[0].err.payload.to_string()
        finally:
            stop.set()
            spinner.join()
        c = planner.counter(K.show)
        assert c.queries == 3 and c.errors == 1 and c.rejected == 1
    with pytest.raises(TimeoutError):
        request(b, K.show, ShowRequest("status"), ShowReply, timeout=0.3)


def test_nodes_see_each_other_come_and_go(sessions):
    a, b = sessions
    with Node("monitor", a, K) as monitor:
        watch = monitor.watch_alive()
        assert watch.wait_for("monitor")  # its own token too
        planner = Node("planner", b, K)
        assert watch.wait_for("planner")
        planner.close()
        assert watch.wait_for("planner", alive=False)
        assert watch.alive == {"monitor"}


def test_duplicate_subscription_is_an_error(sessions):
    a, _ = sessions
    with Node("x", a, K) as node:
        node.subscribe(K.poses, PosesMsg, lambda m: None)
        with pytest.raises(BusError):
            node.subscribe(K.poses, PosesMsg, lambda m: None)
    with pytest.raises(BusError):
        Node("bad/name", a, K)


def test_rate_limited_log_suppresses_repeats(caplog):
    rl = RateLimitedLog(logging.getLogger("t.rl"), period=0.2)
    with caplog.at_level(logging.WARNING, logger="t.rl"):
        assert rl(logging.WARNING, "k", "first")
        assert not rl(logging.WARNING, "k", "again")
        assert rl(logging.WARNING, "other", "other topic")
        time.sleep(0.25)
        assert rl(logging.WARNING, "k", "later")
    texts = [r.getMessage() for r in caplog.records]
    assert texts == ["first", "other topic", "later (1 similar suppressed)"]


def test_spin_periodic_keeps_the_rate_and_handles_messages_between_ticks(sessions):
    a, b = sessions
    seen, ticks = [], []
    with Node("sim", a, K) as sim, Node("planner", b, K) as planner:
        planner.subscribe(K.clock, ClockMsg, lambda m: seen.append(m.tick))
        wait_matched(sim, planner, K.clock, ClockMsg(0, 0.0, 0.1))
        for t in range(1, 6):
            sim.publish(K.clock, ClockMsg(t, t * 0.1, 0.1))

        def on_tick(tick, now):
            ticks.append(now)
            if tick == 3:
                raise RuntimeError("tick failed")

        t0 = time.monotonic()
        n = planner.spin_periodic(0.02, on_tick, threading.Event(), max_ticks=10)
        wall = time.monotonic() - t0
    assert n == 10 and len(ticks) == 10
    assert 0.17 <= wall < 5.0  # never early; 9 periods of 20 ms after the first, immediate tick
    assert np.median(np.diff(ticks)) == pytest.approx(0.02, abs=0.005)
    assert planner.tick_errors == 1
    assert seen[-5:] == [1, 2, 3, 4, 5]  # handled between ticks
