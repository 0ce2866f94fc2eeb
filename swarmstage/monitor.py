"""The rerun monitor: log bus messages as rerun entities (docs/architecture.md section 8).

Entity paths mirror the bus keys:
    arena/bounds               LineStrips2D, static: the arena rectangle
    arena/robots               Points2D: position, radius, LED colour, id label
    arena/robots/heading       Arrows2D: heading, one robot radius long
    arena/trails               LineStrips2D: the last ``trail_length`` positions of each robot
    arena/goals                Points2D: goals in their pattern colour
    arena/assignment           LineStrips2D: robot -> assigned goal
    arena/patterns             LineStrips2D: outlines of the current step's patterns
    arena/obstacles            LineStrips2D, static: the static obstacles' outlines (section 13)
    arena/intruders            Points2D: the moving obstacles of the obstacles key
    arena/min_separation       Scalars: the minimum centre distance between robots, m
    at_rest/spin_fraction      Scalars: per tick, the share of robots within 0.01 m of their
                               goal that turn faster than 0.5 rad/s (swarmstage.measure.AtRest)
    at_rest/reversals_median   Scalars: per tick, the median over robots of the turn rate's sign
                               reversals so far in the step
    camera/frame               EncodedImage: the camera frame, downsampled, JPEG
    camera/detections          Points2D: detections in the downsampled frame's pixels
    timing/<name>_ms           Scalars: per-stage timings, ms
    events                     TextLog: events (show steps, misses, errors)

Timelines: ``time`` (sim time in simulation, else monotonic time; duration in s) and ``tick``
(control tick sequence). Every ``log_*`` method sets them from its message when the message
carries them (poses: stamp; goals: tick and stamp), else uses the last :meth:`set_time`.

Arena data is logged in arena metres (x right, y up); a static ``Transform3D`` on ``arena``
flips y for display, because rerun's 2-D views draw y downwards.

Threading: rerun's time is thread-local per recording stream; call a Monitor from one thread
only (the monitor node's thread, see swarmstage.node).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import cv2
import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from swarmstage.ids import lookup, rows_of
from swarmstage.measure import AtRest
from swarmstage.messages import (
    NO_STEP,
    ClockMsg,
    CommandsMsg,
    FrameMsg,
    GoalsMsg,
    ObstaclesMsg,
    PatternOutline,
    PatternsMsg,
    PosesMsg,
)
from swarmstage.node import Node

DEFAULT_COLOUR = np.array([200, 200, 200], np.uint8)
OBSTACLE_COLOUR = np.array([40, 40, 40], np.uint8)  # obstacles and intruders: dark
LEVELS = ("TRACE", "DEBUG", "INFO", "WARN", "ERROR", "CRITICAL")


def led_colours(leds: np.ndarray) -> np.ndarray:
    """The display colour of each robot from its LED matrix: (n, 3, 3, 3) uint8 -> (n, 3)
    uint8, the mean over the 9 LEDs, brightened so that dim patterns stay visible; robots whose
    LEDs are all off get DEFAULT_COLOUR."""
    leds = np.asarray(leds, dtype=np.float64).reshape(-1, 9, 3)
    mean = leds.mean(axis=1)
    peak = mean.max(axis=1, keepdims=True)
    out = np.where(peak > 0, mean * (255.0 / np.maximum(peak, 1e-9)), DEFAULT_COLOUR)
    return np.clip(np.rint(out), 0, 255).astype(np.uint8)


def default_blueprint() -> rrb.Blueprint:
    """Arena 2-D view (left), camera view, timing plots and events (right)."""
    return rrb.Blueprint(
        rrb.Horizontal(
            # origin "/" (not "arena"): a view ignores its origin's own transform, and the
            # y flip lives on "arena"
            rrb.Spatial2DView(
                origin="/",
                name="Arena",
                contents=["/arena/**", "- /arena/min_separation"],
            ),
            rrb.Vertical(
                rrb.Spatial2DView(origin="camera", name="Camera"),
                rrb.TimeSeriesView(origin="timing", name="Timing (ms)"),
                rrb.TimeSeriesView(origin="arena/min_separation", name="Minimum separation (m)"),
                rrb.TextLogView(origin="events", name="Events"),
            ),
            column_shares=[3, 2],
        ),
        collapse_panels=True,
    )


def open_recording(
    *,
    record: str | Path | None = None,
    serve_port: int | None = None,
    application_id: str = "swarmstage",
    recording_id: str | None = None,
) -> tuple[rr.RecordingStream, str | None]:
    """A recording stream writing to ``record`` (an .rrd file) and/or serving gRPC on
    ``127.0.0.1:serve_port`` (never on another interface, never spawning a viewer). Returns the
    stream and the server URI (connect a viewer with ``rerun <uri>``), or None when not
    serving. With neither, the stream keeps data in memory only."""
    rec = rr.RecordingStream(application_id, recording_id=recording_id)
    sinks: list = []
    uri = None
    if serve_port is not None:
        server = rr.GrpcServerSink(bind_ip="127.0.0.1", port=serve_port)
        uri = server.uri
        sinks.append(server)
    if record is not None:
        sinks.append(rr.FileSink(str(record)))
    if sinks:
        rec.set_sinks(*sinks, default_blueprint=default_blueprint())
    else:
        rec.memory_recording()
    return rec, uri


class Monitor:
    """Log swarmstage messages to a rerun recording stream.

    arena_size: (width, height) m, for the bounds; robot_radius: m, default marker radius;
    trail_length: positions kept per robot; frame_scale: camera downsampling factor (0.25:
    1280x1024 -> 320x256); jpeg_quality: 1..100.
    """

    def __init__(
        self,
        recording: rr.RecordingStream,
        *,
        arena_size: tuple[float, float] = (1.5, 1.5),
        robot_radius: float = 0.045,
        trail_length: int = 100,
        frame_scale: float = 0.25,
        jpeg_quality: int = 75,
        obstacles: tuple[np.ndarray, ...] = (),
    ) -> None:
        if not 0 < frame_scale <= 1:
            raise ValueError(f"frame_scale must be in (0, 1], got {frame_scale}")
        if trail_length < 2:
            raise ValueError(f"trail_length must be >= 2, got {trail_length}")
        self.rec = recording
        self.robot_radius = robot_radius
        self.trail_length = trail_length
        self.frame_scale = frame_scale
        self.jpeg_quality = int(jpeg_quality)
        self._tick = 0
        self._time = 0.0
        # trails: a ring buffer over robot slots; one sample per log_poses call
        self._trail_ids = np.zeros(0, np.int64)
        self._trail = np.zeros((0, trail_length, 2))
        self._trail_count = 0
        self._trail_head = 0
        self._last_poses: PosesMsg | None = None
        w, h = arena_size
        corners = np.array([[-w, -h], [w, -h], [w, h], [-w, h], [-w, -h]]) / 2
        self.rec.log("arena", rr.Transform3D(scale=[1.0, -1.0, 1.0]), static=True)
        self.rec.log("arena/bounds", rr.LineStrips2D([corners], colors=[[90, 90, 90]]), static=True)
        if obstacles:
            self.log_static_obstacles(obstacles)

    # ------------------------------------------------------------------ time

    def set_time(self, *, tick: int | None = None, time: float | None = None) -> None:
        """Set the ``tick`` sequence and/or the ``time`` (s) timeline for what follows."""
        if tick is not None:
            self._tick = int(tick)
            self.rec.set_time("tick", sequence=self._tick)
        if time is not None:
            self._time = float(time)
            self.rec.set_time("time", duration=self._time)

    # ------------------------------------------------------------------ arena

    def log_poses(
        self,
        poses: PosesMsg,
        radii: np.ndarray | float | None = None,
        colours: np.ndarray | None = None,
    ) -> None:
        """Robots (valid ones only), headings, trails. radii: (n,) or scalar, m (default
        robot_radius); colours: (n, 3) uint8 (e.g. :func:`led_colours` of the commands)."""
        self.set_time(time=poses.stamp)
        n = len(poses)
        r = np.broadcast_to(
            np.asarray(self.robot_radius if radii is None else radii, np.float64), (n,)
        )
        c = np.broadcast_to(DEFAULT_COLOUR if colours is None else np.asarray(colours), (n, 3))
        ok = poses.valid
        xy = poses.poses[ok, :2]
        theta = poses.poses[ok, 2]
        labels = [str(i) for i in poses.ids[ok]]
        self.rec.log(
            "arena/robots",
            rr.Points2D(xy, radii=r[ok], colors=c[ok], labels=labels, show_labels=True),
        )
        heading = r[ok, None] * np.stack([np.cos(theta), np.sin(theta)], axis=1)
        self.rec.log(
            "arena/robots/heading",
            rr.Arrows2D(origins=xy, vectors=heading, colors=[[40, 40, 40]], radii=0.003),
        )
        self._update_trails(poses)
        self._last_poses = poses

    def _update_trails(self, poses: PosesMsg) -> None:
        ids = poses.ids.astype(np.int64)
        new = np.setdiff1d(ids[poses.valid], self._trail_ids)
        if new.size:
            # a new robot's history starts filled with its first position
            first = poses.poses[np.isin(ids, new), :2]
            order = np.argsort(ids[np.isin(ids, new)])
            fill = np.repeat(first[order][:, None, :], self.trail_length, axis=1)
            self._trail_ids = np.concatenate([self._trail_ids, np.sort(new)])
            self._trail = np.concatenate([self._trail, fill])
            sort = np.argsort(self._trail_ids)
            self._trail_ids, self._trail = self._trail_ids[sort], self._trail[sort]
        if self._trail_ids.size == 0:
            return
        # robots not valid now repeat their last position
        head = self._trail_head
        last = self._trail[:, (head - 1) % self.trail_length]
        current = last.copy()
        slot = np.searchsorted(self._trail_ids, ids)
        seen = poses.valid & (slot < self._trail_ids.size)
        seen[seen] &= self._trail_ids[slot[seen]] == ids[seen]
        current[slot[seen]] = poses.poses[seen, :2]
        self._trail[:, head] = current
        self._trail_head = (head + 1) % self.trail_length
        self._trail_count = min(self._trail_count + 1, self.trail_length)
        k = self._trail_count
        idx = (self._trail_head - k + np.arange(k)) % self.trail_length
        strips = self._trail[:, idx]  # (robots, k, 2), oldest first
        self.rec.log(
            "arena/trails",
            rr.LineStrips2D(strips, radii=0.002, colors=[[120, 120, 200]]),
        )

    def trail(self, robot_id: int) -> np.ndarray:
        """The logged trail of one robot, (k, 2) oldest first (for tests and tools)."""
        i = np.searchsorted(self._trail_ids, robot_id)
        if i >= self._trail_ids.size or self._trail_ids[i] != robot_id:
            return np.zeros((0, 2))
        k = self._trail_count
        idx = (self._trail_head - k + np.arange(k)) % self.trail_length
        return self._trail[i, idx].copy()

    def log_goals(self, goals: GoalsMsg, poses: PosesMsg | None = None) -> None:
        """Goals (pattern colours) and assignment lines robot -> goal (from ``poses``, default
        the last logged poses)."""
        self.set_time(tick=goals.tick, time=goals.stamp)
        self.rec.log(
            "arena/goals",
            rr.Points2D(goals.positions, colors=goals.colors, radii=0.008),
        )
        poses = poses or self._last_poses
        if poses is None:
            return
        # match robots of the goals message to the poses message by id (vectorised)
        order = np.argsort(poses.ids)
        where = np.searchsorted(poses.ids[order], goals.ids)
        where = np.minimum(where, max(len(poses) - 1, 0))
        found = (len(poses) > 0) & (goals.assignment >= 0)
        if len(poses):
            found &= poses.ids[order][where] == goals.ids
            found &= poses.valid[order][where]
        starts = poses.poses[order][where][found, :2] if len(poses) else np.zeros((0, 2))
        ends = goals.positions[goals.assignment[found]]
        strips = np.stack([starts, ends], axis=1)
        self.rec.log(
            "arena/assignment",
            rr.LineStrips2D(strips, colors=goals.colors[goals.assignment[found]], radii=0.001),
        )

    def log_patterns(
        self,
        outlines: PatternsMsg | Sequence[PatternOutline],
    ) -> None:
        """The outlines of the current step's patterns, in their colours (logged static: they
        change only when the step does)."""
        if isinstance(outlines, PatternsMsg):
            self.set_time(tick=outlines.tick)
            outlines = outlines.patterns
        strips, colours = [], []
        for p in outlines:  # a handful of patterns and polylines per step
            for line, closed in zip(p.polylines, p.closed, strict=True):
                if line.shape[0] < 2:
                    continue
                strips.append(np.vstack([line, line[:1]]) if closed else line)
                colours.append(p.color)
        self.rec.log(
            "arena/patterns",
            rr.LineStrips2D(strips, colors=colours or None, radii=0.003),
            static=True,
        )

    def log_static_obstacles(self, polygons: tuple[np.ndarray, ...]) -> None:
        """``arena/obstacles``, static: the obstacles' outlines ((k, 2) m; rings closed, walls
        as segments), dark (docs/architecture.md section 13)."""
        strips = [
            np.vstack([p, p[:1]]) if len(p) > 2 else np.asarray(p)
            for p in (np.asarray(q, np.float64) for q in polygons)
        ]
        self.rec.log(
            "arena/obstacles",
            rr.LineStrips2D(strips, colors=[OBSTACLE_COLOUR], radii=0.004),
            static=True,
        )

    def log_moving_obstacles(self, msg: ObstaclesMsg) -> None:
        """``arena/intruders``: the moving obstacles of the obstacles key as dark discs."""
        self.rec.log(
            "arena/intruders",
            rr.Points2D(msg.positions, radii=msg.radii, colors=[OBSTACLE_COLOUR]),
        )

    def log_min_separation(self, metres: float) -> None:
        """The minimum centre distance between any two robots this tick, m."""
        self.rec.log("arena/min_separation", rr.Scalars(float(metres)))

    # ------------------------------------------------------------------ camera

    def log_at_rest(self, spin_fraction: float, reversals_median: float) -> None:
        """The at-rest figures of the tick (swarmstage.measure.AtRest): the share of arrived
        robots spinning, and the median reversals per robot so far in the step."""
        self.rec.log("at_rest/spin_fraction", rr.Scalars(float(spin_fraction)))
        self.rec.log("at_rest/reversals_median", rr.Scalars(float(reversals_median)))

    def log_frame(self, frame: FrameMsg, detections: np.ndarray | None = None) -> None:
        """The camera frame, downsampled by ``frame_scale`` and JPEG-compressed; detections
        (k, 2) in full-resolution pixels (u right, v down) as points on it."""
        self.set_time(time=frame.stamp)
        image = frame.image
        if self.frame_scale < 1:
            h, w = image.shape
            size = (max(1, round(w * self.frame_scale)), max(1, round(h * self.frame_scale)))
            image = cv2.resize(image, size, interpolation=cv2.INTER_AREA)
        ok, jpeg = cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, self.jpeg_quality])
        if not ok:  # pragma: no cover - OpenCV encodes any uint8 image
            raise RuntimeError("JPEG encoding failed")
        self.rec.log(
            "camera/frame", rr.EncodedImage(contents=jpeg.tobytes(), media_type="image/jpeg")
        )
        if detections is not None:
            uv = np.asarray(detections, np.float64).reshape(-1, 2) * self.frame_scale
            self.rec.log("camera/detections", rr.Points2D(uv, radii=1.5, colors=[[255, 64, 64]]))

    # ------------------------------------------------------------------ numbers and text

    def log_timing(self, name: str, ms: float) -> None:
        """One stage's time, ms, as ``timing/<name>_ms``."""
        self.rec.log(f"timing/{name}_ms", rr.Scalars(float(ms)))

    def log_event(self, text: str, level: str = "INFO") -> None:
        level = level.upper()
        if level == "WARNING":
            level = "WARN"
        if level not in LEVELS:
            raise ValueError(f"level must be one of {LEVELS}, got {level!r}")
        self.rec.log("events", rr.TextLog(text, level=level))

    def flush(self) -> None:
        self.rec.flush()

    def close(self) -> None:
        """Flush and detach the sinks (finishes the .rrd file, stops the gRPC server)."""
        self.rec.flush()
        self.rec.disconnect()


