"""The lab backend (`swarmstage run --config`): the one stack on threads or processes (camera
node playing a recording of the 10-robot fleet, tracker, planner on the wall clock, radio
writing SSR1 to a pty whose other side is the robots' firmware, in a process of its own), the
operator stop measured at the robots, shutdown, the summary measured on tracked poses."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from radio.ssr1 import FLAG_STOP
from swarmstage.backends.lab import LabRun, run_lab
from swarmstage.bus import AliveWatcher, free_port, open_session
from swarmstage.cli import main
from swarmstage.lab_config import load_lab
from swarmstage.messages import ShowReply, ShowRequest
from swarmstage.node import request
from tests.swarmstage.recordings import fleet_on_a_ring

ROOT = Path(__file__).resolve().parents[3]
FPS = 30.0
# 48 frames = 1.6 s = two cycles of the fleet's 12-bit codes at 15 bit/s: with no clock drift
# the recording loops seamlessly (the LED codes carry on across the seam).
FRAMES = 48
TICK = 0.1  # s, the control period
SLACK = 0.02  # s, transport allowance on top of one tick (zenoh + pty + firmware thread)


# ------------------------------------------------------------------------------ fixtures
@pytest.fixture(scope="module")
def recording(tmp_path_factory) -> Path:
    return fleet_on_a_ring(tmp_path_factory.mktemp("lab") / "rec", FRAMES)


# The robots' side runs in a process of its own, as real robots do not share the lab PC's
# interpreter: the firmware stamps what it receives with its own monotonic clock (the same
# system-wide CLOCK_MONOTONIC as the lab's), so latencies are measured where the robots are.
ROBOTS_PROCESS = r"""
import json, os, sys, threading, tty
from radio.ssr1 import FrameParser
from simrobots.firmware import FirmwareBank, StreamHost
from swarmstage.config import load_fleet

addresses = [r.address for r in load_fleet().robots]
bank = FirmwareBank(addresses, record=True)
raw = []  # (seq, [[address, left, right, flags], ...]) of every valid frame, in order


class Tap:
    def __init__(self):
        self.parser = FrameParser()

    def feed(self, data):
        for seq, recs in self.parser.feed(data):
            raw.append([seq, [[r.address, r.left, r.right, r.flags] for r in recs]])
        return bank.feed(data)

    def tick(self):
        bank.tick()


master, slave = os.openpty()
tty.setraw(slave)
host = StreamHost(Tap()).start(master)
print(json.dumps({"port": os.ttyname(slave), "addresses": addresses}), flush=True)
for line in sys.stdin:
    req = json.loads(line)
    cmd = req["cmd"]
    if cmd == "wheels":
        out = bank.wheel_steps(addresses).tolist()
    elif cmd == "history":
        with bank.lock:
            out = {str(a): [[h.time, h.left, h.right] for h in bank.robots[a].history
                            if h.time >= req["since"]] for a in addresses}
    elif cmd == "trips":
        with bank.lock:
            out = [bank.robots[a].watchdog_trips for a in addresses]
    elif cmd == "frames":
        out = raw[req.get("start", 0):]
    else:
        break
    print(json.dumps(out), flush=True)
