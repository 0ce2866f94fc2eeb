"""Bench section ``camera``: frame -> poses latency through the Basler SDK (docs/benchmarks.md).

The pylon SDK's camera emulator (``PYLON_CAMEMU``, set here when not set) serves a realistic
recording of the 10-robot fleet (1280x1024, simrobots' realistic profile) at 30 and 60 fps to a
:class:`tracker.pylon_source.PylonSource` (newest frame only, as the lab's camera node reads it)
and the fleet's tracker. Per frame: latency = poses out (``Tracker.process`` returned) minus the
frame's arrival from the SDK (the grabber's ``RetrieveResult`` returned), ms: median and p99;
with the frames the SDK delivered per second, the ones the tracker never saw (gaps in the
camera's counter and frames replaced by a newer one before they were read) and the machine's
load average (wall-clock figures on a shared machine include other jobs' time).
"""

from __future__ import annotations

import math
import os
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np


def _recording(folder: Path, frames: int) -> Path:
    import dataclasses

    from simrobots.camera import SimCamera
    from simrobots.camera_effects import realistic
    from simrobots.recording import write_recording
    from swarmstage.bench.tracker import fleet_trajectories
    from swarmstage.config import load_arena, load_fleet
    from tracker.camera_model import CameraModel
    from tracker.frames import Frame
    from tracker.ledcode import codes_as_arrays

    fleet = load_fleet()
    n = len(fleet.robots)
    t = np.arange(frames) / 30.0
    poses = fleet_trajectories(n, t, seed=1, radius=0.097, v_max=0.1298, extent=0.55)
    cam = SimCamera(
        CameraModel(load_arena().camera),
        codes_as_arrays([r.code for r in fleet.robots]),
        fleet.bit_period,
        seed=3,
        profile=dataclasses.replace(realistic(), drop_burst_per_frame=0.0),
    )
    shots = [Frame(k, t[k], cam.render(poses[k], t[k], index=k)) for k in range(frames)]
    return write_recording(folder, shots)


def _latency(rec: Path, fps: float, frames: int) -> dict[str, Any]:
    from swarmstage.config import load_arena, load_fleet
    from swarmstage.stack import make_tracker
    from tracker.camera_settings import CameraSettings
    from tracker.frames import RecordingSource
    from tracker.pylon_source import PylonSource

    tracker = make_tracker(load_fleet(), load_arena(), exposure=0.008)
    with RecordingSource(rec) as r:  # compile the tracker's kernels first
        warm = make_tracker(load_fleet(), load_arena(), exposure=0.008)
        for f in list(r)[:3]:
            warm.process(f)
    settings = CameraSettings(emulator_images=str(rec), frame_rate=fps, exposure_us=8000.0)
    lat = []
    with PylonSource(
        "pylon:0", settings=settings, width=1280, height=1024, queue=1, max_slip=math.inf
    ) as src:
        arrivals: dict[int, float] = {}
        deadline = time.monotonic() + 10.0 + 3 * frames / fps
        while len(lat) < frames and time.monotonic() < deadline:
            frame = src.read(1.0)
            if frame is None:
                continue
            tracker.process(frame)
            done = time.monotonic()
            arrivals.update(src.arrivals)
            lat.append(done - arrivals[frame.index])
        first, last = src.arrivals[0], src.arrivals[-1]
        stats = src.stats()
    delivered = (last[0] - first[0]) / (last[1] - first[1]) if last[1] > first[1] else 0.0
    ms = 1e3 * np.asarray(lat)
    return {
        "fps_set": fps,
        "fps_delivered": round(float(delivered), 2),
        "frames_tracked": int(ms.size),
        "not_tracked": int(stats["dropped"] + stats["replaced"]),
        "median_ms": round(float(np.median(ms)), 3),
        "p99_ms": round(float(np.percentile(ms, 99)), 3),
    }


def run(quick: bool) -> dict[str, Any]:
    os.environ.setdefault("PYLON_CAMEMU", "1")
    try:
        from tracker.pylon_source import list_devices

        devices = list_devices()
    except Exception as e:  # noqa: BLE001 - no SDK: the section says so
        return {"skipped": f"pylon SDK unavailable: {e}"}
    if not any(d["class"] == "BaslerCamEmu" for d in devices):
        return {"skipped": "no emulated pylon camera (PYLON_CAMEMU was 0 when the SDK started)"}
    frames = 30 if quick else 150
    with tempfile.TemporaryDirectory(prefix="swarmstage-bench-camera-") as d:
        rec = _recording(Path(d) / "rec", 60 if quick else 150)
        rows = [_latency(rec, fps, frames) for fps in (30.0, 60.0)]
    return {
        "what": "frame -> poses latency through the pylon SDK (emulator, realistic 1280x1024, "
        "10 robots): poses out minus the frame's arrival from the SDK",
        "load_average_1min": round(os.getloadavg()[0], 2),
        "latency": rows,
    }
