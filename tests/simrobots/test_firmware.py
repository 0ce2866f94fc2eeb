"""SSR1 firmware emulator: CRC, address and sequence checks, stop and LED flags, watchdog."""

from __future__ import annotations

import socket
import time

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from radio.ssr1 import FLAG_LEDS_VALID, FLAG_STOP, Record, encode_frames
from simrobots.firmware import FirmwareBank, StreamHost


def frame(seq: int, *records: Record) -> bytes:
    (f,) = encode_frames(list(records), seq)
    return f


def leds(value: int) -> np.ndarray:
    return np.full((3, 3, 3), value, np.uint8)


def test_acts_only_on_its_address() -> None:
    bank = FirmwareBank([1, 2])
    assert (
        bank.feed(frame(0, Record(1, 100, -100, FLAG_LEDS_VALID, leds(9)), Record(7, 5, 5)), 0.0)
        == 1
    )
    r1, r2 = bank.robots[1], bank.robots[2]
    assert (r1.left, r1.right) == (100, -100) and r1.leds.max() == 9 and r1.last_seq == 0
    assert (r2.left, r2.right, r2.accepted) == (0, 0, 0) and bank.foreign_records == 1
    assert bank.wheel_steps([2, 1]).tolist() == [[0, 0], [100, -100]]


def test_old_and_duplicate_sequence_numbers_are_ignored_with_wraparound() -> None:
    bank = FirmwareBank([1])
    r = bank.robots[1]
    for seq, left, acted in [
        (250, 1, True),
        (250, 2, False),  # duplicate
        (200, 3, False),  # older
        (255, 4, True),
        (0, 5, True),  # wrapped: (0 - 255) mod 256 = 1 -> newer
        (127, 6, True),  # +127: still newer
        (0, 7, False),  # (0 - 127) mod 256 = 129 -> old
    ]:
        assert bank.feed(frame(seq, Record(1, left, 0)), 0.0) == int(acted), seq
    assert r.left == 6 and r.old_seq == 3 and r.accepted == 4
    assert bank.feed(frame(255, Record(1, 8, 0)), 0.0) == 0  # (255 - 127) mod 256 = 128: old


def test_after_the_watchdog_any_seq_is_accepted() -> None:
    """A restarted PC starts at seq 0 again: robots take it once their watchdog has fired."""
    bank = FirmwareBank([1])
    bank.feed(frame(50, Record(1, 50, 50)), 0.0)  # (0 - 50) mod 256 = 206: 0 is old
    assert bank.feed(frame(0, Record(1, 60, 60)), 0.1) == 0
    bank.tick(0.6)
    assert not bank.robots[1].moving
    assert bank.feed(frame(0, Record(1, 60, 60)), 0.7) == 1 and bank.robots[1].left == 60


def test_stop_and_led_flags_and_motor_clamp() -> None:
    bank = FirmwareBank([1], max_wheel_steps=1000)
    r = bank.robots[1]
    bank.feed(frame(1, Record(1, 30000, -30000, FLAG_LEDS_VALID, leds(7))), 0.0)
    assert (r.left, r.right) == (1000, -1000) and r.leds.max() == 7
    bank.feed(frame(2, Record(1, 500, 500, 0, leds(200))), 0.0)  # LEDs not valid: kept
    assert (r.left, r.right) == (500, 500) and r.leds.max() == 7
    bank.feed(frame(3, Record(1, 500, 500, FLAG_STOP | FLAG_LEDS_VALID, leds(1))), 0.0)
    assert (r.left, r.right) == (0, 0) and r.leds.max() == 1


def test_watchdog_stops_the_wheels_after_half_a_second() -> None:
    bank = FirmwareBank([1, 2], watchdog=0.5)
    bank.feed(frame(1, Record(1, 300, 300), Record(2, 300, 300)), 10.0)
    bank.feed(frame(2, Record(2, 300, 300)), 10.3)
    bank.tick(10.499)
    assert bank.robots[1].moving and bank.robots[2].moving
    bank.tick(10.5)
    assert not bank.robots[1].moving and bank.robots[1].stopped_at == 10.5
    assert bank.robots[2].moving  # its last valid frame came at 10.3
    bank.tick(10.8)
    assert not bank.robots[2].moving and bank.robots[2].watchdog_trips == 1


