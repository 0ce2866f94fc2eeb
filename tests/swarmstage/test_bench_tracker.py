"""`swarmstage bench` tracker section: the report's shape and sane figures (quick mode)."""

from __future__ import annotations

import json

from swarmstage.bench import run_all


def test_tracker_bench_quick():
    report = run_all(("tracker",), quick=True)
    tr = report["tracker"]
    json.dumps(report)  # JSON-able
    assert [r["robots"] for r in tr["frame_ms"]] == [10, 50, 100]
    for r in tr["frame_ms"]:
        assert 0 < r["median_ms"] < 200 and r["frames"] >= 5
        assert r["camera"] == "realistic"
    assert [r["camera"] for r in tr["frame_ms_ideal"]] == ["ideal", "ideal"]
    lock = tr["cold_start_lock"][0]
    assert lock["robots"] == 10 and 0.5 < lock["seconds"] < 3.0 and lock["frames"] > 15
    assert "realistic" in tr["aim"] and "5 ms" in tr["aim"]
    assert [r["robots"] for r in tr["render_ms"]] == [10, 50]
    for r in tr["render_ms"]:
        assert r["ideal_ms"] > 0 and r["ideal_bank_ms"] > 0 and r["realistic_ms"] > 0
        assert r["realistic_over_ideal_bank"] > 0
