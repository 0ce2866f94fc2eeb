"""Bus payloads: exact byte layout, round trips, and rejection of every malformed payload."""

from __future__ import annotations

import struct

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from swarmstage.messages import (
    MESSAGE_TYPES,
    NO_GOAL,
    ClockMsg,
    CommandsMsg,
    FrameMsg,
    GoalsMsg,
    PatternOutline,
    PatternsMsg,
    PayloadError,
    PosesMsg,
    ShowReply,
    ShowRequest,
)

F32 = np.float32


def f32(a):
    return np.asarray(a, dtype=np.float64).astype(F32).astype(np.float64)


def poses_msg(n: int, seed: int = 0) -> PosesMsg:
    rng = np.random.default_rng(seed)
    return PosesMsg(
        frame=17,
        stamp=1.25,
        ids=np.arange(1, n + 1),
        poses=f32(rng.uniform(-0.75, 0.75, (n, 3))),
        age=f32(rng.uniform(0, 1, n)),
        valid=rng.random(n) < 0.8,
        locked=rng.random(n) < 0.5,
    )


def commands_msg(n: int, seed: int = 0) -> CommandsMsg:
    rng = np.random.default_rng(seed)
    return CommandsMsg(
        tick=5,
        stamp=0.5,
        ids=np.arange(1, n + 1),
        v=f32(rng.uniform(-0.13, 0.13, n)),
        w=f32(rng.uniform(-4.9, 4.9, n)),
        leds=rng.integers(0, 256, (n, 3, 3, 3)),
    )


# ---------------------------------------------------------------------------- exact layouts


def test_poses_layout_byte_by_byte():
    msg = PosesMsg(
        frame=7,
        stamp=2.5,
        ids=[3, 9],
        poses=[[0.25, -0.5, 1.0], [np.nan, np.nan, np.nan]],
        age=[0.0, 0.75],
        valid=[True, False],
        locked=[True, True],
    )
    data = msg.encode()
    assert len(data) == 22 + 2 * 19
    assert struct.unpack_from("<4sHIId", data, 0) == (b"SSPO", 1, 2, 7, 2.5)
    assert struct.unpack_from("<HffffB", data, 22) == (3, 0.25, -0.5, 1.0, 0.0, 0b11)
    rid, x, y, th, age, flags = struct.unpack_from("<HffffB", data, 41)
    assert (rid, age, flags) == (9, 0.75, 0b10) and np.isnan(x)
    back = PosesMsg.decode(data)
    assert back == msg  # an invalid robot's NaN pose travels unchanged


def test_commands_layout_byte_by_byte():
    leds = np.arange(27, dtype=np.uint8).reshape(1, 3, 3, 3)
    msg = CommandsMsg(tick=42, stamp=4.2, ids=[12], v=[0.125], w=[-2.0], leds=leds)
    data = msg.encode()
    assert len(data) == 22 + 37
    assert struct.unpack_from("<4sHIId", data, 0) == (b"SSCM", 1, 1, 42, 4.2)
    assert struct.unpack_from("<Hff", data, 22) == (12, 0.125, -2.0)
    assert data[32:] == bytes(range(27))  # row-major rows x columns x RGB
    assert CommandsMsg.decode(data) == msg


def test_frame_layout_and_zero_copy():
    image = np.arange(12, dtype=np.uint8).reshape(3, 4)
    data = FrameMsg(frame=9, stamp=0.3, image=image).encode()
    assert struct.unpack_from("<4sHIIId", data, 0) == (b"SSFR", 1, 4, 3, 9, 0.3)
    assert data[26:] == image.tobytes()
    back = FrameMsg.decode(data)
    assert back.image.shape == (3, 4) and np.array_equal(back.image, image)
    assert not back.image.flags.owndata and not back.image.flags.writeable  # a view, no copy
    buf = bytearray(back.size)
    assert FrameMsg(frame=9, stamp=0.3, image=image).encode_into(buf) == len(data)
    assert bytes(buf) == data


