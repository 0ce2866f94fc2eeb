"""Bus payloads: one frozen dataclass per message, packed little-endian binary
(docs/architecture.md section 7).

Every payload starts with a 4-byte ASCII magic and a u16 version (``VERSION``), then a fixed
header, then (for the per-robot messages) a packed array of fixed-size records. There is no
padding anywhere. The byte-by-byte layout of every message is in ``docs/bus.md``; the constants
here (``*_HEADER`` struct formats and ``*_RECORD`` numpy dtypes) are that layout, so a reader in
any language only needs the document.

``encode()`` returns ``bytes``; ``decode(data)`` accepts any bytes-like object and raises
:class:`PayloadError` (a ``ValueError``) naming the message and what was wrong: wrong magic,
wrong version, truncated or trailing bytes, a count that does not match the length, non-finite
numbers where they matter (poses of valid robots, commands, stamps), duplicate robot ids, bad
UTF-8, out-of-range indices. Decoding never raises anything else.

Array layouts (one robot order throughout a message):
    ids (n,) uint16, poses (n, 3) float64 [x m, y m, theta rad], v (n,) m/s, w (n,) rad/s,
    leds (n, 3, 3, 3) uint8 rows x columns x RGB (as radio SSR1), image (H, W) uint8.
Floats travel as f32 on the wire except stamps and times (f64); decoded arrays are float64.
"""

from __future__ import annotations

import dataclasses
import math
import struct
from dataclasses import dataclass, field
from typing import Any, ClassVar, Self

import numpy as np

VERSION = 1
"""The payload version every message in this module writes and accepts."""


class PayloadError(ValueError):
    """A payload that does not parse; the message says which message type and why."""


# --------------------------------------------------------------------------------------------
# Layouts. Header formats start with the magic (4s) and version (H).

POSES_MAGIC = b"SSPO"
POSES_HEADER = struct.Struct("<4sHIId")  # magic, version, count, frame, stamp -> 22 bytes
POSES_RECORD = np.dtype(
    [("id", "<u2"), ("x", "<f4"), ("y", "<f4"), ("theta", "<f4"), ("age", "<f4"), ("flags", "u1")]
)  # 19 bytes
POSE_VALID = 0x01
POSE_LOCKED = 0x02

COMMANDS_MAGIC = b"SSCM"
COMMANDS_HEADER = struct.Struct("<4sHIId")  # magic, version, count, tick, stamp -> 22 bytes
COMMANDS_RECORD = np.dtype(
    [("id", "<u2"), ("v", "<f4"), ("w", "<f4"), ("leds", "u1", (27,))]
)  # 37 bytes

FRAME_MAGIC = b"SSFR"
FRAME_HEADER = struct.Struct("<4sHIIId")  # magic, version, width, height, frame, stamp -> 26 bytes

GOALS_MAGIC = b"SSGO"
GOALS_HEADER = struct.Struct("<4sHIdiII")  # magic, version, tick, stamp, step, goals, robots: 30
GOALS_GOAL = np.dtype(
    [("x", "<f4"), ("y", "<f4"), ("rgb", "u1", (3,)), ("pattern", "<u2")]
)  # 13 bytes
GOALS_ROBOT = np.dtype([("id", "<u2"), ("goal", "<i4")])  # 6 bytes

CLOCK_MAGIC = b"SSCK"
CLOCK_HEADER = struct.Struct("<4sHQddI")  # magic, version, tick, time, period, frame -> 34 bytes

SHOW_REQUEST_MAGIC = b"SSSC"
SHOW_REQUEST_HEADER = struct.Struct("<4sHBiI")  # magic, version, command, step, text len: 15
SHOW_REPLY_MAGIC = b"SSSR"
SHOW_REPLY_HEADER = struct.Struct("<4sHBBiIHHI")  # ..., ok, state, step, steps, 3 lengths: 24

PATTERNS_MAGIC = b"SSPT"
PATTERNS_HEADER = struct.Struct("<4sHIiI")  # magic, version, tick, step, pattern count -> 18
PATTERNS_PATTERN = struct.Struct("<3BI")  # r, g, b, polyline count -> 7 bytes
PATTERNS_POLYLINE = struct.Struct("<BI")  # closed, point count -> 5 bytes, then count x (f32, f32)
PATTERNS_POINT = np.dtype([("x", "<f4"), ("y", "<f4")])

OBSTACLES_MAGIC = b"SSOB"
OBSTACLES_HEADER = struct.Struct("<4sHId")  # magic, version, count, stamp -> 18 bytes
OBSTACLES_RECORD = np.dtype(
    [("id", "<u2"), ("x", "<f4"), ("y", "<f4"), ("vx", "<f4"), ("vy", "<f4"), ("radius", "<f4")]
)  # 22 bytes

