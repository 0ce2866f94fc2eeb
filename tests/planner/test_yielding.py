"""Making way for a blocked robot (planner/yielding.py, docs/control.md "Making way") and goals
kept clear of lost robots (docs/architecture.md section 13): the two causes of the full-loop
campaign's steps that never converged (issue 9: episodes 96, 27 and 158 of the 200).

The closed loop integrates the exact unicycle over each 0.1 s tick and feeds Planner.step poses
with tracker-like noise (2 mm, 2 deg); the scene is campaign episode 96's: a robot 15 cm
outside a thin bar whose goal lies between two robots resting on theirs 0.21 m apart (NH-ORCA
needs 2 x 2 (r + eps_max) = 0.22 m to pass between them)."""

from __future__ import annotations

import numpy as np
import pytest

from planner.goals import Goals
from planner.patterns import disk
from planner.planner import Planner
from planner.yielding import BLOCKED_TICKS, YIELD_SPEED, YIELD_TICKS, MakeWay
from tests.planner.test_at_rest import _drive

# episode 96 at 9 s (its robots 1, 15, 23, 27, 9, 2, 19, 5, 11, 17, m): the first robot's goal,
# then the goals of the robots resting around it; 15 and 23 are 0.21 m apart
SCENE = np.array(
    [
        [0.105, 0.025],
        [-0.006, 0.106],
        [0.192, 0.130],
        [0.185, -0.076],
        [0.012, -0.094],
        [0.338, 0.168],
        [-0.152, 0.059],
        [0.333, -0.029],
        [-0.142, -0.118],
        [0.448, 0.085],
    ]
)
START = (0.08, 0.18)  # the blocked robot, 0.155 m from its goal, outside the gap


class _FixedGoals(Planner):
    """A planner whose goals are ``goals`` (m, 2) m whatever the pattern."""

    def __init__(self, robot, goals: np.ndarray, **kw) -> None:
        super().__init__(robot, **kw)
        self._fixed = np.asarray(goals, np.float64)

    def _goals_for_count(self, count: int, fleet: int) -> Goals:
        m = self._fixed.shape[0]
        return Goals(self._fixed.copy(), np.zeros(m, np.int64), np.zeros((m, 3), np.uint8), 0.11)


def _pass_the_gap(epuck, seed: int, heading: float, *, make_way: bool = True, ticks: int = 400):
    """Episode 96's scene through Planner.step. Returns (time every robot is within 1 cm of
    its goal, s, or None; the smallest centre distance, m; (ticks of robots within 1 cm of
    their goals turning faster than 0.5 rad/s, ticks of robots within 1 cm of their goals))."""
    pose = np.column_stack([SCENE, np.random.default_rng(seed + 7).uniform(-3, 3, len(SCENE))])
    pose[0] = [START[0], START[1], heading]
    planner = _FixedGoals(epuck, SCENE, seed=seed)
    planner.set_patterns([disk((0.0, 0.0), 1.0, (255, 255, 255))])
    if not make_way:
        planner.make_way.blocked_ticks = 10**9  # nobody is ever blocked: the plain hold
    rng = np.random.default_rng(seed)
    n = pose.shape[0]
    closest, arrival, rest, spin = np.inf, None, 0, 0
    for k in range(ticks):
        seen = pose.copy()
        seen[:, :2] += rng.normal(0.0, 0.002, (n, 2))
        seen[:, 2] += rng.normal(0.0, np.radians(2.0), n)
        cmds = planner.step(seen, epuck.control_period * k)
        home = np.linalg.norm(pose[:, :2] - cmds.goal, axis=1) < 0.01
        rest += int(home.sum())
        spin += int(np.count_nonzero(home & (np.abs(cmds.w) > 0.5)))
        _drive(pose, cmds.v, cmds.w, epuck.control_period)
        gap = np.linalg.norm(pose[:, None, :2] - pose[None, :, :2], axis=2)
        closest = min(closest, float(gap[np.triu_indices(n, 1)].min()))
        there = np.linalg.norm(pose[:, :2] - cmds.goal, axis=1) < 0.01
        if arrival is None and there.all():
            arrival = epuck.control_period * (k + 1)
    return arrival, closest, (spin, rest)


