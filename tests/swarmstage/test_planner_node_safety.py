"""The planner node's safety rules on a real (loopback) zenoh session (docs/architecture.md
section 13): obstacle disks from the tracker are avoided, an old obstacles message is dropped, a
robot on a stale or unverified pose is stopped on the next tick and moves again once its track
is confirmed, a robot lost for more than 1 s loses its goal and rejoins when detected again."""

from __future__ import annotations

import numpy as np
import pytest

from planner import patterns as P
from planner.failures import LOST_GOAL_AFTER, SEARCH_REST
from planner.show import Show, Step
from swarmstage.bus import keys, loopback_endpoint, open_session
from swarmstage.config import load_bus
from swarmstage.messages import ObstaclesMsg, PosesMsg
from swarmstage.node import Node
from swarmstage.nodes.planner_node import PlannerNode

IDS = np.arange(1, 5)
START = np.array([[-0.6, 0.0, 0.0], [0.5, 0.5, np.pi], [0.5, -0.5, 0.0], [-0.5, 0.5, 0.0]])


def _show():
    d = P.disk((0.3, 0.0), 0.15, (255, 0, 0))
    return Show("unit", 4, (Step("a", 1.0, (d,)),))


def _poses(poses, stamp, *, age=None, locked=None, frame=1):
    n = len(IDS)
    return PosesMsg(
        frame,
        stamp,
        IDS,
        poses,
        np.zeros(n) if age is None else np.asarray(age, float),
        np.ones(n, bool),
        np.ones(n, bool) if locked is None else np.asarray(locked, bool),
    )


def _disk(xy, stamp, radius=0.045):
    xy = np.asarray(xy, float).reshape(-1, 2)
    k = xy.shape[0]
    return ObstaclesMsg(stamp, np.arange(k), xy, np.zeros((k, 2)), np.full(k, radius))


@pytest.fixture
def node():
    with open_session(load_bus(), "listen", loopback_endpoint()) as session:
        n = Node("planner", session, keys("unit"))
        yield n
        n.close()


def _drive(p, poses, ticks, *, obstacle=None, dt=0.1):
    """Closed loop on unicycle kinematics; returns the (ticks, n, 3) poses."""
    out = []
    poses = poses.copy()
    for k in range(ticks):
        t = 0.1 + k * dt
        if obstacle is not None:
            p.on_obstacles(_disk(obstacle, t))
        p.on_poses(_poses(poses, t, frame=k + 1))
        cmds = p.step(k, t)
        poses[:, 0] += cmds.v * np.cos(poses[:, 2]) * dt
        poses[:, 1] += cmds.v * np.sin(poses[:, 2]) * dt
        poses[:, 2] += cmds.w * dt
        out.append(poses.copy())
    return np.array(out)


def test_an_anonymous_disk_on_the_way_is_avoided(node, epuck):
    free = PlannerNode(node, epuck, IDS, show=_show(), lockstep=False, seed=1)
    path = _drive(free, START, 40)
    # without the disk robot 1 drives through where the disk will be (it would hit it)
    spot = np.array([-0.3, 0.0])
    assert np.linalg.norm(path[:, 0, :2] - spot, axis=1).min() < epuck.radius
    node2 = Node("planner2", node.session, keys("unit2"))
    try:
        p = PlannerNode(node2, epuck, IDS, show=_show(), lockstep=False, seed=1)
        # 6 s: the smooth turns of docs/control.md detour at the turn rate that spends eps_i
        path = _drive(p, START, 60, obstacle=spot)
    finally:
        node2.close()
    gap = np.linalg.norm(path[:, 0, :2] - spot, axis=1).min()
    assert gap >= 2 * epuck.radius - 1e-3, gap  # never touched the disk
    assert p.obstacle_ticks == 60 and p.obstacles_dropped == 0
    # and robot 1 went on past it towards its goal
    assert path[-1, 0, 0] > -0.2


