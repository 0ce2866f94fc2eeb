"""SerialLink over loop://, socket:// and a pty; TickScheduler timing."""

from __future__ import annotations

import os
import socket
import threading
import time
import tty

import serial

from radio.link import SerialLink, TickScheduler
from radio.ssr1 import FrameParser, Record, encode_frames


def test_loop_url_one_write_per_tick_and_counters() -> None:
    frames = encode_frames([Record(a, 10 * a, -a) for a in range(10)], 0)
    with SerialLink("loop://", baud=115200, write_timeout=0.05) as link:
        assert link.wait_connected(1.0)
        assert link.send_tick(frames)
        assert link.send_tick(frames)
        echoed = link.port.read(10_000)
    assert len(echoed) == 2 * 354
    out = FrameParser().feed(echoed)
    assert [s for s, _ in out] == [0, 1, 0, 1] and len(out[0][1]) == 7 and len(out[1][1]) == 3
    assert link.counters() == {
        "frames": 4, "bytes": 708, "ticks": 2, "dropped_ticks": 0, "errors": 0,
        "write_timeouts": 0, "reconnects": 0,
    }  # fmt: skip


def test_socket_url_reaches_a_tcp_dongle() -> None:
    srv = socket.create_server(("127.0.0.1", 0))
    port = srv.getsockname()[1]
    got = bytearray()

    def serve() -> None:
        conn, _ = srv.accept()
        with conn:
            conn.settimeout(2.0)
            while len(got) < 2 * 245:
                data = conn.recv(4096)
                if not data:
                    break
                got.extend(data)

    t = threading.Thread(target=serve, daemon=True)
    t.start()
    frames = encode_frames([Record(a, 1, 2) for a in range(14)], 9)
    with SerialLink(f"socket://127.0.0.1:{port}", write_timeout=0.05) as link:
        assert link.wait_connected(2.0)
        assert link.send_tick(frames)
        t.join(3.0)
    srv.close()
    assert bytes(got) == b"".join(frames)


def test_dtr_and_rts_are_low_before_open() -> None:
    """A dongle resetting on DTR/RTS must not see them asserted by our open()."""
    seen = {}

    def factory(url, **kw):  # noqa: ANN001, ANN003 - a real pyserial port, observed at open()
        port = serial.serial_for_url(url, **kw)
        real_open = port.open

        def open_() -> None:
            seen.update(dtr=port.dtr, rts=port.rts, is_open=port.is_open)
            real_open()

        port.open = open_
        return port

    with SerialLink("loop://", port_factory=factory) as link:
        assert link.wait_connected(1.0)
        assert seen == {"dtr": False, "rts": False, "is_open": False}
        assert link.port.dtr is False and link.port.rts is False


def test_missing_device_never_blocks_and_opens_when_it_appears(tmp_path) -> None:
    path = tmp_path / "ttyDONGLE"
    with SerialLink(str(path), reconnect_min=0.01, reconnect_max=0.05) as link:
        t0 = time.monotonic()
        for _ in range(20):
            assert not link.send_tick([b"\xa5\x5a"])
        assert (
            time.monotonic() - t0 < 0.25
        )  # dropped at once (20 opens would take 1 s), no waiting for the device
        time.sleep(0.05)
        assert link.dropped_ticks == 20 and link.last_error.startswith(f"open {path}")
        master, slave = os.openpty()
        tty.setraw(slave)
        os.symlink(os.ttyname(slave), path)
        try:
            assert link.wait_connected(1.0)
            assert link.reconnects == 0  # the first open is not a re-connection
            assert link.send_tick([b"hello"])
            assert os.read(master, 100) == b"hello"
        finally:
            link.close()
            os.close(master)
            os.close(slave)


def test_write_timeout_bounds_a_congested_tick() -> None:
    """Nobody drains the pty: the buffer fills and each tick returns after ~the write timeout."""
    master, slave = os.openpty()
    tty.setraw(slave)
    try:
        with SerialLink(os.ttyname(slave), write_timeout=0.02) as link:
            assert link.wait_connected(1.0)
            worst = 0.0
            for _ in range(30):
                t0 = time.monotonic()
                link.send_tick([b"x" * 4000])
                worst = max(worst, time.monotonic() - t0)
            assert link.write_timeouts >= 1 and link.connected  # congested, not gone
            assert worst < 0.02 + 0.25, worst  # bounded (a blocking write never returns)
    finally:
        os.close(master)
        os.close(slave)


def test_tick_scheduler_has_no_drift_and_skips_missed_slots() -> None:
    now = [100.0]
    slept = []

    def sleep(dt: float) -> None:
        slept.append(dt)
        now[0] += dt

    sched = TickScheduler(0.1, clock=lambda: now[0], sleep=sleep)
    dues = []
    for k in range(50):
        now[0] += 0.037 if k % 3 else 0.093  # variable work per tick, always < 1 period
        dues.append(sched.wait())
    # Tick k is due at start + k * period exactly: lateness never accumulates.
    assert all(abs(d - (100.0 + k * 0.1)) < 1e-9 for k, d in enumerate(dues))
    assert sched.missed == 0
    now[0] += 0.35  # a long stall: slots 50 and 51 missed, not replayed in a burst
    due = sched.wait()
    assert sched.missed == 2 and abs(due - (100.0 + 52 * 0.1)) < 1e-9