def min_separation(positions: np.ndarray) -> float:
    """Minimum centre distance between any two of the (n, 2) positions, m (inf for n < 2)."""
    if positions.shape[0] < 2:
        return float("inf")
    from scipy.spatial import cKDTree

    distances, _ = cKDTree(positions).query(positions, k=2)
    return float(distances[:, 1].min())


class MonitorNode:
    """The monitor as a bus node: subscribes to poses, goals, patterns, commands (for the LED
    colours), clock and camera frames of the arena and logs them through a :class:`Monitor`,
    all on the thread that spins ``self.node`` (rerun time is thread-local).

    frame_every: log every k-th camera frame (frames are latest-only: a slow monitor skips);
    radii: robot id -> radius, m (default the Monitor's robot_radius).
    """

    def __init__(
        self,
        node: Node,
        monitor: Monitor,
        *,
        frame_every: int = 3,
        radii: dict[int, float] | None = None,
    ) -> None:
        if frame_every < 1:
            raise ValueError(f"frame_every must be >= 1, got {frame_every}")
        self.node = node
        self.monitor = monitor
        self.frame_every = frame_every
        pairs = sorted((radii or {}).items())
        self._radius_ids = np.array([i for i, _ in pairs], np.int64)
        self._radius_values = np.array([r for _, r in pairs], np.float64)
        self._colour_ids = np.zeros(0, np.int64)
        self._colours = np.zeros((0, 3), np.uint8)
        self._frames = 0
        self._alive: set[str] = set()
        self._goals: GoalsMsg | None = None
        self._poses: PosesMsg | None = None
        self._rest_ids = np.zeros(0, np.int64)
        self._rest = AtRest(0)
        self._rest_step = NO_STEP
        k = node.keys
        node.subscribe(k.poses, PosesMsg, self.on_poses, latest_only=True)
        node.subscribe(k.goals, GoalsMsg, self.on_goals, latest_only=True)
        node.subscribe(k.patterns, PatternsMsg, self.on_patterns)
        node.subscribe(k.cmd, CommandsMsg, self.on_commands, latest_only=True)
        node.subscribe(k.clock, ClockMsg, self.on_clock, latest_only=True)
        node.subscribe(k.frame, FrameMsg, self.on_frame, latest_only=True)
        node.subscribe(k.obstacles, ObstaclesMsg, self.monitor.log_moving_obstacles)

    def on_clock(self, msg: ClockMsg) -> None:
        self.monitor.set_time(tick=msg.tick, time=msg.time)

    def on_commands(self, msg: CommandsMsg) -> None:
        order = np.argsort(msg.ids)
        self._colour_ids = msg.ids[order].astype(np.int64)
        self._colours = led_colours(msg.leds)[order]
        self._log_at_rest(msg)

    def _log_at_rest(self, msg: CommandsMsg) -> None:
        """This tick's at-rest figures from the commands, the latest poses and the latest
        goals (what a lab run sees too: tracked poses, not a simulator's truth)."""
        goals, poses = self._goals, self._poses
        if goals is None or poses is None or goals.step == NO_STEP:
            return
        ids = msg.ids.astype(np.int64)
        if goals.step != self._rest_step or not np.array_equal(ids, self._rest_ids):
            self._rest_ids = ids.copy()
            self._rest = AtRest(ids.shape[0])
            self._rest_step = goals.step
        goal = np.full((ids.shape[0], 2), np.nan)
        rows = rows_of(ids, goals.ids)
        has = (goals.assignment >= 0) & (rows >= 0)
        if goals.positions.shape[0]:
            goal[rows[has]] = goals.positions[goals.assignment[has]]
        pos = np.full((ids.shape[0], 2), np.nan)
        rows = rows_of(ids, poses.ids)
        seen = (rows >= 0) & poses.valid & poses.locked
        pos[rows[seen]] = poses.poses[seen, :2]
        self._rest.tick(np.linalg.norm(goal - pos, axis=1), msg.w)
        self.monitor.log_at_rest(self._rest.tick_spin_fraction, self._rest.reversals_median)

    def on_poses(self, msg: PosesMsg) -> None:
        ids = msg.ids.astype(np.int64)
        radii = lookup(self._radius_ids, self._radius_values, ids, self.monitor.robot_radius)
        colours = lookup(self._colour_ids, self._colours, ids, DEFAULT_COLOUR)
        self.monitor.log_poses(msg, radii=radii, colours=colours)
        self._poses = msg
        sep = min_separation(msg.poses[msg.valid, :2])
        if np.isfinite(sep):
            self.monitor.log_min_separation(sep)

    def on_goals(self, msg: GoalsMsg) -> None:
        self.monitor.log_goals(msg)
        self._goals = msg

    def on_patterns(self, msg: PatternsMsg) -> None:
        self.monitor.log_patterns(msg)
        self.monitor.log_event(f"step {msg.step}: {len(msg.patterns)} pattern(s)")

    def on_frame(self, msg: FrameMsg) -> None:
        self._frames += 1
        if (self._frames - 1) % self.frame_every == 0:
            self.monitor.log_frame(msg)

    def log_counters(self) -> None:
        """Bad payloads and drops per key as events (call now and then, e.g. once a second)."""
        for key, c in self.node.counters().items():
            if c.rejected or c.dropped or c.errors:
                self.monitor.log_event(
                    f"{key}: {c.rejected} rejected, {c.dropped} dropped, {c.errors} errors",
                    "WARN",
                )