def test_an_external_message_older_than_half_a_second_is_dropped_the_trackers_kept(node, epuck):
    """An intruder moves: its message ages out after 0.5 s. A robot without an ID is
    commanded nothing and stays where it was seen: the tracker's disk is kept, however old."""
    p = PlannerNode(node, epuck, IDS, show=_show(), lockstep=False)
    p.on_external(_disk([0.2, 0.3], 1.0))
    p.on_poses(_poses(START, 1.0))
    fresh = p.fresh(1.0)
    assert p.moving_obstacles(1.4, fresh) is not None
    assert p.moving_obstacles(1.6, fresh) is None and p.obstacles_dropped == 1
    p.on_obstacles(_disk([-0.3, 0.0], 1.0))
    positions, _, _ = p.moving_obstacles(30.0, fresh)
    np.testing.assert_allclose(positions, [[-0.3, 0.0]])
    # a disk on a robot detected in that frame is that robot itself: left out
    p.on_obstacles(_disk([START[1, :2] + 0.01, [-0.3, 0.0]], 1.1))
    positions, _, radii = p.moving_obstacles(2.0, p.fresh(1.1))
    np.testing.assert_allclose(positions, [[-0.3, 0.0]])
    assert radii.tolist() == [0.045]


def test_a_stale_robot_stops_on_the_next_tick_and_resumes_when_confirmed(node, epuck):
    p = PlannerNode(node, epuck, IDS, show=_show(), lockstep=False)
    p.on_poses(_poses(START, 0.1))
    cmds = p.step(0, 0.1)
    assert p.runner.state == "moving" and np.all(np.abs(cmds.v) + np.abs(cmds.w) > 0)
    goal = cmds.goal_index.copy()
    # robot 2 not detected for 0.3 s (coasting, still valid and locked): stopped at once
    p.on_poses(_poses(START, 0.2, age=[0.0, 0.3, 0.0, 0.0], frame=2))
    cmds = p.step(1, 0.2)
    assert cmds.v[1] == 0.0 and cmds.w[1] == 0.0 and np.all(cmds.holonomic[1] == 0.0)
    assert cmds.goal_index[1] == goal[1]  # keeps its goal: no regeneration for the others
    assert np.all(np.abs(cmds.v[[0, 2, 3]]) > 0)
    assert p.planner.active.all() and p.held == 1
    # a short coast (age 0.2 s <= 0.25 s) is still fresh
    p.on_poses(_poses(START, 0.3, age=[0.0, 0.2, 0.0, 0.0], frame=3))
    assert p.step(2, 0.3).v[1] != 0.0
    # ID in doubt (row not locked): stopped too, at its last verified pose
    p.on_poses(_poses(START + 0.05, 0.4, locked=[True, False, True, True], frame=4))
    cmds = p.step(3, 0.4)
    assert cmds.v[1] == 0.0 and cmds.w[1] == 0.0
    np.testing.assert_array_equal(p.poses[1], START[1])
    # confirmed again (detected in this frame, locked): moves on the next tick
    p.on_poses(_poses(START, 0.5, frame=5))
    cmds = p.step(4, 0.5)
    assert cmds.v[1] != 0.0 and cmds.goal_index[1] == goal[1]
    # poses that stop coming age at the tick: 0.3 s later every robot is stale
    cmds = p.step(5, 0.8)
    assert np.all(cmds.v == 0.0) and np.all(cmds.w == 0.0)


def test_a_stale_robot_is_avoided_as_an_obstacle_that_does_not_react(epuck):
    """Planner core: a robot that is not fresh stands still and the other one drives around it,
    taking the whole avoidance."""
    from planner.planner import Planner

    poses = np.array([[-0.4, 0.0, 0.0], [0.0, 0.0, np.pi / 2]])  # robot 1 on robot 0's way
    planner = Planner(epuck, seed=0)
    planner.set_patterns((P.disk((0.4, 0.0), 0.12, (1, 2, 3)),))
    fresh = np.array([True, False])
    gap = np.inf
    for k in range(60):
        cmds = planner.step(poses, 0.1 * k, fresh=fresh)
        assert cmds.v[1] == 0.0 and cmds.w[1] == 0.0 and cmds.goal_index[1] >= 0
        poses[0, 0] += cmds.v[0] * np.cos(poses[0, 2]) * 0.1
        poses[0, 1] += cmds.v[0] * np.sin(poses[0, 2]) * 0.1
        poses[0, 2] += cmds.w[0] * 0.1
        gap = min(gap, float(np.linalg.norm(poses[0, :2] - poses[1, :2])))
    assert gap >= 2 * epuck.radius, gap
    assert poses[0, 0] > 0.1  # it went past


