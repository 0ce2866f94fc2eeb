"""The tracker on a live Basler camera: a realistic recording of the fleet driving loops, served
frame by frame by the pylon SDK's camera emulator (``pylon:0815-0000``), tracked as it arrives.
The poses equal, frame for frame, those of the same recording replayed with the same stamps,
and meet the realistic tracker's bars against the truth; ``swarmstage replay --camera``."""

from __future__ import annotations

import csv
import math
import time

import numpy as np
import pytest

from swarmstage.cli import main
from swarmstage.config import load_arena, load_fleet
from swarmstage.stack import make_tracker
from tests.tracker.camera_recordings import EMULATOR, FPS, realistic_fleet
from tests.tracker.test_tracker_realistic import figures
from tracker.camera_settings import CameraSettings
from tracker.frames import Frame, RecordingSource
from tracker.pylon_source import PylonSource

FRAMES = 150  # 5 s at 30 fps: the bars are measured after 3 s


def tracker_for_8ms():
    """The fleet's tracker told the rendered camera's exposure (8 ms, as [camera] exposure_us
    tells a lab run's tracker)."""
    return make_tracker(load_fleet(), load_arena(), exposure=0.008)


@pytest.fixture(scope="module")
def driving(tmp_path_factory):
    return realistic_fleet(tmp_path_factory.mktemp("cam") / "rec", FRAMES, seed=1)


def test_tracking_through_the_sdk_equals_the_replay_and_meets_the_bars(driving, capsys):
    rec, truth, cam = driving
    settings = CameraSettings(emulator_images=str(rec), frame_rate=FPS)
    with RecordingSource(rec) as r:
        recorded = {f.index: f.image for f in r}
    warm = tracker_for_8ms()  # compiles the tracker's kernels before the camera runs
    for k in range(3):
        warm.process(Frame(k, k / FPS, recorded[k]))
    live = tracker_for_8ms()
    outs, stamps = [], []
    with PylonSource(
        EMULATOR, settings=settings, width=1280, height=1024, queue=90, max_slip=math.inf
    ) as src:
        while len(outs) < FRAMES:
            frame = src.read(2.0)
            assert frame is not None, f"no frame after {len(outs)}"
            if frame.index >= FRAMES:
                break
            outs.append(live.process(frame))
            stamps.append(frame.stamp)
        stats = src.stats()
    dropped = stats["dropped"] + stats["replaced"]
    numbers = [o.frame for o in outs]
    # the replay: the same recording, frame k with the stamp camera frame k got
    replay = tracker_for_8ms()
    same = 0
    for out, stamp in zip(outs, stamps, strict=True):
        ref = replay.process(Frame(out.frame, stamp, recorded[out.frame]))
        if dropped == 0:
            assert np.array_equal(ref.ids, out.ids) and np.array_equal(ref.locked, out.locked)
            assert np.array_equal(ref.poses, out.poses) and np.array_equal(ref.age, out.age)
            same += 1
    if dropped == 0:
        assert numbers == list(range(FRAMES)) and same == FRAMES
    else:
        assert numbers == sorted(numbers) and len(numbers) == FRAMES - dropped
    # the bars of the realistic tracker, against the truth, on host stamps
    t = np.arange(FRAMES) / FPS
    rows = [
        (o.frame, o.stamp, truth[o.frame], cam.in_view(truth[o.frame], t[o.frame])[:, :2].all(1), o)
        for o in outs
    ]
    f = figures(rows, truth.shape[1])
    with capsys.disabled():
        print(
            f"\n[pylon:0] {len(outs)} frames through the SDK ({dropped} dropped, "
            f"{stats['reconnects']} reconnects), poses equal to the replay's in {same} frames; "
            f"right-ID {f['right']:.4f}, wrong rows {f['wrong']}, position RMS "
            f"{f['pos_rms_mm']:.2f} mm, heading RMS {f['head_rms_deg']:.2f} deg, all locked at "
            f"{f['lock_s']:.2f} s; the emulator's pacing against the host's clock: "
            f"{stats['clock_ppm']:+.0f} ppm, residual {1e3 * stats['clock_residual_s']:.2f} ms"
        )
    assert f["right"] >= 0.98 and f["wrong"] == 0 and f["pos_rms_mm"] <= 3.0
    assert stats["stamps"] == "counter"  # the emulator has no running clock


def test_replay_camera_cli(driving, tmp_path, capsys):
    rec = driving[0]
    cam = tmp_path / "camera.toml"
    cam.write_text(
        f'[camera]\nsource = "{EMULATOR}"\nemulator_images = "{rec}"\nframe_rate = 30.0\n'
        "exposure_us = 8000\n"
    )
    out = tmp_path / "poses.csv"
    t0 = time.monotonic()
    code = main(["replay", "--camera", str(cam), "--frames", "60", "--poses-out", str(out)])
    took = time.monotonic() - t0
    text = capsys.readouterr().out
    assert code == 0, text
    assert "replay: 60 frames tracked" in text
    assert "camera: 60 frames, " in text and "0 reconnects" in text and "counter stamps" in text
    with open(out, newline="") as f:
        rows = list(csv.DictReader(f))
    frames = sorted({int(r["frame"]) for r in rows})
    assert frames and frames[-1] <= 59 + int(text.split("camera: 60 frames, ")[1].split()[0])
    assert took >= 59 / 30.0  # live: at the camera's rate
    # a key the source cannot honour: the CLI's configuration error, exit status 2
    bad = tmp_path / "bad.toml"
    bad.write_text(f'[camera]\nsource = "{rec}"\nexposure_us = 8000\n')
    assert main(["replay", "--camera", str(bad), "--frames", "5"]) == 2
    err = capsys.readouterr().err
    assert "bad.toml: camera.exposure_us:" in err and "a recording source cannot set it" in err
    unknown = tmp_path / "unknown.toml"
    unknown.write_text(f'[camera]\nsource = "{EMULATOR}"\nexposure = 8000\nshutter = 3\n')
    assert main(["replay", "--camera", str(unknown)]) == 2
    assert "unknown.toml: camera.shutter: unknown key" in capsys.readouterr().err
    out_of_range = tmp_path / "range.toml"
    out_of_range.write_text(f'[camera]\nsource = "{EMULATOR}"\ngain_db = 99.0\n')
    assert main(["replay", "--camera", str(out_of_range), "--frames", "5"]) == 2
    err = capsys.readouterr().err
    assert "camera setting gain_db = 99.0 refused by the camera (range 0.0 .. 48" in err
