"""Clearing the way for a moving obstacle (planner.clearing): the robots on its path ahead, and
their neighbours beside it, part early and as a group; none behind it or far to the side."""

from __future__ import annotations

import math
import tempfile
from pathlib import Path

import numpy as np

from planner.clearing import LOOKAHEAD, MARGIN, clear_the_way

R, EPS, VP, KA = 0.045, 0.01, 0.12, 0.1
KW = dict(radius=R, eps_max=EPS, vp=VP, ka=KA)


def test_the_corridor_ahead_and_its_band_part_to_their_own_sides():
    """An obstacle of radius 0.05 m at the origin walking +x at 0.08 m/s: its corridor reaches
    0.08 x 4 + 0.095 = 0.415 m ahead; half width 0.095 + 0.02 + 0.02 = 0.135 m, the band a row
    of 0.1 m beyond it (0.235 m from the axis)."""
    half_width = R + 0.05 + 2 * EPS + MARGIN
    edge = half_width + (2 * R + EPS)
    assert math.isclose(edge, 0.235)
    pos = np.array(
        [
            [0.20, 0.01],  # on the axis ahead, just left of it: full speed to +y
            [0.20, -0.01],  # just right: full speed to -y
            [0.30, 0.20],  # in the band: eq. 5 towards the band's edge, 0.035 m away
            [0.30, 0.24],  # beyond the band: left alone
            [-0.01, 0.05],  # just behind the obstacle's centre: it walks away, NH-ORCA alone
            [0.08 * LOOKAHEAD + 0.095 + 0.01, 0.0],  # beyond the lookahead
        ]
    )
    v, clearing = clear_the_way(pos, [[0.0, 0.0]], [[0.08, 0.0]], [0.05], **KW)
    assert clearing.tolist() == [True, True, True, False, False, False]
    np.testing.assert_allclose(v[0], [0.0, VP], atol=1e-15)
    np.testing.assert_allclose(v[1], [0.0, -VP], atol=1e-15)
    np.testing.assert_allclose(v[2], [0.0, (VP / KA) * (edge - 0.20)], atol=1e-12)
    np.testing.assert_allclose(v[3:], 0.0, atol=0.0)
    # the same along any heading: rotate the scene by 2 rad
    c, s = math.cos(2.0), math.sin(2.0)
    rot = np.array([[c, -s], [s, c]])
    vr, cr = clear_the_way(pos @ rot.T, [[0.0, 0.0]], [rot @ [0.08, 0.0]], [0.05], **KW)
    assert cr.tolist() == clearing.tolist()
    np.testing.assert_allclose(vr, v @ rot.T, atol=1e-12)


def test_a_still_or_slow_disc_sweeps_no_corridor_and_the_nearer_obstacle_decides():
    pos = np.array([[0.1, 0.0]])
    v, clearing = clear_the_way(pos, [[0.0, 0.0]], [[0.005, 0.0]], [0.05], **KW)
    assert not clearing.any() and not v.any()
    v, clearing = clear_the_way(pos, np.zeros((0, 2)), np.zeros((0, 2)), np.zeros(0), **KW)
    assert not clearing.any()
    # two obstacles: one 0.1 m behind the robot going +x (robot to its left: +y) and one
    # 0.3 m away going -x (robot to its left, seen from it: -y); the nearer one decides
    pos = np.array([[0.1, 0.02]])
    v, clearing = clear_the_way(
        pos, [[0.0, 0.0], [0.4, 0.0]], [[0.08, 0.0], [-0.08, 0.0]], [0.05, 0.05], **KW
    )
    assert clearing.tolist() == [True]
    assert v[0, 1] == VP and v[0, 0] == 0.0


def test_an_intruder_through_a_held_disk_touches_no_robot():
    """The ideal loop (deterministic): 15 robots hold a disk of radius 0.285 m and an intruder
    (radius 0.049 m, 0.092 m/s, 77 % of the robots' top speed) walks through it -- trial 25
    of ``scripts/intruder_crowd.py --trials 40 --seed 1``. Without clearing the way it touched
    two robots (least clearance -53.9 mm) and pushed two robots into each other."""
    from simrobots.intruders import Intruder
    from swarmstage.config import load_robot_type
    from swarmstage.ideal_loop import run_ideal
    from swarmstage.shows import load_show
    from swarmstage.simulation import SimOptions

    robot = load_robot_type("epuck")
    heading, offset, speed, radius = 0.97, -0.024, 0.092, 0.049
    d = np.array([math.cos(heading), math.sin(heading)])
    mid = offset * np.array([-d[1], d[0]])
    start, end = mid - 0.7 * d, mid + 0.7 * d
    t0 = 10.0
    t1 = t0 + 1.4 / speed
    text = """name = "crowd hold"
robots = 15
[[step]]
name = "disk"
hold = 60.0
  [[step.pattern]]
  shape = "disk"
  center = [0.0, 0.0]
  radius = 0.285
  color = [200, 80, 40]
"""
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "crowd.toml"
        path.write_text(text)
        show = load_show(path, robots=15)
        walk = Intruder(t0, t1, tuple(start), tuple(end), radius)
        opts = SimOptions(seed=1025, intruders=(walk,), duration=t1 + 1.0)
        result = run_ideal(robot, show, 15, opts)
    ob = result.extra["obstacles"]
    assert ob["intruder_contacts"] == 0
    assert ob["min_intruder_clearance"] > 0.005  # m
    assert result.contacts == 0
