"""The simulator node: the world, the simulated camera, the robots' firmware behind a pty, and
the lockstep clock (docs/architecture.md section 7). It simulates, and measures nothing: the
measurement listener (swarmstage.nodes.measure_node) does that on the true poses it publishes.

One control tick k (period dt, camera at ``fps``, so ``fps * dt`` frames per tick): apply the
scheduled events (perturbations); publish the true poses of tick k on ``sim/truth`` (SSPO, the
frame field = k, valid = not failed); publish the clock tick with the last frame published;
wait for the planner's commands of tick k on the bus, for their SSR1 bytes to reach the
firmware through the pty and for the tick's goals (bounded waits, counted when missed); apply
the firmware's wheel speeds; advance the world frame by frame, rendering and publishing each
camera frame. The firmware's watchdog runs on simulated time. The run ends when the planner
announces the end of the show (an empty step on ``patterns``), at ``options.duration`` or at
``max_time``.
"""

from __future__ import annotations

import logging
import math
import os
import time
from collections import deque

import numpy as np

from planner.robot import RobotType
from simrobots.camera import SimCamera
from simrobots.firmware import FirmwareBank, StreamHost
from simrobots.intruders import Intruders
from simrobots.world import World
from swarmstage.bus import AliveWatcher
from swarmstage.lockstep import LockstepClock
from swarmstage.messages import (
    FRAME_HEADER,
    FRAME_MAGIC,
    NO_STEP,
    VERSION,
    ClockMsg,
    GoalsMsg,
    ObstaclesMsg,
    PatternsMsg,
    PosesMsg,
)
from swarmstage.node import Node
from swarmstage.simulation import Events, SimOptions

log = logging.getLogger(__name__)

# frames the warm-up captures, at most, for one the camera delivers (the realistic profile's
# bursts are a few frames; a camera that delivers none of these is broken)
WARM_UP_CAPTURES = 100


class PtyDongle:
    """The radio dongle's side of a pseudo-terminal: the firmware bank reads what the radio
    node writes to ``path`` (the slave device, opened by the radio's SerialLink)."""

    def __init__(self, bank: FirmwareBank) -> None:
        import tty

        self.master, self._slave = os.openpty()
        tty.setraw(self._slave)
        self.path = os.ttyname(self._slave)
        self.host = StreamHost(bank).start(self.master)

    def close(self) -> None:
        self.host.stop()
        for fd in (self.master, self._slave):
            try:
                os.close(fd)
            except OSError:
                pass


class FramePayload:
    """The simulator's camera frames as bus payloads (the FrameMsg wire format: header, then
    the (H, W) uint8 pixels row-major), built without a copy: the camera renders straight into
    ``image``, a view into the payload buffer, and :meth:`stamp` writes the header in front.

    :meth:`encode` (what ``Node.publish`` sends) hands the payload to zenoh through an explicit
    shared-memory buffer (``zenoh.shm``): one copy into the buffer, none in the put. A plain
    put of a frame makes two (and above the transport's 16 MiB SHM pool, e.g. the 26 MB frame
    of a 6.7 m arena, it goes over TCP); docs/bus.md. When no SHM buffer can be had (the pool
    busy, SHM unavailable) the payload goes as a plain put. The buffer is reused: encode the
    frame before the next one is rendered (publishing does)."""

    POOL_FRAMES = 4  # frames the SHM pool holds (in flight to slow subscribers)

    def __init__(self, width: int, height: int, *, shared_memory: bool = True) -> None:
        self.width, self.height = int(width), int(height)
        self.size = FRAME_HEADER.size + self.width * self.height
        self.payload = bytearray(self.size)
        self.image = np.frombuffer(
            self.payload, np.uint8, self.width * self.height, FRAME_HEADER.size
        ).reshape(self.height, self.width)
        self.frame = -1
        self.shared_memory = shared_memory
        self._provider = None
        self.shm_puts = 0
        self.plain_puts = 0

    def stamp(self, frame: int, stamp: float) -> FramePayload:
        """Write the header of frame ``frame`` (u32) stamped ``stamp`` (s) in front of the
        pixels now in ``image``; returns self (the message to publish)."""
        self.frame = int(frame)
        FRAME_HEADER.pack_into(
            self.payload, 0, FRAME_MAGIC, VERSION, self.width, self.height, self.frame, stamp
        )
        return self

    def encode(self):  # noqa: ANN201 - zenoh.ZBytes or bytearray, both put as they are
        buf = self._shm_buffer()
        if buf is None:
            self.plain_puts += 1
            return self.payload
        buf[0 : self.size] = self.payload
        self.shm_puts += 1
        import zenoh

        return zenoh.ZBytes(buf)

    def _shm_buffer(self):  # noqa: ANN202
        if not self.shared_memory:
            return None
        try:
            import zenoh.shm as shm

            if self._provider is None:
                self._provider = shm.ShmProvider.default_backend(self.POOL_FRAMES * self.size)
            return self._provider.alloc(self.size, shm.GarbageCollect())
        except Exception as e:  # noqa: BLE001 - SHM is an optimisation: fall back to a plain put
            if self._provider is None:
                log.info("frames without explicit shared memory: %s", e)
                self.shared_memory = False
            return None