def test_the_trackers_disks_and_an_intruder_are_avoided_together(node, epuck):
    """Two sources on the obstacles keys: the tracker's robots without an ID (obstacles/
    anonymous) and a motion-capture system's intruder (obstacles); a newer message of one
    never hides the other's; the intruder's ages out, the tracker's does not."""
    p = PlannerNode(node, epuck, IDS, show=_show(), lockstep=False)
    p.on_poses(_poses(START, 1.0))
    p.on_obstacles(_disk([-0.3, 0.0], 1.0))  # tracker
    p.on_external(_disk([0.2, 0.3], 1.05, radius=0.2))  # intruder, newer
    positions, _, radii = p.moving_obstacles(1.1, p.fresh(1.0))
    np.testing.assert_allclose(positions, [[-0.3, 0.0], [0.2, 0.3]])
    np.testing.assert_allclose(radii, [0.045, 0.2])
    # 1.56 s: the tracker's message is 0.56 s old (kept), the intruder's 0.51 s (dropped)
    positions, _, radii = p.moving_obstacles(1.56, p.fresh(1.0))
    np.testing.assert_allclose(positions, [[-0.3, 0.0]])
    assert p.obstacles_dropped == 1
    assert node.keys.anonymous.startswith(node.keys.obstacles + "/")


def test_a_coasting_robot_stands_still_while_an_anonymous_robot_is_seen(node, epuck):
    """A pick-up: robot 2's track coasts (not detected in the latest frame, age 0.1 s, still
    within the 0.25 s coast) while a robot-shaped detection without an ID appears elsewhere:
    robot 2 may be that robot, so it stands still; the robots detected in the frame drive on."""
    p = PlannerNode(node, epuck, IDS, show=_show(), lockstep=False)
    age = [0.0, 0.1, 0.0, 0.0]
    p.on_poses(_poses(START, 1.0, age=age))
    assert p.fresh(1.0).tolist() == [True, True, True, True]  # nobody put down: coast on
    p.on_obstacles(_disk([[0.0, 0.3]], 1.0))
    assert p.fresh(1.0).tolist() == [True, False, True, True]
    assert p.coast_holds == 1
    # the disk is robot 3 itself (detected in this frame): no hold
    p.on_obstacles(_disk([START[2, :2] + 0.01], 1.0))
    assert p.fresh(1.0).tolist() == [True, True, True, True]


