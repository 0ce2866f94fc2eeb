"""`swarmstage bench` section "bus": payload encode/decode, loopback latency, lockstep rate,
the full loop's frame -> SSR1 latency over plain TCP beside mutual TLS (``mtls``).

All figures are medians (and p99 for latencies) in milliseconds, with ``n`` samples stated.
Latency is publish -> subscriber callback (decoded), two zenoh sessions of one process on
loopback (listen + connect, like the nodes of a run), one message in flight at a time.
"""

from __future__ import annotations

import threading
import time
from typing import Any

import numpy as np

from swarmstage.bus import keys, loopback_endpoint, open_session
from swarmstage.config import BusConfig
from swarmstage.messages import ClockMsg, CommandsMsg, FrameMsg, PosesMsg


def _poses(n: int) -> PosesMsg:
    rng = np.random.default_rng(n)
    return PosesMsg(
        1, 0.5, np.arange(n), rng.uniform(-0.7, 0.7, (n, 3)), np.zeros(n), np.ones(n), np.ones(n)
    )


def _frame() -> FrameMsg:
    image = np.random.default_rng(0).integers(0, 256, (1024, 1280), dtype=np.uint8)
    return FrameMsg(1, 0.5, image)


def _time_ms(fn, reps: int) -> float:
    fn()
    samples = []
    for _ in range(reps):
        t0 = time.perf_counter()
        fn()
        samples.append(time.perf_counter() - t0)
    return float(np.median(samples) * 1e3)


