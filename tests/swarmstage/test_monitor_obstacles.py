"""The monitor's obstacles (docs/architecture.md section 13): the static ones as dark outlines
(static), the moving ones of the obstacles key as dark discs on the timeline."""

from __future__ import annotations

import os

import numpy as np

from swarmstage.messages import ObstaclesMsg
from swarmstage.monitor import OBSTACLE_COLOUR, Monitor, open_recording
from tests.swarmstage.test_monitor import read_rrd

os.environ["CI"] = "1"


def test_static_and_moving_obstacles_are_logged(tmp_path):
    path = tmp_path / "run.rrd"
    rec, _ = open_recording(record=path)
    pillar = np.array([[0.1, -0.1], [0.3, -0.1], [0.3, 0.1], [0.1, 0.1]])
    wall = np.array([[-0.4, -0.3], [-0.4, 0.3]])
    monitor = Monitor(rec, obstacles=(pillar, wall))
    for k in range(3):
        monitor.set_time(tick=k, time=0.1 * k)
        monitor.log_moving_obstacles(
            ObstaclesMsg(0.1 * k, [7], [[-0.5 + 0.01 * k, 0.2]], [[0.1, 0.0]], [0.08])
        )
    monitor.close()
    rows = read_rrd(path)
    (static,) = rows["/arena/obstacles"]
    assert "tick" not in static
    ring, segment = static["LineStrips2D:strips"]
    np.testing.assert_allclose(ring, np.vstack([pillar, pillar[:1]]))
    np.testing.assert_allclose(segment, wall)
    r, g, b = (int(c) for c in OBSTACLE_COLOUR)
    assert static["LineStrips2D:colors"] == [(r << 24) | (g << 16) | (b << 8) | 0xFF]
    moving = rows["/arena/intruders"]
    assert [row["tick"] for row in moving] == [0, 1, 2]
    np.testing.assert_allclose(moving[2]["Points2D:positions"], [[-0.48, 0.2]], atol=1e-6)
    np.testing.assert_allclose(moving[2]["Points2D:radii"], [0.08], atol=1e-6)