def test_a_robot_lost_for_more_than_a_second_loses_its_goal_and_rejoins(node, epuck):
    """docs/architecture.md section 13: robot 2 (on robot 1's way) is last detected at 0.1 s;
    its rows coast (locked, valid, age growing, the coast on its true pose) until the
    tracker's max_coast (0.5 s), then it is lost (not locked, not valid). Lost for at most 1 s
    it keeps its goal and stands still; lost for more (1.2 s: 1 s + one tick) it has no goal
    and the goals are regenerated for the three others; it is an obstacle at its last pose
    throughout; detected again at 3.0 s it is back in the pattern at once."""
    d = P.disk((0.3, 0.0), 0.15, (255, 0, 0))
    show = Show("unit", 4, (Step("a", 30.0, (d,)),))  # a long hold: the show never ends
    p = PlannerNode(node, epuck, IDS, show=show, lockstep=False, seed=1)
    truth = START.copy()
    truth[1] = [-0.25, 0.0, np.pi / 2]  # robot 2 in robot 1's way to the disk
    last_detected, back, dt = 0.1, 3.0, 0.1
    n = len(IDS)
    gap, frozen, goal, turns = np.inf, None, None, 0
    for k in range(40):
        t = round(0.1 + k * dt, 10)
        lost = t - last_detected
        seen = lost <= 0.0 or t >= back
        age = np.zeros(n)
        age[1] = 0.0 if seen else lost
        valid = np.ones(n, bool)
        valid[1] = seen or lost <= 0.5
        p.on_poses(
            PosesMsg(k + 1, t, IDS, truth.copy(), age, valid, valid.copy())  # lost: not locked
        )
        cmds = p.step(k, t)
        if seen and t < back:
            goal = cmds.goal_index[1]
        elif lost > 0.25 and t < back:  # not fresh: stopped, at its last pose
            # lost for 1 s past the loss rule's 1 s, it is searched for: a turn on the spot
            searched = lost >= LOST_GOAL_AFTER + SEARCH_REST - 1e-9
            assert cmds.v[1] == 0.0 and cmds.w[1] in ((0.0, 1.0) if searched else (0.0,)), t
            turns += int(cmds.w[1] != 0.0)
            if frozen is None:
                frozen = truth[1].copy()
            np.testing.assert_array_equal(p.poses[1], frozen)
        if 0.25 < lost <= 1.0 + 1e-9:
            assert cmds.goal_index[1] == goal >= 0 and p.planner.active[1], t
            assert p.planner.goals.positions.shape[0] == 4
        elif 1.0 < lost and t < back:
            assert cmds.goal_index[1] == -1 and not p.planner.active[1], t
            assert np.all(cmds.goal_index[[0, 2, 3]] >= 0)
            assert p.planner.goals.positions.shape[0] == 3  # regenerated for the others
        elif t >= back:
            assert cmds.goal_index[1] >= 0 and p.planner.goals.positions.shape[0] == 4, t
        truth[:, 0] += cmds.v * np.cos(truth[:, 2]) * dt
        truth[:, 1] += cmds.v * np.sin(truth[:, 2]) * dt
        truth[:, 2] += cmds.w * dt
        others = np.delete(truth[:, :2], 1, axis=0)
        gap = min(gap, float(np.linalg.norm(others - truth[1, :2], axis=1).min()))
    assert p.loss.dropped == [(1.2, 1)] and p.loss.rejoined == [(back, 1)]
    assert turns == 9  # lost 2 s at 2.1 s: turning until back at 3.0 s
    assert frozen is not None and np.linalg.norm(frozen[:2] - [-0.25, 0.0]) < 0.03
    # never touched, and avoided closely (robot 1 heads straight through it otherwise)
    assert 2 * epuck.radius - 1e-3 <= gap < 3 * epuck.radius, gap
    assert cmds.v[1] != 0.0 or cmds.w[1] != 0.0  # driving again


def test_a_stale_robots_coast_path_is_avoided_not_only_its_coasted_pose(node, epuck):
    """Campaign episode 11: robot 2 lost its detections and was stopped, but the tracker
    coasted its track on at the old velocity, 45 mm past where it stood; the planner avoided
    only the coasted pose and another robot drove into the real one. The segment from the
    last detection to the coasted pose is covered by disks at most half a radius apart."""
    p = PlannerNode(node, epuck, IDS, show=_show(), lockstep=False)
    p.on_poses(_poses(START, 1.0))
    assert p.coast_paths(p.fresh(1.0)) is None  # everybody fresh: nothing
    coasted = START.copy()
    coasted[1, :2] += [0.0, -0.045]  # the coast ran 45 mm on
    p.on_poses(_poses(coasted, 1.3, age=[0.0, 0.3, 0.0, 0.0], frame=2))
    fresh = p.fresh(1.3)
    assert fresh.tolist() == [True, False, True, True]
    positions, velocities, radii = p.coast_paths(fresh)
    # from the last detection towards the coasted pose, at most r/2 apart, the coasted end
    # itself being the robot's own disk
    np.testing.assert_allclose(positions[0], START[1, :2])
    gaps = np.linalg.norm(np.diff(positions, axis=0), axis=1)
    assert positions.shape == (2, 2) and np.all(gaps <= 0.5 * epuck.radius + 1e-12)
    assert np.linalg.norm(positions[-1] - coasted[1, :2]) <= 0.5 * epuck.radius + 1e-12
    assert np.all(velocities == 0.0) and np.all(radii == epuck.radius)
    # they reach the planner with the bus's disks, and are counted
    moving = p.moving_obstacles(1.3, fresh)
    assert moving is not None and moving[0].shape == (2, 2) and p.obstacle_ticks == 0
    p.step(0, 1.3)
    assert p.coast_path_ticks == 2  # the call above and the tick
    # detected again: fresh, no path
    p.on_poses(_poses(START, 1.4, frame=3))
    assert p.coast_paths(p.fresh(1.4)) is None


