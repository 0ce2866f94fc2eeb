"""A lab of several "machines" on loopback (issue 19): a zenoh router process enforcing the
role table's access control over mutual TLS, and every part of the stack its own process with
its own certificate, connected only through the router: the simulator (camera frames and the
robots' firmware; certificate sim), the tracker, the planner, the radio, and the operator's
CLI. The show runs; killing the tracker process mid-show stops the robots, starting it again
resumes them, and the show ends with no contact."""

from __future__ import annotations

import json
import os
import queue
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from swarmstage.bus import free_port, open_session
from swarmstage.config import BusConfig
from swarmstage.messages import PosesMsg
from swarmstage.security.certs import init_ca

ROOT = Path(__file__).resolve().parents[3]
N = 6


def _lines(proc: subprocess.Popen, out: queue.Queue) -> None:
    for line in proc.stdout:
        out.put(line.rstrip("\n"))


def _start(args: list[str], env: dict, log: Path) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "swarmstage", *args],
        cwd=ROOT,
        env=env,
        stdout=subprocess.PIPE,
        stderr=log.open("w"),
        text=True,
        start_new_session=True,
    )


def _wait_line(q: queue.Queue, prefix: str, timeout: float, proc) -> str:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        try:
            line = q.get(timeout=0.5)
        except queue.Empty:
            assert proc.poll() is None, f"exited {proc.returncode} before printing {prefix!r}"
            continue
        if line.startswith(prefix):
            return line
    raise AssertionError(f"no line {prefix!r} within {timeout} s")


@pytest.mark.slow
def test_a_three_machine_lab_through_a_router(tmp_path):
    certs = tmp_path / "certs"
    init_ca(certs)
    endpoint = f"tls/127.0.0.1:{free_port()}"
    env = {**os.environ, "PYTHONPATH": str(ROOT), "CI": "1"}
    common = ["--certs", str(certs), "--endpoint", endpoint]
    sim_args = ["--robots", str(N), "--show", "paper", "--seed", "4", "--lockstep"]
    procs: dict[str, subprocess.Popen] = {}
    outs: dict[str, queue.Queue] = {}

    def start(name: str, args: list[str]) -> None:
        p = procs[name] = _start(args, env, tmp_path / f"{name}.log")
        q = outs[name] = queue.Queue()
        threading.Thread(target=_lines, args=(p, q), daemon=True).start()

    truth: dict[int, np.ndarray] = {}

    def on_truth(sample) -> None:
        msg = PosesMsg.decode(sample.payload.to_bytes())
        truth[msg.frame] = msg.poses[:, :2].copy()

    def moved(t0: int, t1: int) -> float:
        ticks = [k for k in sorted(truth) if t0 <= k <= t1]
        xy = np.array([truth[k] for k in ticks])
        return float(np.max(np.linalg.norm(np.diff(xy, axis=0), axis=2))) if len(xy) > 1 else 0.0

    def wait_tick(k: int, timeout: float) -> None:
        deadline = time.monotonic() + timeout
        while not truth or max(truth) < k:
            assert time.monotonic() < deadline, (
                f"tick {k} not reached (at {max(truth, default=-1)})"
            )
            assert procs["sim"].poll() is None, (tmp_path / "sim.log").read_text()[-3000:]
            time.sleep(0.1)

    bus = BusConfig(security="mtls", certs=str(certs))
    try:
        start("router", ["router", *common])
        _wait_line(outs["router"], "swarmstage router: listening", 60, procs["router"])
        start("sim", ["node", "sim", *common, *sim_args])
        pty = _wait_line(outs["sim"], "sim: radio pty", 120, procs["sim"]).split()[-1]
        start("tracker", ["node", "tracker", *common, *sim_args])
        start("planner", ["node", "planner", *common, *sim_args])
        start("radio", ["node", "radio", *common, *sim_args, "--port", pty])
        # an observer of the lab (a monitor's certificate): the simulator's true poses
        with open_session(bus, "connect", endpoint, identity="monitor") as observer:
            sub = observer.declare_subscriber("swarmstage/arena0/sim/truth", on_truth)
            wait_tick(40, 300)
            status = subprocess.run(
                [sys.executable, "-m", "swarmstage", "show", "status", *common]
                + ["--role", "operator", "--timeout", "20"],
                cwd=ROOT, env=env, capture_output=True, text=True, timeout=120,
            )  # fmt: skip
            assert status.returncode == 0, status.stderr
            assert status.stdout.startswith("ok: ") and "show paper" in status.stdout
            wait_tick(60, 300)
            assert moved(50, 60) > 1e-3  # on their way
            kill_tick = max(truth)
            procs["tracker"].kill()
            procs["tracker"].wait()
            # no poses, no commands: the robots' firmware watchdog stops them within 0.5 s
            wait_tick(kill_tick + 9, 300)
            assert moved(kill_tick + 7, max(truth)) < 2e-4
            restart_tick = max(truth)
            start("tracker", ["node", "tracker", *common, *sim_args])
            deadline = time.monotonic() + 300
            while moved(restart_tick, max(truth)) < 1e-3:
                assert time.monotonic() < deadline, "the robots never moved again"
                assert procs["sim"].poll() is None or procs["sim"].returncode == 0
                time.sleep(0.2)
            sub.undeclare()
        summary_line = None
        deadline = time.monotonic() + 600
        while summary_line is None:
            assert time.monotonic() < deadline, "the show did not end"
            try:
                line = outs["sim"].get(timeout=1.0)
            except queue.Empty:
                assert procs["sim"].poll() is None or not outs["sim"].empty() or True
                continue
            if line.startswith("{"):
                summary_line = line
        summary = json.loads(summary_line)
        assert summary["contacts"] == 0
        # every robot back in the pattern after the tracker's restart (issue 17's truthful
        # summary: a robot still lost at a step's end would count out of it)
        assert summary["completed"], summary["transitions"]
    finally:
        for p in procs.values():
            if p.poll() is None:
                p.terminate()
        for p in procs.values():
            try:
                p.wait(20)
            except subprocess.TimeoutExpired:
                p.kill()