host.stop()
"""


class Robots:
    """The fleet's firmware behind a pty, in its own process (the dongle's far side)."""

    def __init__(self) -> None:
        env = {**os.environ, "PYTHONPATH": str(ROOT)}
        self.proc = subprocess.Popen(
            [sys.executable, "-c", ROBOTS_PROCESS],
            cwd=ROOT,
            env=env,
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            text=True,
        )
        hello = json.loads(self.proc.stdout.readline())
        self.port = hello["port"]
        self.addresses = hello["addresses"]
        self._lock = threading.Lock()

    def _ask(self, **req):
        with self._lock:
            self.proc.stdin.write(json.dumps(req) + "\n")
            self.proc.stdin.flush()
            return json.loads(self.proc.stdout.readline())

    def wheels(self) -> np.ndarray:
        return np.array(self._ask(cmd="wheels"), np.int64)

    def history(self, since: float) -> dict[int, np.ndarray]:
        """Per address: (k, 3) [arrival time (monotonic s), left, right] since ``since``."""
        h = self._ask(cmd="history", since=since)
        return {int(a): np.array(rows, np.float64).reshape(-1, 3) for a, rows in h.items()}

    def watchdog_trips(self) -> list[int]:
        return self._ask(cmd="trips")

    def frames(self, start: int = 0) -> list:
        """Valid SSR1 frames received: [seq, [[address, left, right, flags], ...]]."""
        return self._ask(cmd="frames", start=start)

    def wait(self, predicate, timeout: float, poll: float = 0.005) -> float | None:
        """Monotonic time predicate(wheels) was first seen to hold, None on timeout."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if predicate(self.wheels()):
                return time.monotonic()
            time.sleep(poll)
        return None

    def halted_after(self, t: float) -> float:
        """When every robot's firmware had acted on the zero command received after ``t`` from
        which on it received nothing else, s after t. (A zero before a later motion command is
        the planner holding that robot for a tick before the stop came, not the stop.)"""
        latest = 0.0
        for a, h in self.history(t).items():
            still = (h[:, 1] == 0) & (h[:, 2] == 0)
            assert h.shape[0] and still[-1], f"robot {a}: not at 0 by command now"
            moved = np.flatnonzero(~still)
            first = moved[-1] + 1 if moved.size else 0
            latest = max(latest, h[first, 0] - t)
        return latest

    def close(self) -> None:
        try:
            self.proc.stdin.write(json.dumps({"cmd": "quit"}) + "\n")
            self.proc.stdin.close()
            self.proc.wait(5)
        except (OSError, subprocess.TimeoutExpired, ValueError):
            self.proc.kill()
            self.proc.wait()


@pytest.fixture
def robots():
    r = Robots()
    yield r
    r.close()


# On a 2-core machine shared with other test runs the recording's PNG decoding and the tracker
# can fall up to a second behind: the camera passes frames up to 0.5 s late (a dropped frame is
# an erasure for the LED code, and too many keep the IDs from locking) and the planner holds the
# robots only after 1.5 s without fresh poses, and each robot only after 0.75 s without a
# detection (stale_after: with the default 0.25 s a replay 0.5 s behind held every robot for the
# whole 120 s wait, 3 busy loops beside it on 2 cores; below the 1 s after which a robot not
# seen loses its goal, so a dead camera still holds robots by this rule first). None changes
# what the tests measure.
LAB = "pose_timeout = 1.5\nstale_after = 0.75"
CAMERA = "max_lag = 0.5"


def write_lab(tmp_path: Path, rec: Path, port: str, *, loop: bool = True) -> Path:
    bus = tmp_path / "bus.toml"
    bus.write_text(f'[bus]\nlisten = "tcp/127.0.0.1:{free_port()}"\n')
    lab = tmp_path / "lab.toml"
    lab.write_text(
        f'[lab]\nbus = "bus.toml"\nshow = "paper"\nseed = 1\n{LAB}\n'
        f'[camera]\nsource = "{rec}"\nloop = {str(loop).lower()}\n{CAMERA}\n'
        f'[radio]\nport = "{port}"\n'
    )
    return lab


RING = """
name = "ring_show"
robots = 10
[[step]]
name = "ring"
hold = 2.0
  [[step.pattern]]
  shape = "ring"
  center = [0.05, 0.0]
  r_inner = 0.25
  r_outer = 0.5
  color = [0, 0, 255]
"""


def _until(predicate, timeout: float) -> bool:
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            return False
        time.sleep(0.001)
    return True


def moving(w: np.ndarray) -> bool:
    return bool(np.any(w != 0))


def halted(w: np.ndarray) -> bool:
    return bool(np.all(w == 0))


# ------------------------------------------------------------------------------ the stop
def _flagged(frames: list) -> tuple[list, set]:
    """Frames whose every record says stop now with zero wheels, and the addresses in them."""
    flagged = [f for f in frames if all(r[3] & FLAG_STOP and r[1] == 0 and r[2] == 0 for r in f[1])]
    return flagged, {r[0] for f in flagged for r in f[1]}


