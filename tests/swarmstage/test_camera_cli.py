"""`swarmstage camera list | probe | snap | expose` on the pylon SDK's camera emulator. The
exposure assistant is checked against the truth: the emulator serves frames rendered at
several exposures (tests/tracker/camera_recordings.exposure_bank) and the assistant's choice
must be the shortest at which, measured at the LEDs' true pixels, every robot's R and F LEDs
are detected with peaks below saturation and the background below the detection level."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from swarmstage.cli import main
from tests.swarmstage.recordings import noise_recording
from tests.tracker.camera_recordings import EMULATOR, exposure_bank
from tracker.detect import BlobDetector, DetectorConfig
from tracker.frames import RecordingSource

# the assistant's ladder (300 us up by factors of 1.25); the robots are identified at the
# longest (the realistic profile's LEDs saturate at its nominal 8 ms)
LADDER = tuple(300.0 * 1.25**k for k in range(5))
EXPOSURES = tuple(float(int(e)) for e in LADDER)
LOCK_US = EXPOSURES[-1]


def test_camera_list_and_probe(capsys):
    assert main(["camera", "list"]) == 0
    out = capsys.readouterr().out
    assert "pylon    pylon:0815-0000      Emulation" in out and "(BaslerCamEmu, pylon:0)" in out
    assert main(["camera", "probe", "pylon:0", "--frames", "20"]) == 0
    out = capsys.readouterr().out
    print(out)
    for words in (
        "model: Emulation",
        "serial: 0815-0000",
        "ExposureTime",
        "range 1 .. 1e+07 step 0.1 us",
        "Gain ",
        "range 0 .. 48 dB",
        "PixelFormat ",
        "choices Mono8, Mono10, Mono12",
        "measured: 20 frames,",
        "stamps: counter",
    ):
        assert words in out, words
    assert main(["camera", "probe", "pylon:0815-0042"]) == 2
    assert "no such pylon camera" in capsys.readouterr().err


def test_camera_snap(tmp_path, capsys):
    rec = noise_recording(tmp_path / "noise", n=3, size=(64, 48))
    cam = tmp_path / "cam.toml"
    cam.write_text(f'[camera]\nsource = "{EMULATOR}"\nemulator_images = "{rec}"\n')
    out = tmp_path / "snap.png"
    assert main(["camera", "snap", EMULATOR, "--camera", str(cam), "--out", str(out)]) == 0
    with RecordingSource(rec) as r:
        first = next(iter(r)).image
    assert np.array_equal(cv2.imread(str(out), cv2.IMREAD_UNCHANGED), first)
    assert main(["camera", "snap", EMULATOR, "--camera", str(cam), "--out", str(out),
                 "--frames", "3"]) == 0  # fmt: skip
    assert sorted(p.name for p in tmp_path.glob("snap_*.png")) == [
        "snap_000.png", "snap_001.png", "snap_002.png"
    ]  # fmt: skip


@pytest.fixture(scope="module")
def bank(tmp_path_factory):
    return exposure_bank(
        tmp_path_factory.mktemp("expose") / "bank",
        EXPOSURES,
        frames=6,
        lock_us=LOCK_US,
        lock_frames=96,  # four 12-bit code cycles at 2 frames per bit: loops seamlessly
    )


def truth_passes(rec, truth, cam, frames: int = 12) -> tuple[bool, float]:
    """At the LEDs' true pixels, in the first ``frames`` frames: every R and F detected in every
    frame, peaks < 255, and the background's 99.9th percentile (grey minus the detector's
    level, every pixel 14 px clear of every LED) < 0."""
    ok = True
    worst = -np.inf
    with RecordingSource(rec) as r:
        for f in r:
            if f.index >= frames:
                break
            uv, which = cam.spot_centres(truth[f.index], f.index / 30.0)
            det = BlobDetector(DetectorConfig())
            blobs = det(f.image)
            rf = which[:, 1] < 2
            d = np.linalg.norm(uv[rf, None] - blobs.uv[None], axis=2).min(axis=1)
            ok &= bool(np.all(d < 1.5))
            u, v = np.rint(uv[rf]).astype(int).T
            patch = np.max([f.image[v + a, u + b] for a in (-1, 0, 1) for b in (-1, 0, 1)], 0)
            ok &= bool(np.all(patch < 255))
            clear = np.ones(f.image.shape, np.uint8)
            for cu, cv_ in np.rint(uv).astype(int):
                cv2.circle(clear, (int(cu), int(cv_)), 14, 0, -1)
            keep = clear.astype(bool)
            excess = f.image[keep].astype(float) - det.level[keep]
            worst = max(worst, float(np.percentile(excess, 99.9)))
    return ok and worst < 0, worst


def test_expose_finds_the_shortest_exposure_the_truth_allows(bank, tmp_path, capsys):
    folder, runs = bank
    truth = {e: truth_passes(*runs[e]) for e in EXPOSURES}
    shortest = min(e for e in EXPOSURES if truth[e][0])
    print({e: (ok, round(w, 1)) for e, (ok, w) in truth.items()}, "truth:", shortest)
    assert shortest not in (EXPOSURES[0], EXPOSURES[-1]), truth  # the ladder brackets it
    assert not truth[EXPOSURES[0]][0] and truth[LOCK_US][0]
    cam = tmp_path / "cam.toml"
    cam.write_text(
        f'[camera]\nsource = "{EMULATOR}"\nemulator_images = "{folder}"\n'
        f"exposure_us = {LOCK_US}\nframe_rate = 30.0\n"
    )
    lab = tmp_path / "lab.toml"
    lab.write_text('[lab]\nshow = "paper"\n\n[camera]\nsource = "pylon:0"\nmax_lag = 0.5\n\n'
                   '[radio]\nport = "/dev/null"\n')  # fmt: skip
    code = main(
        ["camera", "expose", EMULATOR, "--fleet", "config/fleet.toml", "--camera", str(cam),
         "--min-us", "300", "--max-us", "800", "--ratio", "1.25", "--frames", "4",
         "--lock-timeout", "30",
         "--write", str(lab)]
    )  # fmt: skip
    cap = capsys.readouterr()
    out = cap.out
    print(out)
    assert code == 0, out + cap.err
    chosen = float(out.split("expose: shortest exposure ")[1].split()[0])
    # the emulator served the folder nearest the exposure the camera took
    assert min(EXPOSURES, key=lambda e: abs(e - chosen)) == shortest, (chosen, shortest)
    assert "margins per robot:" in out and "background:" in out
    text = lab.read_text()
    assert f"exposure_us = {chosen:g}  # swarmstage camera expose" in text
    assert text.index("exposure_us") > text.index("[camera]") > 0
    assert "max_lag = 0.5" in text and "[radio]" in text  # the rest as it was
