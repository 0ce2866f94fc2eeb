"""`swarmstage camera list | probe | snap | expose`: lab cameras (docs/lab.md, "The camera").

    swarmstage camera list
    swarmstage camera probe SOURCE [--camera FILE] [--frames N]
    swarmstage camera snap SOURCE --out F.png [--frames N] [--camera FILE]
    swarmstage camera expose SOURCE --fleet F [--arena A] [--camera FILE] [--write LAB]
                             [--min-us U] [--max-us U] [--ratio R] [--frames N]

SOURCE: ``camera:N``, ``/dev/videoN``, ``pylon:N``, ``pylon:SERIAL``. ``--camera FILE``: the
device keys of FILE's ``[camera]`` table (a lab config) are applied first (its ``source`` is
not used). ``list``: the devices of every backend. ``probe``: model, the features the keys set
with their ranges, the measured frame rate and stamp jitter. ``snap``: N frames (default 1) to
F.png (N > 1: F_000.png, F_001.png, ...). ``expose``: the LED exposure assistant: with the
fleet's robots standing in view it identifies them, then tries exposures from ``--min-us`` up
by factors of ``--ratio`` and takes the shortest at which every robot's R and F LEDs are
detected in every frame with their peaks below saturation and the background's 99.9th
percentile below the tracker's detection level (tracker.exposure); it prints the margins per
robot and, with ``--write LAB``, stores ``exposure_us`` in LAB's ``[camera]`` table.
Exit status: 0, 1 (no exposure passes / robots not identified), 2 (bad input or camera error).
"""

from __future__ import annotations

import argparse
import math
import re
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

HELP = "lab cameras: list devices, probe one, snap frames, find the LED exposure"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    sub = parser.add_subparsers(dest="action", required=True, metavar="ACTION")
    sub.add_parser("list", help="devices of every backend (OpenCV/V4L2, Basler pylon)")
    p = sub.add_parser("probe", help="model, features and ranges, frame rate, stamp jitter")
    p.add_argument("source", metavar="SOURCE")
    p.add_argument("--camera", metavar="FILE", help="apply FILE's [camera] device keys first")
    p.add_argument("--frames", type=int, default=30, help="frames to time (default 30)")
    p = sub.add_parser("snap", help="grab frames to PNG")
    p.add_argument("source", metavar="SOURCE")
    p.add_argument("--out", required=True, metavar="F.png")
    p.add_argument("--frames", type=int, default=1, metavar="N")
    p.add_argument("--camera", metavar="FILE", help="apply FILE's [camera] device keys first")
    p = sub.add_parser("expose", help="the shortest exposure that shows every robot's LEDs")
    p.add_argument("source", metavar="SOURCE")
    p.add_argument("--fleet", required=True, metavar="F", help="the fleet file (codes, ids)")
    p.add_argument("--arena", metavar="A", help="arena + camera file (default config/arena.toml)")
    p.add_argument("--camera", metavar="FILE", help="apply FILE's [camera] device keys first")
    p.add_argument("--write", metavar="LAB", help="store exposure_us in LAB's [camera] table")
    p.add_argument("--min-us", type=float, default=200.0)
    p.add_argument("--max-us", type=float, default=20000.0)
    p.add_argument("--ratio", type=float, default=1.25)
    p.add_argument("--frames", type=int, default=6, help="frames measured per exposure")
    p.add_argument("--lock-timeout", type=float, default=10.0, help="s to identify the robots")


def _settings(file: str | None, source: str) -> Any:
    from tracker.camera_settings import CameraSettings

    if file is None:
        return CameraSettings()
    from swarmstage.config import Where, check_keys, read_toml, table
    from swarmstage.lab_config import _CAMERA_KEYS, camera_settings

    path = Path(file)
    wc = Where(path) / "camera"
    cam = table(read_toml(path).get("camera"), wc)
    check_keys(cam, wc, _CAMERA_KEYS, set())
    cam = {k: v for k, v in cam.items() if k not in ("source", "exposure", "loop", "max_lag")}
    return camera_settings(cam, wc, path.resolve().parent, source)


def _open(source: str, settings: Any, width: int | None = None, height: int | None = None) -> Any:
    from tracker.frames import open_source, source_kind

    if source_kind(source) == "recording":
        raise SystemExit(f"swarmstage camera: error: {source}: not a camera (camera:N, pylon:N)")
    if source_kind(source) == "opencv" and width is None:
        from swarmstage.config import load_arena

        cam = load_arena().camera
        width, height = cam.width, cam.height
    return open_source(
        source, width=width, height=height, settings=settings, queue=64, max_slip=math.inf
    )


