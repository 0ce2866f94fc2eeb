"""The planner's avoidance inputs: static obstacles (its own or per tick), moving obstacles,
and the seeded perturbation of v_pref (deterministic for a seed, off with 0)."""

from __future__ import annotations

import numpy as np

from planner import patterns as P
from planner.nhorca import nh_orca
from planner.planner import Planner

BOX = np.array([[0.0, -0.1], [0.2, -0.1], [0.2, 0.1], [0.0, 0.1]])


def ticks(planner, poses, k=5, **kw):
    out = []
    for t in range(k):
        out.append(planner.step(poses, 0.1 * t, **kw))
    return out


def test_same_seed_same_commands_and_perturbation_off(epuck):
    poses = np.array([[-0.5, 0.0, 0.0], [0.5, 0.05, np.pi], [0.0, -0.5, 1.5]])
    pattern = [P.disk((0.0, 0.3), 0.15, (0, 0, 255))]
    runs = []
    for seed in (3, 3, 4):
        planner = Planner(epuck, seed=seed)
        planner.set_patterns(pattern)
        runs.append(ticks(planner, poses))
    for a, b in zip(runs[0], runs[1], strict=True):
        np.testing.assert_array_equal(a.holonomic, b.holonomic)
        np.testing.assert_array_equal(a.v, b.v)
    assert (
        max(np.abs(a.holonomic - c.holonomic).max() for a, c in zip(runs[0], runs[2], strict=True))
        > 1e-5
    )
    # Commands.preferred stays eq. 5; with the perturbation off NH-ORCA gets exactly that
    planner = Planner(epuck, seed=3, v_pref_perturbation=0.0)
    planner.set_patterns(pattern)
    cmds = planner.step(poses, 0.0)
    np.testing.assert_array_equal(cmds.preferred, runs[0][0].preferred)
    res = nh_orca(poses, np.zeros((3, 2)), cmds.preferred, epuck, dt=epuck.control_period)
    np.testing.assert_array_equal(cmds.holonomic, res.holonomic)
    assert np.abs(runs[0][0].holonomic - cmds.holonomic).max() > 0.0  # the perturbation acts


def test_obstacles_and_moving_reach_nh_orca(epuck):
    poses = np.array([[-0.06, 0.0, 0.0]])  # 1.5 cm from the box, facing it
    pattern = [P.disk((0.5, 0.0), 0.1, (0, 255, 0))]
    planner = Planner(epuck, seed=0, obstacles=[BOX], v_pref_perturbation=0.0)
    planner.set_patterns(pattern)
    cmds = planner.step(poses, 0.0)
    assert cmds.preferred[0, 0] > 0.1  # it wants to go through the box
    expect = nh_orca(poses, np.zeros((1, 2)), cmds.preferred, epuck, dt=0.1, obstacles=[BOX])
    np.testing.assert_array_equal(cmds.holonomic, expect.holonomic)
    # not into the box: at most closing the margin over the obstacle time horizon (2 s)
    assert cmds.holonomic[0, 0] <= (0.06 - epuck.radius - epuck.max_tracking_error) / 2.0 + 1e-12
    # per tick: no obstacles at all, then a disc coming at the robot
    free = Planner(epuck, seed=0, obstacles=[BOX], v_pref_perturbation=0.0)
    free.set_patterns(pattern)
    assert free.step(poses, 0.0, obstacles=()).holonomic[0, 0] > 0.1
    moving = (np.array([[0.15, 0.0]]), np.array([[-0.1, 0.0]]), np.array([0.05]))
    other = Planner(epuck, seed=0, v_pref_perturbation=0.0)
    other.set_patterns(pattern)
    cmds = other.step(poses, 0.0, moving=moving)
    expect = nh_orca(poses, np.zeros((1, 2)), cmds.preferred, epuck, dt=0.1, moving=moving)
    np.testing.assert_array_equal(cmds.holonomic, expect.holonomic)
    assert cmds.holonomic[0, 0] < 0.0  # backs off
