"""Replay of a recording written to disk gives exactly the poses of tracking the frames live."""

from __future__ import annotations

import numpy as np
import pytest

from simrobots.camera import SimCamera
from simrobots.recording import write_recording
from swarmstage.bench.tracker import fleet_trajectories
from swarmstage.config import load_arena
from tracker.camera_model import CameraModel
from tracker.frames import RecordingSource
from tracker.ledcode import codes_as_arrays, generate_codebook
from tracker.tracker import Tracker

BIT = 1.0 / 15.0
N = 8


@pytest.fixture(scope="module")
def recorded():
    model = CameraModel(load_arena().camera)
    t = np.arange(60) / 30.0
    poses = fleet_trajectories(N, t, seed=4)
    codes = generate_codebook(N)
    cam = SimCamera(model, codes_as_arrays(codes), BIT, seed=5, drop_frames=[20])
    frames = [f for k in range(t.size) if (f := cam.capture(poses[k], t[k], k)) is not None]
    return model, codes, frames


def same(a, b):
    return (
        a.frame == b.frame
        and a.stamp == b.stamp
        and np.array_equal(a.ids, b.ids)
        and np.array_equal(a.poses, b.poses)
        and np.array_equal(a.age, b.age)
        and np.array_equal(a.valid, b.valid)
        and np.array_equal(a.locked, b.locked)
    )


@pytest.mark.parametrize("video", [False, True])
def test_replay_equals_live(recorded, tmp_path, video):
    model, codes, frames = recorded
    ids = list(range(1, N + 1))
    live_trk = Tracker(model, codes, ids, BIT)
    live = [live_trk.process(f) for f in frames]
    path = write_recording(tmp_path / ("rec.mkv" if video else "rec"), frames, video=video)
    replay_trk = Tracker(model, codes, ids, BIT)
    with RecordingSource(path, width=model.width, height=model.height) as src:
        replayed = [replay_trk.process(f) for f in src]
    assert len(replayed) == len(live) == 59
    assert all(same(a, b) for a, b in zip(live, replayed, strict=True))
    assert live[-1].locked.sum() == N  # the comparison covers locked poses
    assert live_trk.counters == replay_trk.counters


def test_replay_of_a_jpeg_folder_from_the_command_line(tmp_path, capsys):
    """`swarmstage replay` of a folder of JPEG frames (a realistic camera's MJPEG frames with
    their jittered stamps): the robots are tracked and their locked poses written."""
    import csv

    from simrobots.camera_effects import realistic
    from swarmstage.cli import main
    from swarmstage.config import load_fleet
    from tracker.frames import jpg_name

    fleet = load_fleet()
    n = len(fleet.robots)
    model = CameraModel(load_arena().camera)
    t = np.arange(75) / 30.0
    poses = fleet_trajectories(n, t, seed=8, extent=0.5)
    cam = SimCamera.from_config(load_arena().camera, fleet, seed=9, profile=realistic())
    frames = [f for k in range(t.size) if (f := cam.capture(poses[k], t[k], k)) is not None]
    rec = write_recording(tmp_path / "jpg", frames, jpeg_quality=90)
    assert (rec / jpg_name(0)).is_file() and not list(rec.glob("*.png"))
    out = tmp_path / "poses.csv"
    assert main(["replay", str(rec), "--poses-out", str(out)]) == 0
    text = capsys.readouterr().out
    assert f"{len(frames)} frames tracked, 0 bad frames skipped" in text
    with out.open(newline="") as f:
        rows = list(csv.DictReader(f))
    last = [r for r in rows if int(r["frame"]) == frames[-1].index]
    assert sorted(int(r["id"]) for r in last) == fleet.ids.tolist()  # all locked by the end
    row_of = {int(i): k for k, i in enumerate(fleet.ids.tolist())}
    for r in rows:
        k, i = int(r["frame"]), row_of[int(r["id"])]
        stamp = next(f.stamp for f in frames if f.index == k)
        assert float(r["stamp"]) == stamp  # the jittered stamps, as recorded
        assert np.hypot(float(r["x"]) - poses[k, i, 0], float(r["y"]) - poses[k, i, 1]) < 0.006
    assert model.width == 1280