def test_goals_layout_byte_by_byte():
    msg = GoalsMsg(
        tick=3,
        stamp=0.3,
        step=1,
        positions=[[0.5, 0.25], [-0.5, 0.0]],
        colors=[[255, 0, 0], [0, 0, 255]],
        pattern=[0, 1],
        ids=[4, 5, 6],
        assignment=[1, 0, NO_GOAL],
    )
    data = msg.encode()
    assert len(data) == 30 + 2 * 13 + 3 * 6
    assert struct.unpack_from("<4sHIdiII", data, 0) == (b"SSGO", 1, 3, 0.3, 1, 2, 3)
    assert struct.unpack_from("<ff3BH", data, 30) == (0.5, 0.25, 255, 0, 0, 0)
    assert struct.unpack_from("<Hi", data, 56 + 12) == (6, -1)
    assert GoalsMsg.decode(data) == msg


def test_clock_and_show_layouts():
    data = ClockMsg(tick=2**40, time=12.5, control_period=0.1, frame=375).encode()
    assert data == struct.pack("<4sHQddI", b"SSCK", 1, 2**40, 12.5, 0.1, 375)
    assert ClockMsg.decode(data) == ClockMsg(2**40, 12.5, 0.1, 375)

    req = ShowRequest("load", text="paper")
    assert req.encode() == struct.pack("<4sHBiI", b"SSSC", 1, 3, 0, 5) + b"paper"
    assert ShowRequest.decode(ShowRequest("goto", step=4).encode()) == ShowRequest("goto", 4)

    rep = ShowReply(True, "holding", "paper", 2, 7, "ring", "")
    data = rep.encode()
    assert data == struct.pack("<4sHBBiIHHI", b"SSSR", 1, 1, 2, 2, 7, 5, 4, 0) + b"paperring"
    assert ShowReply.decode(data) == rep


def test_patterns_round_trip():
    ring = PatternOutline(
        (0, 128, 255), (np.array([[0, 0], [1, 0], [1, 1.0]]), np.zeros((0, 2))), (True, False)
    )
    msg = PatternsMsg(tick=1, step=0, patterns=(ring, PatternOutline((1, 2, 3))))
    data = msg.encode()
    assert data[:18] == struct.pack("<4sHIiI", b"SSPT", 1, 1, 0, 2)
    assert data[18:25] == struct.pack("<3BI", 0, 128, 255, 2)
    assert data[25:30] == struct.pack("<BI", 1, 3)
    assert PatternsMsg.decode(data) == msg


# ---------------------------------------------------------------------------- rejections


@pytest.mark.parametrize("n", [0, 1, 50])
def test_poses_and_commands_round_trip(n):
    for msg in (poses_msg(n), commands_msg(n)):
        assert type(msg).decode(msg.encode()) == msg


@pytest.mark.parametrize("make", [lambda: poses_msg(3), lambda: commands_msg(3)])
def test_malformed_payloads_are_payload_errors(make):
    msg = make()
    data = msg.encode()
    cls = type(msg)
    cases = {
        "wrong magic": b"XXXX" + data[4:],
        "version": data[:4] + struct.pack("<H", 2) + data[6:],
        "truncated": data[:-1],
        "trailing": data + b"\0",
        "count": data[:6] + struct.pack("<I", 4) + data[10:],
        "empty": b"",
        "header only": data[:10],
    }
    for label, bad in cases.items():
        with pytest.raises(PayloadError) as e:
            cls.decode(bad)
        assert str(e.value), label
    with pytest.raises(PayloadError, match="version 2"):
        cls.decode(cases["version"])
    with pytest.raises(PayloadError, match="trailing"):
        cls.decode(cases["trailing"])
    with pytest.raises(PayloadError, match="truncated"):
        cls.decode(cases["count"])
    with pytest.raises(PayloadError, match="magic"):
        cls.decode(data[:4][::-1] + data[4:])


