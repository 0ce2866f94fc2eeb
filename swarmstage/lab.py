"""The lab PC (``swarmstage run --config FILE``): live camera, tracker, planner on the wall clock,
serial radio, optional rerun monitor, each node on its own thread with its own zenoh session
(or, with ``processes``, the planner and the tracker in processes of their own).

The run's first session (this module's, on the main thread) listens on the bus config's
endpoint; every node connects there, and so does an operator (``swarmstage show stop``).

Safety:

- the operator stop (``ShowRequest("stop")`` on the show queryable) is seen twice: the planner
  answers it (zero commands at once and from then on), and the radio's :class:`StopTap`, a
  second queryable that never answers, halts every robot on the spot (*stop now*) and keeps the
  radio's :class:`StopGate` closed until the next "next" / "goto" / "load", so neither a busy
  planner thread nor a tick computed before the stop can delay it or undo it;
- a planner tick whose newest poses are older than ``pose_timeout`` treats every robot as lost
  (v = w = 0) until poses come again: a dead camera or tracker never leaves robots driving on
  stale poses;
- shutdown (SIGINT / SIGTERM, a node failing, the camera stream ending) first sends a stop
  request, ends the planner, then sends SSR1 frames with the *stop now* flag to every robot of
  the fleet (``all_stop_repeats`` times) before the radio link closes; the robots' firmware
  watchdog (0.5 s) covers a PC that dies outright.

Config file format and measured stop latency: ``docs/lab.md``; example ``config/lab.toml``.
"""

from __future__ import annotations

import dataclasses
import logging
import os
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from planner.robot import RobotType
from swarmstage.bus import Keys, keys, open_session
from swarmstage.config import (
    ArenaFile,
    BusConfig,
    ConfigError,
    FleetConfig,
    Where,
    check_keys,
    config_dir,
    integer,
    load_arena,
    load_bus,
    load_fleet,
    load_radio,
    load_robot_type,
    number,
    read_toml,
    string,
    table,
)
from swarmstage.node import Node
from swarmstage.shows import LoadedShow

log = logging.getLogger(__name__)

_LAB_KEYS = {"fleet", "arena", "radio", "bus", "robot_type", "show", "seed"}
_LAB_KEYS |= {"start_timeout", "pose_timeout", "all_stop_repeats", "processes"}
PROCESS_NODES = ("planner", "tracker")  # the nodes that can run as processes of their own
_CAMERA_KEYS = {"source", "exposure", "loop", "max_lag"}
_MONITOR_KEYS = {"record", "serve"}
SWITCH_INTERVAL = 0.001  # s, the interpreter's thread switch interval during a lab run


# ------------------------------------------------------------------------------ config
@dataclass(frozen=True)
class LabConfig:
    """A lab run, validated (every file it names loaded and checked).

    camera_source: "camera:N", a device path (/dev/videoN) or a recording (absolute path);
    exposure: camera exposure in the backend's units (None: auto); loop: replay a recording
    forever; max_lag: s a recording frame may be overdue before it is dropped;
    start_timeout: s of poses after which the show starts with the robots identified so far;
    pose_timeout: s without new poses after which every robot is commanded to stand still;
    all_stop_repeats: stop-flag frames sent to every robot on shutdown;
    processes: nodes (of PROCESS_NODES) run as processes of their own instead of threads;
    record: rerun .rrd file to write; serve: rerun gRPC port on 127.0.0.1 (None: neither).
    """

    path: Path
    robot: RobotType
    fleet: FleetConfig
    arena: ArenaFile
    radio: Any  # radio.settings.RadioConfig, port set from [radio].port
    bus: BusConfig
    show: LoadedShow
    camera_source: str
    exposure: float | None = None
    loop: bool = False
    max_lag: float = 0.1
    seed: int = 0
    start_timeout: float = 10.0
    pose_timeout: float = 0.5
    all_stop_repeats: int = 3
    processes: tuple[str, ...] = ()
    record: str | None = None
    serve: int | None = None

    @property
    def keys(self) -> Keys:
        return keys(self.arena.arena.name)

    @property
    def live(self) -> bool:
        """The camera is a live device, not a recording."""
        return is_live_spec(self.camera_source)


def is_live_spec(spec: str) -> bool:
    return spec.startswith("camera:") or spec.startswith("/dev/video")