def test_corrupted_frame_is_never_acted_on_and_the_stream_recovers() -> None:
    bank = FirmwareBank([1])
    good = frame(5, Record(1, 123, 321))
    bad = bytearray(good)
    bad[9] ^= 0x04  # a bit of the left wheel speed
    assert bank.feed(bytes(bad), 0.0) == 0 and bank.robots[1].accepted == 0
    assert bank.feed(b"\x00\xa5noise" + good[:20], 0.0) == 0
    # The cut frame swallows the start of the next one, fails its CRC, and the parser rescans.
    assert bank.feed(good, 0.0) == 1 and bank.robots[1].left == 123
    assert bank.parser.rejected >= 1 and bank.parser.garbage_bytes > 0


records_st = st.builds(
    Record,
    address=st.integers(1, 4),
    left=st.integers(-1000, 1000),
    right=st.integers(-1000, 1000),
    flags=st.integers(0, 3),
    leds=st.integers(0, 255).map(leds),
)


@settings(max_examples=200, deadline=None)
@given(st.binary(max_size=400), st.binary(max_size=400))
def test_never_raises_on_arbitrary_bytes(a, b) -> None:
    bank = FirmwareBank([1, 2, 3])
    bank.feed(a, 0.0)
    bank.feed(b, 0.1)
    bank.tick(1.0)
    assert all(abs(r.left) <= 1000 and abs(r.right) <= 1000 for r in bank.robots.values())


@settings(max_examples=200, deadline=None)
@given(st.lists(records_st, min_size=1, max_size=7, unique_by=lambda r: r.address), st.data())
def test_bit_flip_or_truncation_never_moves_a_robot(records, data) -> None:
    good = frame(9, *records)
    bit = data.draw(st.integers(0, 8 * len(good) - 1))
    bad = bytearray(good)
    bad[bit // 8] ^= 1 << (bit % 8)
    cut = data.draw(st.integers(0, len(good) - 1))
    bank = FirmwareBank([1, 2, 3, 4])
    noise = data.draw(st.binary(max_size=50))
    assert bank.feed(noise + bytes(bad) + good[:cut], 0.0) == 0
    bank.tick(0.1)
    assert all(r.accepted == 0 and not r.moving for r in bank.robots.values())


def test_stream_host_reads_a_socket_and_keeps_the_watchdog_running() -> None:
    a, b = socket.socketpair()
    bank = FirmwareBank([1], watchdog=0.2)
    with StreamHost(bank, poll=0.002).start(b) as host:
        a.sendall(b"junk" + frame(1, Record(1, 400, 400)))
        end = time.monotonic() + 5.0
        while bank.robots[1].accepted == 0 and time.monotonic() < end:
            time.sleep(0.002)
        assert bank.robots[1].left == 400
        a.close()  # peer gone: the host detaches, the watchdog still fires
        end = time.monotonic() + 5.0
        while bank.robots[1].moving and time.monotonic() < end:
            time.sleep(0.002)
        r = bank.robots[1]
        assert not r.moving and 0.2 <= r.stopped_at - r.last_valid < 0.25
        assert host.consumer_errors == 0
    b.close()


def test_stream_host_waits_out_a_pty_with_no_slave_open() -> None:
    """The link closes and reopens the port: the emulator keeps reading the same pty."""
    import os

    from radio.link import SerialLink

    master, slave = os.openpty()
    name = os.ttyname(slave)
    os.close(slave)  # only the link holds the slave side, as with a real device node
    bank = FirmwareBank([1])
    with StreamHost(bank, poll=0.002).start(master) as host:
        for seq, left in ((1, 100), (2, 200)):
            with SerialLink(name) as link:
                assert link.wait_connected(1.0)
                assert link.send_tick(encode_frames([Record(1, left, 0)], seq))
                end = time.monotonic() + 5.0
                while bank.robots[1].left != left and time.monotonic() < end:
                    time.sleep(0.002)
            assert bank.robots[1].left == left
            time.sleep(0.02)  # slave closed now: the master reads EIO for a while
        assert host.consumer_errors == 0
    os.close(master)