def codec(quick: bool) -> dict[str, Any]:
    reps = 30 if quick else 300
    out: dict[str, Any] = {"repetitions": reps}
    for n in (10, 50, 1000):
        msg = _poses(n)
        data = msg.encode()
        out[f"poses_{n}"] = {
            "bytes": len(data),
            "encode_ms": _time_ms(msg.encode, reps),
            "decode_ms": _time_ms(lambda d=data: PosesMsg.decode(d), reps),
        }
    frame = _frame()
    data = frame.encode()
    out["frame_1280x1024"] = {
        "bytes": len(data),
        "encode_ms": _time_ms(frame.encode, max(5, reps // 10)),
        "decode_ms": _time_ms(lambda: FrameMsg.decode(data), reps),
    }
    return out


def _latency(session_a, session_b, payloads: list[bytes], decode, gap: float) -> dict[str, Any]:
    arrived = threading.Event()
    stamps: list[float] = []

    def on_sample(sample) -> None:
        decode(sample.payload.to_bytes())
        stamps.append(time.perf_counter())
        arrived.set()

    sub = session_b.declare_subscriber("bench/lat", on_sample)
    pub = session_a.declare_publisher("bench/lat")
    try:
        while not arrived.is_set():  # wait for the subscription to reach the publisher
            pub.put(payloads[0])
            arrived.wait(0.05)
        time.sleep(0.05)
        lat = []
        for p in payloads:
            stamps.clear()
            arrived.clear()
            t0 = time.perf_counter()
            pub.put(p)
            if arrived.wait(2.0):
                lat.append(stamps[0] - t0)
            time.sleep(gap)
    finally:
        sub.undeclare()
        pub.undeclare()
    ms = np.array(lat) * 1e3
    return {
        "n": int(ms.size),
        "median_ms": float(np.median(ms)),
        "p99_ms": float(np.percentile(ms, 99)),
    }


def latency(quick: bool) -> dict[str, Any]:
    n = 50 if quick else 500
    bus = BusConfig()
    ep = loopback_endpoint()
    out: dict[str, Any] = {}
    with open_session(bus, "listen", ep) as a, open_session(bus, "connect", ep) as b:
        poses = _poses(50).encode()
        out["poses_50"] = _latency(a, b, [poses] * n, PosesMsg.decode, 0.002)
        frame = _frame().encode()
        out["frame_1280x1024"] = _latency(a, b, [frame] * max(10, n // 5), FrameMsg.decode, 0.01)
    return out


def lockstep(quick: bool) -> dict[str, Any]:
    """Ticks per second of a sim node against an echo responder (answers each clock tick with
    commands for 50 robots) over two loopback sessions."""
    from swarmstage.lockstep import LockstepClock
    from swarmstage.node import Node

    ticks = 200 if quick else 2000
    n = 50
    k = keys("bench")
    bus = BusConfig()
    ep = loopback_endpoint()
    leds = np.zeros((n, 3, 3, 3), np.uint8)
    with open_session(bus, "listen", ep) as a, open_session(bus, "connect", ep) as b:
        with Node("sim", a, k) as sim, Node("echo", b, k) as echo:

            def answer(clock: ClockMsg) -> None:
                echo.publish(
                    k.cmd,
                    CommandsMsg(
                        clock.tick, clock.time, np.arange(n), np.zeros(n), np.zeros(n), leds
                    ),
                )

            echo.subscribe(k.clock, ClockMsg, answer)
            echo.advertise(k.cmd)
            stop = threading.Event()
            thread = threading.Thread(target=echo.spin, args=(stop,), daemon=True)
            thread.start()
            try:
                clock = LockstepClock(sim, control_period=0.1, timeout=1.0)
                clock.wait_for_responder()
                t0 = time.perf_counter()
                for _ in range(ticks):
                    clock.step()
                wall = time.perf_counter() - t0
            finally:
                stop.set()
                thread.join()
    s = clock.stats
    return {
        "ticks": ticks,
        "robots": n,
        "ticks_per_s": ticks / wall,
        "speedup_vs_realtime": ticks * 0.1 / wall,
        "missed": s.missed,
        "mean_wait_ms": 1e3 * s.wait_total / ticks,
        "max_wait_ms": 1e3 * s.wait_max,
    }


def end_to_end(quick: bool) -> dict[str, Any]:
    """The full simulated loop (camera frames -> tracker -> planner -> SSR1 through a pty):
    latency from a frame's publication to its tick's SSR1 bytes leaving for the radio, and
    the lockstep speed-up over real time (simulated s / wall s), for 10 and 50 robots."""
    from swarmstage.backends.sim import run_full
    from swarmstage.bus import loopback_endpoint
    from swarmstage.config import load_robot_type
    from swarmstage.shows import load_show
    from swarmstage.simulation import SimOptions

    robot = load_robot_type("epuck")
    out: dict[str, Any] = {}
    for n, duration in ((10, 4.0 if quick else 20.0), (50, 2.0 if quick else 12.0)):
        show = load_show("paper", robots=n)
        options = SimOptions(seed=0, duration=duration)
        result = run_full(robot, show, n, options, endpoint=loopback_endpoint())
        out[str(n)] = {
            "latency_ms": result.extra["latency_ms"],
            "speedup": result.sim_time / result.wall_time,
            "sim_s": result.sim_time,
            "wall_s": result.wall_time,
            "ticks_missed": result.extra["lockstep"]["missed"],
            "contacts": result.contacts,
        }
    return out


def mtls_pair(quick: bool) -> dict[str, Any]:
    """The full simulated loop (10 robots) over plain TCP and over mutual TLS with the role
    certificates and the access-control policy (docs/bus.md "Security"), one after the other
    in the same bench run: frame -> SSR1 latency median and p99 of each, and their ratio."""
    import tempfile

    from swarmstage.backends.sim import run_sim
    from swarmstage.config import load_robot_type
    from swarmstage.security.certs import init_ca
    from swarmstage.shows import load_show
    from swarmstage.simulation import SimOptions
    from swarmstage.stack import Stack

    robot = load_robot_type("epuck")
    n, duration = 10, (6.0 if quick else 20.0)
    show = load_show("paper", robots=n)
    out: dict[str, Any] = {"robots": n, "sim_s": duration}
    with tempfile.TemporaryDirectory() as tmp:
        init_ca(tmp)
        for name, certs in (("tcp", None), ("mtls", tmp)):
            stack = Stack.for_sim(robot, show, n, seed=0, endpoint=loopback_endpoint())
            result = run_sim(stack.secured(certs), SimOptions(seed=0, duration=duration))
            out[name] = {
                "latency_ms": result.extra["latency_ms"],
                "wall_s": result.wall_time,
                "ticks_missed": result.extra["lockstep"]["missed"],
                "contacts": result.contacts,
            }
    lat = {k: (out[k]["latency_ms"] or {}) for k in ("tcp", "mtls")}
    if lat["tcp"].get("median") and lat["mtls"].get("median"):
        out["median_ratio_mtls_over_tcp"] = lat["mtls"]["median"] / lat["tcp"]["median"]
        out["p99_ratio_mtls_over_tcp"] = lat["mtls"]["p99"] / lat["tcp"]["p99"]
    return out


def run(quick: bool) -> dict[str, Any]:
    return {
        "codec": codec(quick),
        "latency": latency(quick),
        "lockstep": lockstep(quick),
        "end_to_end": end_to_end(quick),
        "mtls": mtls_pair(quick),
    }


if __name__ == "__main__":  # python -m swarmstage.bench.bus
    import json

    print(json.dumps(run(quick=False), indent=2))