def _file(value: Any, where: Where, base: Path) -> Path:
    p = Path(string(value, where))
    p = p if p.is_absolute() else base / p
    if not p.is_file():
        raise where.error(f"file not found: {p}")
    return p


def load_lab(path: str | Path) -> LabConfig:
    """Read and validate a lab config (``config/lab.toml`` is the example). Relative paths in
    it are relative to its folder; left-out files are the built-in config's. Every error is a
    ConfigError naming the file and the key."""
    path = Path(path)
    data = read_toml(path)
    where = Where(path)
    base = path.resolve().parent
    check_keys(data, where, {"lab", "camera", "radio", "monitor"}, {"lab", "camera", "radio"})
    wl = where / "lab"
    lab = table(data["lab"], wl)
    check_keys(lab, wl, _LAB_KEYS, {"show"})

    def sub_file(key: str, default: str) -> Path:
        return _file(lab[key], wl / key, base) if key in lab else config_dir() / default

    fleet = load_fleet(sub_file("fleet", "fleet.toml"))
    arena = load_arena(sub_file("arena", "arena.toml"))
    bus = load_bus(sub_file("bus", "bus.toml"))
    radio = load_radio(sub_file("radio", "radio.toml"))
    robot = _robot_type(lab, wl, base, fleet)
    show = _show(lab, wl, base, len(fleet.robots), arena, robot)
    seed = integer(lab.get("seed", 0), wl / "seed", minimum=0)
    start_timeout = number(lab.get("start_timeout", 10.0), wl / "start_timeout", positive=True)
    pose_timeout = number(lab.get("pose_timeout", 0.5), wl / "pose_timeout", positive=True)
    if pose_timeout < robot.control_period:
        raise (wl / "pose_timeout").error(
            f"must be >= the control period {robot.control_period} s, got {pose_timeout}"
        )
    repeats = integer(lab.get("all_stop_repeats", 3), wl / "all_stop_repeats", minimum=1)
    processes = lab.get("processes", [])
    if not isinstance(processes, list) or not set(processes) <= set(PROCESS_NODES):
        raise (wl / "processes").error(
            f"must be a list of node names out of {list(PROCESS_NODES)}, got {processes!r}"
        )

    wc = where / "camera"
    cam = table(data["camera"], wc)
    check_keys(cam, wc, _CAMERA_KEYS, {"source"})
    source = _camera_source(cam["source"], wc / "source", base, arena)
    exposure = None
    if "exposure" in cam:
        exposure = number(cam["exposure"], wc / "exposure", positive=True)
    loop = cam.get("loop", False)
    if not isinstance(loop, bool):
        raise (wc / "loop").error(f"must be true or false, got {loop!r}")
    if loop and is_live_spec(source):
        raise (wc / "loop").error("only a recording can loop, not a live camera")
    max_lag = number(cam.get("max_lag", 0.1), wc / "max_lag", positive=True)

    wr = where / "radio"
    rad = table(data["radio"], wr)
    check_keys(rad, wr, {"port"}, {"port"})
    radio = dataclasses.replace(radio, port=string(rad["port"], wr / "port"))

    record, serve = None, None
    if "monitor" in data:
        wm = where / "monitor"
        mon = table(data["monitor"], wm)
        check_keys(mon, wm, _MONITOR_KEYS, set())
        if "record" in mon:
            record = string(mon["record"], wm / "record")
        if "serve" in mon:
            serve = integer(mon["serve"], wm / "serve", minimum=1)
            if serve > 65535:
                raise (wm / "serve").error(f"must be a TCP port 1..65535, got {serve}")
    return LabConfig(
        path=path,
        robot=robot,
        fleet=fleet,
        arena=arena,
        radio=radio,
        bus=bus,
        show=show,
        camera_source=source,
        exposure=exposure,
        loop=loop,
        max_lag=max_lag,
        seed=seed,
        start_timeout=start_timeout,
        pose_timeout=pose_timeout,
        all_stop_repeats=repeats,
        processes=tuple(n for n in PROCESS_NODES if n in processes),
        record=record,
        serve=serve,
    )