def test_non_finite_values_rejected_where_they_matter():
    data = bytearray(poses_msg(2).encode())
    struct.pack_into("<HffffB", data, 22, 1, np.nan, 0, 0, 0, 1)  # valid + NaN x
    with pytest.raises(PayloadError, match="robot 1 is valid but has a non-finite pose"):
        PosesMsg.decode(bytes(data))
    struct.pack_into("<HffffB", data, 22, 1, np.nan, 0, 0, 0, 0)  # invalid: NaN is fine
    assert not PosesMsg.decode(bytes(data)).valid[0]

    data = bytearray(commands_msg(2).encode())
    struct.pack_into("<Hf", data, 22 + 37, 2, np.inf)
    with pytest.raises(PayloadError, match="robot 2 has a non-finite v or w"):
        CommandsMsg.decode(bytes(data))

    data = bytearray(ClockMsg(1, 0.1, 0.1).encode())
    struct.pack_into("<d", data, 22, 0.0)
    with pytest.raises(PayloadError, match="control period"):
        ClockMsg.decode(bytes(data))
    with pytest.raises(ValueError):
        CommandsMsg(0, 0.0, [1], [np.nan], [0.0], np.zeros((1, 3, 3, 3)))
    with pytest.raises(ValueError):
        CommandsMsg(0, 0.0, [1], [1e39], [0.0], np.zeros((1, 3, 3, 3)))  # overflows f32


def test_duplicate_ids_and_bad_indices_rejected():
    data = bytearray(commands_msg(2).encode())
    struct.pack_into("<H", data, 22 + 37, 1)
    with pytest.raises(PayloadError, match="duplicate"):
        CommandsMsg.decode(bytes(data))
    goals = GoalsMsg(1, 0.0, 0, [[0, 0]], [[1, 2, 3]], [0], [1], [0]).encode()
    bad = bytearray(goals)
    struct.pack_into("<i", bad, len(bad) - 4, 1)  # robot -> goal 1 of 1
    with pytest.raises(PayloadError, match="assignment"):
        GoalsMsg.decode(bytes(bad))


def test_show_request_rules():
    with pytest.raises(ValueError):
        ShowRequest("dance")
    with pytest.raises(ValueError):
        ShowRequest("load")
    with pytest.raises(ValueError):
        ShowRequest("goto", step=-1)
    bad = struct.pack("<4sHBiI", b"SSSC", 1, 9, 0, 0)
    with pytest.raises(PayloadError, match="unknown command"):
        ShowRequest.decode(bad)
    bad = struct.pack("<4sHBiI", b"SSSC", 1, 3, 0, 2) + b"\xff\xfe"
    with pytest.raises(PayloadError, match="UTF-8"):
        ShowRequest.decode(bad)
    toml = '[[step]]\nname = "disk"\n'
    assert ShowRequest.decode(ShowRequest("load", text=toml).encode()).text == toml


def test_frame_decode_is_zero_copy_for_a_full_camera_frame():
    image = np.random.default_rng(0).integers(0, 256, (1024, 1280), dtype=np.uint8)
    data = FrameMsg(frame=1, stamp=0.0, image=image).encode()
    back = FrameMsg.decode(data)
    # a view into the payload, not a 1.3 MB copy (its speed is in `swarmstage bench`)
    assert np.shares_memory(back.image, np.frombuffer(data, np.uint8))
    assert np.array_equal(back.image, image)


# ---------------------------------------------------------------------------- hypothesis

finite32 = st.floats(-1e6, 1e6, allow_nan=False, width=32)


@st.composite
def any_poses(draw):
    n = draw(st.integers(0, 20))
    ids = draw(st.lists(st.integers(0, 65535), min_size=n, max_size=n, unique=True))
    vals = draw(st.lists(finite32, min_size=4 * n, max_size=4 * n))
    flags = draw(st.lists(st.booleans(), min_size=2 * n, max_size=2 * n))
    a = np.array(vals, dtype=np.float64).reshape(n, 4)
    b = np.array(flags, dtype=bool).reshape(n, 2)
    return PosesMsg(
        draw(st.integers(0, 2**32 - 1)),
        draw(st.floats(allow_nan=False, allow_infinity=False)),
        ids,
        a[:, :3],
        a[:, 3],
        b[:, 0],
        b[:, 1],
    )