def _why(lab: LabRun) -> str:
    """What the planner and tracker nodes say, for a show that did not start."""
    planner, tracker = lab.threads["planner"].core, lab.threads["tracker"].core
    return (
        f"planner {planner.runner.state}, {planner.ticks} ticks, {planner.stale_ticks} on stale "
        f"poses, {planner.held} robot-ticks held; tracker {tracker.frames} frames, "
        f"{tracker.frame_ms:.1f} ms last frame; poses "
        f"{time.monotonic() - planner.last_stamp:.3f} s old, row ages up to "
        f"{float(np.max(planner.age, initial=0.0)):.3f} s, "
        f"{int(planner.locked.sum())} locked, {planner.coast_holds} coast holds, "
        f"{planner.late_ticks} ticks on late poses"
    )


def test_operator_stop_halts_every_robot_within_one_tick(recording, robots, tmp_path, capsys):
    # (pose_timeout 1.5 s, see write_lab: while the planner thread generates a loaded show's
    # goals the tracker thread can fall a second behind; with 0.5 s the "busy tick" below would
    # hold every robot for stale poses instead of moving them)
    cfg = load_lab(write_lab(tmp_path, recording, robots.port))
    lab = LabRun(cfg)
    lab.start()
    try:
        # the show starts once the tracker has locked every ID; then the wheels turn
        assert robots.wait(moving, 120.0) is not None, f"the show never started: {_why(lab)}"
        # a few ticks of motion (on a slow machine the tracker thread can lag the planner past
        # pose_timeout for a moment, and the planner then holds every robot: wait it out)
        time.sleep(0.5)
        assert robots.wait(moving, 30.0) is not None, f"the robots stopped: {_why(lab)}"
        assert lab.threads["planner"].core.runner.state == "moving"
        assert lab.threads["planner"].core.stale_after == 0.75  # [lab] stale_after reached it
        with open_session(cfg.bus, "connect", cfg.bus.listen) as session:
            with AliveWatcher(session, cfg.keys) as alive:
                assert alive.wait_for("planner", timeout=5.0)
                assert alive.wait_for("radio.ready", timeout=5.0)  # its stop tap is known
            assert request(session, cfg.keys.show, ShowRequest("status"), ShowReply).ok
            # (a machine loaded past its cores can stall the radio thread past the firmware's
            # 0.5 s watchdog while the show runs: what must hold is that the stop is by command)
            trips_before = robots.watchdog_trips()
            t_stop = time.monotonic()
            reply = request(session, cfg.keys.show, ShowRequest("stop"), ShowReply)
            t_reply = time.monotonic()
            assert reply.ok and reply.state == "stopped"
            stopped_in = reply.step  # (0, or later on a slow machine where step 0 converged first)
            # the following ticks keep them at 0 by command (not by the 0.5 s watchdog)
            time.sleep(0.5)
            latency = robots.halted_after(t_stop)  # from the firmware's own arrival stamps
            assert latency <= TICK + SLACK
            for a, h in robots.history(t_stop + latency + 1e-6).items():
                assert h.shape[0] >= 3, f"robot {a}: only {h.shape[0]} commands after the stop"
                assert np.all(h[:, 1:] == 0)
            assert robots.watchdog_trips() == trips_before  # no stall after the stop either
            assert halted(robots.wheels())
            radio = lab.threads["radio"].core
            pc = radio.gate.halted_at - t_stop
            with capsys.disabled():
                print(
                    f"\n[lab] operator stop: stop frames written {1e3 * pc:.2f} ms after the "
                    f"request, every robot's firmware at 0 after {1e3 * latency:.2f} ms, "
                    f"planner reply {1e3 * (t_reply - t_stop):.2f} ms "
                    f"(budget {1e3 * (TICK + SLACK):.0f} ms)"
                )
            # "next" resumes the show with the following step
            t_next = time.monotonic()
            reply = request(session, cfg.keys.show, ShowRequest("next"), ShowReply)
            assert reply.ok and reply.state == "moving" and reply.step == stopped_in + 1
            t_move = robots.wait(moving, 30.0)
            assert t_move is not None, (
                f"not moving {time.monotonic() - t_next:.0f} s after next (stopped in step "
                f"{stopped_in}, now {lab.threads['planner'].core.runner.step}): gate closed "
                f"{radio.gate.closed}, tap releases {radio.tap.releases} (show state "
                f"{radio.tap.state_releases}, halts {radio.tap.state_halts}); {_why(lab)}"
            )
            # a stop while the planner thread is busy (Lloyd for a show just loaded): the
            # radio's tap halts the robots anyway, and the busy tick's commands, published
            # after the stop, reach the robots as stops
            planner = lab.threads["planner"].core
            reply = request(session, cfg.keys.show, ShowRequest("load", text=RING), ShowReply)
            assert reply.ok and reply.show == "ring_show", reply.message
            # the next tick generates the new goals (~0.2 s of Lloyd here): stop inside it
            # (PlannerNode sets .tick when a tick begins and counts .ticks when it ends)
            assert _until(
                lambda: (
                    planner.tick == planner.ticks
                    and planner.planner.goals is None
                    and planner.runner.show.name == "ring_show"
                ),
                1.0,
            )
            time.sleep(0.01)
            t_stop2 = time.monotonic()
            reply = request(session, cfg.keys.show, ShowRequest("stop"), ShowReply, timeout=3.0)
            busy = time.monotonic() - t_stop2  # the planner thread's answer
            assert reply.state == "stopped"
            time.sleep(0.3)
            latency2 = robots.halted_after(t_stop2)
            pc2 = radio.gate.halted_at - t_stop2
            assert latency2 <= TICK + SLACK
            # both stops reached the tap; the planner's "stopped" show state may reach the tap
            # before its own copy of the query (another thread) and halt the open gate too
            assert radio.tap.stops == 2
            assert radio.gate.halts == radio.tap.stops + radio.tap.state_halts <= 4
            if busy > TICK:  # the planner was inside its tick: that tick's motion came late
                assert radio.gate.zeroed >= 1  # and went out as a stop
            with capsys.disabled():
                print(
                    f"[lab] stop while the planner thread was busy (it replied after "
                    f"{1e3 * busy:.0f} ms): stop frames written after {1e3 * pc2:.2f} ms, "
                    f"every robot's firmware at 0 after {1e3 * latency2:.2f} ms; "
                    f"{radio.gate.zeroed} planner tick(s) with motion sent as stops"
                )
            reply = request(session, cfg.keys.show, ShowRequest("goto", step=0), ShowReply)
            assert reply.ok and reply.state == "moving"
            # moving again after both stops (once missed in a loaded suite on e05d11e; the
            # planner's own account says why if it happens again)
            t_goto = time.monotonic()
            assert robots.wait(moving, 60.0) is not None, (
                f"not moving {time.monotonic() - t_goto:.0f} s after goto 0: gate closed "
                f"{radio.gate.closed}, tap releases {radio.tap.releases} (show state "
                f"{radio.tap.state_releases}); {_why(lab)}"
            )
        # a dead camera: after pose_timeout the planner commands every robot to stand still
        lab.threads["camera"].join()
        t_cam = time.monotonic()
        t_hold = robots.wait(halted, 2.0)
        assert t_hold is not None and t_hold - t_cam <= cfg.pose_timeout + 2 * TICK + SLACK
        # held by the pose_timeout rule or, sooner, by the stale-pose rule (no detection for
        # 0.25 s: docs/architecture.md section 13)
        assert lab.stats.stale_ticks + lab.threads["planner"].core.held >= 1
        assert lab.threads["planner"].core.runner.state == "moving"  # the show itself goes on
    finally:
        n_before = len(robots.frames())
        lab.shutdown("test")
    # shutdown: the planner was stopped first, then every robot got the stop-now flag
    assert lab.stats.stop_reply == "stopped" and lab.stats.all_stop_sent
    time.sleep(0.1)
    flagged, addressed = _flagged(robots.frames(n_before))
    assert len(flagged) >= cfg.all_stop_repeats * 2  # 10 robots: 2 SSR1 frames per tick
    assert addressed == set(robots.addresses)
    assert halted(robots.wheels())
    # the same figures as a simulation, measured on the tracked poses: the recorded robots
    # stand still on their ring (0.55 m radius, 10 robots: 0.340 m apart), so nothing converges
    s = lab.result().summary()
    # two stops by the operator, one by the shutdown
    assert s["loop"] == "lab" and s["robots"] == 10 and s["operator_stops"] == 3
    assert s["contacts"] == 0 and s["wheel_limit_breaches"] == 0 and not s["completed"]
    names = [t["name"] for t in s["transitions"]]
    assert names[:2] == ["circle", "two lines"] and "ring" in names, names
    assert all(t["time"] is None and t["bound"] > 0 for t in s["transitions"])
    # a step before the one stopped in can only have ended by timing out (the recorded robots
    # never move): on a slow machine the stretch before the operator's stop outlasts step 0
    assert all(t["stuck"] == (t["step"] < stopped_in) for t in s["transitions"][:2]), (
        stopped_in,
        s["transitions"][:2],
    )
    # How well the tracker followed the replay: judged when the camera passed on at least 90 %
    # of the frames. On a machine loaded past its cores (load 7 on 2 cores) the camera drops
    # frames as overdue, and the LED codes' erasures then left 8 of 10 robots unidentified for
    # the last 10 s; the replay's own figures are tests/swarmstage/test_replay_camera.py's.
    cam = lab.threads["camera"].core
    late = cam.late / max(1, cam.late + cam.published)
    if late > 0.1:
        with capsys.disabled():
            print(
                f"[lab] tracking not judged: the camera dropped {100 * late:.0f} % of frames late"
            )
        return
    chord = 2 * 0.55 * np.sin(np.pi / 10)
    assert abs(s["min_separation"] - (chord - 2 * 0.045)) < 0.005, (s["min_separation"], late)
    pose = lab.result().trace["pose"]
    seen = np.isfinite(pose[:, :, 0])
    # every robot tracked at the end: within the last 10 s of ticks (rows repeat the newest
    # poses message, in which a robot can be coasting, not valid)
    assert seen[-100:].any(axis=0).all(), (seen[-100:].sum(axis=0), late)
    radius = np.hypot(pose[..., 0], pose[..., 1])[seen]
    assert np.max(np.abs(radius - 0.55)) < 0.005