def lab_bus(path: str | Path) -> tuple[BusConfig, str]:
    """Only the bus config and the arena name of a lab config (what an operator's client needs
    to reach the run), without loading the rest: a stop must not wait for shows to load."""
    path = Path(path)
    data = read_toml(path)
    where = Where(path)
    wl = where / "lab"
    lab = table(data.get("lab"), wl)
    base = path.resolve().parent

    def sub_file(key: str, default: str) -> Path:
        return _file(lab[key], wl / key, base) if key in lab else config_dir() / default

    return load_bus(sub_file("bus", "bus.toml")), load_arena(
        sub_file("arena", "arena.toml")
    ).arena.name


def _robot_type(lab: dict, wl: Where, base: Path, fleet: FleetConfig) -> RobotType:
    types = sorted({r.type for r in fleet.robots})
    if "robot_type" in lab:
        name = string(lab["robot_type"], wl / "robot_type")
        if types != [name] and Path(name).stem not in types:
            raise (wl / "robot_type").error(
                f"{name!r} but the fleet's robots are of type {', '.join(types)}"
            )
        p = base / name
        target: str | Path = p if p.suffix == ".toml" and p.is_file() else name
    elif len(types) == 1:
        target = types[0]
    else:
        raise (wl / "robot_type").error(
            f"missing, and the fleet mixes robot types ({', '.join(types)}): the planner runs one"
        )
    try:
        return load_robot_type(target)
    except ConfigError as e:
        if "file not found" in str(e):
            raise (wl / "robot_type").error(f"no robot type {target!r} ({e})") from None
        raise


def _show(
    lab: dict, wl: Where, base: Path, robots: int, arena: ArenaFile, robot: RobotType
) -> LoadedShow:
    w = wl / "show"
    name = string(lab["show"], w)
    try:
        return load_lab_show(name, base=base, robots=robots, arena=arena, robot=robot)
    except ConfigError as e:
        raise w.error(str(e)) from None


def load_lab_show(
    text: str, *, base: Path, robots: int, arena: ArenaFile, robot: RobotType
) -> LoadedShow:
    """A show for the lab's fleet in the lab's (real) arena: a built-in name, a show file
    (relative to ``base``) or the TOML text of a show (an operator's "load" request).

    A show drawn for fewer robots is scaled up with its arena (``swarmstage.shows``); the lab
    cannot grow its arena, so every scaled step must still fit inside the real one."""
    import tomllib

    from planner.patterns import PatternError
    from planner.show import validate_step
    from swarmstage.shows import load_show, parse_show, prepare_show

    if "\n" in text or "=" in text:
        where = Where("<show request>")
        try:
            data = tomllib.loads(text)
        except tomllib.TOMLDecodeError as e:
            raise ConfigError(f"<show request>: not valid TOML: {e}") from None
        show = prepare_show(
            parse_show(data, where, base), where, robots=robots, arena=arena.arena, robot=robot
        )
        label = show.show.name
    else:
        local = base / text
        target: str | Path = local if local.is_file() else text
        show = load_show(target, robots=robots, arena=arena.arena, robot=robot)
        label = text
    if show.scale != 1.0:
        for i, step in enumerate(show.show.steps):
            try:
                validate_step(step, arena.arena.half_extent)
            except PatternError as e:
                raise ConfigError(
                    f"{label}: drawn for {show.show.robots} robots, scaled x{show.scale:.3f} "
                    f"for the fleet's {robots}, step {i} ({step.name}) no longer fits the "
                    f"{arena.arena.size[0]} x {arena.arena.size[1]} m arena: {e.reason}"
                ) from None
    return show


def _camera_source(value: Any, where: Where, base: Path, arena: ArenaFile) -> str:
    from tracker.frames import FrameError, RecordingSource

    spec = string(value, where)
    cam = arena.camera
    if spec.startswith("camera:"):
        try:
            index = int(spec.split(":", 1)[1])
        except ValueError:
            index = -1
        if index < 0:
            raise where.error(f"{spec!r}: expected camera:N with N a camera index >= 0")
        return spec
    if spec.startswith("/dev/video"):
        if not Path(spec).exists():
            raise where.error(f"{spec}: no such camera device")
        return spec
    p = Path(spec)
    p = p if p.is_absolute() else base / p
    try:
        rec = RecordingSource(p)
    except FrameError as e:
        raise where.error(
            f"{e} (a camera source is camera:N, /dev/videoN or a recording folder/video)"
        ) from None
    try:
        first = next(iter(rec), None)
    finally:
        rec.close()
    if first is None:
        raise where.error(f"{p}: no readable frame in the recording")
    h, w = first.image.shape
    if (w, h) != (cam.width, cam.height):
        raise where.error(
            f"{p}: frames are {w}x{h} px, the arena's camera is {cam.width}x{cam.height}"
        )
    return str(p)


