"""The one stack: every node of a run built from configuration, the same way for every backend
and in every process of a run (docs/architecture.md sections 1 and 7; docs/stack.md).

A :class:`Stack` holds what the nodes are built from: the robot type, the fleet and its LED
codes, the arena and the camera calibration the tracker sees, the radio, the bus, the show.
:meth:`Stack.node` returns how to build and run one node (:class:`NodeSpec`), for a thread of
the run (swarmstage.runner.NodeThread) or a ``swarmstage node NAME`` process alike.

The backend is the only difference between a simulated run and a lab run:

======================  ===========================================  =============================
                        sim (``swarmstage sim``)                     lab (``swarmstage run``)
======================  ===========================================  =============================
camera frames           the simulator renders them onto the bus      camera node: device/recording
radio                   SSR1 into a pty: the robots' firmware        SSR1 into the serial dongle
clock                   lockstep on simulated time (the sim's ticks) the wall clock, 10 Hz
measurement             the simulator's true poses (``sim/truth``)   the tracker's poses
======================  ===========================================  =============================

Nodes: ``tracker`` (frames -> poses), ``planner`` (poses -> commands, goals, show state),
``radio`` (commands -> robots, behind the operator stop's gate, all-stop on the way out),
``monitor`` (rerun), ``measure`` (the figures of the run, swarmstage.nodes.measure_node) and,
on the lab PC, ``camera``. A new node or a new input of one is added here, once.
"""

from __future__ import annotations

import dataclasses
import threading
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from planner.failures import STALE_AFTER
from planner.robot import RobotType
from swarmstage.bus import Keys, keys
from swarmstage.config import (
    ArenaFile,
    BusConfig,
    CameraConfig,
    ConfigError,
    FleetConfig,
    RobotEntry,
    config_dir,
    load_arena,
    load_bus,
    load_fleet,
    load_radio,
)
from swarmstage.node import Node
from swarmstage.shows import LoadedShow, load_show_request

if TYPE_CHECKING:
    from swarmstage.lab_config import LabConfig

BACKENDS = ("sim", "lab")
NODE_NAMES = ("tracker", "planner", "radio", "monitor", "measure", "camera")
PROCESS_NODES = ("tracker", "planner", "radio", "monitor")  # `swarmstage node NAME`
LAB_SWITCH_INTERVAL = 0.001  # s, the interpreter's thread switch interval on the lab PC

Loop = Callable[[Node, Any, threading.Event], None]


def spin(node: Node, core: Any, stop: threading.Event) -> None:
    """The loop of a node that only reacts to messages."""
    node.spin(stop, poll=0.02)


@dataclass(frozen=True)
class NodeSpec:
    """How to run one node: ``build(node)`` makes its core (subscribed and ready when it
    returns), ``loop(node, core, stop)`` runs it until ``stop``, ``before_close(core)`` runs
    before the core closes (the radio's all-stop)."""

    name: str
    build: Callable[[Node], Any]
    loop: Loop = spin
    before_close: Callable[[Any], None] | None = None


# ------------------------------------------------------------------------------ configuration
def check_tracking(
    fleet: FleetConfig,
    arena: ArenaFile,
    *,
    fleet_source: str | Path = "config/fleet.toml",
    arena_source: str | Path = "config/arena.toml",
) -> Any:
    """The camera model of ``arena`` after checking what the tracker relies on: the fleet's
    codebook (unique cyclic codes, tracker.ledcode) and the calibration (the whole arena in
    view). ConfigError naming the file otherwise."""
    from tracker.camera_model import CameraModel, CameraModelError
    from tracker.ledcode import CodeError, validate_codebook

    try:
        validate_codebook([r.code for r in fleet.robots])
    except CodeError as e:
        raise ConfigError(f"{fleet_source}: robot codes: {e}") from None
    try:
        model = CameraModel(arena.camera)
        model.check(arena.arena.size)
    except CameraModelError as e:
        raise ConfigError(f"{arena_source}: camera: {e}") from None
    return model


def make_tracker(
    fleet: FleetConfig, arena: ArenaFile, *, exposure: float = 0.0, **sources: str | Path
) -> Any:
    """A tracker.Tracker for the fleet's codes through the arena's camera, validated by
    :func:`check_tracking` (``sources``: its fleet_source and arena_source, for errors).
    ``exposure``: the camera's exposure time, s (the LED code's edges shift by half of it)."""
    from tracker.tracker import Tracker

    model = check_tracking(fleet, arena, **sources)
    codes = [r.code for r in fleet.robots]
    return Tracker(
        model,
        codes,
        fleet.ids.tolist(),
        fleet.bit_period,
        fps=float(arena.camera.fps),
        exposure=exposure,
    )


