"""`swarmstage bench` camera section: frame -> poses latency through the pylon SDK's emulator
(quick mode): the report's shape and sane figures (no wall-clock bar)."""

from __future__ import annotations

import json

import tests.tracker.camera_recordings  # noqa: F401 - PYLON_CAMEMU before the SDK starts
from swarmstage.bench import SECTIONS, run_all


def test_camera_bench_quick():
    assert "camera" in SECTIONS
    report = run_all(("camera",), quick=True)
    cam = report["camera"]
    json.dumps(report)
    assert "skipped" not in cam, cam
    assert [r["fps_set"] for r in cam["latency"]] == [30.0, 60.0]
    for r in cam["latency"]:
        assert r["frames_tracked"] == 30 and r["not_tracked"] >= 0
        assert 0 < r["median_ms"] <= r["p99_ms"]
        assert 0 < r["fps_delivered"] <= 1.2 * r["fps_set"]
    assert "through the pylon SDK" in cam["what"] and cam["load_average_1min"] >= 0