# ------------------------------------------------------------------------------ stop path
def stop_commands(addresses: np.ndarray, *, leds_off: bool = False) -> Any:
    """TickCommands: *stop now* and zero wheels for every address; LEDs off, or (default) as
    they are."""
    from radio.adapters import TickCommands

    n = int(np.asarray(addresses).shape[0])
    zeros = np.zeros(n, np.int64)
    return TickCommands(
        np.asarray(addresses, np.int64),
        zeros,
        zeros,
        np.zeros((n, 3, 3, 3), np.uint8),
        np.ones(n, bool),
        leds_valid=leds_off,
    )


class StopGate:
    """The radio's CommandSink with the operator stop in front of it.

    ``halt()`` (from the stop tap, on zenoh's thread) sends *stop now* to every robot at once
    and closes the gate: until ``release()`` (the operator's next / goto / load) every tick the
    radio node passes on goes out as *stop now* too, so no command the planner computed before
    it saw the stop can set a robot moving again. Sends from both threads are serialised.
    """

    def __init__(self, sink: Any, addresses: np.ndarray) -> None:
        self.sink = sink
        self.addresses = np.asarray(addresses, np.int64)
        self._lock = threading.Lock()
        self.closed = False
        self.halts = 0
        self.zeroed = 0  # ticks with motion in them that the closed gate turned into stops
        self.halted_at: float | None = None  # monotonic s the last halt() went out

    def send(self, commands: Any) -> None:
        with self._lock:
            if self.closed and not np.all(commands.stop):
                if np.any(commands.left) or np.any(commands.right):
                    self.zeroed += 1
                commands = stop_commands(commands.addresses)
            self.sink.send(commands)

    def halt(self) -> None:
        with self._lock:
            self.closed = True
            self.sink.send(stop_commands(self.addresses))
            self.halts += 1
            self.halted_at = time.monotonic()

    def release(self) -> None:
        with self._lock:
            self.closed = False

    def close(self) -> None:
        self.sink.close()


class StopTap:
    """A second queryable on the show key that sees every operator request and never
    answers (the planner does: zenoh delivers a query to every matching queryable and the
    requester takes the replies there are). "stop" halts the gate right there, on zenoh's
    thread, whatever the planner thread is busy with (a step's Lloyd can take hundreds of ms);
    "next", "goto" and "load" release it."""

    def __init__(self, session: Any, key: str, gate: StopGate) -> None:
        self.gate = gate
        self.stops = 0
        self.releases = 0
        self.rejected = 0
        self._queryable = session.declare_queryable(key, self._on_query)

    def _on_query(self, query: Any) -> None:
        from swarmstage.messages import PayloadError, ShowRequest

        try:
            payload = query.payload
            try:
                req = ShowRequest.decode(payload.to_bytes() if payload is not None else b"")
            except PayloadError:
                self.rejected += 1  # the planner answers it with the error
                return
            if req.command == "stop":
                self.gate.halt()
                self.stops += 1
            elif req.command in ("next", "goto", "load"):
                self.gate.release()
                self.releases += 1
        except Exception:  # noqa: BLE001 - never kill zenoh's thread; the planner still stops
            log.exception("stop tap failed")
        finally:
            query.drop()

    def close(self) -> None:
        self._queryable.undeclare()


def ssr1_link(sink: Any) -> Any:
    """The SSR1 dongle's SerialLink behind a sink (Ssr1Sink, or a RoutedSink's default)."""
    for candidate in (sink, getattr(sink, "default", None)):
        link = getattr(candidate, "link", None)
        if link is not None and hasattr(link, "ticks"):
            return link
    return None


class LabRadio:
    """The radio node with its stop gate and tap (closes all three)."""

    def __init__(self, node: Any, gate: StopGate, tap: StopTap) -> None:
        self.node = node
        self.gate = gate
        self.tap = tap

    def close(self) -> None:
        self.tap.close()
        self.node.node.close()  # no more commands in, then the link goes
        self.node.close()


# ------------------------------------------------------------------------------ threads
Loop = Callable[[Node, Any, threading.Event], None]


