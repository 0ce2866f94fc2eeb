"""Stock-robot emulators: byte streams written from the published layouts."""

from __future__ import annotations

import socket
import time

from hypothesis import given, settings
from hypothesis import strategies as st

from simrobots.epuck_emulators import Epuck1Protocol, Epuck2Protocol, Epuck2Server

# e-puck2: left 500, right -300, LED1 + body, LED2 red 100, LED8 (10, 20, 30), speaker 0
PKT2 = bytes.fromhex("800000f401d4fe116400000000000000000a141e00")


def test_epuck2_packet_fields_and_resync() -> None:
    r = Epuck2Protocol()
    assert r.feed(b"\x01\x02" + PKT2[:10]) == 0  # garbage, then half a packet
    assert r.feed(PKT2[10:] + PKT2) == 2
    assert (r.left, r.right, r.led_mask) == (500, -300, 0x11)
    assert r.rgb.tolist() == [[100, 0, 0], [0, 0, 0], [0, 0, 0], [10, 20, 30]]
    assert r.garbage_bytes == 2 and r.packets == 2


def test_epuck2_clamps_like_the_firmware() -> None:
    r = Epuck2Protocol(max_wheel_steps=1000)
    r.feed(bytes.fromhex("8000003075d08aff" + "c8" * 12 + "00"))  # +-30000
    assert (r.left, r.right, r.led_mask) == (1000, -1000, 0x3F) and r.rgb.max() == 100


def test_epuck2_server_listens_on_loopback() -> None:
    with Epuck2Server() as srv:
        with socket.create_connection(("127.0.0.1", srv.port), timeout=1.0) as s:
            s.sendall(PKT2)
            end = time.monotonic() + 5.0
            while srv.robot.packets == 0 and time.monotonic() < end:
                time.sleep(0.005)
        assert srv.robot.left == 500 and srv.connections == 1


def test_epuck1_binary_and_ascii() -> None:
    r = Epuck1Protocol()
    # two set-speed commands in one binary sequence, an unknown binary command, then 0x00
    r.feed(bytes.fromhex("bcf401d4febc0a000b00b700"))
    assert r.history == [(500, -300), (10, 11)] and r.ignored == 1
    r.feed(b"D,-200,150\r\nH\r\n")  # ASCII mode: D sets the speeds, H (help) is ignored here
    assert (r.left, r.right) == (-200, 150) and r.ignored == 2
    r.feed(bytes.fromhex("bc3075d08a00"))  # +-30000 -> motor limit
    assert (r.left, r.right) == (1000, -1000)


@settings(max_examples=200, deadline=None)
@given(st.lists(st.binary(max_size=120), max_size=5))
def test_emulators_never_raise_and_stay_within_limits(chunks) -> None:
    r2, r1 = Epuck2Protocol(), Epuck1Protocol()
    for c in chunks:
        r2.feed(c)
        r1.feed(c)
    assert abs(r2.left) <= 1000 and abs(r2.right) <= 1000 and r2.rgb.max() <= 100
    assert abs(r1.left) <= 1000 and abs(r1.right) <= 1000
