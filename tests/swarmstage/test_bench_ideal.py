"""`swarmstage bench --section ideal` and the planner section's Planner.step-vs-RVO2 crowd:
the report's shape and sane figures in quick mode (speed targets are read off the full
report, never asserted)."""

from __future__ import annotations

import json

from swarmstage.cli import main


def test_bench_ideal_quick(tmp_path):
    out = tmp_path / "bench.json"
    assert main(["bench", "--quick", "--section", "ideal", "--json", str(out)]) == 0
    row = json.loads(out.read_text())["ideal"]["30"]
    assert row["robots"] == 30
    assert (
        row["command"] == "swarmstage sim --robots 30 --show thousand --loop ideal --duration 5.0"
    )
    assert abs(row["sim_time_s"] - 5.0) < 0.11
    assert row["wall_time_s"] > 0 and row["realtime_factor"] > 0
    assert row["contacts"] == 0
    assert 50.0 < row["peak_rss_mb"] < 4096.0  # a Python with numpy, scipy and numba loaded
    assert row["ticks"] == 50
    assert 0 < row["loop_cpu_s"] <= row["process_cpu_s"] and row["realtime_factor_cpu"] > 0


def test_planner_step_crowd_beside_rvo2(epuck):
    from swarmstage.bench.planner import planner_step_crowd

    row = planner_step_crowd(40, 3, epuck)
    assert row["planner_step"]["repeat"] == 3 and row["planner_step"]["median_ms"] > 0
    assert 0.0 <= row["goal_changes_per_robot_per_tick"] < 1.0
    assert row["first_tick"]["wall_s"] > 0 and row["first_tick"]["cpu_s"] > 0
    assert row["planner_step"]["max_ms"] >= row["planner_step"]["median_ms"]
    # the first tick's assignment checked against scipy and the dense certificate
    (check,) = row["checked_ticks"]
    assert check["tick"] == 0 and check["optimal"] and row["every_checked_tick_optimal"]
    assert check["relative_cost_difference"] <= 1e-12
    assert check["dense_certificate_violation_m2"] <= 1e-12
    if row["rvo2_do_step"] is not None:  # pyrvo is a test extra
        assert row["rvo2_do_step"]["median_ms"] > 0
        assert row["planner_step_over_rvo2"] > 0


def test_goal_generation_large_reports_every_step():
    from swarmstage.bench.planner import goal_generation_large

    row = goal_generation_large(120, shows=("paper",))
    assert row["goals"] == 120
    steps = [k for k in row if k.startswith("paper step")]
    assert len(steps) >= 2 and "disk" in row
    assert all(row[k]["cpu_s"] > 0 and row[k]["wall_s"] > 0 for k in ["disk", *steps])
