"""`swarmstage calibrate`: the arena homography from reference LEDs in a recording.

    swarmstage calibrate RECORDING --refs refs.toml|refs.csv [--arena config/arena.toml]
                         [--out new_arena.toml]

``refs.toml``: one ``[[ref]]`` table per reference LED, ``x``, ``y`` in arena metres and an
optional ``name``. ``refs.csv``: header ``x,y`` or ``name,x,y``. At least 4 references; 6 or more
let RANSAC flag a wrongly placed one. Prints the RMS error in mm and every reference's residual;
with ``--out`` writes an arena.toml with the new ``[camera].homography`` (arena, size, K, dist, fps
kept from ``--arena``). Exit status 0 when the RMS is within ``--max-rms-mm``, 1 when not (nothing
written then), 2 on bad input.
"""

from __future__ import annotations

import argparse
import csv
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from swarmstage.config import (
    ArenaConfig,
    CameraConfig,
    ConfigError,
    Where,
    check_keys,
    number,
    read_toml,
    string,
    table,
)

HELP = "arena homography from reference LEDs in a recording (RANSAC, RMS in mm)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("recording", help="PNG folder with frames.csv, or a .mkv/.avi + sidecar")
    parser.add_argument("--refs", required=True, help="reference LED positions (.toml or .csv)")
    parser.add_argument("--arena", default=None, help="arena.toml with K, dist, rough homography")
    parser.add_argument("--out", default=None, help="write the calibrated arena.toml here")
    parser.add_argument(
        "--frames", type=int, default=60, help="frames to take the median of (default 60)"
    )
    parser.add_argument(
        "--ransac-px", type=float, default=2.0, help="RANSAC inlier threshold, px (default 2)"
    )
    parser.add_argument(
        "--match-px",
        type=float,
        default=40.0,
        help="max distance of a spot from its predicted place, px (default 40)",
    )
    parser.add_argument(
        "--max-rms-mm", type=float, default=2.0, help="fail above this RMS, mm (default 2)"
    )


@dataclass(frozen=True)
class Reference:
    name: str
    x: float  # m
    y: float  # m


def load_refs(path: str | Path) -> list[Reference]:
    """Reference LEDs from a .toml (``[[ref]]`` x, y[, name]) or .csv (``[name,]x,y``) file."""
    path = Path(path)
    where = Where(path)
    refs: list[Reference] = []
    if path.suffix.lower() == ".csv":
        try:
            rows = list(csv.reader(path.read_text(encoding="utf-8").splitlines()))
        except OSError as e:
            raise ConfigError(f"{path}: cannot read: {e}") from None
        header = [c.strip() for c in rows[0]] if rows else []
        if header not in (["x", "y"], ["name", "x", "y"]):
            raise ConfigError(f"{path}: line 1: header must be 'x,y' or 'name,x,y', got {header}")
        for line, row in enumerate(rows[1:], start=2):
            if not row or not "".join(row).strip():
                continue
            if len(row) != len(header):
                raise ConfigError(f"{path}: line {line}: expected {len(header)} columns")
            item = dict(zip(header, (c.strip() for c in row), strict=True))
            try:
                x, y = float(item["x"]), float(item["y"])
            except ValueError:
                raise ConfigError(f"{path}: line {line}: x and y must be numbers") from None
            if not (np.isfinite(x) and np.isfinite(y)):
                raise ConfigError(f"{path}: line {line}: x and y must be finite")
            refs.append(Reference(item.get("name") or f"ref{len(refs) + 1}", x, y))
    else:
        data = read_toml(path)
        check_keys(data, where, {"ref"}, {"ref"})
        items = data["ref"]
        if not isinstance(items, list):
            raise (where / "ref").error("must be an array of [[ref]] tables")
        for i, item in enumerate(items):
            w = where / "ref" / i
            item = table(item, w)
            check_keys(item, w, {"name", "x", "y"}, {"x", "y"})
            name = string(item["name"], w / "name") if "name" in item else f"ref{i + 1}"
            refs.append(Reference(name, number(item["x"], w / "x"), number(item["y"], w / "y")))
    if len(refs) < 4:
        raise ConfigError(f"{path}: need >= 4 reference LEDs, got {len(refs)}")
    names = [r.name for r in refs]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise ConfigError(f"{path}: duplicate reference name {dup[0]!r}")
    return refs


def _row(values: np.ndarray) -> str:
    return "[" + ", ".join(repr(float(v)) for v in values) + "]"


def _matrix(m: np.ndarray) -> str:
    return "[" + ", ".join(_row(r) for r in m) + "]"