def test_recording_end_stops_the_run_with_an_all_stop(recording, robots, tmp_path):
    cfg = load_lab(write_lab(tmp_path, recording, robots.port, loop=False))
    t0 = time.monotonic()
    rrd = tmp_path / "lab.rrd"
    run = run_lab(cfg, threading.Event(), record=str(rrd))
    assert rrd.stat().st_size > 10_000  # the monitor wrote frames, poses, ...
    assert run.stats.shutdown_reason == "camera stream ended"
    assert time.monotonic() - t0 < 15.0
    assert run.stats.all_stop_sent
    assert run.threads["camera"].core.published + run.threads["camera"].core.late == FRAMES
    time.sleep(0.1)
    flagged, addressed = _flagged(robots.frames()[-2:])
    assert len(flagged) == 2 and addressed == set(robots.addresses)


def test_all_stop_over_a_dead_link_is_reported(recording, tmp_path, caplog):
    cfg = load_lab(write_lab(tmp_path, recording, str(tmp_path / "no-such-tty"), loop=False))
    run = run_lab(cfg, threading.Event())
    assert run.stats.shutdown_reason == "camera stream ended"
    assert not run.stats.all_stop_sent
    assert "all-stop not delivered: radio link" in caplog.text


def _node_processes(lab: Path) -> list[int]:
    """Pids of `swarmstage node NAME --config LAB` processes still running."""
    pids = []
    for d in Path("/proc").iterdir():
        try:
            cmd = (d / "cmdline").read_bytes().split(b"\0")
        except OSError:
            continue
        if str(lab).encode() in cmd and b"node" in cmd:
            pids.append(int(d.name))
    return pids


