"""SSR1 codec: golden bytes written from the docs/architecture.md section 6 table, round trips,
rejection."""

from __future__ import annotations

import binascii

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from radio import ssr1
from radio.ssr1 import FrameError, FrameParser, Record, decode_frame, encode_frames

# --- golden frames, by hand from the table -------------------------------------------------
# 1 record: address 0x0102, left 776, right -776, flags 0x02 (LEDs valid),
# LEDs byte k = k (row-major r, c, channel: 9r + 3c + ch), seq 7.
# fmt: off
GOLDEN_1_BODY = (
    "01" "07" "01"                        # version 1, seq 7, n 1
    "0201" "0803" "f8fc" "02"             # u16 258, i16 776, i16 -776, flags
    "000102030405060708090a0b0c0d0e0f101112131415161718191a"  # 27 LED bytes
)
GOLDEN_1_CRC = "3c87"  # crc_hqx(body, 0xFFFF) = 0x873C, little-endian
GOLDEN_1 = "a55a" + GOLDEN_1_BODY + GOLDEN_1_CRC

# 7 records, seq 0xFF: address k, left 100k, right -100k, flags 2 (record 7: 3 = stop + LEDs),
# LEDs all 0 but the centre cell (1, 1) = (k, 2k, 3k) at byte offset (1*3 + 1)*3 = 12.
#  address  left    right   flags  LED cells (0,0)..(1,0)        (1,1)     (1,2)..(2,2)
GOLDEN_7_RECORDS = [
    "0100" "6400" "9cff" "02" "000000000000000000000000" "010203" "000000000000000000000000",
    "0200" "c800" "38ff" "02" "000000000000000000000000" "020406" "000000000000000000000000",
    "0300" "2c01" "d4fe" "02" "000000000000000000000000" "030609" "000000000000000000000000",
    "0400" "9001" "70fe" "02" "000000000000000000000000" "04080c" "000000000000000000000000",
    "0500" "f401" "0cfe" "02" "000000000000000000000000" "050a0f" "000000000000000000000000",
    "0600" "5802" "a8fd" "02" "000000000000000000000000" "060c12" "000000000000000000000000",
    "0700" "bc02" "44fd" "03" "000000000000000000000000" "070e15" "000000000000000000000000",
]
GOLDEN_7_BODY = "01ff07" + "".join(GOLDEN_7_RECORDS)
GOLDEN_7_CRC = "1c08"  # 0x081C little-endian
GOLDEN_7 = "a55a" + GOLDEN_7_BODY + GOLDEN_7_CRC
# fmt: on


def golden_records_7() -> list[Record]:
    out = []
    for k in range(1, 8):
        leds = np.zeros((3, 3, 3), np.uint8)
        leds[1, 1] = (k, 2 * k, 3 * k)
        out.append(Record(k, 100 * k, -100 * k, 3 if k == 7 else 2, leds))
    return out


def test_crc_is_ccitt_false_check_value() -> None:
    assert ssr1.crc16(b"123456789") == 0x29B1  # the catalogued CRC-16/CCITT-FALSE check


def test_golden_crcs_follow_the_table() -> None:
    # The literal CRCs above are crc_hqx over bytes 2 .. 4+34n, stored little-endian.
    for body, crc in ((GOLDEN_1_BODY, GOLDEN_1_CRC), (GOLDEN_7_BODY, GOLDEN_7_CRC)):
        assert binascii.crc_hqx(bytes.fromhex(body), 0xFFFF).to_bytes(2, "little").hex() == crc


def test_golden_one_record() -> None:
    leds = np.arange(27, dtype=np.uint8).reshape(3, 3, 3)
    frames = encode_frames([Record(0x0102, 776, -776, 0x02, leds)], 7)
    assert [f.hex() for f in frames] == [GOLDEN_1]
    assert len(frames[0]) == 41
    seq, recs = decode_frame(bytes.fromhex(GOLDEN_1))
    assert seq == 7 and recs == [Record(0x0102, 776, -776, 0x02, leds)]
    assert recs[0].leds[0, 0].tolist() == [0, 1, 2] and recs[0].leds[2, 2].tolist() == [24, 25, 26]


def test_golden_seven_records() -> None:
    frames = encode_frames(golden_records_7(), 0xFF)
    assert [f.hex() for f in frames] == [GOLDEN_7]
    assert len(frames[0]) == 5 + 7 * 34 + 2 == 245
    seq, recs = decode_frame(bytes.fromhex(GOLDEN_7))
    assert seq == 0xFF and recs == golden_records_7()
    assert recs[6].stop and recs[6].leds_valid and not recs[0].stop


def test_split_into_frames_of_seven_with_wrapping_seq() -> None:
    recs = [Record(a, 0, 0) for a in range(16)]
    frames = encode_frames(recs, 254)
    assert [len(f) for f in frames] == [245, 245, 5 + 2 * 34 + 2]
    decoded = [decode_frame(f) for f in frames]
    assert [s for s, _ in decoded] == [254, 255, 0]
    assert [r.address for _, rs in decoded for r in rs] == list(range(16))
    assert ssr1.tick_size(16) == sum(len(f) for f in frames) == 565
    assert encode_frames([], 3) == []


def test_encoder_clamps_to_the_wheel_limit() -> None:
    frames = encode_frames([Record(1, 30000, -32768)], 0, max_wheel_steps=1000)
    _, (rec,) = decode_frame(frames[0])
    assert (rec.left, rec.right) == (1000, -1000)
    packed = ssr1.pack_records(
        np.array([1, 2]), np.array([1e9, np.nan]), np.array([-5.4, 999.6]), 2,
        np.zeros((2, 3, 3, 3), np.uint8), max_wheel_steps=1000,
    )  # fmt: skip
    assert packed["left"].tolist() == [1000, 0] and packed["right"].tolist() == [-5, 1000]


