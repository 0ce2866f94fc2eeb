"""ORCA's livelock in exactly symmetric situations, and the seeded perturbation of v_pref that
breaks it (planner.control.perturb_preferred, as RVO2's examples do): closed loops of eq. 5,
NH-ORCA and exact unicycle kinematics in 10 sub-steps per tick."""

from __future__ import annotations

import numpy as np
import pytest

from planner.control import perturb_preferred, preferred_velocity
from planner.nhorca import nh_orca
from tests.planner.test_nhorca import unicycle

DT = 0.1


def symmetric(name):
    """(poses (n, 3), goals (n, 2)): exactly symmetric starts, every robot facing its goal."""
    if name == "head_on_pair":
        return np.array([[-0.4, 0.0, 0.0], [0.4, 0.0, np.pi]]), np.array([[0.4, 0.0], [-0.4, 0.0]])
    n = {"cross4": 4, "ring6": 6}[name]
    a = np.arange(n) * (2.0 * np.pi / n)
    start = (0.4 if n == 4 else 0.5) * np.column_stack([np.cos(a), np.sin(a)])
    return np.column_stack([start, a + np.pi]), -start


def closed_loop(robot, poses, goals, rng, *, seconds, substeps=10):
    """Returns (done_at s or None, smallest centre distance, poses after every tick)."""
    n = poses.shape[0]
    vel = np.zeros((n, 2))
    min_dist = np.inf
    trajectory = []
    for tick in range(int(round(seconds / DT))):
        pref = preferred_velocity(
            poses[:, :2], goals, vp=robot.preferred_speed, ka=robot.slowdown_distance
        )
        if rng is not None:
            pref = perturb_preferred(pref, rng, vp=robot.preferred_speed)
        res = nh_orca(poses, vel, pref, robot, dt=DT)
        vel = res.holonomic
        for _ in range(substeps):
            poses = unicycle(poses, res.v, res.w, DT / substeps)
            d = np.linalg.norm(poses[:, None, :2] - poses[None, :, :2], axis=2) + 9 * np.eye(n)
            min_dist = min(min_dist, d.min())
        trajectory.append(poses)
        if np.all(np.linalg.norm(poses[:, :2] - goals, axis=1) < 0.01):
            return (tick + 1) * DT, min_dist, np.array(trajectory)
    return None, min_dist, np.array(trajectory)


@pytest.mark.parametrize("name", ["head_on_pair", "cross4", "ring6"])
@pytest.mark.parametrize("seed", [0, 1])
def test_exact_symmetric_swap_completes(epuck, name, seed):
    poses, goals = symmetric(name)
    done, min_dist, _ = closed_loop(epuck, poses, goals, np.random.default_rng(seed), seconds=60.0)
    assert done is not None  # every robot within 0.01 m of its goal
    assert min_dist >= epuck.diameter  # zero contacts


@pytest.mark.parametrize("name", ["cross4", "ring6"])
def test_without_the_perturbation_they_livelock(epuck, name):
    """The scenarios are real livelocks: unperturbed, the symmetry holds and nobody arrives."""
    poses, goals = symmetric(name)
    done, min_dist, traj = closed_loop(epuck, poses, goals, None, seconds=40.0)
    assert done is None and min_dist >= epuck.diameter
    dist = np.linalg.norm(traj[-1, :, :2] - goals, axis=1)
    assert dist.min() > 0.3 and np.ptp(dist) < 1e-6  # all stuck, all alike


def test_same_seed_same_trajectory(epuck):
    poses, goals = symmetric("cross4")
    a = closed_loop(epuck, poses, goals, np.random.default_rng(7), seconds=8.0)[2]
    b = closed_loop(epuck, poses, goals, np.random.default_rng(7), seconds=8.0)[2]
    c = closed_loop(epuck, poses, goals, np.random.default_rng(8), seconds=8.0)[2]
    np.testing.assert_array_equal(a, b)
    assert np.abs(a - c).max() > 1e-3
