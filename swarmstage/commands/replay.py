"""`swarmstage replay SOURCE`: run the tracker over a recording (docs/architecture.md section 9),
or ``swarmstage replay --camera FILE [--frames N | --duration S]`` over a live camera.

SOURCE is a recording (a folder of PNG frames with ``frames.csv``, or an FFV1 video with its
sidecar). With ``--camera FILE`` the frames come from the live source FILE's ``[camera]`` table
names (a lab config, or any TOML file with a ``[camera]`` table: ``source`` and the device keys
of docs/lab.md), with those settings applied, until N frames or S seconds (or Ctrl-C); frame
numbers are the camera's own counter from the first frame, so a dropped frame leaves a gap, and
the summary says how many were dropped, the reconnects and the longest gap.

``--fleet`` / ``--arena`` override the config files; ``--poses-out F.csv`` writes one row
per robot whose ID is locked, per frame: ``frame,stamp,id,x,y,theta`` (arena metres, radians).
With ``--record F.rrd`` the run is also logged to rerun: the camera frames with the detected
robots, and the planner running dry (no radio) on the tracked poses at the control rate: its
goals, assignment, pattern outlines and per-stage timings.
"""

from __future__ import annotations

import argparse
import csv
import math
import sys
import time
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import Any

HELP = "track a recording: poses of the robots with locked IDs (CSV)"

CSV_HEADER = ("frame", "stamp", "id", "x", "y", "theta")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "source", metavar="SOURCE", nargs="?", help="PNG folder with frames.csv, or a video"
    )
    parser.add_argument(
        "--camera", metavar="FILE", help="a live camera: the [camera] table of FILE (lab config)"
    )
    parser.add_argument("--frames", type=int, metavar="N", help="live: stop after N frames")
    parser.add_argument("--duration", type=float, metavar="S", help="live: stop after S seconds")
    parser.add_argument("--fleet", metavar="F", help="fleet file (default config/fleet.toml)")
    parser.add_argument(
        "--arena", metavar="F", help="arena + camera file (default config/arena.toml)"
    )
    parser.add_argument("--poses-out", metavar="F.csv", help="write the locked poses as CSV")
    parser.add_argument(
        "--record", metavar="F.rrd", help="rerun recording: frames, poses, dry planner"
    )
    parser.add_argument("--show", default="paper", help="the show the dry planner runs")
    parser.add_argument("--robot-type", default="epuck")
    parser.add_argument("--seed", type=int, default=0)


def track(frames: Iterable[Any], tracker: Any) -> Iterator[Any]:
    """TrackedPoses for every frame of ``frames`` (Frame objects) through ``tracker``."""
    for frame in frames:
        yield tracker.process(frame)


def pose_rows(out: Any) -> list[tuple[int, float, int, float, float, float]]:
    """The CSV rows of one TrackedPoses: robots whose ID is locked, full float precision."""
    ids, poses = out.published()
    return [
        (out.frame, out.stamp, int(i), float(p[0]), float(p[1]), float(p[2]))
        for i, p in zip(ids.tolist(), poses, strict=True)
    ]


def build_tracker(fleet_path: str | None, arena_path: str | None) -> Any:
    """A Tracker from the fleet and arena files; ConfigError for a bad codebook or a broken
    calibration (the message names the file)."""
    from swarmstage.config import load_arena, load_fleet
    from swarmstage.stack import make_tracker

    return make_tracker(
        load_fleet(fleet_path),
        load_arena(arena_path),
        fleet_source=fleet_path or "config/fleet.toml",
        arena_source=arena_path or "config/arena.toml",
    )


def camera_table(path: str) -> tuple[str, Any]:
    """(source spec, CameraSettings) of FILE's ``[camera]`` table (ConfigError naming file and
    key). Relative paths are relative to FILE's folder."""
    from swarmstage.config import Where, check_keys, read_toml, string, table
    from swarmstage.lab_config import _CAMERA_KEYS, camera_settings
    from tracker.frames import source_kind

    file = Path(path)
    where = Where(file)
    data = read_toml(file)
    wc = where / "camera"
    cam = table(data.get("camera"), wc)
    check_keys(cam, wc, _CAMERA_KEYS, {"source"})
    spec = string(cam["source"], wc / "source")
    if source_kind(spec) == "recording" and not Path(spec).is_absolute():
        spec = str(file.resolve().parent / spec)
    return spec, camera_settings(cam, wc, file.resolve().parent, spec)


