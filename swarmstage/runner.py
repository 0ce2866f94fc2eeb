"""Running the stack's nodes: on threads of the run's process, or as ``swarmstage node NAME``
processes; one :class:`Run` owns them, the same for every backend (docs/stack.md).

- :class:`NodeThread`: one node (swarmstage.stack.NodeSpec) on its own thread with its own
  zenoh session, connecting to the run's endpoint.
- :meth:`Run.spawn`: one node as a process of its own (``swarmstage node NAME`` with the
  stack's arguments); it declares ``alive/<name>.ready`` once built, which the run waits for.
  :func:`run_node_process` is that process's side.
- :class:`Run`: the run's listening session (an endpoint in use is a clear error, never a move
  to another port), its threads and processes, and the shutdown in the safety path's order:
  a stop request to the planner, the planner ended, the camera, then the radio with its
  all-stop to every robot, then everything else (swarmstage.safety).
"""

from __future__ import annotations

import contextlib
import logging
import os
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from swarmstage.bus import AliveWatcher, BusConfig, Keys, _someone_listens, open_session, secured
from swarmstage.node import Node
from swarmstage.security.roles import role_for_node
from swarmstage.stack import NodeSpec, Stack

log = logging.getLogger(__name__)

# the order a run stops its nodes in: no more commands from the planner, no more frames, then
# the radio sends the all-stop and closes; the measurement listener hears everything before it
SHUTDOWN_ORDER = ("planner", "camera", "radio", "tracker", "monitor", "measure")


class NodeThread:
    """One node on its own thread and its own zenoh session (``role`` "connect" to
    ``endpoint``; "auto" for a node process started on its own). The core is reachable as
    ``core`` once ``ready`` is set; ``node`` is its bus Node; ``done`` is set when the thread
    ends, ``error`` holds what ended it early."""

    def __init__(
        self,
        spec: NodeSpec,
        bus: BusConfig,
        endpoint: str,
        arena_keys: Keys,
        *,
        role: str = "connect",
    ) -> None:
        self.spec = spec
        self.name = spec.name
        self.bus = bus
        self.endpoint = endpoint
        self.keys = arena_keys
        self.role = role
        self.ready = threading.Event()
        self.stop = threading.Event()
        self.done = threading.Event()
        self.error: BaseException | None = None
        self.core: Any = None
        self.node: Node | None = None
        self.thread = threading.Thread(target=self._run, name=f"node {self.name}", daemon=True)
        self.thread.start()

    def _run(self) -> None:
        try:
            identity = role_for_node(self.name) if secured(self.bus) else None
            with open_session(
                self.bus,
                self.role,
                self.endpoint,
                identity=identity,  # type: ignore[arg-type]
            ) as session:
                node = self.node = Node(self.name, session, self.keys)
                try:
                    self.core = self.spec.build(node)
                    node.mark_ready()
                    self.ready.set()
                    self.spec.loop(node, self.core, self.stop)
                finally:
                    try:
                        if self.spec.before_close is not None and self.core is not None:
                            self.spec.before_close(self.core)
                    finally:
                        close = getattr(self.core, "close", None)
                        if callable(close):
                            close()
                        node.close()
        except BaseException as e:  # noqa: BLE001 - reported by the run
            self.error = e
            if isinstance(e, (ValueError, OSError)):  # bad input / device: no traceback
                log.error("node %s failed: %s", self.name, e)
            else:
                log.exception("node %s failed", self.name)
        finally:
            self.ready.set()
            self.done.set()

    def join(self, timeout: float = 10.0) -> None:
        self.stop.set()
        self.thread.join(timeout=timeout)


@dataclass
class RunStats:
    """What a run's shutdown and safety path did (filled while it runs; read any time)."""

    shutdown_reason: str = ""
    stop_reply: str = ""  # the planner's answer to the shutdown stop request
    all_stop_sent: bool = False
    operator_stops: int = 0  # stop requests the radio's tap acted on
    gated_ticks: int = 0  # ticks with motion that arrived while stopped, sent as stops
    stale_ticks: int = 0  # wall-clock planner ticks with poses older than pose_timeout
    counters: dict[str, Any] = field(default_factory=dict)