NO_GOAL = -1
"""GoalsMsg.assignment value of a robot without a goal."""
NO_STEP = -1
"""Step index when no show step is active."""


# --------------------------------------------------------------------------------------------
# Helpers


def _view(data: Any) -> memoryview:
    try:
        view = memoryview(data)
    except TypeError:
        raise PayloadError(f"payload must be bytes-like, got {type(data).__name__}") from None
    if view.ndim != 1 or view.itemsize != 1:
        view = view.cast("B")
    return view


def _header(name: str, data: Any, magic: bytes, header: struct.Struct) -> tuple[memoryview, tuple]:
    """Check magic, version and minimum length; return the view and the unpacked header."""
    view = _view(data)
    if len(view) < 6:
        raise PayloadError(f"{name}: {len(view)} bytes, shorter than magic + version (6)")
    got_magic = bytes(view[:4])
    if got_magic != magic:
        raise PayloadError(f"{name}: wrong magic {got_magic!r}, expected {magic!r}")
    version = int.from_bytes(view[4:6], "little")
    if version != VERSION:
        raise PayloadError(f"{name}: unsupported version {version}, this reader knows {VERSION}")
    if len(view) < header.size:
        raise PayloadError(f"{name}: truncated header: {len(view)} bytes, need {header.size}")
    return view, header.unpack_from(view, 0)


def _expect_length(name: str, view: memoryview, expected: int, what: str) -> None:
    if len(view) != expected:
        kind = "truncated" if len(view) < expected else "trailing bytes"
        raise PayloadError(f"{name}: {kind}: {len(view)} bytes, {what} needs {expected}")


def _finite_stamp(name: str, label: str, value: float) -> None:
    if not math.isfinite(value):
        raise PayloadError(f"{name}: {label} is not finite ({value})")


def _unique_ids(name: str, ids: np.ndarray) -> None:
    if ids.size > 1 and np.unique(ids).size != ids.size:
        raise PayloadError(f"{name}: duplicate robot ids")


def _as(value: Any, dtype: Any, shape: tuple[int, ...], label: str) -> np.ndarray:
    """Coerce a constructor argument to a read-only array of the given dtype and shape."""
    arr = np.array(value, dtype=dtype, copy=True)
    if arr.shape != shape:
        raise ValueError(f"{label}: expected shape {shape}, got {arr.shape}")
    arr.flags.writeable = False
    return arr


_F32_MAX = float(np.finfo(np.float32).max)


def _f32_ok(arr: np.ndarray) -> np.ndarray:
    """Elementwise: finite and representable as a finite f32 (what the wire carries)."""
    with np.errstate(invalid="ignore"):
        return np.isfinite(arr) & (np.abs(arr) <= _F32_MAX)


def _check_stamp(value: float, label: str = "stamp") -> float:
    value = float(value)
    if not math.isfinite(value):
        raise ValueError(f"{label}: must be finite, got {value}")
    return value


def _uint(value: int, bits: int, label: str) -> int:
    value = int(value)
    if not 0 <= value < (1 << bits):
        raise ValueError(f"{label}: must fit in u{bits}, got {value}")
    return value


def _text(name: str, view: memoryview, start: int, length: int, label: str) -> str:
    try:
        return bytes(view[start : start + length]).decode("utf-8")
    except UnicodeDecodeError as e:
        raise PayloadError(f"{name}: {label} is not valid UTF-8 ({e.reason})") from None


class _Message:
    """Field-wise equality that understands numpy arrays (dataclass eq would not)."""

    def __eq__(self, other: object) -> bool:
        if type(other) is not type(self):
            return NotImplemented
        for f in dataclasses.fields(self):  # type: ignore[arg-type]
            a, b = getattr(self, f.name), getattr(other, f.name)
            if isinstance(a, np.ndarray):
                if a.shape != b.shape or not np.array_equal(a, b, equal_nan=a.dtype.kind == "f"):
                    return False
            elif a != b:
                return False
        return True

    __hash__ = None  # type: ignore[assignment]


def _set(obj: Any, **values: Any) -> None:
    for k, v in values.items():
        object.__setattr__(obj, k, v)


# --------------------------------------------------------------------------------------------
# Poses SSPO


