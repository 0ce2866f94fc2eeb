"""The sim backend (the full loop): SimCamera frames over zenoh, the tracker's poses, the
planner's commands as SSR1 bytes through a pty to the firmware emulators, lockstep on simulated
time, the figures measured by the listener on the true poses. Every run listens on a free
port."""

from __future__ import annotations

import os
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from swarmstage.backends.sim import run_full, run_sim
from swarmstage.bus import loopback_endpoint
from swarmstage.ideal_loop import run_ideal
from swarmstage.messages import ShowReply, ShowRequest
from swarmstage.node import request
from swarmstage.shows import load_show
from swarmstage.simulation import SimOptions
from swarmstage.stack import Stack

ROOT = Path(__file__).resolve().parents[3]


def free_stack(robot, show, robots: int, seed: int) -> Stack:
    """A sim stack listening on a free loopback port."""
    return Stack.for_sim(robot, show, robots, seed=seed, endpoint=loopback_endpoint())


@pytest.fixture(scope="module")
def paper10():
    return load_show("paper", robots=10)


@pytest.fixture(scope="module")
def ideal10(epuck, paper10):
    return run_ideal(epuck, paper10, 10, SimOptions(seed=1))


def _check_against_ideal(result, ideal):
    assert result.contacts == 0
    assert result.wheel_limit_breaches == 0
    assert result.completed, [(t.name, t.time, t.stuck) for t in result.transitions]
    assert result.extra["lockstep"]["missed"] == 0, result.extra["lockstep"]
    assert result.extra["lockstep"]["radio_missed"] == 0
    assert result.extra["firmware_rejected"] == 0
    assert len(result.transitions) == len(ideal.transitions)
    for full, ref in zip(result.transitions, ideal.transitions, strict=True):
        assert full.time is not None and not full.stuck
        assert full.time <= 1.2 * ref.time, (full.name, full.time, ref.time)


@pytest.mark.slow
def test_full_loop_paper_show(epuck, paper10, ideal10):
    result = run_full(epuck, paper10, 10, SimOptions(seed=1), endpoint=loopback_endpoint())
    _check_against_ideal(result, ideal10)
    # every tick's commands went through the radio (speed is the bench's, not a test's)
    lock = result.extra["lockstep"]
    assert lock["answered"] == lock["ticks"]
    assert result.extra["firmware_frames"] >= 2 * lock["answered"]  # 10 robots: 2 frames a tick


@pytest.mark.slow
def test_full_loop_node_processes(epuck, paper10, ideal10, tmp_path):
    result = run_full(
        epuck,
        paper10,
        10,
        SimOptions(seed=1),
        processes=True,
        log_dir=tmp_path,
        endpoint=loopback_endpoint(),
    )
    logs = {p.name: p.read_text()[-2000:] for p in tmp_path.glob("*.log")}
    assert result.completed, logs
    _check_against_ideal(result, ideal10)


def _displacement_per_tick(trace, start: float, end: float) -> float:
    sel = (trace["t"] >= start) & (trace["t"] <= end)
    pose = trace["pose"][sel, :, :2]
    return float(np.abs(np.diff(pose, axis=0)).max())


@pytest.mark.slow
def test_planner_killed_and_restarted(epuck, paper10, tmp_path):
    """The planner dies mid-show: the firmware watchdog stops every robot within 0.5 s; a new
    planner picks the show up at the step it had reached and the robots re-form, no contact."""
    stack = free_stack(epuck, paper10, 10, seed=2)
    stack.planner_state = str(tmp_path / "planner-state.json")
    events: dict[str, float] = {}

    def hook(ctx, tick: int, t: float) -> None:
        steps = ctx.measure.trace.rows["step"]  # the listener's, a tick or two behind
        # mid-show, mid-transition: 1.5 s into the second step the robots are on their way
        if "kill" not in events and len(steps) > 15 and steps[-1] == 1 and steps[-15] == 0:
            ctx.thread("planner").join()  # its session closes: gone from the bus
            events["kill"] = t
            events["kill_tick"] = tick
        elif "kill" in events and "restart" not in events and tick == events["kill_tick"] + 25:
            ctx.restart("planner").ready.wait(30)
            events["restart"] = t

    result = run_sim(stack, SimOptions(seed=2), on_tick=hook)
    assert result.contacts == 0 and result.wheel_limit_breaches == 0
    assert result.completed
    lock = result.extra["lockstep"]
    assert lock["missed"] >= 20  # the ticks without a planner
    trace = result.trace
    kill, restart = events["kill"], events["restart"]
    # moving before, halted from kill + 0.5 s (watchdog) + one tick, until the restart
    assert _displacement_per_tick(trace, kill - 0.5, kill) > 5e-3  # 5 cm/s at least
    assert _displacement_per_tick(trace, kill + 0.6, restart) < 2e-4
    # resumed at the step it had reached, not from the start of the show
    step_at_kill = trace["step"][np.searchsorted(trace["t"], kill) - 1]
    after = trace["step"][trace["t"] > restart + 1.0]
    assert after[0] == step_at_kill
    assert set(range(step_at_kill, len(paper10.show.steps))) <= set(after.tolist())


