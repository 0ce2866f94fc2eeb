"""SSR1, the PC -> dongle -> robots wire format (docs/architecture.md section 6), byte-exact.

Frame (little-endian):

    off    size   field
    0      2      0xA5 0x5A                  sync
    2      1      1                          version
    3      1      seq                        u8, +1 per frame, wraps at 256
    4      1      n                          records in this frame, 1..7
    5      34*n   records
    5+34n  2      CRC-16/CCITT-FALSE over bytes 2 .. 4+34n (poly 0x1021, init 0xFFFF,
                  = binascii.crc_hqx(b, 0xFFFF)), little-endian

Record (34 bytes): u16 address | i16 left steps/s | i16 right steps/s | u8 flags (bit0 stop now,
bit1 LEDs valid, bits 2..7 reserved: sent as 0, ignored by the firmware) | 27 x u8 LED matrix,
3 x 3 row-major (top row first, seen from above with the robot facing up), R G B 0..255 each.

"Newer" sequence numbers: seq is newer than last when (seq - last) mod 256 is in 1..127
(serial-number arithmetic, RFC 1982 style); 0 and 128..255 are duplicates or old.
"""

from __future__ import annotations

import binascii
import struct
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from radio.wheels import clamp_steps

SYNC = b"\xa5\x5a"
VERSION = 1
HEADER_SIZE = 5  # sync (2) + version + seq + n
RECORD_SIZE = 34
CRC_SIZE = 2
MAX_RECORDS = 7
MAX_FRAME_SIZE = HEADER_SIZE + MAX_RECORDS * RECORD_SIZE + CRC_SIZE  # 245 bytes

FLAG_STOP = 0x01
FLAG_LEDS_VALID = 0x02

# One record as a numpy structured dtype: the encoder packs a whole tick in one go.
RECORD_DTYPE = np.dtype(
    [("address", "<u2"), ("left", "<i2"), ("right", "<i2"), ("flags", "u1"), ("leds", "u1", (27,))]
)
assert RECORD_DTYPE.itemsize == RECORD_SIZE


class FrameError(ValueError):
    """A byte string is not a valid SSR1 frame; ``reason`` is a short machine-readable tag
    (sync, version, count, length, crc) and the message says what was wrong."""

    def __init__(self, reason: str, message: str) -> None:
        super().__init__(f"{reason}: {message}")
        self.reason = reason


def crc16(data: bytes | bytearray | memoryview) -> int:
    """CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF, no reflection, no final xor)."""
    return binascii.crc_hqx(data, 0xFFFF)


def is_newer(seq: int, last: int | None) -> bool:
    """True when ``seq`` is newer than ``last`` in 8-bit serial arithmetic (see module doc).
    Anything is newer than ``None`` (no frame seen yet)."""
    return last is None or 1 <= (seq - last) % 256 <= 127


def frame_size(n_records: int) -> int:
    """Bytes of one frame with n records (1..7)."""
    return HEADER_SIZE + RECORD_SIZE * n_records + CRC_SIZE


def tick_size(n_robots: int) -> int:
    """Bytes one tick takes on the wire for n robots (frames of 7, the last one shorter)."""
    full, rest = divmod(n_robots, MAX_RECORDS)
    return full * frame_size(MAX_RECORDS) + (frame_size(rest) if rest else 0)


def link_load(n_robots: int, baud: int, period: float) -> float:
    """Fraction of a serial link's capacity one tick per ``period`` s uses at ``baud``
    (8N1: 10 bits on the wire per byte)."""
    return tick_size(n_robots) * 10 / baud / period