def _closed_loop(p, truth, ticks, *, seen, obstacles=None, dt=0.1, t0=0.1):
    """Closed loop on unicycle kinematics through the planner node, the tracker's rows as it
    sends them: a robot not seen (``seen(t)`` (n,) bool) is neither valid nor locked at the
    pose it was last seen at, its age growing; ``obstacles(t)``: the tracker's anonymous disks
    of the frame ((k, 2) m). Returns the (ticks, n, 3) true poses and the commands."""
    n = truth.shape[0]
    last = np.full(n, t0)
    shown = truth.copy()
    path, commands = [], []
    for k in range(ticks):
        t = round(t0 + k * dt, 10)
        now = np.asarray(seen(t), bool)
        last[now] = t
        shown[now] = truth[now]
        if obstacles is not None:
            p.on_obstacles(_disk(obstacles(t), t))
        p.on_poses(PosesMsg(k + 1, t, IDS, shown.copy(), t - last, now, now.copy()))
        cmds = p.step(k, t)
        truth[:, 0] += cmds.v * np.cos(truth[:, 2]) * dt
        truth[:, 1] += cmds.v * np.sin(truth[:, 2]) * dt
        truth[:, 2] += cmds.w * dt
        path.append(truth.copy())
        commands.append(cmds)
    return np.array(path), commands


def test_an_anonymous_disk_the_tracker_stops_publishing_stays_an_obstacle(node, epuck):
    """A robot without an ID seen on robot 1's way for three frames, then never again (the
    tracker's messages are empty from then on, and at the end none come at all): the planner
    remembers the disk where it was seen, robot 1 drives around it (without the disk it
    drives through that place: test_an_anonymous_disk_on_the_way_is_avoided), and a robot
    detected there explains it away."""
    p = PlannerNode(node, epuck, IDS, show=_show(), lockstep=False, seed=1)
    spot = np.array([-0.3, 0.0])
    everyone = np.ones(len(IDS), bool)
    path, _ = _closed_loop(
        p,
        START.copy(),
        60,
        seen=lambda t: everyone,
        obstacles=lambda t: spot if t < 0.35 else np.zeros((0, 2)),
    )
    gap = np.linalg.norm(path[:, 0, :2] - spot, axis=1).min()
    assert gap >= 2 * epuck.radius - 1e-3, gap
    assert path[-1, 0, 0] > -0.2  # and it went on past it
    np.testing.assert_allclose(p.remembered, [spot])
    assert p.remembered_ticks == 60 - 3 and p.obstacles_dropped == 0
    # 10 s later without any message: still avoided
    positions, _, _ = p.moving_obstacles(16.0, p.fresh(6.1))
    np.testing.assert_allclose(positions, [spot])
    # a robot detected 5 cm from it: that robot stands there, the disk is gone
    poses = path[-1].copy()
    poses[3, :2] = spot + [0.05, 0.0]
    p.on_poses(_poses(poses, 6.2, frame=99))
    assert p.remembered.shape == (0, 2)