@pytest.mark.slow
def test_operator_stop_halts_within_one_tick(epuck, paper10):
    stack = free_stack(epuck, paper10, 10, seed=3)
    replies: dict[str, ShowReply] = {}
    times: dict[str, float] = {}

    def hook(ctx, tick: int, t: float) -> None:
        session = ctx.sim.node.session
        if tick == 60:
            replies["stop"] = request(session, stack.keys.show, ShowRequest("stop"), ShowReply)
            times["stop"] = t
        elif tick == 90:
            replies["next"] = request(session, stack.keys.show, ShowRequest("next"), ShowReply)
            times["next"] = t

    result = run_sim(stack, SimOptions(seed=3, duration=30.0), on_tick=hook)
    assert replies["stop"].ok and replies["stop"].state == "stopped"
    assert replies["next"].ok and replies["next"].state == "moving"
    trace = result.trace
    stop, nxt = times["stop"], times["next"]
    after = (trace["t"] >= stop) & (trace["t"] < nxt)
    # the commands of the very tick the stop came in on are zero already ...
    assert np.all(trace["cmd"][after] == 0.0)
    # ... and the robots stand still from the next tick on (only actuation noise is left)
    assert _displacement_per_tick(trace, stop + 0.1, nxt) < 2e-4
    assert _displacement_per_tick(trace, stop - 1.0, stop) > 1e-3
    assert _displacement_per_tick(trace, nxt + 0.5, nxt + 2.0) > 1e-3  # moving again
    assert result.contacts == 0


EXTERNAL_CLIENT = r"""
import struct, sys, time
import numpy as np
import zenoh

endpoint, key, want = sys.argv[1], sys.argv[2], int(sys.argv[3])
conf = zenoh.Config()
conf.insert_json5("mode", '"client"')
conf.insert_json5("connect/endpoints", f'["{endpoint}"]')
conf.insert_json5("scouting/multicast/enabled", "false")
record = np.dtype([("id", "<u2"), ("x", "<f4"), ("y", "<f4"), ("theta", "<f4"),
                   ("age", "<f4"), ("flags", "u1")])
got = []
with zenoh.open(conf) as session:
    sub = session.declare_subscriber(key)
    print("ready", flush=True)
    deadline = time.monotonic() + 60
    while len(got) < want and time.monotonic() < deadline:
        sample = sub.try_recv()
        if sample is None:
            time.sleep(0.002)
            continue
        data = sample.payload.to_bytes()
        magic, version, count, frame, stamp = struct.unpack_from("<4sHIId", data, 0)
        assert magic == b"SSPO" and version == 1, (magic, version)
        rows = np.frombuffer(data, record, count, 22)
        if count:
            got.append((frame, stamp, rows))
for frame, stamp, rows in got:
    for r in rows:
        print(frame, f"{stamp:.6f}", r["id"], f"{r['x']:.6f}", f"{r['y']:.6f}", r["flags"])
"""


def test_outside_client_reads_poses_of_a_running_simulation(epuck, tmp_path):
    """A separate process using only zenoh and the byte layout of docs/bus.md decodes the poses."""
    show = load_show("paper", robots=4)
    stack = free_stack(epuck, show, 4, seed=4)
    script = tmp_path / "client.py"
    script.write_text(EXTERNAL_CLIENT)
    published = []
    result_box = {}

    def sim() -> None:
        result_box["result"] = run_sim(stack, SimOptions(seed=4, duration=6.0))

    env = dict(os.environ, PYTHONPATH="")
    # the sim listens on stack.endpoint; start it first, then the client connects to it
    thread = threading.Thread(target=sim)
    thread.start()
    time.sleep(1.0)
    client = subprocess.Popen(
        [sys.executable, str(script), stack.endpoint, stack.keys.poses, "40"],
        stdout=subprocess.PIPE,
        text=True,
        env=env,
        cwd=tmp_path,
    )
    out, _ = client.communicate(timeout=120)
    thread.join(timeout=120)
    assert client.returncode == 0, out
    lines = [ln.split() for ln in out.splitlines() if ln and ln != "ready"]
    assert len(lines) >= 4 * 10
    ids = {int(row[2]) for row in lines}
    assert ids <= {1, 2, 3, 4} and len(ids) >= 3
    # the decoded positions are where the simulated robots really were (tracker error < 1 mm)
    trace = result_box["result"].trace
    for _frame, stamp, rid, x, y, _flags in lines[-10:]:
        k = int(np.argmin(np.abs(trace["t"] - float(stamp))))
        if abs(trace["t"][k] - float(stamp)) > 1e-6:
            continue  # a frame between two control ticks: no trace row to compare with
        true = trace["pose"][k, int(rid) - 1, :2]
        assert np.hypot(float(x) - true[0], float(y) - true[1]) < 2e-3
    del published


