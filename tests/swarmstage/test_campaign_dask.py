"""`swarmstage campaign --scheduler` on a real Dask cluster started here as separate processes on
loopback (`dask scheduler`, two `dask worker`, dashboards off): the same 16 ideal-loop episodes
as a local run, with one worker killed mid-campaign while it runs an episode. Every episode is
logged once, with the figures of the local run (the ideal loop is deterministic)."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from swarmstage.bus import free_port
from swarmstage.campaign.log import read_log
from swarmstage.cli import main
from tests.swarmstage.test_campaign import FIGURES, by_k, tiny_spec

EPISODES = 16
DASK = str(Path(sys.executable).with_name("dask"))


def _start(args: list[str], log: Path) -> subprocess.Popen:
    f = log.open("w")
    return subprocess.Popen(
        [DASK, *args], stdout=f, stderr=subprocess.STDOUT, start_new_session=True
    )


def _stop(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGTERM)
        try:
            proc.wait(10)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(10)


def _wait_port(port: int, timeout: float = 60.0) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        with socket.socket() as s:
            if s.connect_ex(("127.0.0.1", port)) == 0:
                return
        time.sleep(0.2)
    pytest.fail(f"no Dask scheduler on 127.0.0.1:{port} after {timeout} s")


def _ppid(pid: int) -> int | None:
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    return int(stat.rsplit(")", 1)[1].split()[1])


def episode_processes_under(root: int) -> list[int]:
    """Pids of the episode processes (``swarmstage.campaign.child``) descended from root."""
    found = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            cmd = (entry / "cmdline").read_bytes()
        except OSError:
            continue
        if b"swarmstage.campaign.child" not in cmd:
            continue
        pid = p = int(entry.name)
        while p and p != 1:
            p = _ppid(p)
            if p == root:
                found.append(pid)
                break
    return found


def _alive(pid: int) -> bool:
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


@pytest.mark.slow
def test_cluster_gives_the_local_figures_with_a_worker_killed_mid_campaign(tmp_path):
    spec = tiny_spec(tmp_path)
    local, remote = tmp_path / "local.jsonl", tmp_path / "cluster.jsonl"
    base = ["campaign", spec, "--episodes", str(EPISODES), "--seed", "11", "--quiet"]
    port = free_port()
    address = f"tcp://127.0.0.1:{port}"
    procs = [_start(["scheduler", "--host", "127.0.0.1", "--port", str(port),
                     "--no-dashboard"], tmp_path / "scheduler.log")]  # fmt: skip
    try:
        _wait_port(port)
        for name in ("w1", "w2"):
            procs.append(
                _start(
                    [
                        "worker",
                        address,
                        "--host",
                        "127.0.0.1",
                        "--nthreads",
                        "1",
                        "--nworkers",
                        "1",
                        "--no-dashboard",
                        "--name",
                        name,
                    ],
                    tmp_path / f"{name}.log",
                )  # fmt: skip
            )
        victim = procs[1]
        codes = []
        runner = threading.Thread(
            target=lambda: codes.append(main([*base, "--scheduler", address, "--log", str(remote)]))
        )
        runner.start()
        # kill worker w1 (its whole process group: the CLI, its nanny, the worker) while it
        # runs an episode, once a few episodes are logged
        deadline = time.monotonic() + 600
        lost: list[int] = []
        while time.monotonic() < deadline and runner.is_alive():
            done = len(read_log(remote)[0])
            running = episode_processes_under(victim.pid)
            if done >= 3 and running:
                os.killpg(victim.pid, signal.SIGKILL)
                lost = running
                break
            time.sleep(0.1)
        assert lost, "worker w1 never ran an episode after the third was logged"
        logged_at_kill = len(read_log(remote)[0])
        time.sleep(2.0)
        assert not any(_alive(p) for p in lost)  # its episode process died with it
        runner.join(900)
        assert not runner.is_alive()
        assert codes == [0]
        assert logged_at_kill < EPISODES
        cluster = by_k(remote)  # every episode logged once
        assert sorted(cluster) == list(range(EPISODES))
        # the episodes logged after the kill (one line of grace for the race) ran on w2
        order = [r["k"] for r in read_log(remote)[0]]
        after = {cluster[k]["worker"]["via"] for k in order[logged_at_kill + 1 :]}
        assert len(after) == 1 and len(order) - logged_at_kill >= 2
        # the same episodes locally: the same figures
        assert main([*base, "--jobs", "2", "--log", str(local)]) == 0
        here = by_k(local)
        for k in range(EPISODES):
            assert {f: cluster[k][f] for f in FIGURES} == {f: here[k][f] for f in FIGURES}, k
            assert cluster[k]["verdict"] == "ok"
    finally:
        for p in reversed(procs):
            _stop(p)