def test_a_lost_robot_stays_an_obstacle_across_regenerations_and_steps(node, epuck):
    """docs/architecture.md section 13: robot 2 is last seen at 0.1 s standing between the
    two steps' disks and is never seen again (its rows invalid and unlocked, as the tracker
    sends a lost robot's); robot 4 is lost from 3 s to 5 s (its goal dropped, the goals
    regenerated twice). For 45 s, over both steps, the three others drive past robot 2 and
    never come within 2 radii of it; its pose in the planner never changes. The first step
    waits for robot 2 while it is searched for (20 s after the drop, planner.showrun)."""
    d1 = P.disk((0.35, 0.0), 0.12, (255, 0, 0))
    d2 = P.disk((-0.65, 0.0), 0.12, (0, 255, 0))
    show = Show("unit", 4, (Step("right", 1.0, (d1,)), Step("left", 30.0, (d2,))))
    p = PlannerNode(node, epuck, IDS, show=show, lockstep=False, seed=2)
    truth = np.array(
        [[-0.7, 0.05, 0.0], [-0.2, 0.0, np.pi / 2], [-0.7, -0.2, 0.0], [-0.6, 0.2, 0.0]]
    )
    lost_place = truth[1].copy()

    def seen(t):
        s = np.ones(4, bool)
        s[1] = t <= 0.1 + 1e-9
        s[3] = not 3.0 <= t < 5.0
        return s

    path, cmds = _closed_loop(p, truth, 450, seen=seen)
    # robot 2 drove one tick (4 mm) and never moved again: an obstacle at its last seen
    # pose all along, without a goal after 1.1 s; searched for, it only turns on the spot
    np.testing.assert_array_equal(path[1:, 1, :2], np.broadcast_to(path[0, 1, :2], (449, 2)))
    turning = np.array([c.w[1] for c in cmds]) != 0.0
    assert turning.any() and all(c.v[1] == 0.0 for c in cmds[1:])
    np.testing.assert_array_equal(p.poses[1], lost_place)
    others = np.delete(path[:, :, :2], 1, axis=1)
    gaps = np.linalg.norm(others - path[:, 1:2, :2], axis=2)
    assert gaps.min() >= 2 * epuck.radius - 1e-3, gaps.min()
    assert all(c.goal_index[1] == -1 for c in cmds[11:])
    assert p.loss.dropped[0] == (1.2, 1) and (5.0, 3) in p.loss.rejoined
    # both steps ran, the first one waiting out the search (not timing out), and the others
    # passed by it closely (on the way out and back)
    assert p.runner.step == 1 and p.runner.state in ("moving", "holding")
    assert p.runner.timed_out == []
    near = gaps.min(axis=1) < 3 * epuck.radius
    assert near[:100].any() and near[230:].any()
    # the last step's goals lie in the left disk, reached by the three (robot 4 back in it)
    final = path[-1, [0, 2, 3], :2]
    assert np.all(np.linalg.norm(final - [-0.65, 0.0], axis=1) < 0.12 + 0.02)


@pytest.mark.parametrize("stale_after, held", [(0.25, True), (1.0, False)])
def test_poses_late_past_stale_after_hold_every_robot_and_are_said_once_per_10_s(
    node, epuck, caplog, stale_after, held
):
    """A replay lagging 0.5 s behind the wall clock: each robot is seen in every frame, but
    each frame is 0.5 s old at the tick. Held with the default 0.25 s, moving with 1 s."""
    p = PlannerNode(node, epuck, IDS, show=_show(), lockstep=False, stale_after=stale_after)
    for k in range(150):  # 15 s
        t = 0.1 + 0.1 * k
        p.on_poses(_poses(START, t - 0.5, frame=k + 1))
        cmds = p.step(k, t)
    assert np.all(cmds.v == 0.0) == held
    assert np.any(cmds.v != 0.0) != held
    warned = [r for r in caplog.records if "poses are 0.50 s old at the tick" in r.message]
    assert p.late_ticks == (150 if held else 0)
    assert len(warned) == (2 if held else 0)  # at 0.1 s and 10.1 s


