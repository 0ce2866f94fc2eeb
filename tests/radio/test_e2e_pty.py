"""End to end over a real pty: planner-side sink -> SerialLink -> pty -> firmware emulators.

The dongle is the device: the link opens a symlink (like /dev/serial/by-id/...) that points at
a pty slave; the emulated robots read the master side. Killing the device closes the master
and removes the symlink; bringing it back makes a new pty behind the same symlink.
"""

from __future__ import annotations

import os
import time
import tty

import numpy as np
import pytest

from radio.adapters import Ssr1Sink, TickCommands
from radio.link import SerialLink, TickScheduler
from simrobots.firmware import FirmwareBank, StreamHost

ADDRESSES = np.arange(1, 11)  # 10 robots
WRITE_TIMEOUT = 0.03


class Device:
    """A pty standing in for the USB dongle, reachable through a stable symlink."""

    def __init__(self, link_path) -> None:  # noqa: ANN001
        self.link_path = link_path
        self.master, self.slave = os.openpty()
        tty.setraw(self.slave)
        os.symlink(os.ttyname(self.slave), link_path)

    def unplug(self) -> None:
        os.unlink(self.link_path)
        os.close(self.master)
        os.close(self.slave)


def random_tick(rng: np.random.Generator, n: int) -> TickCommands:
    left = rng.integers(-1000, 1001, n)
    right = rng.integers(-1000, 1001, n)
    # Never all-zero wheels, so "moving" is unambiguous after the reconnection.
    left[left == 0] = 1
    leds = rng.integers(0, 256, (n, 3, 3, 3), dtype=np.uint8)
    return TickCommands(ADDRESSES, left, right, leds, np.zeros(n, bool))


@pytest.fixture
def rig(tmp_path):
    dev = Device(tmp_path / "dongle")
    bank = FirmwareBank(ADDRESSES, record=True, watchdog=0.5)
    host = StreamHost(bank, poll=0.002).start(dev.master)
    link = SerialLink(
        str(tmp_path / "dongle"),
        baud=921600,
        write_timeout=WRITE_TIMEOUT,
        reconnect_min=0.02,
        reconnect_max=0.1,
    )
    assert link.wait_connected(2.0)
    yield dev, bank, host, link
    link.close()
    host.stop()
    try:
        dev.unplug()
    except OSError:
        pass


def wait_until(predicate, timeout: float) -> bool:  # noqa: ANN001
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if predicate():
            return True
        time.sleep(0.002)
    return predicate()


def test_300_ticks_of_10_robots_arrive_exactly(rig, campaign) -> None:
    """30 s of 10 Hz commands (300 ticks), run 20x faster than real time on the same schedule
    machinery (in real time, 30 s, with --campaign): every robot acts on exactly the 300
    commands sent, in order, bit for bit."""
    _, bank, host, link = rig
    sink = Ssr1Sink(link, max_wheel_steps=1000)
    rng = np.random.default_rng(4)
    sent = []
    sched = TickScheduler(0.1 if campaign else 0.005)
    for _ in range(300):
        sched.wait()
        cmd = random_tick(rng, 10)
        sink.send(cmd)
        sent.append(cmd)
    assert wait_until(lambda: all(len(r.history) == 300 for r in bank.robots.values()), 5.0), [
        len(r.history) for r in bank.robots.values()
    ]
    for i, address in enumerate(ADDRESSES):
        hist = bank.robots[int(address)].history
        got_lr = np.array([[h.left, h.right] for h in hist])
        want_lr = np.array([[c.left[i], c.right[i]] for c in sent])
        np.testing.assert_array_equal(got_lr, want_lr)
        np.testing.assert_array_equal(
            np.stack([h.leds for h in hist]), np.stack([c.leds[i] for c in sent])
        )
        # 2 frames per tick (7 + 3 records): each robot's seq advances by 2 per tick, mod 256.
        seqs = np.array([h.seq for h in hist])
        np.testing.assert_array_equal(np.diff(seqs) % 256, 2)
    assert link.frames == 600 and link.ticks == 300
    assert link.bytes == 300 * 354 == host.bytes_read
    assert link.errors == 0 and bank.parser.rejected == 0 and bank.parser.garbage_bytes == 0
    # (sched.missed is not asserted: on a shared machine a 5 ms slot may overrun; the data
    # above must be exact regardless)


def test_link_death_watchdog_and_reconnection_in_real_time(rig, tmp_path) -> None:
    """Real-time 10 Hz: robots move; the device dies -> every robot stops within 0.5 s of its
    last valid frame; the control loop keeps ticking without blocking; a new device appears
    behind the same path -> the link reconnects by itself and the robots move again."""
    dev, bank, host, link = rig
    sink = Ssr1Sink(link, max_wheel_steps=1000)
    rng = np.random.default_rng(7)
    sched = TickScheduler(0.1)
    durations = []
    unplugged_at = replugged_at = None
    new_dev = None
    moving_again_at = None
    for k in range(45):  # 4.5 s
        sched.wait()
        if k == 10:  # device dies after 1 s of motion
            assert all(r.moving for r in bank.robots.values())
            host.detach()
            dev.unplug()
            unplugged_at = time.monotonic()
        if k == 25:  # back after 1.5 s
            new_dev = Device(tmp_path / "dongle")
            host.attach(new_dev.master)
            replugged_at = time.monotonic()
        t0 = time.monotonic()
        sink.send(random_tick(rng, 10))
        durations.append(time.monotonic() - t0)
        if k == 24:
            # Link down for 1.4 s: every robot stopped 0.5 s after its last valid frame (plus
            # the emulator's 2 ms poll and scheduling jitter on a shared machine), not before.
            delays = [r.stopped_at - r.last_valid for r in bank.robots.values()]
            print(f"watchdog delays: {min(delays):.4f} .. {max(delays):.4f} s")
            for r in bank.robots.values():
                assert not r.moving and r.last_valid <= unplugged_at
            assert 0.5 <= min(delays) and max(delays) <= 0.5 + 0.25, delays
            assert not link.connected
            assert link.errors >= 1 and link.dropped_ticks >= 10
        if replugged_at and moving_again_at is None and all(r.moving for r in bank.robots.values()):
            moving_again_at = time.monotonic()
    print(
        f"moving again {moving_again_at and moving_again_at - replugged_at} s after replug; "
        f"max send_tick {1e3 * max(durations):.2f} ms; {link.counters()}"
    )
    try:
        assert link.reconnects == 1
        assert moving_again_at is not None, "robots never moved again"
        # Reconnect backoff is capped at 0.1 s here: moving again within a few ticks.
        assert moving_again_at - replugged_at < 2.0
        assert all(r.watchdog_trips == 1 for r in bank.robots.values())
        # The control loop never blocked on the link, dead or alive.
        assert max(durations) < WRITE_TIMEOUT + 0.25, max(durations)
        assert bank.parser.rejected == 0
    finally:
        host.detach()
        if new_dev is not None:
            new_dev.unplug()