class Run:
    """The nodes of one run of ``stack``: ``open()`` the listening session, ``start`` threads
    and ``spawn`` processes, ``wait_ready``, ``failure()`` while it runs, ``shutdown()``.

    log_dir: where node processes write their output (``NAME.log``; default: stderr)."""

    def __init__(self, stack: Stack, *, log_dir: str | Path | None = None) -> None:
        self.stack = stack
        self.keys = stack.keys
        self.endpoint = stack.endpoint
        self.log_dir = None if log_dir is None else Path(log_dir)
        self.threads: dict[str, NodeThread] = {}
        self.procs: dict[str, subprocess.Popen] = {}
        self._stats = RunStats()
        self.session: Any = None
        self._session_cm: Any = None
        self._switch: float | None = None
        self._shut = False

    # ---------------------------------------------------------------- start
    def open(self, *, join_router: bool = False) -> Any:
        """Open the run's listening session on the stack's endpoint (BusError naming it when
        it is in use) and return it. ``join_router`` (mTLS, a simulator whose nodes run
        elsewhere): when an mTLS listener answers at the endpoint already (a lab's router),
        join it as a client instead."""
        if self.stack.switch_interval is not None:
            self._switch = sys.getswitchinterval()
            sys.setswitchinterval(min(self._switch, self.stack.switch_interval))
        # mTLS: the simulator's session is the hub of a simulated run, the launcher's (role
        # "router") of a lab run
        identity, role = None, "listen"
        if secured(self.stack.bus):
            identity = "sim" if self.stack.backend == "sim" else "router"
            if join_router and _someone_listens(self.endpoint):  # a lab's router: join it
                role = "connect"
                log.info("mTLS: %s listens already (a router): connecting to it", self.endpoint)
        self._session_cm = open_session(self.stack.bus, role, self.endpoint, identity=identity)
        try:
            self.session = self._session_cm.__enter__()
        except BaseException:
            self._restore_switch()
            raise
        return self.session

    def start(self, name: str, **options: Any) -> NodeThread:
        """Node ``name`` on a thread (``options``: swarmstage.stack.Stack.node's). A node of
        that name started before (and stopped) is replaced: a restart."""
        if name == "radio":
            options.setdefault("on_all_stop", self._on_all_stop)
        spec = self.stack.node(name, **options)
        t = NodeThread(spec, self.stack.bus, self.endpoint, self.keys)
        self.threads[name] = t
        return t

    def spawn(self, name: str, *extra: str) -> subprocess.Popen:
        """Node ``name`` as a ``swarmstage node`` process of its own, in a session of its own
        (Ctrl-C reaches the run, which stops the robots first and then ends its processes); a
        node process whose run vanished ends by itself."""
        args = [sys.executable, "-m", "swarmstage", "node", name, *self.stack.process_args()]
        args += list(extra)
        out: Any = subprocess.DEVNULL
        err: Any = None
        if self.log_dir is not None:
            out = err = open(self.log_dir / f"{name}.log", "w")  # noqa: SIM115 - closed below
        proc = subprocess.Popen(args, stdout=out, stderr=err, start_new_session=True)
        if self.log_dir is not None:
            out.close()  # the child has its own descriptor
        self.procs[name] = proc
        return proc

    def wait_ready(self, timeout: float = 60.0) -> None:
        """Until every thread and process started so far is up; RuntimeError naming the node
        that is not (after ``timeout`` s, or at once when it failed)."""
        deadline = time.monotonic() + timeout
        for t in self.threads.values():
            if not t.ready.wait(max(0.0, deadline - time.monotonic())):
                raise RuntimeError(f"node {t.name} did not start within {timeout:.0f} s")
            if t.error is not None:
                raise RuntimeError(f"node {t.name} did not start: {t.error!r}")
        if not self.procs:
            return
        with AliveWatcher(self.session, self.keys) as alive:
            for name, proc in self.procs.items():
                while not alive.wait_for(f"{name}.ready", timeout=0.1):
                    if proc.poll() is not None:
                        raise RuntimeError(
                            f"node {name} (process {proc.pid}) exited with status "
                            f"{proc.returncode} before it was ready"
                        )
                    if time.monotonic() > deadline:
                        raise RuntimeError(f"node {name} (process {proc.pid}) did not start")

    # ---------------------------------------------------------------- while it runs
    def failure(self, ended_ok: tuple[str, ...] = ()) -> str | None:
        """Why the run must end now, or None: a node process exited, a node thread failed or
        ended (a thread in ``ended_ok`` ending without error is reported as "NAME ended")."""
        for name, proc in self.procs.items():
            if proc.poll() is not None:
                return f"node {name} process exited with status {proc.returncode}"
        for t in list(self.threads.values()):
            if t.error is not None or t.done.is_set():
                if t.name in ended_ok and t.error is None:
                    return f"{t.name} ended"
                return f"node {t.name} stopped: {t.error!r}"
        return None

    def core(self, name: str) -> Any:
        """The core of a node thread (None: not running on a thread of this run)."""
        t = self.threads.get(name)
        return None if t is None else t.core

    @property
    def stats(self) -> RunStats:
        """The run's figures, the radio's and the planner's read from their cores now."""
        s = self._stats
        radio = self.core("radio")
        if radio is not None and hasattr(radio, "tap"):
            s.operator_stops = radio.tap.stops
            s.gated_ticks = radio.gate.zeroed
        planner = self.core("planner")
        if planner is not None:
            s.stale_ticks = planner.stale_ticks
        return s

    def _on_all_stop(self, sent: bool) -> None:
        self._stats.all_stop_sent = sent

    # ---------------------------------------------------------------- shutdown
    def request_stop(self, timeout: float = 0.5) -> str:
        """Ask the planner to stop every robot (the first step of every shutdown)."""
        from swarmstage.messages import ShowReply, ShowRequest
        from swarmstage.node import request

        try:
            reply = request(
                self.session, self.keys.show, ShowRequest("stop"), ShowReply, timeout=timeout
            )
            return reply.state
        except Exception as e:  # noqa: BLE001 - the all-stop does not need it
            return f"failed: {e}"

    def shutdown(self, reason: str = "shutdown") -> None:
        """Stop the robots first, then every node (SHUTDOWN_ORDER), then close the session.
        Idempotent."""
        if self._shut:
            return
        self._shut = True
        s = self._stats
        s.shutdown_reason = reason
        log.info("run stopping (%s)", reason)
        planner = self.threads.get("planner")
        planner_up = "planner" in self.procs or (planner is not None and planner.ready.is_set())
        if self.session is not None and planner_up:
            s.stop_reply = self.request_stop()
        names = [n for n in SHUTDOWN_ORDER if n in self.threads or n in self.procs]
        names += [n for n in {**self.threads, **self.procs} if n not in names]
        for name in names:
            t = self.threads.get(name)
            if t is not None:
                t.join()
            proc = self.procs.get(name)
            if proc is not None:
                end_process(name, proc)
        self.stats  # noqa: B018 - the cores' last figures
        for name, t in self.threads.items():
            if t.node is not None:
                s.counters[name] = t.node.counters()
        if self._session_cm is not None:
            self._session_cm.__exit__(None, None, None)
            self._session_cm = None
            self.session = None
        self._restore_switch()

    def _restore_switch(self) -> None:
        if self._switch is not None:
            sys.setswitchinterval(self._switch)
            self._switch = None


