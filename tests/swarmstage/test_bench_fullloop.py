"""`swarmstage bench --section fullloop`: the report's shape and sane figures in quick mode
(the real-time factor and the stage times are read off the full report, never asserted)."""

from __future__ import annotations

import json

from swarmstage.cli import main


def test_bench_fullloop_quick(tmp_path):
    out = tmp_path / "bench.json"
    assert main(["bench", "--quick", "--section", "fullloop", "--json", str(out)]) == 0
    report = json.loads(out.read_text())["fullloop"]
    row = report["run"]
    assert row["command"] == "swarmstage sim --robots 10 --show paper --duration 1"
    assert row["robots"] == 10 and row["camera"] == "1280x1024" and not row["processes"]
    assert row["camera_profile"] == "realistic"
    assert abs(row["sim_time_s"] - 1.0) < 0.11  # the loop: ticks 0..9
    assert row["loop_wall_s"] > 0 and row["realtime_factor"] > 0
    assert row["realtime_factor"] == row["sim_time_s"] / row["loop_wall_s"]
    assert 0 < row["loop_cpu_s"] and row["cpu_s_per_sim_s"] > 0
    assert row["run_wall_s"] >= row["loop_wall_s"]  # start-up and warm-up come first
    assert row["ticks"] == row["ticks_answered"] == 10 and row["ticks_missed"] == 0
    assert row["radio_missed"] == 0 and row["contacts"] == 0
    # every frame went through shared memory: 30 in the loop, the warm-up's first (repeated)
    assert row["frames_shared_memory"] >= 30
    stages = row["stages_ms"]
    for name in ("render", "publish", "world", "prepare", "commands", "radio"):
        assert stages[name] > 0, name
    for name in ("tracker node", "planner node", "radio node"):  # node threads: their own
        assert stages[name] > 0, name
    assert stages["commands"] >= stages["prepare"]  # the wait includes laying the backgrounds
    assert all(row["stages_p90_ms"][k] >= v for k, v in stages.items())
    assert row["stages_mean_ms"].keys() == stages.keys()
    assert all(v > 0 for v in row["stages_mean_ms"].values() if v is not None)
    (render,) = report["render_ms"]
    assert render["robots"] == 10 and render["camera"] == "1280x1024" and render["frames"] >= 2
    assert render["background_ms"] > 0 and render["spots_ms"] > 0 and render["frame_ms"] > 0