def _spin(node: Node, core: Any, stop: threading.Event) -> None:
    node.spin(stop, poll=0.02)


class LabThread:
    """One node on its own thread and its own zenoh session (connecting to ``endpoint``).
    ``build(node)`` makes the core; ``loop(node, core, stop)`` runs it (default: handle
    messages until stop); ``before_close(core)`` runs on the thread before the core closes."""

    def __init__(
        self,
        name: str,
        bus: BusConfig,
        endpoint: str,
        arena_keys: Keys,
        build: Callable[[Node], Any],
        *,
        loop: Loop = _spin,
        before_close: Callable[[Any], None] | None = None,
    ) -> None:
        self.name = name
        self.bus = bus
        self.endpoint = endpoint
        self.keys = arena_keys
        self.build = build
        self.loop = loop
        self.before_close = before_close
        self.ready = threading.Event()
        self.stop = threading.Event()
        self.done = threading.Event()
        self.error: BaseException | None = None
        self.core: Any = None
        self.thread = threading.Thread(target=self._run, name=f"lab {name}", daemon=True)
        self.thread.start()

    def _run(self) -> None:
        try:
            with open_session(self.bus, "connect", self.endpoint) as session:
                node = Node(self.name, session, self.keys)
                try:
                    self.core = self.build(node)
                    self.ready.set()
                    self.loop(node, self.core, self.stop)
                finally:
                    try:
                        if self.before_close is not None and self.core is not None:
                            self.before_close(self.core)
                    finally:
                        close = getattr(self.core, "close", None)
                        if callable(close):
                            close()
                        node.close()
        except BaseException as e:  # noqa: BLE001 - reported by the run
            self.error = e
            if isinstance(e, (ValueError, OSError)):  # bad input / device: no traceback
                log.error("lab node %s failed: %s", self.name, e)
            else:
                log.exception("lab node %s failed", self.name)
        finally:
            self.ready.set()
            self.done.set()

    def join(self, timeout: float = 10.0) -> None:
        self.stop.set()
        self.thread.join(timeout=timeout)


# ------------------------------------------------------------------------------ the run
@dataclass
class LabStats:
    """What a lab run did (filled while it runs; read any time)."""

    stale_ticks: int = 0  # planner ticks with poses older than pose_timeout (robots held)
    shutdown_reason: str = ""
    stop_reply: str = ""  # the planner's answer to the shutdown stop request
    all_stop_sent: bool = False
    operator_stops: int = 0  # stop requests the radio's tap acted on
    gated_ticks: int = 0  # ticks with motion that arrived while stopped, sent as stops
    counters: dict[str, Any] = field(default_factory=dict)