def live_frames(source: Any, frames: int | None, duration: float | None) -> Iterator[Any]:
    """A live source's frames until ``frames`` of them or ``duration`` s (None: no limit)."""
    t_end = None if duration is None else time.monotonic() + duration
    n = 0
    while (frames is None or n < frames) and (t_end is None or time.monotonic() < t_end):
        frame = source.read(0.2)
        if frame is None:
            if getattr(source, "ended", False):
                return
            continue
        n += 1
        yield frame


def warm_up(fleet_path: str | None, arena_path: str | None) -> None:
    """Run a throwaway tracker over a few frames, so the compiled kernels are ready before a
    live camera's first frame (a first frame that takes seconds would drop a backlog)."""
    import numpy as np

    from tracker.frames import Frame

    t = build_tracker(fleet_path, arena_path)
    h, w = t.model.height, t.model.width
    image = np.full((h, w), 10, np.uint8)
    image[h // 2 - 2 : h // 2 + 2, w // 2 - 2 : w // 2 + 2] = 255  # one blob
    for k in range(3):
        t.process(Frame(k, k / 30.0, image))


def run(args: argparse.Namespace) -> int:
    from tracker.frames import FrameError, RecordingSource, open_source, source_kind

    if (args.source is None) == (args.camera is None):
        print("swarmstage replay: error: give a recording SOURCE or --camera FILE", file=sys.stderr)
        return 2
    if args.camera is None and (args.frames is not None or args.duration is not None):
        print("swarmstage replay: error: --frames/--duration need --camera", file=sys.stderr)
        return 2
    tracker = build_tracker(args.fleet, args.arena)
    if args.camera is not None:
        warm_up(args.fleet, args.arena)
    live = False
    try:
        if args.camera is not None:
            spec, settings = camera_table(args.camera)
            live = source_kind(spec) != "recording"
            # every frame the camera delivers is tracked, up to 2 s behind (replay, not control)
            source = open_source(
                spec,
                width=tracker.model.width,
                height=tracker.model.height,
                settings=settings,
                queue=64,
                max_slip=math.inf,  # no planner compares the stamps with the host's clock
            )
        else:
            source = RecordingSource(
                args.source, width=tracker.model.width, height=tracker.model.height
            )
    except FrameError as e:
        print(f"swarmstage replay: error: {e}", file=sys.stderr)
        return 2
    frames_in = live_frames(source, args.frames, args.duration) if live else source
    out_file = None
    writer = None
    if args.poses_out:
        Path(args.poses_out).parent.mkdir(parents=True, exist_ok=True)
        out_file = open(args.poses_out, "w", newline="", encoding="utf-8")  # noqa: SIM115
        writer = csv.writer(out_file)
        writer.writerow(CSV_HEADER)
    rows = 0
    last = None
    dry = DryPlanner.from_args(args, tracker) if args.record else None
    try:
        with source:
            for frame in frames_in:
                t0 = time.perf_counter()
                out = tracker.process(frame)
                tracker_ms = (time.perf_counter() - t0) * 1e3
                last = out
                if writer is not None:
                    r = pose_rows(out)
                    writer.writerows(r)
                    rows += len(r)
                if dry is not None:
                    dry.on_frame(frame, out, tracker_ms)
    finally:
        if out_file is not None:
            out_file.close()
        if dry is not None:
            dry.close()
    locked = sorted(last.ids[last.locked].tolist()) if last is not None else []
    c = tracker.counters
    print(
        f"replay: {source.frames} frames tracked, {source.skipped} bad frames skipped by the "
        f"source, {c.skipped_frames} by the tracker; {c.blobs} blobs ({c.stray_blobs} stray); "
        f"{tracker.swaps_repaired} IDs repaired; locked at the end: {locked}"
        + (f"; {rows} pose rows -> {args.poses_out}" if args.poses_out else "")
    )
    if live:
        st = source.stats()
        print(
            f"camera: {st['frames']} frames, {st.get('dropped', 0)} dropped (gaps in the camera's "
            f"counter), {st.get('reconnects', 0)} reconnects, longest gap "
            f"{st.get('longest_gap_s', 0.0):.3f} s, {st.get('stamps', 'host')} stamps"
        )
    if source.frames == 0:
        name = args.camera if args.source is None else args.source
        print(f"swarmstage replay: error: {name}: no readable frame", file=sys.stderr)
        return 1
    return 0


class DryPlanner:
    """The planner without a radio on the tracked poses, logged with the frames to rerun."""

    def __init__(self, tracker: Any, robot: Any, show: Any, record: str, seed: int) -> None:
        import numpy as np

        from planner.planner import Planner
        from planner.showrun import ShowRunner
        from swarmstage.monitor import Monitor, open_recording

        self.np = np
        self.tracker = tracker
        self.ids = np.asarray(tracker.ids, np.int64)
        self.planner = Planner(robot, seed=seed, ids=self.ids)
        self.runner = ShowRunner(show.show, max_speed=robot.max_speed)
        self.show = show
        rec, _ = open_recording(record=record)
        self.monitor = Monitor(rec, arena_size=tuple(show.arena.size), robot_radius=robot.radius)
        self.period = robot.control_period
        self.next_tick: float | None = None
        self.tick = 0
        self.frames = 0

    @classmethod
    def from_args(cls, args: argparse.Namespace, tracker: Any) -> DryPlanner:
        from swarmstage.config import load_robot_type
        from swarmstage.shows import load_show

        robot = load_robot_type(args.robot_type)
        show = load_show(args.show, robots=len(tracker.ids), robot=robot)
        return cls(tracker, robot, show, args.record, args.seed)

    def on_frame(self, frame: Any, out: Any, tracker_ms: float) -> None:
        from swarmstage.ids import rows_of
        from swarmstage.messages import FrameMsg, GoalsMsg, PatternsMsg
        from swarmstage.nodes.planner_node import pattern_outline
        from swarmstage.nodes.tracker_node import poses_message

        np, m = self.np, self.monitor
        m.set_time(time=frame.stamp)
        if self.frames % 3 == 0:
            m.log_frame(FrameMsg(frame.index, frame.stamp, frame.image))
        self.frames += 1
        poses_msg = poses_message(out)
        m.log_poses(poses_msg)
        m.log_timing("tracker", tracker_ms)
        if self.next_tick is None:
            self.next_tick = frame.stamp
        if frame.stamp + 1e-9 < self.next_tick:
            return
        self.next_tick += self.period
        # fleet order; a robot not locked (yet) has no pose for the planner
        poses = np.full((self.ids.shape[0], 3), np.nan)
        rows = rows_of(self.ids, poses_msg.ids)
        use = poses_msg.locked & (rows >= 0)
        poses[rows[use]] = poses_msg.poses[use]
        valid = np.zeros(self.ids.shape[0], bool)
        valid[rows[use]] = poses_msg.valid[use]
        if self.runner.state == "idle" and valid.all():
            self.runner.start(frame.stamp)
            self._patterns(PatternsMsg, pattern_outline)
        t0 = time.perf_counter()
        cmds = self.planner.step(poses, frame.stamp, active=valid)
        m.set_time(tick=self.tick, time=frame.stamp)
        m.log_timing("planner", (time.perf_counter() - t0) * 1e3)
        if self.planner.goals is not None and self.runner.state in ("moving", "holding"):
            g = self.planner.goals
            m.log_goals(
                GoalsMsg(
                    self.tick,
                    frame.stamp,
                    self.runner.step,
                    g.positions,
                    g.colors,
                    g.pattern,
                    self.ids,
                    cmds.goal_index,
                ),
                poses_msg,
            )
        if self.runner.update(frame.stamp, cmds.distance, cmds.goal_index >= 0) is not None:
            self._patterns(PatternsMsg, pattern_outline)
        self.tick += 1

    def _patterns(self, PatternsMsg: Any, pattern_outline: Any) -> None:  # noqa: N803
        self.planner.set_patterns(self.runner.patterns())
        outlines = tuple(pattern_outline(p) for p in self.runner.patterns())
        self.monitor.log_patterns(PatternsMsg(self.tick, max(self.runner.step, -1), outlines))
        self.monitor.log_event(f"step {self.runner.step}: {self.runner.step_name}")

    def close(self) -> None:
        self.monitor.close()
