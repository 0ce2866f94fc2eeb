"""Moving obstacles (discs with a known velocity that do not react: a person, a cart, a robot
nobody controls) in ORCA and NH-ORCA: every robot takes the whole avoidance against them."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from planner.control import preferred_velocity
from planner.nhorca import nh_orca
from planner.obstacles import MovingObstacles, as_moving
from planner.orca import orca_velocities
from tests.planner import rvo_reference as ref
from tests.planner.test_nhorca import unicycle

TAU, DT, ND, MN, VMAX, R = 2.0, 0.1, 0.7, 10, 0.13, 0.045
KW = dict(max_speed=VMAX, tau=TAU, dt=DT, neighbor_dist=ND, max_neighbors=MN)


def test_validation():
    m = MovingObstacles([[0.0, 0.0]], [[0.1, 0.0]], [0.2])
    assert len(m) == 1 and m.positions.dtype == np.float64
    with pytest.raises(dataclasses.FrozenInstanceError):
        m.radii = np.ones(1)  # type: ignore[misc]
    with pytest.raises(ValueError):
        m.positions[0, 0] = 1.0  # read-only
    with pytest.raises(ValueError, match="velocities"):
        MovingObstacles(np.zeros((2, 2)), np.zeros((1, 2)), np.ones(2))
    with pytest.raises(ValueError, match="radii"):
        MovingObstacles(np.zeros((2, 2)), np.zeros((2, 2)), np.ones(3))
    with pytest.raises(ValueError, match="> 0"):
        MovingObstacles(np.zeros((1, 2)), np.zeros((1, 2)), np.zeros(1))
    with pytest.raises(ValueError, match="finite"):
        MovingObstacles(np.full((1, 2), np.nan), np.zeros((1, 2)), np.ones(1))
    assert len(as_moving(None)) == 0
    assert len(as_moving((np.zeros((3, 2)), np.zeros((3, 2)), np.ones(3)))) == 3


def test_still_disc_is_a_static_robot_and_velocity_counts():
    """A moving obstacle at rest is avoided exactly like a failed (static) robot there: the
    whole avoidance u. Moving away at the robot's speed it needs no avoidance; coming
    head-on the robot gives way more than against the same disc at rest."""
    pos = np.array([[0.0, 0.0], [0.25, 0.01]])
    vel = np.array([[0.12, 0.0], [0.0, 0.0]])
    pref = np.array([[0.12, 0.0], [0.0, 0.0]])
    static = orca_velocities(pos, vel, pref, np.full(2, R), static=np.array([False, True]), **KW)
    disc = (pos[1:], np.zeros((1, 2)), np.array([R]))
    alone = orca_velocities(pos[:1], vel[:1], pref[:1], np.full(1, R), moving=disc, **KW)
    np.testing.assert_allclose(alone[0], static[0], atol=1e-15)
    assert np.linalg.norm(alone[0] - pref[0]) > 0.02  # it really had to avoid
    away = orca_velocities(
        pos[:1], vel[:1], pref[:1], np.full(1, R), **KW, moving=(pos[1:], [[0.12, 0.0]], [R])
    )
    np.testing.assert_allclose(away[0], pref[0], atol=1e-15)
    toward = orca_velocities(
        pos[:1], vel[:1], pref[:1], np.full(1, R), **KW, moving=(pos[1:], [[-0.1, 0.0]], [R])
    )
    assert abs(toward[0, 1]) > abs(alone[0, 1])
    # beyond neighbor_dist it is ignored
    far = orca_velocities(
        pos[:1], vel[:1], pref[:1], np.full(1, R), **KW, moving=([[0.8, 0.0]], [[-0.1, 0.0]], [R])
    )
    np.testing.assert_allclose(far[0], pref[0], atol=1e-15)


def test_equals_reference_with_robots():
    rng = np.random.default_rng(41)
    n = 120
    pos = rng.uniform(-0.6, 0.6, (n, 2))
    vel = rng.normal(0.0, 0.06, (n, 2))
    pref = rng.normal(0.0, 0.1, (n, 2))
    radii = rng.uniform(0.03, 0.05, n)
    moving = (
        rng.uniform(-0.6, 0.6, (5, 2)),
        rng.normal(0, 0.1, (5, 2)),
        rng.uniform(0.05, 0.15, 5),
    )
    got = orca_velocities(pos, vel, pref, radii, moving=moving, **KW)
    from planner.obstacles import ObstacleSet

    expect = ref.orca_step_obstacles(
        pos, vel, pref, radii, VMAX, TAU, DT, ND, MN, ObstacleSet.empty(), 2.0, moving
    )
    np.testing.assert_allclose(got, np.array(expect), atol=1e-12, rtol=0)


def crossing(robot, *, disc_start, disc_vel, disc_radius, start, goal, seconds=40.0, substeps=10):
    """One robot driven by NH-ORCA at a goal across the path of a disc moving at constant
    velocity; exact kinematics in sub-steps. Returns (smallest centre distance robot-disc,
    final pose)."""
    poses = np.array([start], dtype=float)
    goals = np.array([goal], dtype=float)
    disc = np.array(disc_start, dtype=float)
    dv = np.array(disc_vel, dtype=float)
    vel = np.zeros((1, 2))
    closest = np.inf
    for _ in range(int(round(seconds / DT))):
        pref = preferred_velocity(
            poses[:, :2], goals, vp=robot.preferred_speed, ka=robot.slowdown_distance
        )
        res = nh_orca(
            poses,
            vel,
            pref,
            robot,
            dt=DT,
            moving=MovingObstacles(disc[None], dv[None], [disc_radius]),
        )
        vel = res.holonomic
        for _ in range(substeps):
            poses = unicycle(poses, res.v, res.w, DT / substeps)
            disc = disc + dv * (DT / substeps)
            closest = min(closest, float(np.linalg.norm(poses[0, :2] - disc)))
    return closest, poses[0]


@pytest.mark.parametrize(
    ("disc_start", "disc_vel", "radius"),
    [
        ((0.0, -0.42), (0.0, 0.1), 0.1),  # arrives where the robot crosses, when it crosses
        ((0.0, -0.35), (0.0, 0.1), 0.15),  # a person
        ((0.0, -0.5), (0.0, 0.1), 0.1),  # a little later
        ((0.3, -0.3), (-0.0707, 0.0707), 0.1),  # diagonally
        ((0.0, 0.42), (0.0, -0.1), 0.1),  # from the other side
        ((0.6, 0.0), (-0.1, 0.0), 0.1),  # head-on
    ],
)
def test_robot_crossing_a_moving_disc_never_touches_it(epuck, disc_start, disc_vel, radius):
    """A disc at 0.1 m/s crosses the robot's path where and when the robot would be there: the
    robot gives way (alone: the disc does not) and never touches it, then reaches its goal."""
    closest, final = crossing(
        epuck, disc_start=disc_start, disc_vel=disc_vel, disc_radius=radius,
        start=(-0.5, 0.0, 0.0), goal=(0.5, 0.0),
    )  # fmt: skip
    assert closest >= epuck.radius + radius
    assert np.linalg.norm(final[:2] - [0.5, 0.0]) < 0.01


def test_nh_eps_bounded_by_moving_gap(epuck):
    poses = np.array([[0.0, 0.0, 0.0]])
    moving = ([[0.2, 0.0]], [[-0.1, 0.0]], [0.15])
    res = nh_orca(poses, np.zeros((1, 2)), np.array([[0.1, 0.0]]), epuck, dt=DT, moving=moving)
    assert res.eps[0] == pytest.approx(0.5 * (0.2 - epuck.radius - 0.15))
    assert res.holonomic[0, 0] < 0.0  # backs off: the disc comes at it