class LabRun:
    """The lab stack. ``start()`` brings every node up (raises if one fails), ``wait(stop)``
    returns when ``stop`` is set, a node fails or the camera ends, ``shutdown()`` stops the
    robots and everything else. :func:`run_lab` does all three.

    The nodes' cores are reachable while it runs: ``threads[name].core`` for camera, tracker,
    planner, radio, monitor (a (MonitorNode, Monitor) pair)."""

    def __init__(
        self,
        config: LabConfig,
        *,
        record: str | None = None,
        serve: int | None = None,
        processes: tuple[str, ...] | None = None,
    ):
        self.config = config
        self.processes = tuple(config.processes if processes is None else processes)
        self.procs: dict[str, subprocess.Popen] = {}
        self.record = record if record is not None else config.record
        self.serve = serve if serve is not None else config.serve
        self.keys = config.keys
        self.endpoint = config.bus.listen
        self.threads: dict[str, LabThread] = {}
        self.stats = LabStats()
        self._session_cm: Any = None
        self.session: Any = None
        self._shut = False
        self._switch: float | None = None

    # ---------------------------------------------------------------- builders
    def _camera(self, node: Node):
        from swarmstage.nodes.camera_node import CameraNode
        from tracker.frames import LiveCameraSource, RecordingSource

        c = self.config
        cam = c.arena.camera
        if c.live:
            spec = c.camera_source
            device: int | str = int(spec.split(":", 1)[1]) if spec.startswith("camera:") else spec
            source: Any = LiveCameraSource(
                device, width=cam.width, height=cam.height, fps=cam.fps, exposure=c.exposure
            )
        else:
            source = RecordingSource(c.camera_source, width=cam.width, height=cam.height)
        return CameraNode(
            node, source, width=cam.width, height=cam.height, loop=c.loop, max_lag=c.max_lag
        )

    def _tracker(self, node: Node):
        from swarmstage.nodes.tracker_node import TrackerNode
        from tracker.camera_model import CameraModel
        from tracker.tracker import Tracker

        c = self.config
        fleet = c.fleet
        tracker = Tracker(
            CameraModel(c.arena.camera),
            [r.code for r in fleet.robots],
            fleet.ids.tolist(),
            fleet.bit_period,
            fps=c.arena.camera.fps,
        )
        # the newest frame only: a missed frame is an erasure for the LED code, never a backlog
        return TrackerNode(node, tracker, lockstep=False)

    def _planner(self, node: Node):
        from swarmstage.nodes.planner_node import PlannerNode

        c = self.config
        # PlannerNode primes every step's goals and the NH-ORCA tables when it is built
        return PlannerNode(
            node,
            c.robot,
            c.fleet.ids,
            seed=c.seed,
            show=c.show.show,
            lockstep=False,
            start_timeout=c.start_timeout,
            load_show=self._load_request,
        )

    def _load_request(self, text: str):
        """An operator's "load": a show name / file (relative to the lab config) or TOML."""
        c = self.config
        return load_lab_show(
            text,
            base=c.path.resolve().parent,
            robots=len(c.fleet.robots),
            arena=c.arena,
            robot=c.robot,
        ).show

    def _planner_loop(self, node: Node, core: Any, stop: threading.Event) -> None:
        from swarmstage.messages import ClockMsg

        period = self.config.robot.control_period
        pose_timeout = self.config.pose_timeout
        node.advertise(node.keys.clock)

        def on_tick(tick: int, now: float) -> None:
            node.drain()  # after an overrun the tick starts at once: take the newest poses
            if core.first_stamp is not None and now - core.last_stamp > pose_timeout:
                core.valid[:] = False  # no fresh poses: every robot stands still
                self.stats.stale_ticks += 1
            core.step(tick, now)
            # the wall-clock tick for the monitor's timeline (docs/architecture.md section 2:
            # monotonic time here)
            node.publish(node.keys.clock, ClockMsg(tick, now, period))

        node.spin_periodic(period, on_tick, stop)

    def _radio(self, node: Node) -> LabRadio:
        from radio.adapters import make_sink
        from swarmstage.nodes.radio_node import RadioNode

        c = self.config
        sink = make_sink(c.radio, max_wheel_steps=c.robot.max_wheel_steps)
        gate = StopGate(sink, np.array([r.address for r in c.fleet.robots], np.int64))
        radio = RadioNode(node, gate, c.robot, {r.id: r.address for r in c.fleet.robots})
        return LabRadio(radio, gate, StopTap(node.session, node.keys.show, gate))

    def _radio_all_stop(self, core: LabRadio) -> None:
        link = ssr1_link(core.gate.sink)
        before = link.ticks if link is not None else 0
        try:
            for k in range(self.config.all_stop_repeats):
                if k:
                    time.sleep(0.01)  # a frame lost on the radio is covered by the next
                core.gate.send(stop_commands(core.gate.addresses, leds_off=True))
        except Exception:  # noqa: BLE001 - the firmware watchdog still stops them
            log.exception("all-stop failed; the robots' watchdog stops them within 0.5 s")
            return
        if link is not None and link.ticks == before:
            log.error(
                "all-stop not delivered: radio link %s is down (%s); the robots' watchdog "
                "stops them within 0.5 s of their last frame",
                link.url, link.last_error or "not open",
            )  # fmt: skip
            return
        self.stats.all_stop_sent = True
        log.info("all-stop sent to %d robots", core.gate.addresses.shape[0])

    def _monitor(self, node: Node):
        from swarmstage.monitor import Monitor, MonitorNode, open_recording

        rec, uri = open_recording(record=self.record, serve_port=self.serve)
        if uri:
            print(f"rerun: serving on {uri} (connect a viewer: rerun --connect {uri})", flush=True)
        c = self.config
        monitor = Monitor(rec, arena_size=tuple(c.arena.arena.size), robot_radius=c.robot.radius)
        return _MonitorCore(MonitorNode(node, monitor), monitor)

    def node_parts(self, name: str) -> tuple[Callable[[Node], Any], Loop]:
        """(build, loop) of a node that can run as a process (PROCESS_NODES)."""
        if name == "planner":
            return self._planner, self._planner_loop
        if name == "tracker":
            return self._tracker, _spin
        raise ValueError(f"node {name!r} cannot run on its own (only {PROCESS_NODES})")

    def _spawn(self, name: str) -> None:
        """``swarmstage run --config FILE --node NAME``: one node in a process of its own,
        connecting to this run's session; it prints one line on stdout once it is up."""
        args = [sys.executable, "-m", "swarmstage", "run"]
        args += ["--config", str(self.config.path.resolve()), "--node", name]
        # a session of its own: Ctrl-C reaches the run, which stops the robots first and then
        # ends its node processes (SIGTERM); a node whose run vanished ends by itself
        self.procs[name] = subprocess.Popen(
            args, stdout=subprocess.PIPE, text=True, start_new_session=True
        )

    def _wait_ready(self, name: str, proc: subprocess.Popen, timeout: float) -> None:
        ready: list[str] = []
        reader = threading.Thread(target=lambda: ready.append(proc.stdout.readline()))
        reader.daemon = True
        reader.start()
        reader.join(timeout)
        if not ready or not ready[0].startswith(READY):
            raise RuntimeError(f"lab node {name} (process {proc.pid}) did not start")

    # ---------------------------------------------------------------- lifetime
    def _thread(self, name: str, build, **kw) -> LabThread:
        t = LabThread(name, self.config.bus, self.endpoint, self.keys, build, **kw)
        self.threads[name] = t
        return t

    def start(self, timeout: float = 60.0) -> None:
        """Open the listening session and start every node; raises RuntimeError (after shutting
        down what started) when a node does not come up."""
        # Hand the GIL over every 1 ms instead of 5: the stop's way through four threads
        # (zenoh, planner node, zenoh, radio) must not queue behind a busy Lloyd or tracker.
        self._switch = sys.getswitchinterval()
        sys.setswitchinterval(min(self._switch, SWITCH_INTERVAL))
        self._session_cm = open_session(self.config.bus, "listen", self.endpoint)
        self.session = self._session_cm.__enter__()
        try:
            # the radio first, the camera last: commands have a way out before any pose exists
            self._thread("radio", self._radio, before_close=self._radio_all_stop)
            for name in PROCESS_NODES:
                if name in self.processes:
                    self._spawn(name)
                else:
                    build, loop = self.node_parts(name)
                    self._thread(name, build, loop=loop)
            if self.record or self.serve:
                self._thread("monitor", self._monitor)
            for t in self.threads.values():
                if not t.ready.wait(timeout) or t.error is not None:
                    raise RuntimeError(f"lab node {t.name} did not start: {t.error!r}")
            for name, proc in self.procs.items():
                self._wait_ready(name, proc, timeout)
            cam = self._thread("camera", self._camera, loop=lambda n, core, s: core.run(s))
            if not cam.ready.wait(timeout) or cam.error is not None:
                raise RuntimeError(f"lab node camera did not start: {cam.error}")
        except BaseException:
            self.shutdown("start failed")
            raise
        radio = self.threads["radio"].core
        link = ssr1_link(radio.gate.sink) if isinstance(radio, LabRadio) else None
        if link is not None and link.ticks == 0:
            log.warning(
                "radio link %s not open yet (%s): retrying; the robots get nothing meanwhile",
                link.url, link.last_error or "opening",
            )  # fmt: skip
        log.info(
            "lab run up: %d robots, show %s, camera %s, radio %s, bus %s",
            len(self.config.fleet.robots), self.config.show.show.name,
            self.config.camera_source, self.config.radio.port, self.endpoint,
        )  # fmt: skip

    def wait(self, stop: threading.Event, poll: float = 0.05) -> str:
        """Until ``stop`` is set, a node fails or the camera stream ends; returns why."""
        cam = self.threads.get("camera")
        while not stop.wait(poll):
            for name, proc in self.procs.items():
                if proc.poll() is not None:
                    return f"node {name} process exited with status {proc.returncode}"
            for t in self.threads.values():
                if t.error is not None or t.done.is_set():
                    if t is cam and t.error is None:
                        return "camera stream ended"
                    return f"node {t.name} stopped: {t.error!r}"
        return "stop requested"

    def shutdown(self, reason: str = "shutdown") -> None:
        """Stop the robots first, then every node. Idempotent."""
        if self._shut:
            return
        self._shut = True
        self.stats.shutdown_reason = reason
        log.info("lab run stopping (%s)", reason)
        planner = self.threads.get("planner")
        planner_up = "planner" in self.procs or (planner is not None and planner.ready.is_set())
        if self.session is not None and planner_up:
            from swarmstage.messages import ShowReply, ShowRequest
            from swarmstage.node import request

            try:
                reply = request(
                    self.session, self.keys.show, ShowRequest("stop"), ShowReply, timeout=0.5
                )
                self.stats.stop_reply = reply.state
            except Exception as e:  # noqa: BLE001 - the all-stop below does not need it
                self.stats.stop_reply = f"failed: {e}"
        # no more commands from the planner, then the radio sends the all-stop and closes
        for name in ("planner", "camera", "radio", "tracker", "monitor"):
            t = self.threads.get(name)
            if t is not None:
                t.join()
            proc = self.procs.get(name)
            if proc is not None:
                _end_process(name, proc)
        for name, t in self.threads.items():
            core = t.core
            if isinstance(core, _MonitorCore):
                core = core[0]
            elif isinstance(core, LabRadio):
                core = core.node
            node = getattr(core, "node", None)
            if isinstance(node, Node):
                self.stats.counters[name] = node.counters()
        radio = self.threads.get("radio")
        if radio is not None and isinstance(radio.core, LabRadio):
            self.stats.operator_stops = radio.core.tap.stops
            self.stats.gated_ticks = radio.core.gate.zeroed
        if self._session_cm is not None:
            self._session_cm.__exit__(None, None, None)
            self._session_cm = None
            self.session = None
        if self._switch is not None:
            sys.setswitchinterval(self._switch)
            self._switch = None