@st.composite
def any_commands(draw):
    n = draw(st.integers(0, 20))
    ids = draw(st.lists(st.integers(0, 65535), min_size=n, max_size=n, unique=True))
    vw = np.array(draw(st.lists(finite32, min_size=2 * n, max_size=2 * n))).reshape(n, 2)
    leds = draw(st.binary(min_size=27 * n, max_size=27 * n))
    return CommandsMsg(
        draw(st.integers(0, 2**32 - 1)),
        draw(st.floats(allow_nan=False, allow_infinity=False)),
        ids,
        vw[:, 0],
        vw[:, 1],
        np.frombuffer(leds, np.uint8).reshape(n, 3, 3, 3),
    )


@st.composite
def any_goals(draw):
    m = draw(st.integers(0, 10))
    n = draw(st.integers(0, 10))
    pos = np.array(draw(st.lists(finite32, min_size=2 * m, max_size=2 * m))).reshape(m, 2)
    ids = draw(st.lists(st.integers(0, 65535), min_size=n, max_size=n, unique=True))
    asg = draw(st.lists(st.integers(-1, m - 1), min_size=n, max_size=n))
    colors = np.frombuffer(draw(st.binary(min_size=3 * m, max_size=3 * m)), np.uint8)
    return GoalsMsg(
        draw(st.integers(0, 2**32 - 1)),
        draw(st.floats(allow_nan=False, allow_infinity=False)),
        draw(st.integers(-1, 1000)),
        pos,
        colors.reshape(m, 3),
        draw(st.lists(st.integers(0, 65535), min_size=m, max_size=m)),
        ids,
        asg,
    )


@st.composite
def any_patterns(draw):
    outlines = []
    for _ in range(draw(st.integers(0, 3))):
        lines, closed = [], []
        for _ in range(draw(st.integers(0, 3))):
            k = draw(st.integers(0, 6))
            lines.append(np.array(draw(st.lists(finite32, min_size=2 * k, max_size=2 * k))))
            closed.append(draw(st.booleans()))
        color = tuple(draw(st.lists(st.integers(0, 255), min_size=3, max_size=3)))
        outlines.append(PatternOutline(color, tuple(ln.reshape(-1, 2) for ln in lines), closed))
    return PatternsMsg(draw(st.integers(0, 2**32 - 1)), draw(st.integers(-1, 99)), outlines)


any_clock = st.builds(
    ClockMsg,
    st.integers(0, 2**64 - 1),
    st.floats(allow_nan=False, allow_infinity=False),
    st.floats(1e-6, 10),
    st.integers(0, 2**32 - 1),
)
any_request = st.one_of(
    st.sampled_from([ShowRequest("status"), ShowRequest("next"), ShowRequest("stop")]),
    st.builds(ShowRequest, st.just("goto"), st.integers(0, 2**31 - 1)),
    st.builds(ShowRequest, st.just("load"), st.just(0), st.text(min_size=1)),
)
any_reply = st.builds(
    ShowReply,
    st.booleans(),
    st.sampled_from(["idle", "moving", "holding", "stopped", "finished"]),
    st.text(max_size=30),
    st.integers(-1, 100),
    st.integers(0, 100),
    st.text(max_size=30),
    st.text(max_size=100),
)
any_frame = st.builds(
    lambda h, w, seed: FrameMsg(
        seed, 0.5, np.random.default_rng(seed).integers(0, 256, (h, w), dtype=np.uint8)
    ),
    st.integers(1, 16),
    st.integers(1, 16),
    st.integers(0, 1000),
)
any_message = st.one_of(
    any_poses(),
    any_commands(),
    any_goals(),
    any_patterns(),
    any_clock,
    any_request,
    any_reply,
    any_frame,
)


