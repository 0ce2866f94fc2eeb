"""The Basler source through the vendor SDK's own camera emulator (PYLON_CAMEMU), not a mock:
frames equal to the files served, settings applied and read back, clear errors, frame numbers
from the camera's counter, host stamps where the camera has no clock, a lost device reopened."""

from __future__ import annotations

import logging
import threading
import time

import cv2
import numpy as np
import pytest

from tests.swarmstage.recordings import noise_recording
from tests.tracker.camera_recordings import EMULATOR
from tracker.camera_settings import CameraError, CameraSettings
from tracker.frames import RecordingSource, open_source
from tracker.pylon_source import PylonSource, list_devices


def files_of(rec) -> list[np.ndarray]:
    return [cv2.imread(str(p), cv2.IMREAD_UNCHANGED) for p in sorted(rec.glob("*.png"))]


def take(src, n: int, timeout: float = 5.0) -> list:
    out = []
    deadline = time.monotonic() + timeout
    while len(out) < n and time.monotonic() < deadline:
        f = src.read(0.5)
        if f is not None:
            out.append(f)
    assert len(out) == n, f"only {len(out)} of {n} frames in {timeout} s"
    return out


def test_the_sdk_lists_the_emulated_cameras():
    devices = list_devices()
    serials = [d["serial"] for d in devices]
    assert serials[:2] == ["0815-0000", "0815-0001"]
    assert devices[0]["class"] == "BaslerCamEmu" and devices[0]["spec"] == EMULATOR


def test_frames_equal_the_files_and_the_recording_source(tmp_path):
    rec = noise_recording(tmp_path / "noise", n=10, size=(64, 48))  # frames.csv beside them
    files = files_of(rec)
    with RecordingSource(rec) as r:
        recorded = [f.image for f in r]
    settings = CameraSettings(emulator_images=str(rec), frame_rate=60.0)
    with open_source("pylon:0", settings=settings, width=64, height=48, queue=64) as src:
        assert isinstance(src, PylonSource) and src.is_emulator
        frames = take(src, 25)
        stats = src.stats()
    # the emulator cycles through the folder from its first file, pixel for pixel
    for k, f in enumerate(frames):
        assert f.index == k
        assert f.image.dtype == np.uint8 and f.image.shape == (48, 64)
        assert np.array_equal(f.image, files[k % 10])
        assert np.array_equal(f.image, recorded[k % 10])
    assert stats["dropped"] == 0 and stats["reconnects"] == 0 and stats["skipped"] == 0
    stamps = np.array([f.stamp for f in frames])
    assert np.all(np.diff(stamps) > 0)
    assert 1 / 90 < np.median(np.diff(stamps)) < 1 / 40  # 60 fps, host stamps


def test_settings_round_trip_through_the_sdk(tmp_path):
    rec = noise_recording(tmp_path / "noise", n=4, size=(64, 48))
    files = files_of(rec)
    settings = CameraSettings(
        exposure_us=12345.67,
        gain_db=3.3,
        frame_rate=45.0,
        roi=(8, 4, 32, 24),
        pixel_format="Mono8",
        trigger="free",
        stamps="host",
        emulator_images=str(rec),
    )
    with PylonSource(EMULATOR, settings=settings, width=32, height=24, queue=8) as src:
        a = src.applied
        # the device rounds the exposure to its 1 us steps: reported as set
        assert a["exposure_us"] == 12346.0
        assert abs(a["gain_db"] - 3.3) < 1e-3 and a["gain_db"] != 3.3
        assert a["frame_rate"] == 45.0 and a["roi"] == (8, 4, 32, 24)
        cam = src.camera
        assert cam.ExposureTime.Value == 12346.0 and cam.Width.Value == 32
        assert cam.OffsetX.Value == 8 and cam.OffsetY.Value == 4
        assert cam.TriggerMode.Value == "Off"
        frames = take(src, 4)
    for k, f in enumerate(frames):  # the ROI is the sensor's window: a crop of the image
        assert np.array_equal(f.image, files[k][4:28, 8:40])


def test_mono12_is_read_as_16_bit_and_handed_on_as_its_top_8_bits(tmp_path):
    rec = noise_recording(tmp_path / "noise", n=3, size=(64, 48))
    files = files_of(rec)
    settings = CameraSettings(pixel_format="Mono12", emulator_images=str(rec))
    with PylonSource(EMULATOR, settings=settings, width=64, height=48, queue=8) as src:
        assert src.camera.PixelFormat.Value == "Mono12"
        frames = take(src, 3)
    for k, f in enumerate(frames):
        assert f.image.dtype == np.uint8 and np.array_equal(f.image, files[k])


@pytest.mark.parametrize(
    ("settings", "words"),
    [
        (CameraSettings(exposure_us=2e7), ["exposure_us", "20000000", "range 1.0 .. 10000000.0"]),
        (CameraSettings(gain_db=60.0), ["gain_db", "60.0", "range 0.0 .. 48"]),
        (CameraSettings(roi=(0, 0, 5000, 100)), ["roi", "5000", "range 1 .. 4096"]),
        (CameraSettings(frame_rate=9000.0), ["frame_rate", "9000", "range"]),
    ],
)
def test_an_out_of_range_value_is_a_clear_error(settings, words):
    with pytest.raises(CameraError) as e:
        PylonSource(EMULATOR, settings=settings)
    for w in [EMULATOR, *words]:
        assert w in str(e.value)