def arena_toml(arena: ArenaConfig, camera: CameraConfig, homography: np.ndarray, note: str) -> str:
    """arena.toml text (docs/architecture.md section 11) with ``homography`` replacing the
    camera's."""
    return "\n".join(
        [
            f"# {note}",
            "[arena]",
            f'name = "{arena.name}"',
            f"size = {_row(np.asarray(arena.size))}             # metres, centred on the origin",
            "",
            "[camera]",
            f"width = {camera.width}",
            f"height = {camera.height}",
            f"fps = {camera.fps!r}",
            f"K = {_matrix(camera.K)}",
            f"dist = {_row(camera.dist)}   # OpenCV model",
            "# LED-plane metres (x, y, 1) -> undistorted pixels (u, v, 1); v grows downwards.",
            f"homography = {_matrix(homography)}",
            "",
        ]
    )


def run(args: argparse.Namespace) -> int:
    from swarmstage.config import load_arena
    from tracker.calibration import (
        CalibrationError,
        find_reference_leds,
        fit_homography,
        match_references,
        residuals_mm,
        undistort_pixels,
    )
    from tracker.camera_model import CameraModel, CameraModelError
    from tracker.frames import FrameError, RecordingSource

    def fail(message: str) -> int:
        print(f"swarmstage calibrate: error: {message}", file=sys.stderr)
        return 2

    refs = load_refs(args.refs)
    arena_file = load_arena(args.arena)
    cam = arena_file.camera
    xy = np.array([[r.x, r.y] for r in refs], dtype=np.float64)
    try:
        rough = CameraModel(cam)
        with RecordingSource(args.recording, width=cam.width, height=cam.height) as source:
            spots = find_reference_leds(source, len(refs), max_frames=args.frames)
            if source.frames == 0:
                return fail(f"{args.recording}: no usable frame ({source.skipped} skipped)")
        match = match_references(
            spots, xy, rough.H, K=rough.K, dist=rough.dist, max_distance_px=args.match_px
        )
        found = match >= 0
        if found.sum() < 4:
            missing = ", ".join(r.name for r, ok in zip(refs, found, strict=True) if not ok)
            return fail(
                f"only {int(found.sum())} of {len(refs)} references matched a spot within "
                f"{args.match_px} px of where {args.arena or 'the config'} puts them "
                f"(missing: {missing}); check --refs, or raise --match-px"
            )
        uv = spots[match[found]]
        H, rms, inl = fit_homography(
            xy[found], uv, cam.K, cam.dist, ransac_threshold_px=args.ransac_px
        )
        # the new camera must cover the arena one-to-one, or the calibration is broken
        CameraModel(CameraConfig(cam.width, cam.height, cam.fps, cam.K, cam.dist, H)).check(
            arena_file.arena.size
        )
    except (CalibrationError, FrameError, CameraModelError) as e:
        return fail(str(e))

    und = undistort_pixels(uv, cam.K, cam.dist)
    err = residuals_mm(H, xy[found], und)
    inliers = np.zeros(len(refs), dtype=bool)
    inliers[np.flatnonzero(found)[inl]] = True
    residual = np.full(len(refs), np.nan)
    residual[found] = err
    print(f"{len(spots)} steady spots, {int(found.sum())} of {len(refs)} references matched")
    print(f"{'ref':>10} {'x (m)':>8} {'y (m)':>8} {'u (px)':>9} {'v (px)':>9} {'err (mm)':>9}")
    for i, r in enumerate(refs):
        if match[i] < 0:
            print(f"{r.name:>10} {r.x:8.4f} {r.y:8.4f} {'-':>9} {'-':>9} {'-':>9}  NOT FOUND")
            continue
        u, v = spots[match[i]]
        flag = "" if inliers[i] else "  OUTLIER"
        print(f"{r.name:>10} {r.x:8.4f} {r.y:8.4f} {u:9.2f} {v:9.2f} {residual[i]:9.3f}{flag}")
    print(f"RMS {rms:.3f} mm over {int(inliers.sum())} inliers")
    if rms > args.max_rms_mm:
        print(
            f"swarmstage calibrate: RMS {rms:.3f} mm exceeds --max-rms-mm {args.max_rms_mm}: "
            "nothing written",
            file=sys.stderr,
        )
        return 1
    if args.out:
        note = (
            f"calibrated by `swarmstage calibrate` from {args.recording}: RMS {rms:.3f} mm, "
            f"{int(inliers.sum())}/{len(refs)} reference LEDs"
        )
        Path(args.out).write_text(arena_toml(arena_file.arena, cam, H, note), encoding="utf-8")
        load_arena(args.out)  # what we wrote must load
        print(f"wrote {args.out}")
    return 0