@dataclass(frozen=True, eq=False)
class PosesMsg(_Message):
    """Tracked robot poses of one camera frame (tracker -> planner, monitor).

    frame: camera frame number (u32); stamp: capture time, s (sim time in simulation);
    ids (n,) uint16; poses (n, 3) float64 [x, y, theta] in arena metres / radians;
    age (n,) float64 seconds since the robot was last seen (0 when seen in this frame);
    valid (n,) bool (pose usable); locked (n,) bool (id confirmed by its LED code).
    """

    frame: int
    stamp: float
    ids: np.ndarray
    poses: np.ndarray
    age: np.ndarray
    valid: np.ndarray
    locked: np.ndarray

    MAGIC: ClassVar[bytes] = POSES_MAGIC

    def __post_init__(self) -> None:
        n = np.asarray(self.ids).shape[0] if np.ndim(self.ids) == 1 else -1
        if n < 0:
            raise ValueError(f"ids: expected shape (n,), got {np.shape(self.ids)}")
        _set(
            self,
            frame=_uint(self.frame, 32, "frame"),
            stamp=float(self.stamp),
            ids=_as(self.ids, np.uint16, (n,), "ids"),
            poses=_as(self.poses, np.float64, (n, 3), "poses"),
            age=_as(self.age, np.float64, (n,), "age"),
            valid=_as(self.valid, bool, (n,), "valid"),
            locked=_as(self.locked, bool, (n,), "locked"),
        )
        _check_stamp(self.stamp)
        ok = _f32_ok(self.poses).all(axis=1) & _f32_ok(self.age)
        if np.any(self.valid & ~ok):
            raise ValueError("poses: a valid robot has a non-finite (or > f32) pose or age")

    def __len__(self) -> int:
        return int(self.ids.shape[0])

    def encode(self) -> bytes:
        rec = np.empty(len(self), POSES_RECORD)
        rec["id"] = self.ids
        rec["x"] = self.poses[:, 0]
        rec["y"] = self.poses[:, 1]
        rec["theta"] = self.poses[:, 2]
        rec["age"] = self.age
        rec["flags"] = self.valid * POSE_VALID | self.locked * POSE_LOCKED
        head = POSES_HEADER.pack(POSES_MAGIC, VERSION, len(self), self.frame, self.stamp)
        return head + rec.tobytes()

    @classmethod
    def decode(cls, data: Any) -> Self:
        name = "poses"
        view, (_, _, count, frame, stamp) = _header(name, data, POSES_MAGIC, POSES_HEADER)
        need = POSES_HEADER.size + count * POSES_RECORD.itemsize
        _expect_length(name, view, need, f"count {count}")
        _finite_stamp(name, "stamp", stamp)
        rec = np.frombuffer(view, POSES_RECORD, count, POSES_HEADER.size)
        ids = rec["id"]
        _unique_ids(name, ids)
        poses = np.stack([rec["x"], rec["y"], rec["theta"]], axis=1).astype(np.float64)
        age = rec["age"].astype(np.float64)
        valid = (rec["flags"] & POSE_VALID) != 0
        bad = valid & ~(np.isfinite(poses).all(axis=1) & np.isfinite(age))
        if bad.any():
            raise PayloadError(
                f"{name}: robot {int(ids[bad][0])} is valid but has a non-finite pose"
            )
        locked = (rec["flags"] & POSE_LOCKED) != 0
        return cls(frame, stamp, ids, poses, age, valid, locked)


# --------------------------------------------------------------------------------------------
# Commands SSCM


@dataclass(frozen=True, eq=False)
class CommandsMsg(_Message):
    """Wheel and LED commands of one control tick (planner -> radio, and the lockstep barrier).

    tick: control tick (u32); stamp: time the tick was computed for, s;
    ids (n,) uint16; v (n,) float64 m/s forward; w (n,) float64 rad/s CCW;
    leds (n, 3, 3, 3) uint8, 3x3 matrix row-major x RGB (radio SSR1 order).
    """

    tick: int
    stamp: float
    ids: np.ndarray
    v: np.ndarray
    w: np.ndarray
    leds: np.ndarray

    MAGIC: ClassVar[bytes] = COMMANDS_MAGIC

    def __post_init__(self) -> None:
        if np.ndim(self.ids) != 1:
            raise ValueError(f"ids: expected shape (n,), got {np.shape(self.ids)}")
        n = np.shape(self.ids)[0]
        _set(
            self,
            tick=_uint(self.tick, 32, "tick"),
            stamp=float(self.stamp),
            ids=_as(self.ids, np.uint16, (n,), "ids"),
            v=_as(self.v, np.float64, (n,), "v"),
            w=_as(self.w, np.float64, (n,), "w"),
            leds=_as(self.leds, np.uint8, (n, 3, 3, 3), "leds"),
        )
        _check_stamp(self.stamp)
        if not (_f32_ok(self.v).all() and _f32_ok(self.w).all()):
            raise ValueError("v, w: must be finite (and fit an f32)")

    def __len__(self) -> int:
        return int(self.ids.shape[0])

    def encode(self) -> bytes:
        rec = np.empty(len(self), COMMANDS_RECORD)
        rec["id"] = self.ids
        rec["v"] = self.v
        rec["w"] = self.w
        rec["leds"] = self.leds.reshape(len(self), 27)
        head = COMMANDS_HEADER.pack(COMMANDS_MAGIC, VERSION, len(self), self.tick, self.stamp)
        return head + rec.tobytes()

    @classmethod
    def decode(cls, data: Any) -> Self:
        name = "commands"
        view, (_, _, count, tick, stamp) = _header(name, data, COMMANDS_MAGIC, COMMANDS_HEADER)
        need = COMMANDS_HEADER.size + count * COMMANDS_RECORD.itemsize
        _expect_length(name, view, need, f"count {count}")
        _finite_stamp(name, "stamp", stamp)
        rec = np.frombuffer(view, COMMANDS_RECORD, count, COMMANDS_HEADER.size)
        ids = rec["id"]
        _unique_ids(name, ids)
        v = rec["v"].astype(np.float64)
        w = rec["w"].astype(np.float64)
        bad = ~(np.isfinite(v) & np.isfinite(w))
        if bad.any():
            raise PayloadError(f"{name}: robot {int(ids[bad][0])} has a non-finite v or w")
        return cls(tick, stamp, ids, v, w, rec["leds"].reshape(count, 3, 3, 3))


