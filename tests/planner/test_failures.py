"""The failure rule of docs/architecture.md section 13: commanded |v| >= 0.02 m/s for 1 s, moved
< 0.01 m: failed (no goal, goals for the others, avoided as static); re-admitted when it turns
under the probe's command. The loss rule: a robot not detected for more than 1 s loses its goal
until it is detected again."""

from __future__ import annotations

import numpy as np
import pytest

from planner.failures import (
    LOST_GOAL_AFTER,
    SEARCH_FOR,
    FailureDetector,
    FailureRule,
    LostRobots,
)
from planner.patterns import rectangle
from planner.planner import Planner


def test_commanded_but_still_is_failed_after_one_second():
    det = FailureDetector()
    poses = np.zeros((3, 3))
    poses[:, 0] = [0.0, 0.5, -0.5]
    tracked = np.ones(3, bool)
    v = np.array([0.05, 0.05, 0.01])  # robot 2: commanded too slowly to count
    declared = None
    for k in range(20):
        t = 0.1 * k
        poses[0, 0] = 0.0  # robot 0 never moves
        poses[1, 0] = 0.5 + 0.05 * t  # robot 1 moves at 5 cm/s
        poses[2, 0] = -0.5
        failed = det.update(t, poses, tracked, v)
        if failed[0] and declared is None:
            declared = t
        assert not failed[1] and not failed[2]
    assert declared is not None and abs(declared - 1.0) < 1e-9
    assert det.detected == [(declared, 0)]


def test_commanded_to_turn_but_not_turning_is_failed_after_one_second():
    # campaign default seed 0 episode 32: a stalled robot facing away from its goal is
    # commanded to turn on the spot (v ~ 0, w -4.9 rad/s) and was never declared failed
    det = FailureDetector()
    n = 5
    poses = np.zeros((n, 3))
    poses[:, 0] = np.arange(n) * 0.2
    tracked = np.array([True, True, True, True, False])
    v = np.array([0.0, 0.0, 0.005, 0.0, 0.0])
    w = np.array([-4.9, 2.0, 2.0 * np.pi, 0.5, -4.9])  # 3: too slow to count; 4: not tracked
    declared = None
    for k in range(30):
        t = 0.1 * k
        poses[1, 2] = 2.0 * t  # turns as commanded
        poses[2, 2] = np.mod(2.0 * np.pi * t + np.pi, 2.0 * np.pi) - np.pi  # a full turn a second
        failed = det.update(t, poses, tracked, v, w)  # robots 0, 3 and 4 never turn
        if failed[0] and declared is None:
            declared = t
        assert not failed[1:].any(), (k, failed)
    assert declared is not None and abs(declared - 1.0) < 1e-9
    assert det.detected == [(declared, 0)]
    # a probe's turn re-admits it as before (then the planner commands it nothing here)
    w[0] = 0.0
    for k in range(30, 80):
        t = 0.1 * k
        poses[0, 2] = 0.0 if det.probe(t)[0] == 0.0 else poses[0, 2] + 0.1
        det.update(t, poses, tracked, v, w)
    assert not det.failed[0] and [r for _, r in det.readmitted] == [0]