def _frames(src: Any, n: int, timeout: float = 5.0) -> list[Any]:
    out: list[Any] = []
    deadline = time.monotonic() + timeout + n / 5.0
    while len(out) < n and time.monotonic() < deadline:
        f = src.read(0.5)
        if f is not None:
            out.append(f)
        elif getattr(src, "ended", False):
            break
    return out


def cmd_list(_args: argparse.Namespace) -> int:
    from tracker.camera_settings import CameraError

    print("backend  spec                 model                 serial        name")
    try:
        from tracker.pylon_source import list_devices

        for d in list_devices():
            print(
                f"pylon    {d['spec']:<20} {d['model']:<21} {d['serial']:<13} {d['name']}"
                f" ({d['class']}, pylon:{d['index']})"
            )
    except CameraError as e:
        print(f"pylon    (none: {e})")
    for dev in sorted(Path("/dev").glob("video*")):
        print(f"opencv   {str(dev):<20} {'UVC/V4L2':<21} {'-':<13} camera:{dev.name[5:]}")
    return 0


def cmd_probe(args: argparse.Namespace) -> int:
    src = _open(args.source, _settings(args.camera, args.source))
    with src:
        print(f"source: {args.source}")
        info = getattr(src, "info", {})
        for k in ("model", "serial", "class", "name"):
            if k in info:
                print(f"  {k}: {info[k]}")
        print(f"  image: {src.width}x{src.height} px")
        if getattr(src, "applied", None):
            print("  applied (read back): " + ", ".join(f"{k}={v}" for k, v in src.applied.items()))
        if hasattr(src, "feature_ranges"):
            print("features:")
            for name, d in src.feature_ranges().items():
                rng = ""
                if "min" in d:
                    rng = f"  range {d['min']:g} .. {d['max']:g}"
                    rng += f" step {d['inc']:g}" if "inc" in d else ""
                    rng += f" {d['unit']}" if d.get("unit") else ""
                if "choices" in d:
                    rng = "  choices " + ", ".join(d["choices"][:8])
                    rng += ", ..." if len(d["choices"]) > 8 else ""
                print(f"  {name:<22} {d['value']!s:<12}{rng}")
        frames = _frames(src, max(2, args.frames))
        stats = src.stats() if hasattr(src, "stats") else {}
    if len(frames) < 2:
        print(f"swarmstage camera: error: {args.source}: no frames", file=sys.stderr)
        return 1
    arrivals = getattr(src, "arrivals", None)
    if arrivals:  # the host's arrival times (the stamps may be the camera's clock)
        idx = np.array([a[0] for a in arrivals])
        t = np.array([a[1] for a in arrivals])
    else:
        idx = np.array([f.index for f in frames])
        t = np.array([f.stamp for f in frames])
    d = np.diff(t) / np.maximum(np.diff(idx), 1)
    rate = (idx[-1] - idx[0]) / (t[-1] - t[0])
    print(
        f"measured: {len(frames)} frames, {rate:.2f} fps, arrival interval "
        f"{1e3 * np.median(d):.3f} ms median, jitter {1e3 * np.std(d):.3f} ms sd, "
        f"{int(np.sum(np.diff(idx) - 1))} dropped"
    )
    res = stats.get("clock_residual_s")
    print(
        f"stamps: {stats.get('stamps', 'host')}"
        + (
            f" (clock fit to the host: residual {1e3 * res:.3f} ms, {stats['clock_ppm']:+.0f} ppm)"
            if res is not None
            else ""
        )
    )
    return 0


def cmd_snap(args: argparse.Namespace) -> int:
    import cv2

    src = _open(args.source, _settings(args.camera, args.source))
    with src:
        frames = _frames(src, max(1, args.frames))
    if not frames:
        print(f"swarmstage camera: error: {args.source}: no frames", file=sys.stderr)
        return 1
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    names = (
        [out]
        if len(frames) == 1
        else [out.with_name(f"{out.stem}_{k:03d}{out.suffix}") for k in range(len(frames))]
    )
    for f, name in zip(frames, names, strict=True):
        cv2.imwrite(str(name), f.image)
    print(f"snap: {len(frames)} frame(s) {frames[0].image.shape[1]}x{frames[0].image.shape[0]}"
          f" px -> {names[0]}" + (f" .. {names[-1].name}" if len(names) > 1 else ""))  # fmt: skip
    return 0