def test_keys_a_source_cannot_honour_are_clear_errors(tmp_path):
    rec = noise_recording(tmp_path / "noise", n=2)
    with pytest.raises(CameraError, match=r"recording source cannot set it"):
        open_source(rec, settings=CameraSettings(exposure_us=1000.0))
    with pytest.raises(CameraError, match=r"camera:0: camera setting gain_db: a OpenCV"):
        open_source("camera:0", width=64, height=48, settings=CameraSettings(gain_db=1.0))
    with pytest.raises(CameraError, match=r"pixel_format = 'Mono12': a OpenCV \(UVC\) source"):
        open_source("camera:0", width=64, height=48, settings=CameraSettings(pixel_format="Mono12"))
    with pytest.raises(CameraError, match=r"pylon:0815-0042: no such pylon camera"):
        PylonSource("pylon:0815-0042")
    with pytest.raises(CameraError, match=r"delivers 1024x1040 px, the calibration is for 64x48"):
        PylonSource(EMULATOR, width=64, height=48)
    for bad, key in (
        (dict(exposure_us=-1.0), "exposure_us"),
        (dict(pixel_format="Mono10"), "pixel_format"),
        (dict(trigger="line2"), "trigger"),
        (dict(roi=(0, 0, 10)), "roi"),
        (dict(stamps="gps"), "stamps"),
        (dict(emulator_images=str(tmp_path / "none")), "emulator_images"),
    ):
        with pytest.raises(CameraError, match=f"camera setting {key}"):
            CameraSettings(**bad)


def test_the_emulator_has_no_running_clock_said_once(tmp_path, caplog):
    """The emulator's frame stamps stay 0: said once; its frames are stamped from its frame
    counter fitted to the host's arrival times (regular), or with stamps = "host" by their
    arrival (as jittery as the host)."""
    rec = noise_recording(tmp_path / "noise", n=4, size=(64, 48))
    got = {}
    for stamps in ("camera", "host"):
        settings = CameraSettings(stamps=stamps, emulator_images=str(rec), frame_rate=60.0)
        caplog.clear()
        with caplog.at_level(logging.WARNING, logger="tracker.pylon_source"):
            with PylonSource(EMULATOR, settings=settings, width=64, height=48, queue=64) as src:
                frames = take(src, 40)
                got[stamps] = (src.stamp_source, np.array([f.stamp for f in frames]), src.stats())
        said = [r for r in caplog.records if "clock does not run" in r.getMessage()]
        assert len(said) == (1 if stamps == "camera" else 0)
        got[stamps] += (said,)
    msg = got["camera"][3][0].getMessage()
    assert "stamps from its frame counter at the set frame rate (60 fps)" in msg
    (kind, counter, stats, _), (host_kind, host, _, _) = got["camera"], got["host"]
    assert kind == "counter" and host_kind == "host"
    assert np.all(np.diff(counter) > 0) and np.all(np.diff(host) > 0)
    # the emulator's clock: its counter at the set rate (the served files' own pace)
    assert np.allclose(np.diff(counter), 1 / 60, rtol=0, atol=1e-9)
    assert stats["clock_residual_s"] is not None  # the counter's fit to the host's clock


@pytest.mark.parametrize("how", ["DestroyDevice", "Close", "removed"])
def test_a_lost_device_is_reopened(tmp_path, how, caplog):
    rec = noise_recording(tmp_path / "noise", n=6, size=(64, 48))
    files = files_of(rec)
    settings = CameraSettings(emulator_images=str(rec), frame_rate=30.0, exposure_us=5000.0)
    with PylonSource(EMULATOR, settings=settings, width=64, height=48, queue=256) as src:
        before = take(src, 10)
        cam = src.camera
        t_lost = time.monotonic()
        if how == "removed":  # the emulator's own "device removed" event
            cam.FirePnPCallback.Execute()
        else:  # the device destroyed or closed under the running grabber
            threading.Thread(target=getattr(cam, how)).start()
        after = take(src, 10, timeout=10.0)
        stats = src.stats()
        assert src.camera is not cam and src.camera.ExposureTime.Value == 5000.0
    assert stats["reconnects"] == 1 and stats["longest_gap_s"] > 0
    frames = before + after
    numbers = [f.index for f in frames]
    assert numbers == sorted(set(numbers)) and numbers[:10] == list(range(10))
    # the reopened camera serves the folder from its first file again
    (resumed,) = src.resumed_at
    k = next(j for j, f in enumerate(after) if f.index == resumed)
    assert resumed > numbers[9] and after[k].stamp > t_lost
    assert all(np.array_equal(g.image, files[j % 6]) for j, g in enumerate(after[k:]))
    assert "camera lost" in caplog.text and "camera reopened (reconnect 1)" in caplog.text