@pytest.mark.parametrize(
    "kwargs",
    [
        {"address": 65536, "left": 0, "right": 0},
        {"address": -1, "left": 0, "right": 0},
        {"address": 1, "left": 32768, "right": 0},
        {"address": 1, "left": 0, "right": -32769},
        {"address": 1, "left": 0, "right": 0, "flags": 256},
        {"address": 1, "left": 0.5, "right": 0},
        {"address": 1, "left": 0, "right": 0, "leds": np.zeros((3, 3))},
        {"address": 1, "left": 0, "right": 0, "leds": np.full((3, 3, 3), 300)},
    ],
)
def test_record_validation(kwargs) -> None:
    with pytest.raises(ValueError):
        Record(**kwargs)


@pytest.mark.parametrize(
    "mutate, reason",
    [
        (lambda b: b[:-1], "length"),
        (lambda b: b + b"\x00", "length"),
        (lambda b: b"\x5a\xa5" + b[2:], "sync"),
        (lambda b: b[:2] + b"\x02" + b[3:], "version"),
        (lambda b: b[:4] + b"\x00" + b[5:], "count"),
        (lambda b: b[:4] + b"\x08" + b[5:], "count"),
        (lambda b: b[:4] + b"\x02" + b[5:], "length"),
        (lambda b: b[:10] + bytes([b[10] ^ 1]) + b[11:], "crc"),
        (lambda b: b[:-1] + bytes([b[-1] ^ 0x80]), "crc"),
        (lambda b: b"", "length"),
    ],
)
def test_decoder_rejects_with_reason(mutate, reason) -> None:
    good = bytes.fromhex(GOLDEN_1)
    with pytest.raises(FrameError) as e:
        decode_frame(mutate(good))
    assert e.value.reason == reason and str(e.value).startswith(reason)


def test_seq_newer_with_wraparound() -> None:
    assert ssr1.is_newer(0, None)
    assert ssr1.is_newer(1, 0) and ssr1.is_newer(127, 0) and not ssr1.is_newer(128, 0)
    assert ssr1.is_newer(0, 255) and ssr1.is_newer(5, 250) and not ssr1.is_newer(250, 5)
    assert not ssr1.is_newer(9, 9)


def test_parser_resynchronises_after_garbage() -> None:
    f1, f7 = bytes.fromhex(GOLDEN_1), bytes.fromhex(GOLDEN_7)
    p = FrameParser()
    stream = b"\x00\xa5\xa5garbage\xa5\x5a\x09" + f1 + b"\xa5" + f7 + b"\xff" * 3
    out = []
    for i in range(0, len(stream), 5):  # arbitrary chunking
        out += p.feed(stream[i : i + 5])
    assert [s for s, _ in out] == [7, 0xFF]
    assert p.frames == 2 and p.rejected == 1 and p.reasons["version"] == 1
    assert p.garbage_bytes == len(stream) - len(f1) - len(f7)


# --- property tests --------------------------------------------------------------------------

records_st = st.builds(
    Record,
    address=st.integers(0, 0xFFFF),
    left=st.integers(-0x8000, 0x7FFF),
    right=st.integers(-0x8000, 0x7FFF),
    flags=st.integers(0, 0xFF),
    leds=st.binary(min_size=27, max_size=27).map(
        lambda b: np.frombuffer(b, np.uint8).reshape(3, 3, 3)
    ),
)


@settings(max_examples=150, deadline=None)
@given(st.lists(records_st, min_size=1, max_size=30), st.integers(0, 255))
def test_round_trip(records, first_seq) -> None:
    frames = encode_frames(records, first_seq)
    assert len(frames) == -(-len(records) // 7)
    back = [decode_frame(f) for f in frames]
    assert [s for s, _ in back] == [(first_seq + k) % 256 for k in range(len(frames))]
    assert [r for _, rs in back for r in rs] == records
    parsed = FrameParser().feed(b"".join(frames))
    assert [r for _, rs in parsed for r in rs] == records


@settings(max_examples=300, deadline=None)
@given(st.binary(max_size=600))
def test_decode_and_parse_never_raise_on_arbitrary_bytes(data) -> None:
    try:
        decode_frame(data)
    except FrameError:
        pass
    p = FrameParser()
    p.feed(data)
    assert p.pending <= ssr1.MAX_FRAME_SIZE


@settings(max_examples=200, deadline=None)
@given(st.lists(records_st, min_size=1, max_size=7), st.data())
def test_truncation_and_bit_flips_are_never_acted_on(records, data) -> None:
    (frame,) = encode_frames(records, 42)
    cut = data.draw(st.integers(0, len(frame) - 1))
    with pytest.raises(FrameError):
        decode_frame(frame[:cut])
    assert FrameParser().feed(frame[:cut]) == []
    bit = data.draw(st.integers(0, 8 * len(frame) - 1))
    flipped = bytearray(frame)
    flipped[bit // 8] ^= 1 << (bit % 8)
    with pytest.raises(FrameError):
        decode_frame(bytes(flipped))
    # In a stream: the corrupted frame is dropped, the good one after it still comes through.
    p = FrameParser()
    out = p.feed(bytes(flipped) + frame)
    assert [(s, rs) for s, rs in out] == [(42, records)]