@dataclass(frozen=True, eq=False)
class Record:
    """One robot's command: address u16, left/right wheel steps/s int16, flags u8,
    leds (3, 3, 3) uint8 rows x columns x RGB."""

    address: int
    left: int
    right: int
    flags: int = FLAG_LEDS_VALID
    leds: np.ndarray = field(default_factory=lambda: np.zeros((3, 3, 3), np.uint8))

    def __post_init__(self) -> None:
        for name, lo, hi in (
            ("address", 0, 0xFFFF),
            ("left", -0x8000, 0x7FFF),
            ("right", -0x8000, 0x7FFF),
            ("flags", 0, 0xFF),
        ):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
                raise ValueError(f"Record.{name} must be an integer, got {value!r}")
            if not lo <= int(value) <= hi:
                raise ValueError(f"Record.{name} must be in {lo}..{hi}, got {value}")
            object.__setattr__(self, name, int(value))
        leds = np.asarray(self.leds)
        if leds.shape != (3, 3, 3):
            raise ValueError(f"Record.leds must have shape (3, 3, 3), got {leds.shape}")
        if leds.dtype != np.uint8:
            if leds.dtype.kind not in "iu" or leds.min() < 0 or leds.max() > 255:
                raise ValueError("Record.leds must be uint8 (integers 0..255)")
            leds = leds.astype(np.uint8)
        leds = leds.copy()
        leds.flags.writeable = False
        object.__setattr__(self, "leds", leds)

    @property
    def stop(self) -> bool:
        return bool(self.flags & FLAG_STOP)

    @property
    def leds_valid(self) -> bool:
        return bool(self.flags & FLAG_LEDS_VALID)

    def __eq__(self, other: object) -> bool:
        return (
            isinstance(other, Record)
            and (self.address, self.left, self.right, self.flags)
            == (other.address, other.left, other.right, other.flags)
            and np.array_equal(self.leds, other.leds)
        )

    def __hash__(self) -> int:
        return hash((self.address, self.left, self.right, self.flags, self.leds.tobytes()))


def pack_records(
    addresses: np.ndarray,
    left: np.ndarray,
    right: np.ndarray,
    flags: np.ndarray,
    leds: np.ndarray,
    *,
    max_wheel_steps: int | None = None,
) -> np.ndarray:
    """Build the (n,) RECORD_DTYPE array of a tick. addresses (n,) 0..65535; left/right (n,)
    steps/s (any numeric dtype; rounded, non-finite -> 0, clamped to +-max_wheel_steps, None =
    int16 range); flags (n,) or scalar u8; leds (n, 3, 3, 3) 0..255."""
    addresses = np.asarray(addresses)
    n = addresses.shape[0]
    if addresses.ndim != 1 or (n and (addresses.min() < 0 or addresses.max() > 0xFFFF)):
        raise ValueError("addresses must be an (n,) array of u16")
    leds = np.asarray(leds)
    if leds.shape != (n, 3, 3, 3):
        raise ValueError(f"leds must have shape ({n}, 3, 3, 3), got {leds.shape}")
    if leds.dtype != np.uint8 and n and (leds.min() < 0 or leds.max() > 255):
        raise ValueError("leds must be 0..255")
    flags = np.broadcast_to(np.asarray(flags), (n,))
    if n and (flags.min() < 0 or flags.max() > 0xFF):
        raise ValueError("flags must be u8")
    out = np.empty(n, RECORD_DTYPE)
    out["address"] = addresses
    out["left"] = clamp_steps(np.broadcast_to(left, (n,)), max_wheel_steps)
    out["right"] = clamp_steps(np.broadcast_to(right, (n,)), max_wheel_steps)
    out["flags"] = flags
    out["leds"] = leds.reshape(n, 27)
    return out


def encode_packed(packed: np.ndarray, first_seq: int) -> list[bytes]:
    """Frames for an (n,) RECORD_DTYPE array: 7 records per frame, seqs first_seq, +1, ...
    (mod 256)."""
    if not 0 <= first_seq <= 0xFF:
        raise ValueError(f"first_seq must be a u8, got {first_seq}")
    raw = packed.tobytes()
    frames = []
    for k, start in enumerate(range(0, len(packed), MAX_RECORDS)):
        count = min(MAX_RECORDS, len(packed) - start)
        body = (
            bytes((VERSION, (first_seq + k) & 0xFF, count))
            + raw[start * RECORD_SIZE : (start + count) * RECORD_SIZE]
        )
        frames.append(SYNC + body + struct.pack("<H", crc16(body)))
    return frames


def encode_frames(
    records: Sequence[Record], first_seq: int, *, max_wheel_steps: int | None = None
) -> list[bytes]:
    """Encode records into frames of at most 7 records; frame k has seq (first_seq + k) mod 256.
    Wheel speeds are clamped to +-max_wheel_steps (None: no clamp beyond int16)."""
    if not records:
        return []
    packed = pack_records(
        np.array([r.address for r in records]),
        np.array([r.left for r in records]),
        np.array([r.right for r in records]),
        np.array([r.flags for r in records]),
        np.stack([r.leds for r in records]),
        max_wheel_steps=max_wheel_steps,
    )
    return encode_packed(packed, first_seq)