def test_a_robot_passes_between_two_resting_at_goals_0_21_m_apart(epuck):
    """Made way for, the blocked robot arrives within 8 s in all 16 runs (8 seeds x 2
    headings: facing away from its goal and towards it), no two robots closer than 2 r, the
    robots at rest turn fast in at most 1 % of their at-goal ticks (0.66 %; 1.01 % with the
    plain hold). With the plain hold the same runs took 6.5-29 s and one never arrived in 40 s
    while a driving robot's slowed turns spent its whole eps_i; with them spending at most
    SMOOTH_TRACKING_ERROR (issue 17) the plain hold's two runs take 8.7 and 15.4 s, still
    longer than every run made way for."""
    times, gaps, spins = [], [], []
    for seed in range(8):
        for heading in (1.4, -1.5):
            t, gap, spin = _pass_the_gap(epuck, seed, heading)
            times.append(np.inf if t is None else t)
            gaps.append(gap)
            spins.append(spin)
    assert max(times) <= 8.0, times
    assert min(gaps) >= 2 * epuck.radius, gaps
    spin = np.sum(spins, axis=0)
    assert spin[0] <= 0.01 * spin[1], spins
    plain = [_pass_the_gap(epuck, seed, 1.4, make_way=False)[0] for seed in (0, 3)]
    assert all(t is None or t > max(times) for t in plain), plain  # what the rule gains


def _way(n_ticks: int, positions, preferred, distance, holding, goal_index=None):
    mw = MakeWay(radius=0.045, eps_max=0.01, vp=0.12, ka=0.1)
    n = len(positions)
    g = np.arange(n) if goal_index is None else np.asarray(goal_index)
    out = None
    for _ in range(n_ticks):
        out = mw.update(
            np.asarray(positions, float),
            np.asarray(preferred, float),
            np.asarray(distance, float),
            g,
            np.asarray(holding, bool),
            np.ones(n, bool),
        )
    return mw, out


def test_blocked_after_the_stall_and_only_robots_in_the_corridor_make_way():
    # robot 0 heads +y towards a goal 0.15 m away and does not move; robot 1 rests 0.1 m to
    # its right 0.08 m ahead (in the corridor), robot 2 rests 0.1 m to its left, 0.4 m ahead
    # (beyond its goal), robot 3 is in the corridor but not at rest (driving away, blocked too)
    pos = [[0.0, 0.0], [0.1, 0.08], [-0.1, 0.4], [-0.05, 0.1]]
    pref = [[0.0, 0.12], [0.0, 0.0], [0.0, 0.0], [-0.05, 0.0]]
    dist = [0.15, 0.002, 0.002, 0.2]
    hold = [False, True, True, False]
    mw, (vel, yielding) = _way(BLOCKED_TICKS, pos, pref, dist, hold)
    assert not mw.blocked.any() and not yielding.any()  # not yet: BLOCKED_TICKS - 1 stalled
    mw, (vel, yielding) = _way(BLOCKED_TICKS + 1, pos, pref, dist, hold)
    assert mw.blocked.tolist() == [True, False, False, True]
    assert yielding.tolist() == [False, True, False, False]
    clearance = 2 * (0.045 + 0.01) + 0.01  # 0.12 m
    assert vel[1] == pytest.approx([0.12 / 0.1 * (clearance - 0.1), 0.0])  # away, to +x
    assert np.all(vel[[0, 2, 3]] == 0.0)
    # a robot that keeps coming closer is never blocked
    mw = MakeWay(radius=0.045, eps_max=0.01, vp=0.12, ka=0.1)
    for k in range(3 * BLOCKED_TICKS):
        d = np.array([0.5 - 0.002 * k, 0.002])  # 2 mm a tick: 2 cm per second
        mw.update(
            np.array(pos[:2]),
            np.array(pref[:2]),
            d,
            np.arange(2),
            np.array([0, 1], bool),
            np.ones(2, bool),
        )
        assert not mw.blocked.any()


