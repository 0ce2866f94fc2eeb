"""`swarmstage bench --json`: the report's shape and sane figures (quick mode; speed targets
are read off the full report, never asserted in tests)."""

from __future__ import annotations

import json

from swarmstage.cli import main


def test_bench_planner_and_bus_quick(tmp_path, capsys):
    out = tmp_path / "bench.json"
    code = main(
        ["bench", "--quick", "--section", "planner", "--section", "bus", "--json", str(out)]
    )
    assert code == 0
    report = json.loads(out.read_text())
    planner = report["planner"]
    for n in ("10", "50"):
        assert planner["goal_generation"][n]["median_ms"] > 0
        row = planner["tick"][n]
        for stage in ("assignment", "holonomic_orca", "nh_orca", "planner_step"):
            assert row[stage]["median_ms"] > 0 and row[stage]["repeat"] >= 3
    e2e = report["bus"]["end_to_end"]
    for n in ("10", "50"):
        assert e2e[n]["contacts"] == 0
        assert e2e[n]["latency_ms"]["median"] > 0
        assert e2e[n]["latency_ms"]["p99"] >= e2e[n]["latency_ms"]["median"]
        assert e2e[n]["speedup"] > 0


def test_bench_unknown_section():
    import pytest

    with pytest.raises(SystemExit, match="unknown section 'gpu'"):
        main(["bench", "--section", "gpu"])


def test_bench_planner_assignment_and_show_loads_quick(tmp_path):
    out = tmp_path / "bench.json"
    assert main(["bench", "--quick", "--section", "planner", "--json", str(out)]) == 0
    planner = json.loads(out.read_text())["planner"]
    row = planner["assignment"]["200"]
    for kind in ("cold", "warm", "scipy"):
        assert row["random"][kind]["median_ms"] > 0
    tr = row["transition"]
    assert tr["ticks"] >= 2 and tr["warm_median_ms"] > 0 and tr["scipy_median_ms"] > 0
    assert tr["worst_relative_cost_difference"] <= 1e-9  # the warm solver is exact
    assert 0 <= tr["goal_changes_per_robot"] < 1
    loads = planner["show_load"]
    assert {"paper", "shapes", "drawn", "thousand"} <= set(loads)
    assert all(v["loads"] and v["seconds"] > 0 for v in loads.values())