def test_goals_keep_clear_of_a_disk_remembered_for_long(node, epuck):
    """Campaign default seed 0 episode 50: an anonymous disk the tracker published once (beside
    a reflection, nothing there) was remembered for good 47 mm from a goal: its robot spun
    25 s short of it and the step was stuck. A disk remembered for REMEMBERED_CLEAR_AFTER
    (2 s) keeps goals min_goal_spacing from it; the robots converge and never touch it."""
    from planner.goals import generate_goals
    from swarmstage.nodes.planner_node import REMEMBERED_CLEAR_AFTER

    # the goals the planner makes for this show (seed 1); the ghost 40 mm from the first
    goals = generate_goals(_show().steps[0].patterns, 4, seed=1, min_spacing=epuck.min_goal_spacing)
    ghost = goals.positions[0] + [0.04, 0.0]
    p = PlannerNode(node, epuck, IDS, show=_show(), lockstep=False, seed=1)
    everyone = np.ones(len(IDS), bool)
    path, commands = _closed_loop(
        p,
        START.copy(),
        150,
        seen=lambda t: everyone,
        obstacles=lambda t: ghost if t < 0.35 else np.zeros((0, 2)),
    )
    np.testing.assert_allclose(p.remembered, [ghost])  # never explained: still avoided
    gap = np.linalg.norm(path[:, :, :2] - ghost, axis=2).min()
    assert gap >= 2 * epuck.radius - 1e-3, gap
    # from REMEMBERED_CLEAR_AFTER on, no goal is nearer the ghost than min_goal_spacing
    late = [c for c in commands if c.stamp >= 0.3 + REMEMBERED_CLEAR_AFTER + 0.1]
    goals = np.vstack([c.goal for c in late])
    goals = goals[np.isfinite(goals[:, 0])]
    assert goals.shape[0] > 0
    assert np.linalg.norm(goals - ghost, axis=1).min() >= epuck.min_goal_spacing - 1e-3
    assert p.runner.state == "finished"  # the step converged, held and the show ended


def test_goals_keep_clear_of_a_disk_published_at_one_place_for_long(node, epuck):
    """Campaign default seed 0 episode 175: two reflections 36 mm apart were an anonymous
    robot in every message from the first frame to the last (tracker.tracker keeps such a
    pair an obstacle), 43 mm from a goal: its robot stood 64 mm short of it for 20 s, the step
    stuck. A disk published at one place for REMEMBERED_CLEAR_AFTER (2 s) keeps goals
    min_goal_spacing from it like a remembered one; the robots converge, never touching it."""
    from planner.goals import generate_goals
    from swarmstage.nodes.planner_node import REMEMBERED_CLEAR_AFTER

    goals = generate_goals(_show().steps[0].patterns, 4, seed=1, min_spacing=epuck.min_goal_spacing)
    ghost = goals.positions[0] + [0.04, 0.0]
    p = PlannerNode(node, epuck, IDS, show=_show(), lockstep=False, seed=1)
    everyone = np.ones(len(IDS), bool)
    # the tracker's pose noise of a thing at rest: +-1 mm about the ghost
    rng = np.random.default_rng(4)
    path, commands = _closed_loop(
        p,
        START.copy(),
        150,
        seen=lambda t: everyone,
        obstacles=lambda t: ghost + rng.uniform(-0.001, 0.001, 2),
    )
    assert p.remembered.shape[0] == 0  # never gone: in every message, nothing remembered
    assert p.standing_since.tolist() == [0.1]  # the same disk all along, since the first
    gap = np.linalg.norm(path[:, :, :2] - ghost, axis=2).min()
    assert gap >= 2 * epuck.radius - 1e-3, gap
    late = [c for c in commands if c.stamp >= REMEMBERED_CLEAR_AFTER + 0.2]
    goals = np.vstack([c.goal for c in late])
    goals = goals[np.isfinite(goals[:, 0])]
    assert goals.shape[0] > 0
    assert np.linalg.norm(goals - ghost, axis=1).min() >= epuck.min_goal_spacing - 2e-3
    assert p.runner.state == "finished"  # the step converged, held and the show ended


def test_a_disk_inside_a_fresh_robot_is_moved_out_to_touching_distance(node, epuck):
    """A body cannot stand inside another: a tracker disk that overlaps a fresh robot (but is
    not on it: that is the robot itself) is avoided at touching distance along the same line
    (campaign episode 218: a disk of stray blobs 18 mm into robot 8, 5 mm from a put-down robot;
    left inside, NH-ORCA drove robot 8 out of it and into the put-down one)."""
    p = PlannerNode(node, epuck, IDS, show=_show(), lockstep=False)
    p.on_poses(_poses(START, 1.0))
    into = START[0, :2] + 0.072 * np.array([np.cos(1.72), np.sin(1.72)])
    apart = [-0.3, 0.0]
    p.on_obstacles(_disk([into, apart], 1.0))
    positions, _, radii = p.moving_obstacles(1.0, p.fresh(1.0))
    touching = START[0, :2] + (0.045 + epuck.radius) * np.array([np.cos(1.72), np.sin(1.72)])
    np.testing.assert_allclose(positions, [touching, apart], atol=1e-12)
    assert p.disks_moved_out == 1 and p.disks_left_out == 0
    # the tracker's message itself is not changed
    np.testing.assert_allclose(p.obstacles.positions[0], into)