def end_process(name: str, proc: subprocess.Popen, timeout: float = 10.0) -> None:
    """SIGTERM, then SIGKILL after ``timeout`` s."""
    if proc.poll() is None:
        proc.terminate()
        try:
            proc.wait(timeout)
        except subprocess.TimeoutExpired:
            log.warning("node %s (process %d) did not stop; killed", name, proc.pid)
            proc.kill()
            proc.wait()


@contextlib.contextmanager
def switch_interval(seconds: float | None) -> Iterator[None]:
    """Run a block with the interpreter's thread switch interval at most ``seconds``."""
    if seconds is None:
        yield
        return
    before = sys.getswitchinterval()
    sys.setswitchinterval(min(before, seconds))
    try:
        yield
    finally:
        sys.setswitchinterval(before)


def run_node_process(stack: Stack, name: str, stop: threading.Event, **options: Any) -> NodeThread:
    """``swarmstage node NAME``: one node of ``stack`` in this process until ``stop`` is set,
    its parent process ends or the node fails (RuntimeError). It listens on the stack's
    endpoint when nobody does yet, else connects; prints one line on stdout once it is up."""
    with switch_interval(stack.switch_interval):
        spec = stack.node(name, **options)
        t = NodeThread(spec, stack.bus, stack.endpoint, stack.keys, role="auto")
        t.ready.wait()
        if t.error is not None:
            raise RuntimeError(f"node {name} did not start: {t.error}")
        print(f"swarmstage node {name}: ready", flush=True)
        parent = os.getppid()
        while not stop.wait(0.05):
            if t.done.is_set() or os.getppid() != parent:
                break
        t.join()
        if t.error is not None:
            raise RuntimeError(f"node {name} failed: {t.error}")
    return t
