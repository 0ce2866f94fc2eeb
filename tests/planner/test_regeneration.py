"""Goals regenerated when robots are lost or fail (docs/architecture.md section 13): always
as many goals as robots drawing, at the minimum spacing, clear of the robots standing still.
The instance is the one of full-loop campaign episode 34 (24 robots, a disk that holds 22, 24
and 26 robots at the 0.11 m spacing but not 23)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.distance import pdist

from planner.goals import CapacityError, generate_goals
from planner.patterns import disk
from planner.planner import Planner, _clear_of

SPACING = 0.11  # m, the e-puck's minimum goal spacing (diameter + 2 eps_max)
# the campaign's disk: 0.1 of the arena's half extent grown by 1.1 until 24 and 26 robots fit
RADIUS = 0.1 * 0.75 * np.sqrt(24 / 10) * 1.1**11  # 0.3315 m


def _disk():
    return disk((0.0, 0.0), RADIUS, (255, 120, 40))


def test_the_instance_holds_24_but_not_23():
    generate_goals((_disk(),), 24, seed=34, min_spacing=SPACING)
    with pytest.raises(CapacityError):
        generate_goals((_disk(),), 23, seed=34, min_spacing=SPACING)


def test_a_loss_that_leaves_a_count_that_does_not_fit_still_gets_goals(epuck):
    assert epuck.min_goal_spacing == pytest.approx(SPACING, abs=1e-3)
    n = 24
    planner = Planner(epuck, seed=34)
    planner.set_patterns((_disk(),))
    rng = np.random.default_rng(0)
    poses = np.column_stack([rng.uniform(-0.6, 0.6, (n, 2)), rng.uniform(-np.pi, np.pi, n)])
    poses[-1] = [0.9, 0.9, 0.0]  # lost outside the pattern: no goal, not drawing
    active = np.ones(n, bool)
    active[-1] = False
    cmds = planner.step(poses, 0.0, active=active)  # 23 robots drawing: raised before
    g = planner.goals.positions
    assert g.shape == (23, 2)
    assert pdist(g).min() >= SPACING - 1e-6
    assert np.all(cmds.goal_index[:-1] >= 0) and cmds.goal_index[-1] == -1
    assert np.all(np.linalg.norm(g, axis=1) <= RADIUS + 1e-6)  # goals in the disk


def test_goals_pushed_clear_of_a_still_robot_keep_their_spacing():
    # a hexagonal patch at the spacing, and a robot standing still 30 mm off one of its goals
    # (it was lost while driving to it): pushing that goal's neighbours out of its clearance
    # must not bring them closer than the spacing to the goals around them
    a = SPACING
    ij = np.array([(i, j) for i in range(-3, 4) for j in range(-3, 4)], float)
    goals = np.column_stack([a * (ij[:, 0] + 0.5 * ij[:, 1]), a * np.sqrt(3) / 2 * ij[:, 1]])
    still = np.array([[0.03, 0.0]])
    centre = int(np.argmin(np.linalg.norm(goals - still, axis=1)))
    goals = np.delete(goals, centre, axis=0)  # the still robot took the goal nearest to it
    out = _clear_of(goals, still, SPACING)
    assert np.linalg.norm(out - still, axis=1).min() >= SPACING - 1e-9
    assert pdist(out).min() >= SPACING * (1 - 1e-3)  # within 0.1 mm
    # the goals that had room moved little: the far ones not at all
    far = np.linalg.norm(goals - still, axis=1) > 3 * SPACING
    assert np.abs(out[far] - goals[far]).max() < 0.02