def write_exposure(lab: Path, exposure_us: float) -> None:
    """Set ``exposure_us`` in LAB's ``[camera]`` table (the rest of the file as it was)."""
    text = lab.read_text(encoding="utf-8")
    lines = text.splitlines(keepends=True)
    start = next((i for i, ln in enumerate(lines) if re.match(r"\s*\[camera\]\s*$", ln)), None)
    if start is None:
        raise SystemExit(f"swarmstage camera: error: {lab}: no [camera] table")
    end = next(
        (i for i in range(start + 1, len(lines)) if re.match(r"\s*\[", lines[i])), len(lines)
    )
    entry = f"exposure_us = {exposure_us:g}  # swarmstage camera expose\n"
    for i in range(start + 1, end):
        if re.match(r"\s*exposure_us\s*=", lines[i]):
            lines[i] = entry
            break
    else:
        lines.insert(start + 1, entry)
    lab.write_text("".join(lines), encoding="utf-8")


def cmd_expose(args: argparse.Namespace) -> int:
    from swarmstage.commands.replay import build_tracker
    from tracker.exposure import ladder, measure

    tracker = build_tracker(args.fleet, args.arena)
    model = tracker.model
    settings = _settings(args.camera, args.source)
    src = _open(args.source, settings, model.width, model.height)
    if not hasattr(src, "set_exposure"):
        src.close()
        print(f"swarmstage camera: error: {args.source}: cannot set the exposure", file=sys.stderr)
        return 2
    n = len(tracker.ids)
    with src:
        start_us = float(src.applied.get("exposure_us") or src.camera.ExposureTime.Value)
        # 1. identify every robot at the current exposure (they stand still)
        deadline = time.monotonic() + args.lock_timeout
        out = None
        while time.monotonic() < deadline:
            f = src.read(0.5)
            if f is None:
                continue
            out = tracker.process(f)
            if out.locked.sum() == n:
                break
        if out is None or out.locked.sum() < n:
            got = [] if out is None else sorted(out.ids[out.locked].tolist())
            print(
                f"expose: only robots {got} of {n} identified at {start_us:g} us in "
                f"{args.lock_timeout:g} s: are they all in view and on? (try --camera with a "
                "longer exposure_us)",
                file=sys.stderr,
            )
            return 1
        rows = {int(i): j for j, i in enumerate(out.ids) if out.locked[j]}
        poses = np.array([out.poses[rows[int(i)]] for i in tracker.ids])
        print(f"expose: {n} robots identified at {start_us:g} us; trying exposures:")
        chosen = None
        for e in ladder(args.min_us, args.max_us, args.ratio):
            took = src.set_exposure(float(e))
            src.flush()  # frames exposed before the change
            got = _frames(src, args.frames + 2)  # the first two may straddle the change
            frames = [f.image for f in got[2:]]
            if not frames:
                print(f"swarmstage camera: error: {args.source}: no frames", file=sys.stderr)
                return 1
            m = measure(frames, model, poses, took, detector=tracker.detector)
            verdict = "ok" if m.passes else m.why_not()
            print(
                f"  {took:9.1f} us: detected {np.mean(m.detected >= 1):4.0%}, peaks "
                f"{int(m.peak.min())}..{int(m.peak.max())}, background {m.background:+6.1f} "
                f"grey to the level: {verdict}"
            )
            if m.passes:
                chosen = m
                break
        src.set_exposure(chosen.exposure_us if chosen is not None else start_us)
    if chosen is None:
        print("expose: no exposure passes; see above what fails", file=sys.stderr)
        return 1
    print(f"expose: shortest exposure {chosen.exposure_us:g} us; margins per robot:")
    print("  robot  detected  peak  headroom  contrast")
    for i, rid in enumerate(tracker.ids.tolist()):
        print(
            f"  {rid:5d}  {m.detected[i]:8.0%}  {int(m.peak[i]):4d}  {255 - int(m.peak[i]):8d}"
            f"  {m.contrast[i]:8.1f}"
        )
    print(f"  background: {-m.background:.1f} grey below the detection level (99.9th percentile)")
    if args.write:
        write_exposure(Path(args.write), chosen.exposure_us)
        print(f"expose: exposure_us = {chosen.exposure_us:g} written to {args.write} [camera]")
    return 0


def run(args: argparse.Namespace) -> int:
    from tracker.camera_settings import CameraError

    try:
        return {"list": cmd_list, "probe": cmd_probe, "snap": cmd_snap, "expose": cmd_expose}[
            args.action
        ](args)
    except CameraError as e:
        print(f"swarmstage camera: error: {e}", file=sys.stderr)
        return 2