# --------------------------------------------------------------------------------------------
# Frames SSFR


@dataclass(frozen=True, eq=False)
class FrameMsg(_Message):
    """One monochrome camera frame (camera node / simrobots -> tracker, monitor).

    frame: frame number (u32); stamp: capture time, s; image (H, W) uint8, row-major, top row
    first. The decoded image is a read-only view into the payload buffer (no copy).
    """

    frame: int
    stamp: float
    image: np.ndarray

    MAGIC: ClassVar[bytes] = FRAME_MAGIC

    def __post_init__(self) -> None:
        image = np.asarray(self.image)
        if image.ndim != 2 or image.dtype != np.uint8:
            raise ValueError(f"image: expected (H, W) uint8, got {image.shape} {image.dtype}")
        _set(
            self, frame=_uint(self.frame, 32, "frame"), stamp=_check_stamp(self.stamp), image=image
        )

    def encode(self) -> bytes:
        h, w = self.image.shape
        head = FRAME_HEADER.pack(FRAME_MAGIC, VERSION, w, h, self.frame, self.stamp)
        # one copy: join reads the pixels straight from the array's buffer
        return b"".join((head, memoryview(np.ascontiguousarray(self.image)).cast("B")))

    def encode_into(self, buffer: Any) -> int:
        """Write the payload into a writable buffer (e.g. shared memory); returns its size."""
        h, w = self.image.shape
        size = FRAME_HEADER.size + h * w
        out = np.frombuffer(buffer, np.uint8, size)
        FRAME_HEADER.pack_into(out, 0, FRAME_MAGIC, VERSION, w, h, self.frame, self.stamp)
        out[FRAME_HEADER.size :].reshape(h, w)[...] = self.image
        return size

    @property
    def size(self) -> int:
        """Encoded size in bytes."""
        return FRAME_HEADER.size + self.image.size

    @classmethod
    def decode(cls, data: Any) -> Self:
        name = "frame"
        view, (_, _, width, height, frame, stamp) = _header(name, data, FRAME_MAGIC, FRAME_HEADER)
        if width == 0 or height == 0:
            raise PayloadError(f"{name}: empty image {width}x{height}")
        need = FRAME_HEADER.size + width * height
        _expect_length(name, view, need, f"a {width}x{height} image")
        _finite_stamp(name, "stamp", stamp)
        image = np.frombuffer(view, np.uint8, width * height, FRAME_HEADER.size)
        return cls(frame, stamp, image.reshape(height, width))


# --------------------------------------------------------------------------------------------
# Goals SSGO