class _MonitorCore(tuple):
    """(MonitorNode, Monitor) that closes the rerun stream with the node."""

    def __new__(cls, node: Any, monitor: Any) -> _MonitorCore:
        return super().__new__(cls, (node, monitor))

    def close(self) -> None:
        self[1].close()


def run_lab(
    config: LabConfig,
    stop: threading.Event,
    *,
    record: str | None = None,
    serve: int | None = None,
    on_start: Callable[[LabRun], None] | None = None,
) -> LabRun:
    """Run the lab stack until ``stop`` is set (or a node fails / the camera ends), then shut
    down with an all-stop. Returns the finished run (its ``stats``)."""
    run = LabRun(config, record=record, serve=serve)
    run.start()
    try:
        if on_start is not None:
            on_start(run)
        reason = run.wait(stop)
    except BaseException:
        run.shutdown("error")
        raise
    run.shutdown(reason)
    return run


READY = "swarmstage run: node ready"


def _end_process(name: str, proc: subprocess.Popen, timeout: float = 10.0) -> None:
    """SIGTERM, then SIGKILL after ``timeout`` s."""
    if proc.poll() is None:
        proc.terminate()
        try:
            proc.wait(timeout)
        except subprocess.TimeoutExpired:
            log.warning("lab node %s (process %d) did not stop; killed", name, proc.pid)
            proc.kill()
            proc.wait()
    if proc.stdout is not None:
        proc.stdout.close()


def run_node(config: LabConfig, name: str, stop: threading.Event) -> LabStats:
    """One node of the lab stack (PROCESS_NODES) in this process, connecting to the run's
    listening session, until ``stop``: what ``swarmstage run --node NAME`` does for a run with
    ``processes``. Prints READY on stdout once the node is up."""
    run = LabRun(config, processes=())
    build, loop = run.node_parts(name)
    switch = sys.getswitchinterval()
    sys.setswitchinterval(min(switch, SWITCH_INTERVAL))
    try:
        t = LabThread(name, config.bus, run.endpoint, run.keys, build, loop=loop)
        t.ready.wait()
        if t.error is not None:
            raise RuntimeError(f"lab node {name} did not start: {t.error!r}")
        print(f"{READY}: {name}", flush=True)
        parent = os.getppid()
        while not stop.wait(0.05):
            if t.done.is_set() or os.getppid() != parent:
                break
        t.join()
        if t.error is not None:
            raise RuntimeError(f"lab node {name} failed: {t.error!r}")
    finally:
        sys.setswitchinterval(switch)
    return run.stats