def test_a_robot_commanded_to_creep_but_still_is_failed_by_where_it_should_be():
    """Campaign default seed 0 episode 231: robot 11 failed 11 mm from its goal, was commanded
    eq. 5's 13 mm/s (below min_speed) and stood 22 s undeclared, its step stuck. Robots 0-4
    are commanded 13 mm/s along their heading 0 under 2 mm of pose noise: 0 stands (failed
    once 5 cm are due: 50 / 13 = 3.8 s), 1 moves as commanded, 2 moves at a quarter of it,
    3 is told forwards and backwards in turn (the settling law's dither, nothing due), 4 is
    told 3 mm/s (below creep_speed)."""
    rng = np.random.default_rng(0)
    det = FailureDetector()
    n = 5
    v = np.array([0.013, 0.013, 0.013, 0.013, 0.003])
    start = np.column_stack([np.zeros(n), np.arange(n) * 0.2, np.zeros(n)])
    declared = None
    for k in range(100):
        t = 0.1 * k
        truth = start.copy()
        truth[1, 0] = 0.013 * t
        truth[2, 0] = 0.25 * 0.013 * t
        cmd = v.copy()
        cmd[3] = 0.013 if (k // 5) % 2 == 0 else -0.013
        poses = truth + np.column_stack([rng.normal(0.0, 0.002, (n, 2)), np.zeros(n)])
        failed = det.update(t, poses, np.ones(n, bool), cmd)
        if failed[0] and declared is None:
            declared = t
        assert not failed[1:].any(), (k, failed)
    assert declared is not None and 3.8 <= declared <= 4.5, declared
    assert det.detected == [(declared, 0)]
    # a gap in the ticks (a stalled pipeline) is no evidence: the stretch starts again
    det = FailureDetector()
    poses = np.zeros((1, 3))
    for t in (0.0, 0.1, 0.2, 0.3, 1.0, 1.1, 1.2, 1.3, 2.0, 2.1, 2.2, 2.3, 3.0):
        assert not det.update(t, poses, np.ones(1, bool), np.array([0.019]))[0], t


def test_slow_but_moving_and_untracked_robots_are_not_failed():
    det = FailureDetector()
    poses = np.zeros((2, 3))
    for k in range(40):
        t = 0.1 * k
        poses[0, 0] = 0.011 * t  # 1.1 cm/s: moves 1.1 cm per second of commands
        failed = det.update(t, poses, np.array([True, False]), np.array([0.03, 0.05]))
        assert not failed.any(), k


def test_failed_robot_is_readmitted_when_it_turns_under_the_probe():
    det = FailureDetector()
    poses = np.zeros((1, 3))
    t = 0.0
    while not det.update(t, poses, np.ones(1, bool), np.array([0.05]))[0]:
        t += 0.1
    failed_at = t
    # dead: the probe turns it, nothing happens, it stays failed
    for _ in range(60):
        t += 0.1
        assert det.update(t, poses, np.ones(1, bool), np.zeros(1))[0]
    assert det.probe(t).shape == (1,)
    # it works again: whenever the probe commands a turn, it turns
    back = None
    for _ in range(100):
        w = det.probe(t)[0]
        t += 0.1
        poses[0, 2] += w * 0.1
        if not det.update(t, poses, np.ones(1, bool), np.zeros(1))[0]:
            back = t
            break
    assert back is not None and back - failed_at < 1.0 + 4.0 + 6.0 + 1e-9
    assert det.readmitted == [(back, 0)]


def test_planner_frees_a_dead_robots_goal_and_avoids_it(epuck):
    planner = Planner(epuck, seed=0, failures=FailureDetector(), v_pref_perturbation=0.0)
    planner.set_patterns([rectangle([0.4, 0.0], [0.3, 0.5], (255, 0, 0))])
    poses = np.array([[-0.4, -0.2, 0.0], [-0.4, 0.0, 0.0], [-0.4, 0.2, 0.0]])
    dt = epuck.control_period
    freed = None
    for k in range(40):
        t = k * dt
        cmds = planner.step(poses, t)
        # robots 0 and 2 drive as commanded (a unicycle step); robot 1 is dead
        for i in (0, 2):
            th = poses[i, 2] + cmds.w[i] * dt
            poses[i, 0] += cmds.v[i] * dt * np.cos(th)
            poses[i, 1] += cmds.v[i] * dt * np.sin(th)
            poses[i, 2] = th
        if cmds.goal_index[1] < 0 and freed is None:
            freed = t
    assert freed is not None and freed <= 1.2 + 1e-9, freed
    assert planner.failures.detected[0][1] == 1
    assert cmds.v[1] == 0.0 and cmds.goal_index[1] == -1
    # the others still have goals: the two regenerated for them
    assert (cmds.goal_index[[0, 2]] >= 0).all() and planner.goals.positions.shape[0] == 2


def test_planner_without_the_rule_keeps_commanding(epuck):
    planner = Planner(epuck, seed=0, v_pref_perturbation=0.0)
    planner.set_patterns([rectangle([0.4, 0.0], [0.3, 0.5], (255, 0, 0))])
    poses = np.array([[-0.4, 0.0, 0.0]])
    for k in range(30):
        cmds = planner.step(poses, 0.1 * k)
    assert cmds.goal_index[0] >= 0 and cmds.v[0] > 0.02


def test_a_robot_not_detected_for_more_than_one_second_loses_its_goal():
    """The loss rule: robot 0 is detected every tick, robot 1 until 0.5 s (then coasting rows,
    which renew nothing, then nothing), robot 2 never; robot 1 comes back at 3.0 s."""
    lost = LostRobots(3)
    assert lost.lost_goal_after == LOST_GOAL_AFTER == 1.0
    kept = []
    for k in range(40):
        t = round(0.1 * k, 10)
        lost.detected(np.array([0]), t)
        if t <= 0.5:
            lost.detected(np.array([1]), t)
        elif t <= 1.0:  # the tracker's coast: age = t - 0.5, the same last detection
            lost.detected(np.array([1]), t - (t - 0.5))
        elif t >= 3.0:
            lost.detected(np.array([1]), t)
        active = lost.active(t)
        assert active[0] and not active[2]
        kept.append(bool(active[1]))
        if t == 1.5:  # exactly 1 s after the last detection: not "more than" 1 s
            assert lost.lost_for(t)[1] == 1.0 and active[1]
    t = np.round(0.1 * np.arange(40), 10)
    np.testing.assert_array_equal(kept, (t <= 1.5) | (t >= 3.0))
    assert lost.dropped == [(1.6, 1)] and lost.rejoined == [(3.0, 1)]
    assert np.isinf(lost.lost_for(3.9)[2])
    # a late message (an older stamp) or a NaN age does not move a detection back
    lost.detected(np.array([0, 1]), np.array([2.0, np.nan]))
    np.testing.assert_allclose(lost.last_detected[:2], [3.9, 3.9])
    with pytest.raises(ValueError, match="lost_goal_after"):
        LostRobots(3, -0.1)


def test_a_lost_robot_is_searched_for_by_turning_on_the_spot():
    """LostRobots.search: robot 1 last detected at 0.5 s loses its goal after 1.5 s and turns
    at probe_rate from 2.5 s (1 s rest) for probe_time of every probe_every; robot 0 (detected)
    never turns; robot 2 (never detected) turns on the stamp's own cycle."""
    rule = FailureRule()
    lost = LostRobots(3)
    lost.detected(np.array([0, 1]), np.array([0.0, 0.5]))
    turns = {}
    for k in range(80):
        t = round(0.1 * k, 10)
        lost.detected(np.array([0]), t)
        turns[t] = lost.search(t, rule)
    assert all(w[0] == 0.0 for w in turns.values())
    on = np.array([t for t, w in turns.items() if w[1] != 0.0])
    assert {w[1] for w in turns.values()} == {0.0, rule.probe_rate}
    # 1.0 s lost before the drop, 1.0 s of rest: the first turn at 2.5 s, then every 4 s
    first = 2.5 + 0.1 * np.arange(10)  # probe_time 1 s: 10 ticks
    np.testing.assert_allclose(on, np.round(np.r_[first, first + 4.0], 10))
    assert sum(w[2] != 0.0 for w in turns.values()) == 20  # 1 s in each 4 s of 8 s


def test_a_lost_robot_is_awaited_for_search_for_seconds_after_its_goal_is_dropped():
    """LostRobots.awaited: robot 1 last detected at 0.5 s is dropped after 1.5 s and awaited
    until 0.5 + 1 + SEARCH_FOR; robot 0 (detected) and robot 2 (never detected) never are."""
    lost = LostRobots(3)
    lost.detected(np.array([0, 1]), np.array([0.0, 0.5]))
    lost.active(0.5)  # both had a goal
    awaited = {}
    for k in range(250):
        t = round(0.1 * k, 10)
        lost.detected(np.array([0]), t)
        lost.active(t)
        awaited[t] = lost.awaited(t)
    assert not any(a[0] or a[2] for a in awaited.values())
    on = [t for t, a in awaited.items() if a[1]]
    assert on[0] == pytest.approx(1.6) and on[-1] == pytest.approx(0.5 + 1.0 + SEARCH_FOR)
    assert len(on) == round(SEARCH_FOR / 0.1)


def test_the_planner_turns_lost_robots_on_the_spot_only_while_a_step_runs(epuck):
    planner = Planner(epuck, seed=0, v_pref_perturbation=0.0)
    poses = np.array([[-0.4, -0.2, 0.0], [-0.4, 0.2, 0.0]])
    search = np.array([0.0, 1.0])
    active = np.array([True, False])
    idle = planner.step(poses, 0.0, active=active, search=search)
    assert idle.w[1] == 0.0 and idle.v[1] == 0.0  # no step loaded: nobody moves
    planner.set_patterns([rectangle([0.4, 0.0], [0.3, 0.5], (255, 0, 0))])
    cmds = planner.step(poses, 0.1, active=active, search=search)
    assert cmds.w[1] == 1.0 and cmds.v[1] == 0.0 and cmds.goal_index[1] == -1
    # a search turn is never given to a robot the planner controls
    both = planner.step(poses, 0.2, active=np.array([True, True]), search=np.array([1.0, 1.0]))
    assert both.goal_index[1] >= 0 and both.v[1] > 0.0  # it drives to its goal
    planner.stop()
    stopped = planner.step(poses, 0.3, active=active, search=search)
    assert stopped.w[1] == 0.0


def _drive_past_standing(standing_xy, start_pose, goal_xy, *, ticks=250, arena=True, pattern=None):
    """One controlled robot, the standing ones inactive, ideal loop (exact unicycle): the
    closest its disc came to a standing one (m) and its last distance to the goal (m)."""
    from planner.patterns import disk
    from swarmstage.bench.avoidance import unicycle
    from swarmstage.config import load_robot_type

    robot = load_robot_type("epuck")
    planner = Planner(robot, seed=0, arena_half=(0.75, 0.75) if arena else None)
    planner.set_patterns([pattern or disk(tuple(goal_xy), 0.06, (255, 0, 0))])
    poses = np.vstack([np.asarray(start_pose, float), np.column_stack([standing_xy, [0, 0]])])
    active = np.zeros(len(poses), bool)
    active[0] = True
    closest = np.inf
    for tick in range(ticks):
        cmds = planner.step(poses, 0.1 * tick, active=active)
        poses = unicycle(poses, cmds.v, cmds.w, robot.control_period)
        gap = np.hypot(*(poses[1:, :2] - poses[0, :2]).T) - robot.diameter
        closest = min(closest, float(gap.min()))
    return closest, float(np.hypot(*(poses[0, :2] - planner.goal_positions[0])))


def test_a_robot_between_two_standing_robots_goes_round_them():
    # Campaign default seed 0 episode 11: a robot stood 27 s between two failed robots 0.21 m
    # apart (the gap NH-ORCA closes: 2 (r + eps_max) = 0.22 m), its goal 0.2 m beyond. Its
    # v_pref straight through the gap left only velocities that back out: v = 0, a local
    # minimum. The paths go round the standing robots now.
    standing = np.array([[0.084, -0.25], [0.218, -0.087]])
    start = (0.178, -0.193, 1.532)
    goal = (-0.03, -0.175)
    closest, left = _drive_past_standing(standing, start, goal)
    assert closest > 0.0  # never touched
    assert left < 0.01  # arrived (CONVERGED_DISTANCE)
    # the same scene without paths (no arena given: eq. 5's straight line) stays stuck
    closest, left = _drive_past_standing(standing, start, goal, arena=False)
    assert closest > 0.0 and left > 0.15


def test_standing_robot_paths_close_the_gaps_nh_orca_closes_and_no_more():
    from planner.pathing import Paths, standing_robot_obstacles

    r, eps = 0.045, 0.01  # e-puck: NH-ORCA keeps centres 2 (r + eps) = 0.11 m apart
    # closed up to 0.22 m + the 5 mm slack (a gap of 1 mm to spare is no way through)
    for gap, closed in ((0.21, True), (0.224, True), (0.23, False), (0.25, False)):
        standing = np.array([[0.0, 0.0], [gap, 0.0]])
        obstacles = standing_robot_obstacles(standing, radius=r, eps_max=eps)
        if not closed:  # two lone convex discs: NH-ORCA slides round them, no paths needed
            assert obstacles == []
            continue
        paths = Paths.build(obstacles, clearance=r + eps, arena_half=(0.75, 0.75))
        assert not paths.visible(np.array([[gap / 2, -0.3]]), np.array([[gap / 2, 0.3]]))[0]
        # a goal min_goal_spacing (0.11 m) from a standing robot, away from the gap, is free:
        # robots are led to it, not to an exit point short of it
        assert not paths.inside(np.array([[-0.11, 0.0], [0.0, 0.11], [0.0, -0.11]])).any()
        assert paths.inside(np.array([[-0.104, 0.0]]))[0]  # 3-6 mm optimistic, no more
    # a standing robot beside a wall 0.15 m away closes that gap too (3 (r + eps) = 0.165 m)
    wall = [np.array([[0.15, -0.5], [0.15, 0.5]])]
    obstacles = standing_robot_obstacles(
        np.array([[0.0, 0.0]]), radius=r, eps_max=eps, obstacles=wall
    )
    assert [o.shape for o in obstacles] == [(8, 2), (2, 2)]
    paths = Paths.build(wall + obstacles, clearance=r + eps, arena_half=(0.75, 0.75))
    assert not paths.visible(np.array([[0.075, -0.3]]), np.array([[0.075, 0.3]]))[0]
