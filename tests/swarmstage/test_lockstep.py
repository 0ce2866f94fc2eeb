"""Lockstep on simulated time over two real zenoh sessions on loopback.

A toy simulator (integrates x += v dt for a few robots, publishes poses + clock, waits for the
tick's commands) against a toy responder node (a proportional controller towards a goal, run on
its own thread, answering each tick through a TickGate)."""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest

from swarmstage.bus import keys, loopback_endpoint, open_session
from swarmstage.config import BusConfig
from swarmstage.lockstep import LockstepClock, Pacer, TickGate
from swarmstage.messages import ClockMsg, CommandsMsg, PosesMsg
from swarmstage.node import Node

BUS = BusConfig()
K = keys("arena0")
DT = 0.1
N = 5


class Responder:
    """The planner's role: on poses and clock, answer tick k with commands once it has poses of
    frame >= the clock's frame."""

    def __init__(self, session, *, gain: float = 1.5) -> None:
        self.node = Node("planner", session, K)
        self.gate = TickGate()
        self.gain = gain
        self.latest: PosesMsg | None = None
        self.answered = 0
        self.goal = np.linspace(-0.5, 0.5, N)
        self.node.subscribe(K.poses, PosesMsg, self._on_poses)
        self.node.subscribe(K.clock, ClockMsg, self._on_clock)
        self.node.advertise(K.cmd)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self.node.spin, args=(self._stop,), daemon=True)

    def _on_poses(self, msg: PosesMsg) -> None:
        self.latest = msg
        self.gate.on_frame(msg.frame)
        self._answer()

    def _on_clock(self, msg: ClockMsg) -> None:
        self.gate.on_clock(msg)
        self._answer()

    def _answer(self) -> None:
        clock = self.gate.due()
        if clock is None:
            return
        p = self.latest
        v = self.gain * (self.goal - p.poses[:, 0])
        leds = np.zeros((N, 3, 3, 3), np.uint8)
        self.node.publish(K.cmd, CommandsMsg(clock.tick, clock.time, p.ids, v, np.zeros(N), leds))
        self.answered += 1

    def __enter__(self) -> Responder:
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        self._thread.join()
        self.node.close()

    def __exit__(self, *exc) -> None:
        if not self._stop.is_set():
            self.stop()


def run_sim(sim: Node, ticks: int, *, seed: int, timeout: float, realtime: bool = False):
    """The sim side: returns (trajectory (ticks+1, N), clock)."""
    rng = np.random.default_rng(seed)
    x = rng.uniform(-0.7, 0.7, N)
    v = np.zeros(N)
    clock = LockstepClock(sim, control_period=DT, timeout=timeout, realtime=realtime)
    assert clock.wait_for_responder(5.0)
    ids = np.arange(1, N + 1)
    traj = [x.copy()]
    for k in range(ticks):
        pose = np.stack([x, np.zeros(N), np.zeros(N)], axis=1)
        sim.publish(K.poses, PosesMsg(k, k * DT, ids, pose, np.zeros(N), [1] * N, [1] * N))
        cmd = clock.step(frame=k)
        if cmd is not None:
            assert cmd.tick == k and np.array_equal(cmd.ids, ids)
            v = cmd.v
        x = x + v * DT + rng.normal(0, 1e-3, N)  # seeded process noise
        traj.append(x.copy())
    return np.array(traj), clock


@pytest.fixture
def sessions():
    ep = loopback_endpoint()
    with open_session(BUS, "listen", ep) as a, open_session(BUS, "connect", ep) as b:
        yield a, b


def test_200_ticks_zero_misses_faster_than_real_time(sessions):
    a, b = sessions
    with Node("sim", a, K) as sim, Responder(b) as responder:
        t0 = time.perf_counter()
        traj, clock = run_sim(sim, 200, seed=3, timeout=2.0)
        wall = time.perf_counter() - t0
    s = clock.stats
    assert (s.ticks, s.answered, s.missed, s.late) == (200, 200, 0, 0)
    assert responder.answered == 200
    # not paced: far less than the 20 s of simulated time even on a loaded machine
    assert wall < 200 * DT, f"{200 / wall:.0f} ticks/s"
    # the controller converged: the loop really closed over the bus
    assert np.abs(traj[-1] - responder.goal).max() < 0.01
    print(f"lockstep: {200 / wall:.0f} ticks/s, mean wait {1e3 * s.wait_total / 200:.2f} ms")


def test_runs_are_reproducible_for_a_seed(sessions):
    a, b = sessions
    runs = []
    for _ in range(2):
        with Node("sim", a, K) as sim, Responder(b):
            traj, clock = run_sim(sim, 60, seed=11, timeout=2.0)
        assert clock.stats.missed == 0
        runs.append(traj)
    assert np.array_equal(runs[0], runs[1])
    with Node("sim", a, K) as sim, Responder(b):
        other, _ = run_sim(sim, 60, seed=12, timeout=2.0)
    assert not np.array_equal(runs[0], other)