@pytest.mark.slow
def test_cli_run_processes_operator_and_sigint(recording, robots, tmp_path, capsys):
    """`swarmstage run --processes` (planner and tracker in processes of their own): the
    operator's stop measured at the robots, the `swarmstage show` remote, Ctrl-C."""
    lab = write_lab(tmp_path, recording, robots.port)
    cfg = load_lab(lab)
    # (faulthandler: a crash at exit prints every thread's Python stack)
    env = {**os.environ, "PYTHONPATH": str(ROOT), "CI": "1", "PYTHONFAULTHANDLER": "1"}
    proc = subprocess.Popen(
        [sys.executable, "-m", "swarmstage", "run", "--config", str(lab), "--processes"]
        + ["--summary", str(tmp_path / "run.json")],
        cwd=ROOT,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    try:
        if robots.wait(moving, 120.0) is None:
            proc.send_signal(signal.SIGINT)
            try:
                out, _ = proc.communicate(timeout=30)
            except subprocess.TimeoutExpired:
                proc.kill()
                out, _ = proc.communicate()
            pytest.fail(f"the show never started; swarmstage run said:\n{out[-4000:]}")
        assert len(_node_processes(lab)) == 2
        assert main(["show", "status", "--config", str(lab)]) == 0
        with open_session(cfg.bus, "connect", cfg.bus.listen) as session:
            with AliveWatcher(session, cfg.keys) as alive:
                assert alive.wait_for("planner", timeout=5.0)
                assert alive.wait_for("radio.ready", timeout=5.0)  # its stop tap is known
            t_stop = time.monotonic()
            reply = request(session, cfg.keys.show, ShowRequest("stop"), ShowReply)
            assert reply.state == "stopped"
            time.sleep(0.3)
            latency = robots.halted_after(t_stop)
            assert latency <= TICK + SLACK
        with capsys.disabled():
            print(
                f"\n[lab --processes] operator stop: every robot at 0 after {1e3 * latency:.2f} ms"
            )
        assert main(["show", "goto", "2", "--config", str(lab)]) == 0
        assert robots.wait(moving, 30.0) is not None
        t_stop = time.monotonic()
        assert main(["show", "stop", "--config", str(lab)]) == 0
        time.sleep(0.3)
        assert robots.halted_after(t_stop) <= 2.0  # includes the tool's own session set-up
        assert main(["show", "goto", "99", "--config", str(lab)]) == 1  # refused: no step 99
        ring = tmp_path / "ring.toml"
        ring.write_text(RING)
        assert main(["show", "load", str(ring), "--config", str(lab)]) == 0
        assert robots.wait(moving, 30.0) is not None
        ring.write_text(RING.replace("r_outer", "r_outter"))
        assert main(["show", "load", str(ring), "--config", str(lab)]) == 1
        assert "step[0].pattern[0]" in capsys.readouterr().out
        n_before = len(robots.frames())
        proc.send_signal(signal.SIGINT)
        out, _ = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 0, out
    assert "all-stop sent: True" in out and "planner: stopped" in out
    flagged, addressed = _flagged(robots.frames(n_before))
    assert len(flagged) >= 6 and addressed == set(robots.addresses)
    assert halted(robots.wheels())
    assert _node_processes(lab) == []
    summary = json.loads((tmp_path / "run.json").read_text())
    assert summary["loop"] == "lab" and summary["robots"] == 10 and summary["contacts"] == 0
    assert summary["transitions"][0]["name"] == "circle"


def test_show_command_without_a_run(tmp_path, capsys):
    port = free_port()
    assert main(["show", "status", "--endpoint", f"tcp/127.0.0.1:{port}", "--timeout", "0.3"]) == 3
    assert "no planner" in capsys.readouterr().err
    assert main(["show", "goto", "x"]) == 2
    assert "step must be an integer" in capsys.readouterr().err
    assert main(["show", "stop", "now"]) == 2