@settings(max_examples=300, deadline=None)
@given(any_message)
def test_round_trip(msg):
    data = msg.encode()
    back = type(msg).decode(data)
    assert back == msg
    assert back.encode() == data


@settings(max_examples=300, deadline=None)
@given(any_message, st.data())
def test_mutated_payloads_decode_or_raise_payload_error(msg, data):
    """Flip, cut or extend bytes of a valid payload: decode returns a message or raises
    PayloadError, nothing else, for every message type."""
    raw = bytearray(msg.encode())
    op = data.draw(st.sampled_from(["flip", "cut", "extend"]))
    if op == "flip" and raw:
        i = data.draw(st.integers(0, len(raw) - 1))
        raw[i] ^= data.draw(st.integers(1, 255))
    elif op == "cut":
        del raw[data.draw(st.integers(0, len(raw))) :]
    else:
        raw += data.draw(st.binary(min_size=1, max_size=8))
    for cls in MESSAGE_TYPES:
        try:
            cls.decode(bytes(raw))
        except PayloadError:
            pass


@settings(max_examples=300, deadline=None)
@given(st.binary(max_size=200), st.sampled_from([c.MAGIC for c in MESSAGE_TYPES]))
def test_random_bytes_after_a_valid_magic_only_raise_payload_error(tail, magic):
    raw = magic + b"\x01\x00" + tail
    for cls in MESSAGE_TYPES:
        try:
            cls.decode(raw)
        except PayloadError:
            pass


def test_obstacles_round_trip_and_layout():
    import struct as _struct

    from swarmstage.messages import ObstaclesMsg

    msg = ObstaclesMsg(
        12.5,
        ids=[3, 7],
        positions=[[0.1, -0.2], [0.5, 0.25]],
        velocities=[[0.1, 0.0], [0.0, -0.05]],
        radii=[0.045, 0.2],
    )
    data = msg.encode()
    assert len(data) == 18 + 22 * 2
    assert data[:4] == b"SSOB"
    magic, version, count, stamp = _struct.unpack_from("<4sHId", data, 0)
    assert (version, count, stamp) == (1, 2, 12.5)
    i, x, y, vx, vy, r = _struct.unpack_from("<Hfffff", data, 18 + 22)
    assert i == 7 and (x, y, vx, vy) == pytest.approx((0.5, 0.25, 0.0, -0.05))
    assert r == pytest.approx(0.2)
    back = ObstaclesMsg.decode(data)
    assert np.allclose(back.positions, msg.positions) and np.allclose(back.radii, msg.radii, 1e-6)
    assert (
        list(back.ids) == [3, 7]
        and len(
            ObstaclesMsg.decode(
                ObstaclesMsg(0.0, [], np.zeros((0, 2)), np.zeros((0, 2)), []).encode()
            )
        )
        == 0
    )


def test_obstacles_rejects_bad_payloads():
    from swarmstage.messages import ObstaclesMsg, PayloadError

    good = ObstaclesMsg(1.0, [1], [[0.0, 0.0]], [[0.0, 0.0]], [0.1]).encode()
    with pytest.raises(PayloadError, match="truncated"):
        ObstaclesMsg.decode(good[:-1])
    with pytest.raises(PayloadError, match="trailing"):
        ObstaclesMsg.decode(good + b"\0")
    bad_radius = bytearray(good)
    bad_radius[18 + 18 : 18 + 22] = np.float32(-0.1).tobytes()
    with pytest.raises(PayloadError, match="radius"):
        ObstaclesMsg.decode(bytes(bad_radius))
    nan_x = bytearray(good)
    nan_x[18 + 2 : 18 + 6] = np.float32(np.nan).tobytes()
    with pytest.raises(PayloadError, match="not finite"):
        ObstaclesMsg.decode(bytes(nan_x))
    with pytest.raises(ValueError, match="radius"):
        ObstaclesMsg(1.0, [1], [[0.0, 0.0]], [[0.0, 0.0]], [0.0])
