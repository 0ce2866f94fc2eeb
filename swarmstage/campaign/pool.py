"""Episodes in processes of their own: :func:`run_isolated` runs one
(``python -m swarmstage.campaign.child``) with a wall-clock timeout and turns a crash or a hang
into an ``error`` record with the stderr tail; :func:`run_local` runs many on a local pool of
``jobs`` at a time. The Dask path (swarmstage.campaign.dask) runs :func:`run_isolated` on the
cluster's workers, so an episode runs the same way wherever it runs.
"""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterable
from concurrent.futures import FIRST_COMPLETED, ThreadPoolExecutor, wait
from typing import Any

from swarmstage.campaign.child import PARENT_ENV
from swarmstage.campaign.episodes import RESULT_PREFIX, blank_record

STDERR_TAIL = 4000  # characters of an episode's stderr kept in an error record (its end)

_live: set[subprocess.Popen] = set()  # episode processes running now (killed on Ctrl-C)
_live_lock = threading.Lock()


def run_isolated(ep: dict[str, Any], *, via: str = "local") -> dict[str, Any]:
    """Run episode ``ep`` (episodes.draw) in a new Python process; its record, with
    ``wall_s`` and ``worker`` (host, pid of the episode's process, ``via``: "local" or the
    Dask worker's address). Never raises for the episode's sake: a non-zero exit, a signal or
    no result within ``ep["timeout"]`` s is an ``error`` record."""
    t0 = time.monotonic()
    env = dict(os.environ)
    env.setdefault("CI", "1")
    env["PYTHONUNBUFFERED"] = "1"
    env[PARENT_ENV] = str(os.getpid())
    proc = subprocess.Popen(
        [sys.executable, "-m", "swarmstage.campaign.child"],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
        start_new_session=True,  # its own process group: a hang is killed with its children
    )
    with _live_lock:
        _live.add(proc)
    hung = False
    try:
        try:
            out, err = proc.communicate(json.dumps(ep), timeout=float(ep["timeout"]))
        except subprocess.TimeoutExpired:
            hung = True
            _kill(proc)
            out, err = proc.communicate()
    finally:
        with _live_lock:
            _live.discard(proc)
    wall = time.monotonic() - t0
    record = None
    for line in reversed(out.splitlines()):
        if line.startswith(RESULT_PREFIX):
            try:
                record = json.loads(line[len(RESULT_PREFIX) :])
            except json.JSONDecodeError:
                record = None
            break
    if record is None:
        record = blank_record(ep)
        if hung:
            reason = f"hung: no result within {float(ep['timeout']):g} s (killed)"
        elif proc.returncode < 0:
            reason = f"crashed: killed by {_signal_name(-proc.returncode)}"
        else:
            reason = f"crashed: exit status {proc.returncode}"
        record["reason"] = reason
        record["stderr"] = err[-STDERR_TAIL:]
    record.pop("pid", None)
    record["wall_s"] = wall
    record["worker"] = {"host": socket.gethostname(), "pid": proc.pid, "via": via}
    return record


def _kill(proc: subprocess.Popen) -> None:
    try:
        os.killpg(proc.pid, signal.SIGKILL)
    except (ProcessLookupError, PermissionError):
        proc.kill()


def _signal_name(sig: int) -> str:
    try:
        return signal.Signals(sig).name
    except ValueError:
        return f"signal {sig}"


def kill_running() -> None:
    """Kill every episode process this process started that is still running (Ctrl-C)."""
    with _live_lock:
        procs = list(_live)
    for p in procs:
        _kill(p)


def run_local(
    episodes: Iterable[dict[str, Any]],
    jobs: int,
    on_record: Callable[[dict[str, Any]], None],
) -> None:
    """Run ``episodes`` ``jobs`` at a time, each in its own process; ``on_record(record)`` on
    this thread as each finishes (in the order they finish)."""
    pending = iter(episodes)
    with ThreadPoolExecutor(max_workers=jobs, thread_name_prefix="episode") as pool:
        running = set()
        try:
            for ep in pending:
                running.add(pool.submit(run_isolated, ep))
                if len(running) >= jobs:
                    done, running = wait(running, return_when=FIRST_COMPLETED)
                    for f in done:
                        on_record(f.result())
            while running:
                done, running = wait(running, return_when=FIRST_COMPLETED)
                for f in done:
                    on_record(f.result())
        except BaseException:
            for f in running:
                f.cancel()
            kill_running()
            raise
