"""The camera bookkeeping every live source shares: the camera clock's robust fit onto the
host's clock, frame numbers from the camera's counter, settings a source cannot honour."""

from __future__ import annotations

import numpy as np
import pytest

from tracker.camera_settings import CameraError, CameraSettings, ClockFit, FrameCounter, refuse


def test_clock_fit_recovers_offset_and_drift_despite_late_arrivals():
    rng = np.random.default_rng(0)
    n = 600  # 20 s at 30 fps
    capture = 1000.0 + np.arange(n) / 30.0  # host time of each exposure, s
    ppm = 80.0  # the camera's clock runs 80 ppm fast; ticks of 1 ns
    ticks = np.round((capture - capture[0]) * 1e9 * (1 + ppm * 1e-6)).astype(np.int64) + 12345
    delay = 0.004 + rng.exponential(0.0005, n)  # transfer, always positive
    late = rng.random(n) < 0.05
    delay[late] += rng.uniform(0.02, 0.2, late.sum())  # a busy host now and then
    fit = ClockFit(window=5.0)
    arrivals = capture + delay
    stamps = np.array([fit.add(int(t), float(a)) for t, a in zip(ticks, arrivals, strict=True)])
    err = stamps[300:] - capture[300:]  # after the first 10 s
    # the stamps follow the capture times up to the typical delay, late arrivals ignored
    dev = np.abs(err - np.median(err))
    assert np.percentile(dev, 99) < 0.001 and dev.max() < 0.005
    assert 0.003 < np.median(err) < 0.006
    assert abs(fit.ppm - (-ppm)) < 150  # host seconds per tick: 80 ppm fewer
    assert fit.residual < 0.002 and fit.points > 60  # the quicker half of 5 s
    # intervals as regular as the camera's: far less jitter than the arrivals
    assert np.std(np.diff(stamps[300:])) < 0.02 * np.std(np.diff(arrivals[300:]))


def test_frame_counter_gaps_wraps_restarts_and_outages():
    c = FrameCounter(bits=16)
    assert [c.number(b) for b in (100, 101, 104, 105)] == [0, 1, 4, 5]
    assert c.dropped == 2
    w = FrameCounter(bits=16)  # GigE Vision block ids wrap at 16 bits
    assert [w.number(b) for b in (65534, 65535, 0, 2)] == [0, 1, 2, 4] and w.dropped == 1
    c.reconnected(outage_s=1.0, frame_period=1 / 30)
    assert c.number(0) == 5 + 30 and c.lost == 29  # the outage is a gap, not dropped frames
    assert c.number(1) == 36 and c.dropped == 2
    c.number(1)  # the same counter again: a restart, numbered on
    assert c.restarts == 1 and c.last == 37


def test_refuse_names_the_key_and_the_source():
    s = CameraSettings(exposure_us=100.0, stamps="camera")
    with pytest.raises(CameraError, match=r"^cam: camera setting stamps = 'camera': a UVC source"):
        refuse(s, "cam", "UVC", {"exposure_us": None, "stamps": "host"})
    with pytest.raises(CameraError, match=r"^rec: camera setting exposure_us: a recording"):
        refuse(s, "rec", "recording", {})
    refuse(CameraSettings(), "rec", "recording", {})  # nothing asked: nothing refused
    assert CameraSettings(roi=[1, 2, 3, 4]).roi == (1, 2, 3, 4)
    assert CameraSettings(pixel_format="Mono12").bits == 12 and CameraSettings().bits == 8
