"""`swarmstage bench --section avoidance`: the report's shape and sane figures (quick mode;
speed targets are read off the full report, never asserted in tests)."""

from __future__ import annotations

import json

import numpy as np

from swarmstage.bench.avoidance import crowd
from swarmstage.cli import main
from swarmstage.config import load_robot_type


def test_bench_avoidance_quick(tmp_path):
    out = tmp_path / "bench.json"
    assert main(["bench", "--quick", "--section", "avoidance", "--json", str(out)]) == 0
    row = json.loads(out.read_text())["avoidance"]["crowd"]["50"]
    for stage in ("holonomic_orca", "nh_orca", "rvo2_do_step"):
        assert row[stage]["median_ms"] > 0 and row[stage]["repeat"] == 3
    assert row["orca_over_rvo2"] > 0 and row["nh_orca_over_rvo2"] > 0
    assert 0.0 < row["mean_speed_m_s"] <= 0.13 and 0.0 <= row["fallback_fraction"] <= 1.0


def test_crowd_is_a_grid_forming_a_disk():
    robot = load_robot_type("epuck")
    poses, goals = crowd(200, robot)
    d = np.linalg.norm(poses[:, None, :2] - poses[None, :, :2], axis=2) + 9 * np.eye(200)
    assert d.min() >= 0.15 - 0.04 - 1e-12  # jittered 0.15 m grid
    g = np.linalg.norm(goals[:, None] - goals[None], axis=2) + 9 * np.eye(200)
    assert g.min() >= robot.min_goal_spacing - 1e-9  # lattice goals
    radius = np.hypot(*goals.T).max()
    assert radius < 1.1 * np.sqrt(200 * robot.min_goal_spacing**2 * np.sqrt(3) / 2 / np.pi) + 0.11
    assert len({tuple(x) for x in goals.round(9)}) == 200  # a bijection