@dataclass(frozen=True, eq=False)
class GoalsMsg(_Message):
    """Goals of the current show step and the robot -> goal assignment (planner -> monitor).

    tick: control tick (u32); stamp: s; step: show step index (NO_STEP = none);
    positions (m, 2) float64 goal positions, m; colors (m, 3) uint8 RGB of each goal's pattern;
    pattern (m,) uint16 index of the goal's pattern within the step;
    ids (n,) uint16 robots; assignment (n,) int32 goal index per robot (NO_GOAL = none).
    """

    tick: int
    stamp: float
    step: int
    positions: np.ndarray
    colors: np.ndarray
    pattern: np.ndarray
    ids: np.ndarray
    assignment: np.ndarray

    MAGIC: ClassVar[bytes] = GOALS_MAGIC

    def __post_init__(self) -> None:
        positions = np.asarray(self.positions, dtype=np.float64)
        if positions.ndim != 2 or positions.shape[1] != 2:
            raise ValueError(f"positions: expected (m, 2), got {positions.shape}")
        if np.ndim(self.ids) != 1:
            raise ValueError(f"ids: expected shape (n,), got {np.shape(self.ids)}")
        m, n = positions.shape[0], np.shape(self.ids)[0]
        assignment = _as(self.assignment, np.int32, (n,), "assignment")
        if np.any((assignment < NO_GOAL) | (assignment >= m)):
            raise ValueError(f"assignment: indices must be in [-1, {m})")
        step = int(self.step)
        if not NO_STEP <= step < 2**31:
            raise ValueError(f"step: must be >= -1, got {step}")
        _set(
            self,
            tick=_uint(self.tick, 32, "tick"),
            stamp=float(self.stamp),
            step=step,
            positions=_as(positions, np.float64, (m, 2), "positions"),
            colors=_as(self.colors, np.uint8, (m, 3), "colors"),
            pattern=_as(self.pattern, np.uint16, (m,), "pattern"),
            ids=_as(self.ids, np.uint16, (n,), "ids"),
            assignment=assignment,
        )
        _check_stamp(self.stamp)
        if not _f32_ok(self.positions).all():
            raise ValueError("positions: must be finite (and fit an f32)")

    def encode(self) -> bytes:
        m, n = self.positions.shape[0], self.ids.shape[0]
        goals = np.empty(m, GOALS_GOAL)
        goals["x"] = self.positions[:, 0]
        goals["y"] = self.positions[:, 1]
        goals["rgb"] = self.colors
        goals["pattern"] = self.pattern
        robots = np.empty(n, GOALS_ROBOT)
        robots["id"] = self.ids
        robots["goal"] = self.assignment
        head = GOALS_HEADER.pack(GOALS_MAGIC, VERSION, self.tick, self.stamp, self.step, m, n)
        return head + goals.tobytes() + robots.tobytes()

    @classmethod
    def decode(cls, data: Any) -> Self:
        name = "goals"
        view, (_, _, tick, stamp, step, m, n) = _header(name, data, GOALS_MAGIC, GOALS_HEADER)
        need = GOALS_HEADER.size + m * GOALS_GOAL.itemsize + n * GOALS_ROBOT.itemsize
        _expect_length(name, view, need, f"{m} goals and {n} robots")
        _finite_stamp(name, "stamp", stamp)
        if step < NO_STEP:
            raise PayloadError(f"{name}: step {step} < -1")
        goals = np.frombuffer(view, GOALS_GOAL, m, GOALS_HEADER.size)
        robots = np.frombuffer(view, GOALS_ROBOT, n, GOALS_HEADER.size + m * GOALS_GOAL.itemsize)
        positions = np.stack([goals["x"], goals["y"]], axis=1).astype(np.float64)
        if not np.isfinite(positions).all():
            raise PayloadError(f"{name}: non-finite goal position")
        _unique_ids(name, robots["id"])
        assignment = robots["goal"]
        if np.any((assignment < NO_GOAL) | (assignment >= m)):
            raise PayloadError(f"{name}: assignment index outside [-1, {m})")
        return cls(
            tick, stamp, step, positions, goals["rgb"], goals["pattern"], robots["id"], assignment
        )


# --------------------------------------------------------------------------------------------
# Clock SSCK


@dataclass(frozen=True, eq=False)
class ClockMsg(_Message):
    """One control tick of simulated time (simrobots -> all).

    tick: control tick number (u64); time: simulated time of the tick, s; control_period: s;
    frame: number of the last camera frame published before this tick (u32) -- in lockstep a
    planner answers tick k once it has poses of a frame >= this (see swarmstage.lockstep).
    """

    tick: int
    time: float
    control_period: float
    frame: int = 0

    MAGIC: ClassVar[bytes] = CLOCK_MAGIC

    def __post_init__(self) -> None:
        if not math.isfinite(self.time):
            raise ValueError(f"time: must be finite, got {self.time}")
        if not (math.isfinite(self.control_period) and self.control_period > 0):
            raise ValueError(f"control_period: must be finite and > 0, got {self.control_period}")
        _set(
            self,
            tick=_uint(self.tick, 64, "tick"),
            time=float(self.time),
            control_period=float(self.control_period),
            frame=_uint(self.frame, 32, "frame"),
        )

    def encode(self) -> bytes:
        return CLOCK_HEADER.pack(
            CLOCK_MAGIC, VERSION, self.tick, self.time, self.control_period, self.frame
        )

    @classmethod
    def decode(cls, data: Any) -> Self:
        name = "clock"
        view, (_, _, tick, t, period, frame) = _header(name, data, CLOCK_MAGIC, CLOCK_HEADER)
        _expect_length(name, view, CLOCK_HEADER.size, "the clock")
        _finite_stamp(name, "time", t)
        if not (math.isfinite(period) and period > 0):
            raise PayloadError(f"{name}: control period must be finite and > 0, got {period}")
        return cls(tick, t, period, frame)