def test_a_disk_inside_two_fresh_robots_is_moved_beside_both_or_left_out(node, epuck):
    """Campaign episode 218 at 9.0 s: a disk of stray blobs 64 mm from one robot and 72 mm
    from the other (a body needs 90 mm from each): moved out of one it is inside the other.
    Moved out in turn, it ends touching both; inside three robots packed in a triangle there is
    no room near, and it is left out."""
    r = epuck.radius
    poses = START.copy()
    poses[1, :2] = poses[0, :2] + [2 * r + 0.0005, 0.0]  # robots 1 and 2 0.5 mm apart
    p = PlannerNode(node, epuck, IDS, show=_show(), lockstep=False)
    p.on_poses(_poses(poses, 1.0))
    stray = poses[0, :2] + [0.0452, 0.0515]  # 68.5 mm from both
    p.on_obstacles(_disk([stray], 1.0))
    positions, _, _ = p.moving_obstacles(1.0, p.fresh(1.0))
    gaps = np.linalg.norm(positions[0] - poses[:2, :2], axis=1) - 0.045 - r
    assert np.all(gaps >= -1e-4) and np.all(gaps < 0.01), gaps
    assert p.disks_moved_out == 1 and p.disks_left_out == 0
    # robot 4 closes a triangle with robots 1 and 2: a disk at its centre is inside all three
    poses[3, :2] = poses[0, :2] + [r + 0.00025, -(2 * r + 0.0005) * np.sqrt(3) / 2]
    node2 = Node("planner2", node.session, keys("unit2"))
    try:
        p2 = PlannerNode(node2, epuck, IDS, show=_show(), lockstep=False)
    finally:
        node2.close()
    p2.on_poses(_poses(poses, 1.0))
    centre = poses[[0, 1, 3], :2].mean(axis=0)
    beside = poses[0, :2] + [-0.2, 0.0]
    p2.on_obstacles(_disk([centre, beside], 1.0))
    positions, _, radii = p2.moving_obstacles(1.0, p2.fresh(1.0))
    gaps = np.linalg.norm(positions[:, None] - poses[None, :, :2], axis=2) - 0.045 - r
    assert gaps.min() >= -1e-4, gaps  # no disk inside any robot
    np.testing.assert_allclose(positions[-1], beside)  # the one clear of them unchanged
    assert p2.disks_moved_out + p2.disks_left_out == 1


@pytest.mark.parametrize(("beside", "inside"), [(1.1, 1.72), (-1.1, -1.72), (0.8, 1.6)])
def test_a_robot_between_a_disk_inside_it_and_one_beside_it_touches_neither(
    node, epuck, beside, inside
):
    """Robot 1 heads for its goal with a disk 5 mm to its front-left (a put-down robot) and a
    disk 18 mm into it on its left, as in campaign episode 218 (without moving the one inside
    out it touches the one beside by 3.7-12 mm)."""
    p = PlannerNode(node, epuck, IDS, show=_show(), lockstep=False, seed=1)
    real = START[0, :2] + (2 * epuck.radius + 0.005) * np.array([np.cos(beside), np.sin(beside)])
    stray = START[0, :2] + 0.072 * np.array([np.cos(inside), np.sin(inside)])
    everyone = np.ones(len(IDS), bool)
    path, _ = _closed_loop(
        p, START.copy(), 60, seen=lambda t: everyone, obstacles=lambda t: np.array([real, stray])
    )
    gap = np.linalg.norm(path[:, 0, :2] - real, axis=1).min() - 2 * epuck.radius
    assert gap >= 0.0, gap
    assert p.disks_moved_out == 60