class SimNode:
    """Args:
    node: the bus node. robot: robot type. world: the simulated world (fleet order).
    camera: renders frames of the world. ids, addresses: (n,) fleet ids and radio addresses.
    options: duration, events, realtime. lockstep_timeout: wall seconds to wait for a tick's
    commands before counting it missed. The events applied are in ``events_applied``:
    (kind, time s, robot ids).
    """

    def __init__(
        self,
        node: Node,
        robot: RobotType,
        world: World,
        camera: SimCamera,
        ids: np.ndarray,
        addresses: np.ndarray,
        *,
        options: SimOptions,
        arena_half: np.ndarray,
        rng: np.random.Generator,
        fps: float = 30.0,
        lockstep_timeout: float = 5.0,
        radio_timeout: float = 1.0,
        monitor=None,
        timings=None,
    ) -> None:
        self.node = node
        self.robot = robot
        self.world = world
        self.camera = camera
        self.ids = np.asarray(ids, np.int64)
        self.addresses = np.asarray(addresses, np.int64)
        self.options = options
        self.arena_half = arena_half
        self.rng = rng
        self.monitor = monitor
        self.timings = timings  # () -> {stage: ms}, logged per tick when a monitor is given
        frames = fps * robot.control_period
        if abs(frames - round(frames)) > 1e-6 or round(frames) < 1:
            raise ValueError(
                f"camera fps {fps} must give a whole number of frames per control period "
                f"{robot.control_period} s"
            )
        self.frames_per_tick = int(round(frames))
        self.bank = FirmwareBank(
            self.addresses.tolist(), max_wheel_steps=robot.max_wheel_steps, clock=self._now
        )
        self.dongle = PtyDongle(self.bank)
        self.radio_timeout = radio_timeout
        self.clock = LockstepClock(
            node,
            control_period=robot.control_period,
            timeout=lockstep_timeout,
            realtime=options.realtime,
        )
        self.events = Events(options, self.ids)
        self.events_applied: list[tuple[str, float, list[int]]] = []
        self.last_tick = -1  # the last tick simulated
        self.goals: set[int] = set()  # ticks whose goals came (the listener measures on them)
        self.radio_missed = 0
        self.missed_ticks: list[int] = []  # ticks whose commands did not come in time
        self._radio_expected = 0  # SSR1 frames the firmware should have parsed by now
        self.goals_missed = 0
        self.loop_ms: list[float] = []  # wall ms from a tick's clock to its bytes at the robots
        self.frame = -1
        self.last_published = -1
        self.last_published_at = 0.0  # perf_counter when the last frame went out
        # one frame buffer per frame of a tick: while the planner computes, the next tick's
        # frames get their backgrounds (SimCamera.prepare), used in the order prepared
        self.payloads = [
            FramePayload(camera.width, camera.height) for _ in range(self.frames_per_tick)
        ]
        self._prepared: deque[FramePayload] = deque()
        self._free: deque[FramePayload] = deque(self.payloads)
        self.payload = self.payloads[0]  # the last published frame
        # wall seconds per stage of the loop (docs/benchmarks.md): per frame "render",
        # "publish", "world" (motion and firmware); per tick "prepare" (the next frames'
        # backgrounds, while waiting), "commands" (clock out -> the planner's commands in,
        # "prepare" included), "radio" (-> their SSR1 bytes at the firmware), "goals"
        self.stages: dict[str, list[float]] = {}
        self._loop_start: tuple[float, float, float] | None = None  # (wall, sim, cpu) s
        self._loop_end: tuple[float, float, float] | None = None
        self.frame_at: dict[int, float] = {}  # tick -> perf_counter of the frame it answers
        self.alive: AliveWatcher | None = None  # the nodes on the bus, while running
        self.started = False  # the planner has started the show
        self.finished = False
        node.subscribe(node.keys.goals, GoalsMsg, self._on_goals)
        node.subscribe(node.keys.patterns, PatternsMsg, self._on_patterns)
        node.advertise(node.keys.frame, drop_when_congested=False)
        node.advertise(node.keys.truth)
        self.intruders = Intruders(options.intruders)
        if len(self.intruders):
            node.advertise(node.keys.obstacles)

    def _now(self) -> float:
        return self.world.time

    def _on_goals(self, msg: GoalsMsg) -> None:
        self.goals.add(msg.tick)
        if msg.step != NO_STEP:
            self.started = True

    def _on_patterns(self, msg: PatternsMsg) -> None:
        # the planner announces the end of the show with an empty step (an operator stop
        # only halts the robots: the show goes on after "next" / "goto")
        if msg.step == NO_STEP and self.started:
            self.finished = True

    @property
    def radio_port(self) -> str:
        """The pty device the radio node must open."""
        return self.dongle.path

    # ----------------------------------------------------------------------------- loop
    def publish_truth(self, tick: int) -> None:
        """The true poses at the start of ``tick`` for the measurement listener."""
        world = self.world
        n = world.n
        self.node.publish(
            self.node.keys.truth,
            PosesMsg(
                tick, world.time, self.ids, world.poses, np.zeros(n), world.alive, np.ones(n, bool)
            ),
        )

    def publish_intruders(self) -> None:
        """The intruders present now on the obstacles key, as a motion-capture system would
        publish them (positions, velocities, radii; an empty message once they are gone)."""
        if not len(self.intruders):
            return
        idx, pos, vel, rad = self.intruders.at(self.world.time)
        self.node.publish(
            self.node.keys.obstacles, ObstaclesMsg(self.world.time, idx, pos, vel, rad)
        )

    def _record_event(self, kind: str, t: float, robots: list[int]) -> None:
        self.events_applied.append((kind, t, list(robots)))

    def publish_frame(self) -> None:
        """Capture and publish the next camera frame: the camera's stamp (the realistic
        profile jitters it), nothing for a dropped frame (the realistic profile drops bursts).
        The frame is rendered straight into the bus payload (:class:`FramePayload`)."""
        self.frame += 1
        t0 = time.perf_counter()
        queue = self._prepared if self._prepared else self._free
        payload = queue[0]
        frame = self.camera.capture(
            self.world.poses, self.world.time, self.frame, out=payload.image
        )
        t1 = time.perf_counter()
        self._stage("render", t1 - t0)
        if frame is None:  # a dropped frame: the camera never delivered it (nor drew it)
            return
        self._free.append(queue.popleft())
        self.payload = payload
        self.node.publish(self.node.keys.frame, payload.stamp(frame.index, frame.stamp))
        self.last_published = self.frame
        self.last_published_at = time.perf_counter()
        self._stage("publish", self.last_published_at - t1)

    def prepare_frames(self) -> None:
        """Lay the backgrounds of the coming frames into the free buffers (the lockstep wait:
        they need no commands)."""
        t0 = time.perf_counter()
        while self._free and self.camera.prepare(self._free[0].image, kept=True):
            self._prepared.append(self._free.popleft())
        self._stage("prepare", time.perf_counter() - t0)

    def run(
        self,
        *,
        max_time: float | None = None,
        responder_timeout: float = 20.0,
        on_tick=None,
    ) -> None:
        """Run until the show finishes, ``options.duration`` or ``max_time`` (s, sim time).
        ``on_tick(tick, t)`` is called before each tick (tests use it to inject faults)."""
        if not self.clock.wait_for_responder(responder_timeout):
            raise TimeoutError("no planner subscribed to the clock (is the planner node up?)")
        self._warm_up(responder_timeout)
        self.alive = AliveWatcher(self.node.session, self.node.keys)
        try:
            self._loop(max_time, on_tick)
        finally:
            self.alive.close()
            self.alive = None

    def loop_timing(self) -> dict[str, float] | None:
        """The lockstep loop's own pace, start-up and warm-up excluded: simulated and wall
        seconds from its first tick to its end, their ratio (the real-time factor) and the
        CPU seconds this process used meanwhile (every thread)."""
        if self._loop_start is None or self._loop_end is None:
            return None
        (w0, t0, c0), (w1, t1, c1) = self._loop_start, self._loop_end
        wall, sim = w1 - w0, t1 - t0
        return {
            "sim_s": sim,
            "wall_s": wall,
            "realtime_factor": sim / wall if wall > 0 else float("nan"),
            "process_cpu_s": c1 - c0,
        }

    def _loop(self, max_time: float | None, on_tick) -> None:
        world = self.world
        self._loop_start = (time.perf_counter(), world.time, time.process_time())
        try:
            self._ticks(max_time, on_tick)
        finally:
            self._loop_end = (time.perf_counter(), world.time, time.process_time())

    def _ticks(self, max_time: float | None, on_tick) -> None:
        world = self.world
        dt = self.robot.control_period
        active = np.ones(world.n, bool)
        while not self.finished:
            t = world.time
            if self.options.duration is not None and t >= self.options.duration - 1e-9:
                break
            if max_time is not None and t >= max_time:
                break
            events = self.events
            events.apply(
                t, world, self.arena_half, self.rng, self.robot, active, self._record_event
            )
            tick = self.clock.tick
            self.publish_truth(tick)
            self.publish_intruders()  # before the clock: the planner has them for this tick
            self.last_tick = tick
            if on_tick is not None:
                on_tick(tick, t)
            wall0 = time.perf_counter()
            # no planner on the bus (crashed, restarting): do not wait for it, the robots'
            # watchdogs stop them; a planner that comes back is waited for again
            planner_up = self.alive is None or "planner" in self.alive.alive
            if len(self.frame_at) < 100_000:  # the latency benchmark's start points; bounded
                self.frame_at[tick] = self.last_published_at
            if tick > 0:
                # frames that reached the robots outside any tick (the radio's operator-stop
                # frames) do not count for this one
                self._radio_expected = max(self._radio_expected, self.bank.parser.frames)
            cmds = self.clock.step(
                self.last_published, None if planner_up else 0.0, self.prepare_frames
            )
            w1 = time.perf_counter()
            self._stage("commands", w1 - wall0)
            if cmds is None:
                self.missed_ticks.append(tick)
            if cmds is not None:
                # cumulative count: the bytes of a tick may already be in (the warm-up's tick)
                self._radio_expected += math.ceil(len(cmds.ids) / 7)
                arrived = self._wait(
                    lambda: self.bank.parser.frames >= self._radio_expected, self.radio_timeout
                )
                if not arrived:
                    self.radio_missed += 1
                    self._radio_expected = self.bank.parser.frames  # resynchronise
                w2 = time.perf_counter()
                self._stage("radio", w2 - w1)
                if self.timings is not None:  # the nodes' own figures (in-process nodes)
                    for name, ms in self.timings().items():
                        self._stage(f"{name} node", ms * 1e-3)
                self.loop_ms.append((w2 - wall0) * 1e3)
                if tick not in self.goals and not self._wait(
                    lambda k=tick: k in self.goals, self.radio_timeout
                ):
                    self.goals_missed += 1
                self._stage("goals", time.perf_counter() - w2)
            self.bank.tick(world.time)
            world.set_wheel_steps(*self.bank.wheel_steps(self.addresses.tolist()).T)
            self.goals = {k for k in self.goals if k > tick}
            if self.monitor is not None:
                self._log(tick, t)
            for _ in range(self.frames_per_tick):
                w3 = time.perf_counter()
                world.advance(dt / self.frames_per_tick)
                self.bank.tick(world.time)
                self._stage("world", time.perf_counter() - w3)
                self.publish_frame()

    def wait_ready(self, names: tuple[str, ...], timeout: float) -> None:
        """Block until the named nodes have declared themselves ready (``Node.mark_ready``)."""
        deadline = time.monotonic() + timeout
        with AliveWatcher(self.node.session, self.node.keys) as watcher:
            for name in names:
                left = max(0.0, deadline - time.monotonic())
                if not watcher.wait_for(f"{name}.ready", timeout=left):
                    raise TimeoutError(f"node {name} not ready within {timeout} s")

    def _warm_up(self, timeout: float) -> None:
        """Repeat the first frame and clock tick until the first commands come back: nodes
        that start in any order (processes) all see the run's first inputs, and no tick is
        missed while subscriptions propagate. The repeated frame has the same index and stamp,
        so the tracker takes it once. The realistic camera drops frames in bursts, the first
        ones too (campaign seed 0, episode 167: the tick named frame -1 and the run crashed):
        frames are captured until one is delivered, at the same world time."""
        self.publish_frame()
        for _ in range(WARM_UP_CAPTURES):
            if self.last_published >= 0:
                break
            self.publish_frame()
        else:
            raise RuntimeError(
                f"the camera delivered none of the first {WARM_UP_CAPTURES + 1} frames"
            )
        first = self.clock.tick
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if self.payload.frame >= 0:  # the first frame, still in the buffer
                self.node.publish(self.node.keys.frame, self.payload)
            clock = ClockMsg(first, self.clock.time, self.robot.control_period, self.last_published)
            self.node.publish(self.node.keys.clock, clock)
            if self._wait(lambda: self.clock.barrier.has(first), 0.5):
                return
        raise TimeoutError(f"no commands for the first tick within {timeout} s")

    def _stage(self, name: str, seconds: float) -> None:
        times = self.stages.setdefault(name, [])
        if len(times) < 1_000_000:  # bounded
            times.append(seconds)

    def stage_ms(self) -> dict[str, dict[str, float]]:
        """Median, p90 and mean wall ms and the count of every stage (``stages``)."""
        return {
            name: {
                "median_ms": float(np.median(v) * 1e3),
                "p90_ms": float(np.percentile(v, 90) * 1e3),
                "mean_ms": float(np.mean(v) * 1e3),
                "count": len(v),
            }
            for name, v in self.stages.items()
            if v
        }

    def _wait(self, predicate, timeout: float) -> bool:
        """Handle bus messages until ``predicate()`` holds, polling it every millisecond (the
        firmware's bytes arrive on another thread, not through the inbox)."""
        deadline = time.monotonic() + timeout
        while not predicate():
            if time.monotonic() >= deadline:
                return predicate()
            self.node.spin_once(0.001)
        return True

    def _log(self, tick: int, t: float) -> None:
        """Per-stage timings as time series: the loop latency measured here, and whatever the
        ``timings`` callback reports (the in-process launcher passes the nodes' own figures)."""
        m = self.monitor
        m.set_time(tick=tick, time=t)
        if self.loop_ms:
            m.log_timing("loop", self.loop_ms[-1])
        if self.timings is not None:
            for name, ms in self.timings().items():
                m.log_timing(name, ms)

    def close(self) -> None:
        self.dongle.close()