def fleet_for(robots: int) -> FleetConfig:
    """config/fleet.toml when it has exactly ``robots`` robots, else ids 1..N with generated
    codewords (the simulated fleet of any size)."""
    fleet = load_fleet()
    if len(fleet.robots) == robots:
        return fleet
    from tracker.ledcode import generate_codebook

    codes = generate_codebook(robots)
    entries = tuple(RobotEntry(i + 1, "epuck", i + 1, code) for i, code in enumerate(codes))
    return FleetConfig(fleet.bit_period, entries)


def camera_for(show: LoadedShow) -> CameraConfig:
    """The arena camera for a show's (scaled) arena: for a show scaled by s the simulated camera
    has an s times larger sensor behind an s times longer lens, so the whole arena stays in view
    at the same pixels per metre (the LEDs 36 mm apart stay ~24 px apart: the tracker needs
    that) and with the same lens distortion across the arena."""
    return scaled_camera(load_arena().camera, show.scale)


def scaled_camera(camera: CameraConfig, scale: float) -> CameraConfig:
    """``camera`` for an arena ``scale`` times larger: an s times larger sensor behind an s
    times longer lens (the same pixels per metre, the same distortion across the arena)."""
    s = float(scale)
    if s == 1.0:
        return camera
    grow = np.diag([s, s, 1.0])
    return dataclasses.replace(
        camera,
        width=int(round(camera.width * s)),
        height=int(round(camera.height * s)),
        K=grow @ camera.K,
        homography=grow @ camera.homography @ np.diag([1.0 / s, 1.0 / s, 1.0]),
    )