def _unpack(body: bytes, count: int) -> list[Record]:
    arr = np.frombuffer(body, RECORD_DTYPE, count)
    return [
        Record(int(a), int(lft), int(rgt), int(f), leds.reshape(3, 3, 3))
        for a, lft, rgt, f, leds in zip(
            arr["address"], arr["left"], arr["right"], arr["flags"], arr["leds"], strict=True
        )
    ]


def decode_frame(data: bytes | bytearray | memoryview) -> tuple[int, list[Record]]:
    """Decode exactly one frame -> (seq, records). Raises FrameError naming what was wrong."""
    data = bytes(data)
    if len(data) < HEADER_SIZE + CRC_SIZE:
        raise FrameError("length", f"{len(data)} bytes is shorter than any frame")
    if data[:2] != SYNC:
        raise FrameError("sync", f"starts with {data[:2].hex()}, expected a55a")
    if data[2] != VERSION:
        raise FrameError("version", f"version {data[2]}, expected {VERSION}")
    count = data[4]
    if not 1 <= count <= MAX_RECORDS:
        raise FrameError("count", f"{count} records, expected 1..{MAX_RECORDS}")
    if len(data) != frame_size(count):
        raise FrameError("length", f"{len(data)} bytes, {count} records need {frame_size(count)}")
    (crc,) = struct.unpack_from("<H", data, len(data) - CRC_SIZE)
    expected = crc16(data[2:-CRC_SIZE])
    if crc != expected:
        raise FrameError("crc", f"CRC {crc:04x}, computed {expected:04x}")
    return data[3], _unpack(data[HEADER_SIZE:-CRC_SIZE], count)


class FrameParser:
    """Incremental SSR1 parser for a byte stream that may hold garbage, cut or corrupted frames.

    ``feed(chunk)`` returns the (seq, records) of every valid frame completed by the chunk. After
    garbage or a rejected candidate it resynchronises on the next 0xA5 0x5A. Never raises on any
    input. Counters: ``frames`` (valid), ``rejected`` (candidates with a sync that failed the
    version, count or CRC check; ``reasons`` counts them by reason), ``garbage_bytes`` (bytes
    discarded outside valid frames).
    """

    def __init__(self) -> None:
        self._buf = bytearray()
        self.frames = 0
        self.rejected = 0
        self.garbage_bytes = 0
        self.reasons: Counter[str] = Counter()

    def _reject(self, reason: str) -> None:
        # Drop only the first sync byte: a real frame may start inside the bad candidate.
        self.rejected += 1
        self.reasons[reason] += 1
        del self._buf[0]
        self.garbage_bytes += 1

    def feed(self, chunk: bytes | bytearray | memoryview) -> list[tuple[int, list[Record]]]:
        buf = self._buf
        buf += chunk
        out: list[tuple[int, list[Record]]] = []
        while True:
            start = buf.find(SYNC)
            if start < 0:
                # Keep a trailing 0xA5: it may be the first half of the next sync.
                keep = 1 if buf[-1:] == SYNC[:1] else 0
                self.garbage_bytes += len(buf) - keep
                del buf[: len(buf) - keep]
                return out
            if start:
                self.garbage_bytes += start
                del buf[:start]
            if len(buf) < HEADER_SIZE:
                return out
            if buf[2] != VERSION:
                self._reject("version")
                continue
            count = buf[4]
            if not 1 <= count <= MAX_RECORDS:
                self._reject("count")
                continue
            size = frame_size(count)
            if len(buf) < size:
                return out
            (crc,) = struct.unpack_from("<H", buf, size - CRC_SIZE)
            if crc != crc16(bytes(buf[2 : size - CRC_SIZE])):
                self._reject("crc")
                continue
            out.append((buf[3], _unpack(bytes(buf[HEADER_SIZE : size - CRC_SIZE]), count)))
            self.frames += 1
            del buf[:size]

    @property
    def pending(self) -> int:
        """Bytes held waiting for the rest of a frame (at most one frame's worth)."""
        return len(self._buf)