def test_missing_responder_is_counted_and_the_sim_advances(sessions):
    a, b = sessions
    with Node("sim", a, K) as sim:
        responder = Responder(b).__enter__()
        clock = LockstepClock(sim, control_period=DT, timeout=0.02)
        assert clock.wait_for_responder()
        ids = np.arange(1, N + 1)
        for k in range(30):
            if k == 10:
                responder.stop()  # the planner dies mid-run
            pose = np.zeros((N, 3))
            sim.publish(K.poses, PosesMsg(k, k * DT, ids, pose, np.zeros(N), [1] * N, [1] * N))
            clock.step(frame=k)
        s = clock.stats
        assert clock.tick == 30 and s.ticks == 30
        assert s.answered == 10 and s.missed == 20
        assert 0.02 <= s.wait_max < 0.5


def test_late_and_duplicate_commands_are_counted(sessions):
    a, b = sessions
    leds = np.zeros((1, 3, 3, 3), np.uint8)
    with Node("sim", a, K) as sim, Node("planner", b, K) as planner:
        # 1 s: a loaded machine can take longer than 50 ms to deliver a tick's commands
        clock = LockstepClock(sim, control_period=DT, timeout=1.0)
        assert planner.wait_matched(K.cmd)
        assert clock.step() is None  # tick 0: nobody answers
        for tick in (0, 1, 1):  # late for 0; tick 1, and a copy that comes after its wait
            planner.publish(K.cmd, CommandsMsg(tick, 0.1, [1], [0.05], [0.0], leds))
        got = clock.step()  # tick 1
        assert got is not None and got.tick == 1
        for _ in range(2):  # tick 2 twice, both before the sim waits for it
            planner.publish(K.cmd, CommandsMsg(2, 0.2, [1], [0.05], [0.0], leds))
        assert sim.spin_until(lambda: sim.counter(K.cmd).handled == 5, 2.0)
        assert clock.step().tick == 2
        s = clock.stats
        assert (s.ticks, s.missed, s.answered, s.late, s.duplicate) == (3, 1, 2, 2, 1)


def test_tick_gate_waits_for_the_clocks_frame_in_any_order():
    gate = TickGate()
    gate.on_frame(2)
    gate.on_clock(ClockMsg(0, 0.0, DT, frame=3))
    assert gate.due() is None  # poses of frame 3 not seen yet
    gate.on_frame(3)
    assert gate.due().tick == 0
    assert gate.due() is None  # answered once
    gate.on_clock(ClockMsg(0, 0.0, DT, frame=3))  # a repeat of an answered tick
    assert gate.due() is None
    gate.on_clock(ClockMsg(1, 0.1, DT, frame=6))
    gate.on_clock(ClockMsg(2, 0.2, DT, frame=9))  # tick 1 overtaken
    gate.on_frame(9)
    assert gate.due().tick == 2 and gate.skipped == 1


def test_pacer_paces_to_the_wall_clock_only_in_realtime():
    fast = Pacer(realtime=False)
    t0 = time.perf_counter()
    for k in range(50):
        fast.wait_until(k * 0.01)
    assert time.perf_counter() - t0 < 0.25  # unpaced: 0.49 s of sim time does not wait
    real = Pacer(realtime=True, speed=2.0)  # twice real time: 0.4 s of sim in 0.2 s
    t0 = time.perf_counter()
    for k in range(21):
        real.wait_until(k * 0.02)
    assert 0.19 <= time.perf_counter() - t0 < 5.0  # paced: never early (late only on load)


def test_realtime_lockstep_run_takes_sim_time(sessions):
    a, b = sessions
    with Node("sim", a, K) as sim, Responder(b):
        t0 = time.perf_counter()
        _, clock = run_sim(sim, 6, seed=0, timeout=1.0, realtime=True)
        wall = time.perf_counter() - t0
    assert clock.stats.missed == 0
    assert 0.5 * 0.95 <= wall < 30.0  # 6 ticks: paced to t = 0.5 s before the last one


def test_work_while_waiting_runs_once_per_tick_after_the_clock(sessions):
    """LockstepClock.step(while_waiting=...): the simulator's work that needs no commands (the
    next frames' backgrounds) runs after the tick's clock is out, while the responder computes;
    the tick is answered as before."""
    a, b = sessions
    calls = []
    with Node("sim", a, K) as sim, Responder(b) as responder:
        clock = LockstepClock(sim, control_period=DT, timeout=2.0)
        assert clock.wait_for_responder(5.0)
        ids = np.arange(1, N + 1)
        for k in range(20):
            pose = np.zeros((N, 3))
            sim.publish(K.poses, PosesMsg(k, k * DT, ids, pose, np.zeros(N), [1] * N, [1] * N))
            cmd = clock.step(frame=k, while_waiting=lambda k=k: calls.append((k, clock.tick)))
            assert cmd is not None and cmd.tick == k
    assert calls == [(k, k) for k in range(20)]  # once per tick, before its tick advanced
    assert clock.stats.answered == 20 and responder.answered == 20