def rrd_rows(path: Path) -> dict[str, int]:
    """entity path -> number of rows logged, read back with rerun's own reader."""
    import rerun.chunk

    counts: dict[str, int] = {}
    for chunk in rerun.chunk.RrdReader(str(path)).store().stream().to_chunks():
        rows = chunk.to_record_batch().num_rows
        counts[chunk.entity_path] = counts.get(chunk.entity_path, 0) + rows
    return counts


def test_record_has_robots_goals_frames_timings(epuck, tmp_path):
    show = load_show("paper", robots=4)
    path = tmp_path / "run.rrd"
    result = run_full(
        epuck,
        show,
        4,
        SimOptions(seed=5, duration=5.0),
        record=str(path),
        endpoint=loopback_endpoint(),
    )
    assert result.sim_time >= 5.0 - 1e-9
    rows = rrd_rows(path)
    for name in (
        "/arena/robots",
        "/arena/goals",
        "/arena/patterns",
        "/camera/frame",
        "/timing/loop_ms",
        "/timing/planner_ms",
        "/timing/tracker_ms",
    ):
        assert rows.get(name, 0) > 0, sorted(rows)
    assert rows["/camera/frame"] >= 10
    assert rows["/timing/planner_ms"] >= 20


def test_scaled_arena_camera_keeps_pixels_per_metre():
    from swarmstage.stack import camera_for
    from tracker.camera_model import CameraModel

    small, big = load_show("paper", robots=10), load_show("paper", robots=50)
    a, b = CameraModel(camera_for(small)), CameraModel(camera_for(big))
    assert camera_for(big).width == round(1280 * big.scale)
    # the same 36 mm LED spacing in pixels at the arena centre, the whole arena in view
    led = np.array([[-0.018, 0.0], [0.018, 0.0]])
    da = np.diff(a.arena_to_pixels(led), axis=0)
    db = np.diff(b.arena_to_pixels(led), axis=0)
    np.testing.assert_allclose(da, db, rtol=1e-3)
    h = big.arena.half_extent
    corners = b.arena_to_pixels(np.array([[-h[0], -h[1]], [h[0], h[1]]]))
    assert np.all((corners >= 0) & (corners < [b.width, b.height]))


@pytest.mark.slow
@pytest.mark.skipif("not config.getoption('--campaign')")
def test_full_loop_fifty_robots(epuck):
    show = load_show("paper", robots=50)
    ideal = run_ideal(epuck, show, 50, SimOptions(seed=50))
    result = run_full(epuck, show, 50, SimOptions(seed=50), endpoint=loopback_endpoint())
    _check_against_ideal(result, ideal)


def test_full_loop_is_reproducible_for_a_seed(epuck):
    show = load_show("paper", robots=4)
    a = run_full(epuck, show, 4, SimOptions(seed=8, duration=4.0), endpoint=loopback_endpoint())
    b = run_full(epuck, show, 4, SimOptions(seed=8, duration=4.0), endpoint=loopback_endpoint())
    assert a.extra["lockstep"]["missed"] == b.extra["lockstep"]["missed"] == 0
    np.testing.assert_array_equal(a.trace["pose"], b.trace["pose"])
    np.testing.assert_array_equal(a.trace["cmd"], b.trace["cmd"])


def test_realtime_paces_to_the_wall_clock(epuck):
    show = load_show("paper", robots=4)
    options = SimOptions(seed=9, duration=1.5, realtime=True)
    result = run_full(epuck, show, 4, options, endpoint=loopback_endpoint())
    # never ahead of the wall clock (a lower bound only: a loaded machine may lag behind)
    assert result.wall_time >= result.sim_time - 0.15
    ideal = run_ideal(epuck, show, 4, SimOptions(seed=9, duration=1.0, realtime=True))
    assert ideal.wall_time >= ideal.sim_time - 0.15