# --------------------------------------------------------------------------------------------
# Show control SSSC (request) / SSSR (reply), the queryable swarmstage/<arena>/show

SHOW_COMMANDS = ("status", "next", "goto", "load", "stop")
"""Show request commands by their wire code (the index)."""
SHOW_STATES = ("idle", "moving", "holding", "stopped", "finished")
"""Show states by their wire code: no show loaded / moving to the step's goals / converged and
holding / stopped by the operator (robots halted) / past the last step."""


@dataclass(frozen=True, eq=False)
class ShowRequest(_Message):
    """An operator request to the planner's show queryable.

    command: one of SHOW_COMMANDS; step: the target step index for "goto" (else 0);
    text: for "load", a show name (config/shows/NAME.toml) or the full TOML text of a show
    (empty for the other commands).
    """

    command: str
    step: int = 0
    text: str = ""

    MAGIC: ClassVar[bytes] = SHOW_REQUEST_MAGIC

    def __post_init__(self) -> None:
        if self.command not in SHOW_COMMANDS:
            raise ValueError(f"command: must be one of {SHOW_COMMANDS}, got {self.command!r}")
        step = int(self.step)
        if self.command == "goto" and not 0 <= step < 2**31:
            raise ValueError(f"step: goto needs a step index >= 0, got {step}")
        if self.command == "load" and not self.text:
            raise ValueError("text: load needs a show name or TOML text")
        if self.command != "load" and self.text:
            raise ValueError(f"text: only 'load' carries text, not {self.command!r}")
        _set(self, step=step if self.command == "goto" else 0)

    def encode(self) -> bytes:
        text = self.text.encode("utf-8")
        code = SHOW_COMMANDS.index(self.command)
        head = SHOW_REQUEST_HEADER.pack(SHOW_REQUEST_MAGIC, VERSION, code, self.step, len(text))
        return head + text

    @classmethod
    def decode(cls, data: Any) -> Self:
        name = "show request"
        view, (_, _, code, step, length) = _header(
            name, data, SHOW_REQUEST_MAGIC, SHOW_REQUEST_HEADER
        )
        _expect_length(name, view, SHOW_REQUEST_HEADER.size + length, f"text length {length}")
        if code >= len(SHOW_COMMANDS):
            raise PayloadError(f"{name}: unknown command code {code}")
        text = _text(name, view, SHOW_REQUEST_HEADER.size, length, "text")
        try:
            return cls(SHOW_COMMANDS[code], step, text)
        except ValueError as e:
            raise PayloadError(f"{name}: {e}") from None


@dataclass(frozen=True, eq=False)
class ShowReply(_Message):
    """The planner's answer to a ShowRequest: the show state after the request.

    ok: the request was carried out; state: one of SHOW_STATES; show: the show's name ("" when
    none); step: current step index (NO_STEP when none); steps: number of steps in the show;
    step_name: the current step's name; message: why a request failed, or a note.
    """

    ok: bool
    state: str
    show: str = ""
    step: int = NO_STEP
    steps: int = 0
    step_name: str = ""
    message: str = ""

    MAGIC: ClassVar[bytes] = SHOW_REPLY_MAGIC

    def __post_init__(self) -> None:
        if self.state not in SHOW_STATES:
            raise ValueError(f"state: must be one of {SHOW_STATES}, got {self.state!r}")
        step = int(self.step)
        if not NO_STEP <= step < 2**31:
            raise ValueError(f"step: must be >= -1, got {step}")
        for label in ("show", "step_name"):
            if len(getattr(self, label).encode("utf-8")) > 0xFFFF:
                raise ValueError(f"{label}: longer than 65535 bytes")
        _set(self, ok=bool(self.ok), step=step, steps=_uint(self.steps, 32, "steps"))

    def encode(self) -> bytes:
        show, step_name, message = (
            s.encode("utf-8") for s in (self.show, self.step_name, self.message)
        )
        head = SHOW_REPLY_HEADER.pack(
            SHOW_REPLY_MAGIC,
            VERSION,
            int(self.ok),
            SHOW_STATES.index(self.state),
            self.step,
            self.steps,
            len(show),
            len(step_name),
            len(message),
        )
        return head + show + step_name + message

    @classmethod
    def decode(cls, data: Any) -> Self:
        name = "show reply"
        view, (_, _, ok, state, step, steps, ls, ln, lm) = _header(
            name, data, SHOW_REPLY_MAGIC, SHOW_REPLY_HEADER
        )
        _expect_length(name, view, SHOW_REPLY_HEADER.size + ls + ln + lm, "the text lengths")
        if ok > 1:
            raise PayloadError(f"{name}: ok must be 0 or 1, got {ok}")
        if state >= len(SHOW_STATES):
            raise PayloadError(f"{name}: unknown state code {state}")
        if step < NO_STEP:
            raise PayloadError(f"{name}: step {step} < -1")
        at = SHOW_REPLY_HEADER.size
        show = _text(name, view, at, ls, "show name")
        step_name = _text(name, view, at + ls, ln, "step name")
        message = _text(name, view, at + ls + ln, lm, "message")
        return cls(bool(ok), SHOW_STATES[state], show, step, steps, step_name, message)