def test_making_way_is_capped_and_ends():
    # robot 1 right on robot 0's axis: pushed at most YIELD_SPEED; robot 0 asks for at most
    # YIELD_TICKS ticks, and after that must stall again to ask again
    pos = [[0.0, 0.0], [0.0, 0.1]]
    pref = [[0.0, 0.12], [0.0, 0.0]]
    dist, hold = [0.15, 0.002], [False, True]
    mw, (vel, yielding) = _way(BLOCKED_TICKS + 1, pos, pref, dist, hold)
    assert yielding[1] and np.hypot(*vel[1]) == pytest.approx(YIELD_SPEED)
    asked = [bool(yielding[1])]
    for _ in range(YIELD_TICKS + 2 * BLOCKED_TICKS):
        _, yielding = mw.update(
            np.array(pos, float),
            np.array(pref, float),
            np.array(dist),
            np.arange(2),
            np.array(hold),
            np.ones(2, bool),
        )
        asked.append(bool(yielding[1]))
    end = asked.index(False)
    assert end == YIELD_TICKS
    assert asked.index(True, end) - end == BLOCKED_TICKS - 1  # stalled again, asks again
    # arriving (within SETTLE_DISTANCE) releases it at once
    mw, (vel, yielding) = _way(BLOCKED_TICKS + 1, pos, pref, dist, hold)
    _, yielding = mw.update(
        np.array(pos, float),
        np.array(pref, float),
        np.array([0.01, 0.002]),
        np.arange(2),
        np.array(hold),
        np.ones(2, bool),
    )
    assert not yielding.any() and not mw.blocked.any()


# ----------------------------------------------------------------------------- lost robots


def test_goals_clear_of_a_lost_robots_coast_path_and_of_its_moving_pose(epuck):
    """Campaign episodes 27 and 158: a lost robot stands somewhere on its coast path; a goal
    cleared of its coasted pose only lay 75 mm from the path and could not be reached, and the
    coasted pose moved on after the goals were made (a goal 95 mm from it)."""
    spacing = epuck.min_goal_spacing
    goals = np.array([[0.0, 0.0], [0.2, 0.0], [0.4, 0.0], [0.0, 0.3]])
    planner = _FixedGoals(epuck, goals, seed=0)
    planner.set_patterns([disk((0.0, 0.5), 0.05, (255, 255, 255))])
    poses = np.array(
        [[0.0, 0.5, 0.0], [0.2, 0.5, 0.0], [0.4, 0.5, 0.0], [-0.5, -0.5, 0.0], [0.3, 0.06, 0.0]]
    )
    active = np.array([True, True, True, True, False])
    path = np.array([[0.25, 0.02], [0.2, 0.01]])  # where it was last seen, towards the goals
    planner.step(poses, 0.0, active=active, keep_clear=path)
    g = planner.goals.positions
    near = np.vstack([poses[4, :2], path])
    d = np.linalg.norm(g[:, None, :] - near[None, :, :], axis=2)
    assert d.min() >= spacing - 1e-9
    # without the path only the pose is cleared: a goal stays inside the path's clearance
    plain = _FixedGoals(epuck, goals, seed=0)
    plain.set_patterns([disk((0.0, 0.5), 0.05, (255, 255, 255))])
    plain.step(poses, 0.0, active=active)
    assert np.linalg.norm(plain.goals.positions[:, None] - path[None], axis=2).min() < 0.1
    # the lost robot's coasted pose moves on, the active set unchanged: pushed clear again
    poses[4, :2] = [0.15, 0.02]
    planner.step(poses, 0.1, active=active, keep_clear=path)
    g = planner.goals.positions
    assert np.linalg.norm(g - poses[4, :2], axis=1).min() >= spacing - 1e-9


def test_robots_never_seen_take_no_goal_at_the_origin(epuck):
    """A robot with no pose yet (NaN) is not a robot standing at (0, 0) inside the pattern:
    it neither keeps a goal there nor pushes goals away from the origin."""
    n = 6
    goals = np.array([[0.0, 0.0], [0.12, 0.0], [-0.12, 0.0], [0.0, 0.12], [0.0, -0.12]])
    planner = _FixedGoals(epuck, goals, seed=0)
    planner.set_patterns([disk((0.0, 0.0), 1.0, (255, 255, 255))])
    poses = np.column_stack([np.linspace(-0.5, 0.5, n), np.full(n, 0.6), np.zeros(n)])
    poses[5] = np.nan
    planner.step(poses, 0.0, active=np.arange(n) < 5)
    assert planner.goals.positions.shape == (5, 2)
    assert np.linalg.norm(planner.goals.positions, axis=1).min() == pytest.approx(0.0)
