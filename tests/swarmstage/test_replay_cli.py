"""`swarmstage replay`: CSV of locked poses; clear errors for bad input."""

from __future__ import annotations

import csv
import shutil
from pathlib import Path

import cv2
import numpy as np
import pytest

from simrobots.camera import SimCamera
from simrobots.recording import write_recording
from swarmstage.bench.tracker import fleet_trajectories
from swarmstage.cli import main
from swarmstage.config import config_dir, load_arena
from tracker.camera_model import CameraModel
from tracker.frames import png_name
from tracker.ledcode import codes_as_arrays, generate_codebook

BIT = 0.0666667
N = 6
FRAMES = 75


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    root = tmp_path_factory.mktemp("replay")
    model = CameraModel(load_arena().camera)
    codes = generate_codebook(N)
    fleet = root / "fleet.toml"
    text = f"[fleet]\nbit_period = {BIT}\n"
    for i, c in enumerate(codes, start=1):
        text += f'\n[[robot]]\nid = {10 + i}\ntype = "epuck"\naddress = {i}\ncode = "{c}"\n'
    fleet.write_text(text)
    t = np.arange(FRAMES) / 30.0
    poses = fleet_trajectories(N, t, seed=6, extent=0.4)
    cam = SimCamera(model, codes_as_arrays(codes), BIT, seed=7)
    frames = [cam.capture(poses[k], t[k], k) for k in range(FRAMES)]
    rec = write_recording(root / "rec", frames)
    return root, fleet, rec, poses


def read_csv(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as f:
        return list(csv.DictReader(f))


def test_replay_writes_locked_poses(recording, tmp_path, capsys):
    root, fleet, rec, poses = recording
    out = tmp_path / "poses.csv"
    assert main(["replay", str(rec), "--fleet", str(fleet), "--poses-out", str(out)]) == 0
    rows = read_csv(out)
    assert list(rows[0].keys()) == ["frame", "stamp", "id", "x", "y", "theta"]
    ids = {int(r["id"]) for r in rows}
    assert ids == set(range(11, 11 + N))  # only fleet ids, all locked by the end
    for r in rows:
        k, i = int(r["frame"]), int(r["id"]) - 11
        assert float(r["stamp"]) == pytest.approx(k / 30.0)
        assert np.hypot(float(r["x"]) - poses[k, i, 0], float(r["y"]) - poses[k, i, 1]) < 1e-3
        assert abs(np.angle(np.exp(1j * (float(r["theta"]) - poses[k, i, 2])))) < 0.02
    last = [r for r in rows if int(r["frame"]) == FRAMES - 1]
    assert len(last) == N
    assert "75 frames tracked" in capsys.readouterr().out


def test_unreadable_frame_is_counted_and_skipped(recording, tmp_path, capsys):
    root, fleet, rec, poses = recording
    broken = tmp_path / "broken"
    shutil.copytree(rec, broken)
    (broken / png_name(30)).write_bytes(b"not a png")
    cv2.imwrite(str(broken / png_name(31)), np.zeros((100, 100), np.uint8))  # wrong size
    out = tmp_path / "p.csv"
    assert main(["replay", str(broken), "--fleet", str(fleet), "--poses-out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "73 frames tracked, 2 bad frames skipped" in text
    frames = {int(r["frame"]) for r in read_csv(out)}
    assert 30 not in frames and 31 not in frames and 74 in frames


def test_missing_sidecar_is_a_clear_error(recording, tmp_path, capsys):
    root, fleet, rec, poses = recording
    bare = tmp_path / "bare"
    bare.mkdir()
    shutil.copy(rec / png_name(0), bare / png_name(0))
    assert main(["replay", str(bare), "--fleet", str(fleet)]) == 2
    err = capsys.readouterr().err
    assert "frames.csv" in err and "sidecar not found" in err


def test_broken_calibration_is_a_clear_error(recording, tmp_path, capsys):
    root, fleet, rec, poses = recording
    arena = (config_dir() / "arena.toml").read_text()
    # a homography that maps the arena far outside the image
    bad = arena.replace("[0.0, -660.0, 512.0]", "[0.0, -660.0, 5120.0]")
    assert bad != arena
    path = tmp_path / "arena.toml"
    path.write_text(bad)
    assert main(["replay", str(rec), "--fleet", str(fleet), "--arena", str(path)]) == 2
    err = capsys.readouterr().err
    assert str(path) in err and "outside" in err


def test_bad_codebook_is_a_clear_error(recording, tmp_path, capsys):
    root, fleet, rec, poses = recording
    text = fleet.read_text()
    codes = generate_codebook(N)
    bad = tmp_path / "fleet.toml"
    bad.write_text(text.replace(codes[1], codes[0]))  # two robots with one code
    assert main(["replay", str(rec), "--fleet", str(bad)]) == 2
    err = capsys.readouterr().err
    assert str(bad) in err and "code" in err


def test_replay_record_logs_frames_and_the_dry_planner(recording, tmp_path, capsys):
    from tests.swarmstage.backends.test_sim_backend import rrd_rows

    root, fleet, rec, poses = recording
    out = tmp_path / "replay.rrd"
    assert main(["replay", str(rec), "--fleet", str(fleet), "--record", str(out)]) == 0
    rows = rrd_rows(out)
    # frames every third, the robots every frame, the planner at 10 Hz once all IDs locked
    assert rows["/camera/frame"] == FRAMES // 3
    assert rows["/arena/robots"] == FRAMES
    assert rows["/timing/tracker_ms"] == FRAMES
    assert 5 <= rows["/timing/planner_ms"] <= FRAMES // 3 + 1
    assert rows.get("/arena/goals", 0) > 0 and rows.get("/arena/patterns", 0) > 0