# --------------------------------------------------------------------------------------------
# Patterns SSPT


@dataclass(frozen=True, eq=False)
class PatternOutline(_Message):
    """The outline of one pattern: its RGB colour and polylines ((k, 2) float64 metres each,
    ``closed[i]`` meaning the last point joins the first)."""

    color: tuple[int, int, int]
    polylines: tuple[np.ndarray, ...] = field(default=())
    closed: tuple[bool, ...] = field(default=())

    def __post_init__(self) -> None:
        color = tuple(int(c) for c in self.color)
        if len(color) != 3 or not all(0 <= c <= 255 for c in color):
            raise ValueError(f"color: expected 3 values 0..255, got {self.color!r}")
        lines = []
        for i, line in enumerate(self.polylines):
            arr = (
                np.array(line, dtype=np.float64).reshape(-1, 2)
                if np.size(line) == 0
                else np.array(line, dtype=np.float64)
            )
            if arr.ndim != 2 or arr.shape[1] != 2:
                raise ValueError(f"polylines[{i}]: expected (k, 2), got {arr.shape}")
            if not _f32_ok(arr).all():
                raise ValueError(f"polylines[{i}]: points must be finite (and fit an f32)")
            arr.flags.writeable = False
            lines.append(arr)
        closed = tuple(bool(c) for c in self.closed) if self.closed else (False,) * len(lines)
        if len(closed) != len(lines):
            raise ValueError(f"closed: {len(closed)} flags for {len(lines)} polylines")
        _set(self, color=color, polylines=tuple(lines), closed=closed)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, PatternOutline):
            return NotImplemented
        return (
            self.color == other.color
            and self.closed == other.closed
            and len(self.polylines) == len(other.polylines)
            and all(
                a.shape == b.shape and np.array_equal(a, b)
                for a, b in zip(self.polylines, other.polylines, strict=True)
            )
        )


@dataclass(frozen=True, eq=False)
class PatternsMsg(_Message):
    """The outlines of the current show step's patterns (planner -> monitor), sent when the
    step changes. tick: control tick (u32); step: show step index (NO_STEP = none)."""

    tick: int
    step: int
    patterns: tuple[PatternOutline, ...] = ()

    MAGIC: ClassVar[bytes] = PATTERNS_MAGIC

    def __post_init__(self) -> None:
        step = int(self.step)
        if not NO_STEP <= step < 2**31:
            raise ValueError(f"step: must be >= -1, got {step}")
        _set(self, tick=_uint(self.tick, 32, "tick"), step=step, patterns=tuple(self.patterns))

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, PatternsMsg):
            return NotImplemented
        return (self.tick, self.step, self.patterns) == (other.tick, other.step, other.patterns)

    def encode(self) -> bytes:
        parts = [
            PATTERNS_HEADER.pack(PATTERNS_MAGIC, VERSION, self.tick, self.step, len(self.patterns))
        ]
        for p in self.patterns:
            parts.append(PATTERNS_PATTERN.pack(*p.color, len(p.polylines)))
            for line, closed in zip(p.polylines, p.closed, strict=True):
                parts.append(PATTERNS_POLYLINE.pack(int(closed), line.shape[0]))
                pts = np.empty(line.shape[0], PATTERNS_POINT)
                pts["x"], pts["y"] = line[:, 0], line[:, 1]
                parts.append(pts.tobytes())
        return b"".join(parts)

    @classmethod
    def decode(cls, data: Any) -> Self:
        name = "patterns"
        view, (_, _, tick, step, count) = _header(name, data, PATTERNS_MAGIC, PATTERNS_HEADER)
        if step < NO_STEP:
            raise PayloadError(f"{name}: step {step} < -1")
        at = PATTERNS_HEADER.size
        patterns = []
        # Loops over patterns and polylines (a handful per step), never over points.
        for i in range(count):
            if len(view) < at + PATTERNS_PATTERN.size:
                raise PayloadError(f"{name}: truncated at pattern {i} of {count}")
            r, g, b, nlines = PATTERNS_PATTERN.unpack_from(view, at)
            at += PATTERNS_PATTERN.size
            lines, closed = [], []
            for j in range(nlines):
                if len(view) < at + PATTERNS_POLYLINE.size:
                    raise PayloadError(f"{name}: truncated at pattern {i} polyline {j}")
                flag, npts = PATTERNS_POLYLINE.unpack_from(view, at)
                at += PATTERNS_POLYLINE.size
                if flag > 1:
                    raise PayloadError(f"{name}: pattern {i} polyline {j}: closed flag {flag}")
                end = at + npts * PATTERNS_POINT.itemsize
                if len(view) < end:
                    raise PayloadError(f"{name}: truncated in pattern {i} polyline {j} points")
                pts = np.frombuffer(view, PATTERNS_POINT, npts, at)
                at = end
                xy = np.stack([pts["x"], pts["y"]], axis=1).astype(np.float64)
                if not np.isfinite(xy).all():
                    raise PayloadError(f"{name}: pattern {i} polyline {j}: non-finite point")
                lines.append(xy)
                closed.append(bool(flag))
            patterns.append(PatternOutline((r, g, b), tuple(lines), tuple(closed)))
        _expect_length(name, view, at, f"{count} patterns")
        return cls(tick, step, tuple(patterns))