# ------------------------------------------------------------------------------ the stack
@dataclass
class Stack:
    """Everything the nodes of one run are built from (the same in every process of the run).

    backend: "sim" or "lab" (module docstring). endpoint: where the run's first session
    listens and every other connects. start_timeout: s of poses after which the show starts
    with the robots identified so far. pose_timeout: s without fresh poses after which the
    wall-clock planner stops every robot (None: lockstep, no timeout). step_timeout:
    (factor, pad) of the show runner. planner_state: file where the planner keeps its show
    step across restarts. lab: the lab config (lab backend: camera source, config path).
    """

    backend: str
    robot: RobotType
    fleet: FleetConfig
    arena: ArenaFile
    radio: Any  # radio.settings.RadioConfig
    bus: BusConfig
    show: LoadedShow
    seed: int = 0
    endpoint: str = ""
    fleet_source: str = "config/fleet.toml"
    arena_source: str = "config/arena.toml"
    show_base: Path = field(default_factory=lambda: config_dir() / "shows")
    start_timeout: float = 10.0
    pose_timeout: float | None = None
    all_stop_repeats: int = 3
    step_timeout: tuple[float, float] = (4.0, 30.0)
    planner_state: str | None = None
    lab: LabConfig | None = None
    sim_camera: str = "realistic"

    def __post_init__(self) -> None:
        if self.backend not in BACKENDS:
            raise ValueError(f"backend must be one of {BACKENDS}, got {self.backend!r}")
        _ = self.camera_profile  # an unknown profile name: a ValueError naming the choices
        if not self.endpoint:
            self.endpoint = self.bus.listen

    @classmethod
    def for_sim(
        cls,
        robot: RobotType,
        show: LoadedShow,
        robots: int,
        *,
        seed: int = 0,
        endpoint: str | None = None,
        step_timeout: tuple[float, float] = (4.0, 30.0),
        camera: str = "realistic",
    ) -> Stack:
        """The simulated stack: ``robots`` robots (config/fleet.toml when it has that many,
        else generated codes), the show's (scaled) arena seen by a camera scaled with it,
        rendered with the ``camera`` profile (realistic | ideal)."""
        fleet = fleet_for(robots)
        generated = len(load_fleet().robots) != robots
        return cls(
            backend="sim",
            robot=robot,
            fleet=fleet,
            arena=ArenaFile(show.arena, camera_for(show)),
            radio=load_radio(),  # its port is the simulator's pty, given to the radio node
            bus=load_bus(),
            show=show,
            seed=seed,
            endpoint=endpoint or "",
            fleet_source="<generated codebook>" if generated else "config/fleet.toml",
            step_timeout=step_timeout,
            sim_camera=camera,
        )

    @classmethod
    def for_lab(cls, config: LabConfig, *, endpoint: str | None = None) -> Stack:
        """The lab stack of a validated lab config (swarmstage.lab_config.load_lab)."""
        return cls(
            backend="lab",
            robot=config.robot,
            fleet=config.fleet,
            arena=config.arena,
            radio=config.radio,
            bus=config.bus,
            show=config.show,
            seed=config.seed,
            endpoint=endpoint or "",
            fleet_source=str(config.fleet_path),
            arena_source=str(config.arena_path),
            show_base=config.path.resolve().parent,
            start_timeout=config.start_timeout,
            pose_timeout=config.pose_timeout,
            all_stop_repeats=config.all_stop_repeats,
            lab=config,
        )

    @property
    def camera_profile(self) -> Any:
        """The simulated camera's simrobots.camera_effects.CameraProfile (sim backend)."""
        from simrobots.camera_effects import profile_named

        return profile_named(self.sim_camera)

    @property
    def exposure(self) -> float:
        """s, the camera's exposure time the tracker is told: the simulated camera's profile
        in simulation; on the lab PC the [camera] exposure_us when given, else 0 (unknown,
        treated as instantaneous)."""
        if self.backend == "sim":
            return float(self.camera_profile.exposure_s)
        settings = getattr(self.lab, "camera", None)
        if settings is not None and settings.exposure_us is not None:
            return float(settings.exposure_us) * 1e-6
        return 0.0

    @property
    def keys(self) -> Keys:
        return keys(self.arena.arena.name)

    @property
    def ids(self) -> np.ndarray:
        return self.fleet.ids

    @property
    def addresses(self) -> np.ndarray:
        return np.array([r.address for r in self.fleet.robots], np.int64)

    @property
    def lockstep(self) -> bool:
        """The nodes follow the simulator's clock (every frame, every tick) rather than the
        wall clock."""
        return self.backend == "sim"

    @property
    def switch_interval(self) -> float | None:
        """The thread switch interval the run's processes use (None: the interpreter's): on
        the lab PC 1 ms, so the stop's way through four threads (zenoh, planner, zenoh, radio)
        never queues behind a busy Lloyd or tracker."""
        return LAB_SWITCH_INTERVAL if self.backend == "lab" else None

    def secured(self, certs: str | None) -> Stack:
        """This stack over mTLS with the certificates of folder ``certs`` (None: unchanged);
        docs/bus.md "Security"."""
        from swarmstage.commands.common import with_certs

        if not certs:
            return self
        return dataclasses.replace(self, bus=with_certs(self.bus, certs))

    def process_args(self) -> list[str]:
        """The ``swarmstage node NAME`` arguments that rebuild this stack in another process."""
        args = ["--endpoint", self.endpoint]
        if self.bus.security == "mtls" and self.bus.certs:
            args += ["--certs", self.bus.certs]
        if self.lab is not None:
            return [*args, "--config", str(self.lab.path.resolve())]
        show = self.show.source or self.show.show.name
        args += ["--robots", str(len(self.fleet.robots)), "--seed", str(self.seed)]
        args += ["--show", show, "--robot-type", self.robot.name, "--camera", self.sim_camera]
        return [*args, "--lockstep"]

    def load_request(self, text: str):
        """An operator's "load": a show name, a show file (relative to the lab config, or
        config/shows) or TOML text, for this fleet; on the lab PC it must fit the real arena."""
        return load_show_request(
            text,
            base=self.show_base,
            robots=len(self.fleet.robots),
            arena=self.arena.arena if self.lab is not None else None,
            robot=self.robot,
            fixed_arena=self.lab is not None,
        ).show

    # -------------------------------------------------------------------------- nodes
    def node(
        self,
        name: str,
        *,
        radio_port: str | None = None,
        record: str | None = None,
        serve: int | None = None,
        on_all_stop: Callable[[bool], None] | None = None,
    ) -> NodeSpec:
        """How to build and run node ``name`` (NODE_NAMES). radio_port: the radio's serial
        port (default the radio config's; the simulator's pty in simulation); record, serve:
        the monitor's rerun recording file and gRPC port; on_all_stop(sent): told whether the
        radio's all-stop went out."""
        if name == "tracker":
            return NodeSpec(name, self.tracker)
        if name == "planner":
            return NodeSpec(name, self.planner, spin if self.lockstep else _wall_clock)
        if name == "radio":
            return NodeSpec(
                name,
                lambda node: self.radio_node(node, radio_port),
                before_close=lambda core: self._all_stop(core, on_all_stop),
            )
        if name == "monitor":
            return NodeSpec(name, lambda node: self.monitor(node, record, serve))
        if name == "measure":
            return NodeSpec(name, self.measure, lambda node, core, stop: core.run(stop))
        if name == "camera":
            return NodeSpec(name, self.camera, lambda node, core, stop: core.run(stop))
        raise ValueError(f"no node {name!r} (nodes: {', '.join(NODE_NAMES)})")

    def tracker(self, node: Node):
        """Frames -> identified poses. In lockstep every frame in order (the blink code needs
        every sample); on the lab PC the newest frame only (a missed frame is an erasure for
        the LED code, never a backlog)."""
        from swarmstage.nodes.tracker_node import TrackerNode

        tracker = make_tracker(
            self.fleet,
            self.arena,
            exposure=self.exposure,
            fleet_source=self.fleet_source,
            arena_source=self.arena_source,
        )
        return TrackerNode(node, tracker, lockstep=self.lockstep, robot_radius=self.robot.radius)

    def planner(self, node: Node):
        """Poses -> commands. It primes every step's goals and the NH-ORCA tables when built."""
        from swarmstage.nodes.planner_node import PlannerNode

        return PlannerNode(
            node,
            self.robot,
            self.ids,
            seed=self.seed,
            show=self.show.show,
            lockstep=self.lockstep,
            start_timeout=self.start_timeout,
            load_show=self.load_request,
            state_path=self.planner_state,
            pose_timeout=None if self.lockstep else self.pose_timeout,
            step_timeout=self.step_timeout,
            stale_after=STALE_AFTER if self.lab is None else self.lab.stale_after,
            arena_half=self.arena.arena.half_extent,
            # the failure rule needs poses that follow the commands: not a recorded camera
            detect_failures=self.lab is None or self.lab.live,
        )

    def radio_node(self, node: Node, port: str | None = None):
        """Commands -> SSR1 frames (or the stock robots' adapters) behind the stop gate, with
        the stop tap on the show key (swarmstage.safety)."""
        from radio.adapters import make_sink
        from swarmstage.nodes.radio_node import RadioNode
        from swarmstage.safety import SafeRadio, StopGate, StopTap, ssr1_link

        radio = self.radio if port is None else dataclasses.replace(self.radio, port=port)
        sink = make_sink(radio, max_wheel_steps=self.robot.max_wheel_steps)
        link = ssr1_link(sink)
        if link is not None:
            # commands have a way out before the first tick (in simulation a tick sent before
            # the pty is open would be lost); a dongle that is not there is retried meanwhile
            link.wait_connected(5.0 if self.lockstep else 1.0)
        gate = StopGate(sink, self.addresses)
        address_of = {r.id: r.address for r in self.fleet.robots}
        core = RadioNode(node, gate, self.robot, address_of)
        return SafeRadio(
            core, gate, StopTap(node.session, node.keys.show, gate, node.keys.show_state)
        )

    def _all_stop(self, core: Any, report: Callable[[bool], None] | None) -> None:
        from swarmstage.safety import all_stop

        sent = all_stop(core, self.all_stop_repeats)
        if report is not None:
            report(sent)

    def monitor(self, node: Node, record: str | None, serve: int | None):
        """The rerun monitor (a recording file and/or a gRPC server on 127.0.0.1)."""
        from swarmstage.monitor import Monitor, MonitorNode, open_recording

        rec, uri = open_recording(record=record, serve_port=serve)
        if uri:
            print(f"rerun: serving on {uri} (connect a viewer: rerun --connect {uri})", flush=True)
        monitor = Monitor(
            rec,
            arena_size=tuple(self.arena.arena.size),
            robot_radius=self.robot.radius,
            obstacles=self.show.show.obstacle_polygons,
        )
        return MonitorHandle(MonitorNode(node, monitor), monitor)

    def measure(self, node: Node):
        """The run's figures: on the simulator's truth in simulation, else on tracked poses."""
        from swarmstage.nodes.measure_node import MeasureNode

        steps = tuple(s.name for s in self.show.show.steps)
        return MeasureNode(node, self.robot, self.ids, steps=steps, truth=self.backend == "sim")

    def camera(self, node: Node):
        """The lab's frame source (tracker.frames.open_source: an OpenCV or Basler camera with
        the lab config's [camera] settings, or a recording played at its own pace)."""
        from swarmstage.nodes.camera_node import CameraNode
        from tracker.frames import open_source

        if self.lab is None:
            raise ValueError(
                "the camera node needs a lab config (in simulation the simulator renders)"
            )
        c = self.lab
        cam = self.arena.camera
        source = open_source(
            c.camera_source,
            width=cam.width,
            height=cam.height,
            fps=cam.fps,
            settings=c.camera,
            exposure=c.exposure,
        )
        return CameraNode(
            node, source, width=cam.width, height=cam.height, loop=c.loop, max_lag=c.max_lag
        )


def _wall_clock(node: Node, core: Any, stop: threading.Event) -> None:
    core.run_wall_clock(stop)


@dataclass
class MonitorHandle:
    """The monitor node and its Monitor; closing it finishes the recording (the .rrd footer)."""

    node: Any
    monitor: Any

    def close(self) -> None:
        self.monitor.close()