MESSAGE_TYPES: tuple[type, ...] = (
    PosesMsg,
    CommandsMsg,
    FrameMsg,
    GoalsMsg,
    ClockMsg,
    ShowRequest,
    ShowReply,
    PatternsMsg,
)
"""Every bus message class; each has ``MAGIC``, ``encode()`` and ``decode(data)``."""


# --------------------------------------------------------------------------------------------
# Moving obstacles SSOB


@dataclass(frozen=True, eq=False)
class ObstaclesMsg(_Message):
    """Moving obstacles (a person, a cart, a robot that has no locked ID yet) as disks that do
    not react (tracker / an outside motion-capture system / the simulator -> planner, monitor;
    docs/architecture.md section 13).

    stamp: time of the measurement, s (sim time in simulation); ids (k,) uint16 (the sender's
    own numbering, not robot ids); positions (k, 2) float64 m; velocities (k, 2) float64 m/s;
    radii (k,) float64 m, > 0. The planner drops a message older than 0.5 s.
    """

    stamp: float
    ids: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray
    radii: np.ndarray

    MAGIC: ClassVar[bytes] = OBSTACLES_MAGIC

    def __post_init__(self) -> None:
        k = np.asarray(self.ids).shape[0] if np.ndim(self.ids) == 1 else -1
        if k < 0:
            raise ValueError(f"ids: expected shape (k,), got {np.shape(self.ids)}")
        _set(
            self,
            stamp=_check_stamp(self.stamp),
            ids=_as(self.ids, np.uint16, (k,), "ids"),
            positions=_as(self.positions, np.float64, (k, 2), "positions"),
            velocities=_as(self.velocities, np.float64, (k, 2), "velocities"),
            radii=_as(self.radii, np.float64, (k,), "radii"),
        )
        if not (_f32_ok(self.positions).all() and _f32_ok(self.velocities).all()):
            raise ValueError("obstacles: a position or velocity is not finite (or > f32)")
        if not (_f32_ok(self.radii).all() and np.all(self.radii > 0.0)):
            raise ValueError("obstacles: every radius must be finite and > 0 m")

    def __len__(self) -> int:
        return int(self.ids.shape[0])

    def encode(self) -> bytes:
        rec = np.empty(len(self), OBSTACLES_RECORD)
        rec["id"] = self.ids
        rec["x"], rec["y"] = self.positions[:, 0], self.positions[:, 1]
        rec["vx"], rec["vy"] = self.velocities[:, 0], self.velocities[:, 1]
        rec["radius"] = self.radii
        head = OBSTACLES_HEADER.pack(OBSTACLES_MAGIC, VERSION, len(self), self.stamp)
        return head + rec.tobytes()

    @classmethod
    def decode(cls, data: Any) -> Self:
        name = "obstacles"
        view, (_, _, count, stamp) = _header(name, data, OBSTACLES_MAGIC, OBSTACLES_HEADER)
        need = OBSTACLES_HEADER.size + count * OBSTACLES_RECORD.itemsize
        _expect_length(name, view, need, f"count {count}")
        _finite_stamp(name, "stamp", stamp)
        rec = np.frombuffer(view, OBSTACLES_RECORD, count, OBSTACLES_HEADER.size)
        positions = np.stack([rec["x"], rec["y"]], axis=1).astype(np.float64)
        velocities = np.stack([rec["vx"], rec["vy"]], axis=1).astype(np.float64)
        radii = rec["radius"].astype(np.float64)
        if not (np.isfinite(positions).all() and np.isfinite(velocities).all()):
            raise PayloadError(f"{name}: a position or velocity is not finite")
        if not (np.isfinite(radii).all() and np.all(radii > 0.0)):
            raise PayloadError(f"{name}: a radius is not finite and > 0")
        return cls(stamp, rec["id"].copy(), positions, velocities, radii)
