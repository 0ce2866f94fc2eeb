"""Static obstacles in ORCA and NH-ORCA against RVO2 (pyrvo, C++ float32: addObstacle /
processObstacles) and against the float64 line-by-line transcription (rvo_reference), on
scenarios of boxes, corridors of wall segments, concave shapes and agents touching edges; and
NH-ORCA robots in closed loop (exact unicycle kinematics) that never overlap an obstacle.

Agreement with RVO2 is judged per agent on the new velocity: within 1 % of the maximum speed
(the 3-D program's arg-min moves with float32 round-off, see test_orca.py) and within 1e-6 m/s
(a 2-D program, identical up to float32 round-off).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from planner import orca_kernel
from planner.control import preferred_velocity
from planner.nhorca import nh_orca
from planner.obstacles import ObstacleSet, as_obstacle_set
from planner.orca import obstacle_args, orca_velocities
from tests.planner import rvo_reference as ref

pyrvo = pytest.importorskip("pyrvo")

TAU, TAU_O, DT, ND, MN, VMAX, R = 2.0, 2.0, 0.1, 0.7, 10, 0.13, 0.045
REACH = TAU_O * VMAX + R  # RVO2's obstacle range
KW = dict(max_speed=VMAX, tau=TAU, dt=DT, neighbor_dist=ND, max_neighbors=MN)


def f32(a):
    return np.asarray(a, dtype=np.float32).astype(np.float64)


def rect(x0, y0, x1, y1):
    return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]])


SCENES = {
    "boxes": [rect(x, y, x + 0.2, y + 0.15) for x in (-0.6, -0.1, 0.4) for y in (-0.5, 0.0, 0.45)],
    "corridor": [
        np.array([[-1.0, 0.1], [1.0, 0.1]]),  # walls: both sides are avoided
        np.array([[1.0, -0.12], [-1.0, -0.12]]),
        np.array([[-1.0, 0.45], [1.0, 0.45]]),
        np.array([[-0.3, -0.5], [0.2, -0.45], [0.1, -0.3]]),
    ],
    "concave": [
        np.array(  # a U open upwards
            [[-0.4, -0.4], [0.4, -0.4], [0.4, 0.4], [0.2, 0.4], [0.2, -0.2], [-0.2, -0.2]]
            + [[-0.2, 0.4], [-0.4, 0.4]]
        ),
        np.array([[0.6, 0.0], [0.9, 0.1], [0.7, 0.2], [0.9, 0.4], [0.6, 0.4]]),  # a notch
        np.array([[-0.9, 0.5], [-0.5, 0.5], [-0.7, 0.8]]),
    ],
}


def scene(name, rng, n=240):
    """Obstacles (float32-exact), agents outside them, 85 % of them within RVO2's obstacle
    range of an edge; in 'touching' many sit at exactly R from an edge or a vertex, or just
    inside (RVO2's collision branches). Random velocities; preferred velocities half random,
    half towards the nearest obstacle."""
    polys = [f32(p) for p in SCENES["boxes" if name == "touching" else name]]
    obs = ObstacleSet.from_polygons(polys)
    pts = []
    while len(pts) < n:
        p = rng.uniform(-1.1, 1.1, 2)
        if obs.contains(p[None])[0]:
            continue
        d = obs.distance(p[None])[0]
        if name == "touching" and len(pts) < n // 2:
            # put it at a chosen distance from the closest boundary point
            poly = polys[rng.integers(len(polys))]
            k = rng.integers(len(poly))
            a, b = poly[k], poly[(k + 1) % len(poly)]
            t = rng.choice([0.0, rng.uniform(0.05, 0.95), 1.0])
            q = a + t * (b - a)
            e = (b - a) / np.linalg.norm(b - a)
            out = np.array([e[1], -e[0]])  # outward normal of a CCW polygon
            if t in (0.0, 1.0):
                ang = rng.uniform(-1.2, 1.2)
                out = np.array(
                    [
                        np.cos(ang) * out[0] - np.sin(ang) * out[1],
                        np.sin(ang) * out[0] + np.cos(ang) * out[1],
                    ]
                )
            p = q + out * R * rng.choice([1.0, 0.97, 1.001])
            if obs.distance(p[None])[0] < 0.9 * R or obs.contains(p[None])[0]:
                continue
        elif d < 0.6 * R or (d > REACH and rng.random() < 0.85):
            continue
        if pts and np.min(np.linalg.norm(np.array(pts) - p, axis=1)) < 1.2 * R:
            continue
        pts.append(p)
    pos = f32(np.array(pts))
    vel = f32(rng.normal(0.0, 0.06, (n, 2)))
    pref = rng.normal(0.0, 0.1, (n, 2))
    toward = -0.12 * _outward(obs, pos)
    half = rng.random(n) < 0.5
    pref[half] = toward[half]
    return obs, polys, pos, vel, f32(pref)


def _outward(obs, pos):
    """Unit vectors from the nearest boundary point to each agent."""
    a = obs.point
    b = obs.point[obs.next]
    ab = b - a
    t = np.clip(np.einsum("nvc,vc->nv", pos[:, None] - a, ab) / np.sum(ab * ab, 1), 0.0, 1.0)
    q = a[None] + t[..., None] * ab[None]
    d = np.linalg.norm(pos[:, None] - q, axis=2)
    k = d.argmin(axis=1)
    v = pos - q[np.arange(len(pos)), k]
    return v / np.maximum(np.linalg.norm(v, axis=1, keepdims=True), 1e-12)


def on_a_boundary(obs, pos, tol=1e-6):
    """(n,) bool: agents on a decision boundary of RVO2's obstacle code, where float32 and
    float64 may legitimately go different ways: on the line of an edge within range (RVO2's
    right-side visibility test) or at exactly R from an edge or vertex (collision or not)."""
    a = obs.point
    b = obs.point[obs.next]
    ab = b - a
    length = np.linalg.norm(ab, axis=1)
    rel = pos[:, None] - a[None]
    side = (ab[None, :, 0] * rel[..., 1] - ab[None, :, 1] * rel[..., 0]) / length
    t = np.clip(np.einsum("nvc,vc->nv", rel, ab) / length**2, 0.0, 1.0)
    seg = np.linalg.norm(rel - t[..., None] * ab[None], axis=2)
    vert = np.linalg.norm(rel, axis=2)
    near = seg < REACH + tol
    return np.any(near & (np.abs(side) < tol), axis=1) | np.any(
        (np.abs(seg - R) < tol) | (np.abs(vert - R) < tol), axis=1
    )


def rvo_sim(polys, pos, vel):
    sim = pyrvo.RVOSimulator(DT, ND, MN, TAU, TAU_O, R, VMAX)
    for p in polys:
        sim.add_obstacle([tuple(map(float, v)) for v in p])
    sim.process_obstacles()
    for k in range(len(pos)):
        sim.add_agent(tuple(pos[k]), ND, MN, TAU, TAU_O, R, VMAX, tuple(vel[k]))
    return sim


def rvo_velocities(sim, n):
    return np.array([sim.get_agent_velocity(k).to_tuple() for k in range(n)])


def test_obstacle_set_is_rvo2s_processing():
    """Vertices (with the split points of RVO2's obstacle tree), next and previous vertex."""
    polys = [f32(p) for name in SCENES for p in SCENES[name]]
    obs = ObstacleSet.from_polygons(polys)
    sim = rvo_sim(polys, np.zeros((0, 2)), np.zeros((0, 2)))
    nv = sim.get_num_obstacle_vertices()
    assert obs.num_edges == nv > sum(len(p) for p in polys)  # RVO2 split some edges
    theirs = np.array([sim.get_obstacle_vertex(v).to_tuple() for v in range(nv)])
    np.testing.assert_allclose(obs.point, theirs, atol=2e-6)
    assert [sim.get_next_obstacle_vertex(v) for v in range(nv)] == obs.next.tolist()
    assert [sim.get_prev_obstacle_vertex(v) for v in range(nv)] == obs.prev.tolist()
    walls = np.concatenate([np.full(len(p), len(p) == 2) for p in polys])
    assert np.all(obs.convex[: walls.size][walls])  # walls are convex at both ends
    assert not np.all(obs.convex)  # the concave shapes have reflex vertices
    np.testing.assert_allclose(np.hypot(*obs.direction.T), 1.0)


@pytest.mark.parametrize("name", ["boxes", "corridor", "concave", "touching"])
def test_obstacle_neighbours_and_lines_equal_rvo2(name):
    """Every agent's obstacle neighbours (RVO2's order, ties by its tree walk) and obstacle
    half-planes (the first numObstLines of its orcaLines_)."""
    rng = np.random.default_rng(31)
    obs, polys, pos, vel, pref = scene(name, rng)
    n = len(pos)
    sim = rvo_sim(polys, pos, vel)
    for k in range(n):
        sim.set_agent_pref_velocity(k, tuple(pref[k]))
    sim.do_step()
    V = obs.num_edges
    nb_v, nb_d2 = np.empty(V + 1, np.int64), np.empty(V + 1)
    s_node, s_stage = np.empty(2 * V + 2, np.int64), np.empty(2 * V + 2, np.int64)
    lines = np.empty((V + 1, 4))
    with_lines = ties = 0
    skip = on_a_boundary(obs, pos)
    assert skip.sum() <= (0.2 * n if name == "touching" else 0)
    for k in np.flatnonzero(~skip):
        theirs = [
            sim.get_agent_obstacle_neighbor(k, q)
            for q in range(sim.get_agent_num_obstacle_neighbors(k))
        ]
        args = (obs.point, obs.next, obs.node_vertex, obs.node_left, obs.node_right)
        c = orca_kernel.obstacle_neighbours(*pos[k], REACH**2, *args, nb_v, nb_d2, s_node, s_stage)
        assert nb_v[:c].tolist() == theirs, k
        assert ref.obstacle_neighbours(obs, tuple(pos[k]), REACH**2) == theirs
        ties += int(np.any(np.diff(nb_d2[:c]) == 0.0))
        c = orca_kernel.obstacle_lines(
            *pos[k], *vel[k], R, 1.0 / TAU_O, REACH**2, *obstacle_args(obs),
            lines, nb_v, nb_d2, s_node, s_stage,
        )  # fmt: skip
        n_lines = sim.get_agent_num_orca_lines(k) - sim.get_agent_num_agent_neighbors(k)
        assert c == n_lines, k
        for q in range(c):
            (dx, dy), (px, py) = sim.get_agent_orca_line(k, q)
            # The same line: direction and offset det(d, p) (at exactly R from an edge the
            # collision branch, point 0, and the cut-off line are the same line with
            # different points). float32 vs float64: ~1e-7, but a leg of an agent at 1.001 R
            # from a vertex comes from sqrt(d^2 - R^2), where float32 loses digits (~3e-5).
            ours = [lines[q, 2], lines[q, 3], ref.det(lines[q, 2:], lines[q, :2])]
            np.testing.assert_allclose(ours, [dx, dy, ref.det((dx, dy), (px, py))], atol=1e-4)
        mine = ref.obstacle_lines(obs, tuple(pos[k]), tuple(vel[k]), R, TAU_O, VMAX)
        np.testing.assert_allclose(
            np.array(mine).reshape(-1, 4)[:, [0, 1, 2, 3]], lines[:c], atol=1e-12
        )
        with_lines += c > 0
    assert with_lines > 0.6 * n
    assert ties > 5  # agents by convex corners: equal distances, RVO2's tree order matters


@pytest.mark.parametrize("name", ["boxes", "corridor", "concave", "touching"])
def test_one_step_equals_rvo2_with_obstacles(name):
    rng = np.random.default_rng(32)
    obs, polys, pos, vel, pref = scene(name, rng)
    n = len(pos)
    sim = rvo_sim(polys, pos, vel)
    for k in range(n):
        sim.set_agent_pref_velocity(k, tuple(pref[k]))
    sim.do_step()
    expect = rvo_velocities(sim, n)
    beside = np.array([sim.get_agent_num_obstacle_neighbors(k) > 0 for k in range(n)])
    got = orca_velocities(
        pos, vel, pref, np.full(n, R), **KW, obstacles=obs, time_horizon_obstacle=TAU_O
    )
    err = np.abs(got - expect).max(axis=1)
    assert beside.mean() > 0.6  # most agents are beside an obstacle
    assert np.mean(err <= 0.01 * VMAX) >= 0.98
    assert np.mean(err[beside] <= 0.01 * VMAX) >= 0.98
    assert np.mean(err <= 1e-6) >= 0.9


def test_vectorised_equals_reference_with_obstacles_and_moving():
    """Float64 against the float64 transcription (same algorithm): round-off only, also where
    the 3-D program runs; with moving obstacles too."""
    rng = np.random.default_rng(33)
    for name in ("boxes", "concave", "touching"):
        obs, polys, pos, vel, pref = scene(name, rng, n=150)
        moving = (
            rng.uniform(-1, 1, (4, 2)),
            rng.normal(0, 0.08, (4, 2)),
            rng.uniform(0.03, 0.1, 4),
        )
        radii = np.full(len(pos), R)
        got = orca_velocities(pos, vel, pref, radii, **KW, obstacles=obs, moving=moving)
        expect = ref.orca_step_obstacles(
            pos, vel, pref, radii, VMAX, TAU, DT, ND, MN, obs, TAU_O, moving
        )
        np.testing.assert_allclose(got, np.array(expect), atol=1e-12, rtol=0)


def test_lockstep_corridor_equals_rvo2():
    """40 agents crossing a field of boxes between two walls in RVO2 (free-running, 250
    steps); each step this code on RVO2's state. And this code's own free run keeps every agent
    out of the obstacles, as RVO2 does. (Some agents stay behind a box: v_pref aims through it
    and ORCA does not plan paths.)"""
    rng = np.random.default_rng(34)
    polys = [f32(p) for p in SCENES["boxes"][::2]] + [
        f32(np.array([[-1.2, 0.85], [1.2, 0.85]])),
        f32(np.array([[1.2, -0.85], [-1.2, -0.85]])),
    ]
    obs = ObstacleSet.from_polygons(polys)
    n = 40
    start = np.column_stack([np.full(n // 2, -1.1), np.linspace(-0.7, 0.7, n // 2)])
    start = f32(np.vstack([start, start * [-1, 1]]) + rng.uniform(-0.01, 0.01, (n, 2)))
    goals = f32(start * [-1, 1] + rng.uniform(-0.05, 0.05, (n, 2)))
    sim = rvo_sim(polys, start, np.zeros((n, 2)))
    radii = np.full(n, R)
    p, v = start.copy(), np.zeros((n, 2))
    errs, beside = [], []
    clearance = np.inf
    for _ in range(250):
        rp = np.array([sim.get_agent_position(k).to_tuple() for k in range(n)])
        rv = rvo_velocities(sim, n)
        pref = f32(preferred_velocity(rp, goals, vp=0.12, ka=0.1))
        for k in range(n):
            sim.set_agent_pref_velocity(k, tuple(pref[k]))
        sim.do_step()
        mine = orca_velocities(rp, rv, pref, radii, **KW, obstacles=obs)
        errs.extend(np.abs(mine - rvo_velocities(sim, n)).max(axis=1))
        beside.extend(sim.get_agent_num_obstacle_neighbors(k) > 0 for k in range(n))
        v = orca_velocities(
            p, v, preferred_velocity(p, goals, vp=0.12, ka=0.1), radii, **KW, obstacles=obs
        )
        p = p + DT * v
        clearance = min(clearance, obs.distance(p).min())
        assert not obs.contains(p).any()
    errs, beside = np.array(errs), np.array(beside)
    assert beside.mean() > 0.5
    assert np.mean(errs <= 0.01 * VMAX) >= 0.98 and np.mean(errs[beside] <= 0.01 * VMAX) >= 0.98
    assert clearance >= R - 1e-3  # holonomic ORCA: hard obstacle lines, no penetration
    assert np.mean(np.sign(p[:, 0]) == np.sign(goals[:, 0])) >= 0.75  # most got across


def test_validation_errors():
    ok = ObstacleSet.from_polygons([rect(0, 0, 1, 1), [[0, 2], [1, 2]]])
    assert len(ok) == 2 and ok.num_edges >= 6
    with pytest.raises(dataclasses.FrozenInstanceError):
        ok.point = None  # type: ignore[misc]
    with pytest.raises(ValueError):
        ok.point[0, 0] = 5.0  # read-only
    cases = [
        ([[0.0, 0.0]], "at least 2 vertices"),
        ([[0, 0, 0], [1, 1, 1]], r"shape \(k, 2\)"),
        ([[0, 0], [np.nan, 1]], "finite"),
        (rect(0, 0, 1, 1)[::-1], "clockwise"),
        ([[0, 0], [1, 1], [1, 0], [0, 1]], "intersects itself"),
        ([[0, 0], [1, 0], [1, 0], [0, 1]], "coincide"),
        ([[0, 0], [0, 0]], "coincide"),
        ("box", "numbers"),
    ]
    for poly, msg in cases:
        with pytest.raises(ValueError, match=msg):
            ObstacleSet.from_polygons([rect(5, 5, 6, 6), poly], names=["fine", "pillar"])
        with pytest.raises(ValueError, match="obstacle 1 \\('pillar'\\)"):
            ObstacleSet.from_polygons([rect(5, 5, 6, 6), poly], names=["fine", "pillar"])
    assert as_obstacle_set(()) is ObstacleSet.empty() and as_obstacle_set(None).num_edges == 0
    assert as_obstacle_set([rect(0, 0, 1, 1)]) is as_obstacle_set([rect(0, 0, 1, 1)])  # memoised
    np.testing.assert_allclose(
        ok.distance(np.array([[0.5, 0.5], [2.0, 0.5], [0.5, 2.2]])), [0.5, 1.0, 0.2]
    )
    assert ok.contains(np.array([[0.5, 0.5], [0.5, 2.0]])).tolist() == [True, False]


# ---------------------------------------------------------------------------------------------
# NH-ORCA


def unicycle(poses, v, w, dt):
    x, y, th = poses.T
    straight = np.abs(w) < 1e-12
    ws = np.where(straight, 1.0, w)
    th2 = th + w * dt
    dx = np.where(straight, v * dt * np.cos(th), v / ws * (np.sin(th2) - np.sin(th)))
    dy = np.where(straight, v * dt * np.sin(th), -v / ws * (np.cos(th2) - np.cos(th)))
    return np.column_stack([x + dx, y + dy, np.arctan2(np.sin(th2), np.cos(th2))])


def nh_run(robot, poses, goals, obstacles, *, seconds, substeps=10, moving=None):
    """Closed loop at 10 Hz (eq. 5, NH-ORCA), exact kinematics in sub-steps. Returns final
    poses, the smallest clearance (centre to obstacle edge) and robot-robot distance seen."""
    obs = as_obstacle_set(obstacles)
    n = poses.shape[0]
    vel = np.zeros((n, 2))
    clearance = np.inf
    min_dist = np.inf
    for _ in range(int(round(seconds / DT))):
        pref = preferred_velocity(
            poses[:, :2], goals, vp=robot.preferred_speed, ka=robot.slowdown_distance
        )
        res = nh_orca(poses, vel, pref, robot, dt=DT, obstacles=obs)
        vel = res.holonomic
        for _ in range(substeps):
            poses = unicycle(poses, res.v, res.w, DT / substeps)
            clearance = min(clearance, obs.distance(poses[:, :2]).min())
            assert not obs.contains(poses[:, :2]).any()
            if n > 1:
                d = np.linalg.norm(poses[:, None, :2] - poses[None, :, :2], axis=2) + 9 * np.eye(n)
                min_dist = min(min_dist, d.min())
        if np.all(np.linalg.norm(poses[:, :2] - goals, axis=1) < 0.01):
            break
    return poses, clearance, min_dist


@pytest.mark.parametrize(
    ("start", "goal"),
    [
        ((-0.4, -0.1, 0.0), (0.4, 0.2)),  # past the end of a wall
        ((-0.4, 0.25, -0.5), (0.45, -0.5)),  # the other way round, below the wall's end
        ((0.05, -0.25, 1.5), (-0.1, 0.35)),  # from beside the wall, along it and round
    ],
)
def test_nh_robot_past_a_wall_never_overlaps(epuck, start, goal):
    """One robot driven at a goal behind a wall segment (v_pref aims through the wall): it
    slides along, rounds the end and arrives, its body never overlapping the wall."""
    wall = [np.array([[0.0, -0.35], [0.0, 0.12]])]
    final, clearance, _ = nh_run(epuck, np.array([start]), np.array([goal]), wall, seconds=60.0)
    assert clearance >= epuck.radius
    assert np.linalg.norm(final[0, :2] - goal) < 0.01


def test_nh_robots_through_pillars_and_a_concave_corner(epuck):
    """Five robots across a box, a pillar and an L-shaped (concave) obstacle: four crossing
    diagonally, one of them into the L's notch, and robot 0 starting 1 mm from the box's face
    with its goal behind the box: no robot ever overlaps an obstacle or another robot."""
    obstacles = [
        rect(-0.1, -0.1, 0.1, 0.1),
        rect(0.25, 0.3, 0.35, 0.4),
        np.array(
            [[0.25, -0.6], [0.5, -0.6], [0.5, -0.35], [0.4, -0.35], [0.4, -0.5], [0.25, -0.5]]
        ),
    ]
    ys = np.array([-0.45, -0.25, 0.2, 0.4])
    start = np.vstack(
        [[-0.1 - epuck.radius - 0.001, 0.0], np.column_stack([np.full(4, -0.65), ys])]
    )
    goals = np.vstack([[0.6, 0.08], np.column_stack([np.full(4, 0.65), ys[::-1]])])
    goals[1] = [0.325, -0.43]  # in the notch of the L
    poses = np.column_stack([start, np.zeros(5)])
    final, clearance, min_dist = nh_run(epuck, poses, goals, obstacles, seconds=90.0)
    assert clearance >= epuck.radius
    assert min_dist >= epuck.diameter
    assert np.all(np.linalg.norm(final[:, :2] - goals, axis=1) < 0.01)


def test_nh_eps_bounded_by_obstacle_gap(epuck):
    """eps_i <= half the gap to the nearest obstacle edge (the robot tracks within eps, so it
    cannot reach the obstacle); eps = eps_max far from everything; an overlapping robot
    ignores the obstacle here (so it can get out)."""
    box = ObstacleSet.from_polygons([rect(0.0, 0.0, 0.2, 0.2)])
    poses = np.array(
        [
            [-0.055, 0.1, 0.0],
            [-0.051, 0.4, 0.0],
            [0.1, 0.246, 1.0],
            [-1.0, -1.0, 0.0],
            [0.1, -0.04, 0.0],
        ]
    )
    n = poses.shape[0]
    res = nh_orca(
        poses, np.zeros((n, 2)), np.tile([[0.1, 0.0]], (n, 1)), epuck, dt=DT, obstacles=box
    )
    gap = box.distance(poses[:, :2]) - epuck.radius
    eps_max = epuck.max_tracking_error
    expect = np.where(gap > 0, np.minimum(0.5 * gap, eps_max), eps_max)
    np.testing.assert_allclose(res.eps, expect, atol=1e-15)
    assert res.eps[0] == pytest.approx(0.005) and res.eps[2] == pytest.approx(0.0005)
    assert res.eps[3] == eps_max and res.eps[4] == eps_max  # far away; overlapping
    # robot 0 drives at the box face: it does not move into it
    assert res.holonomic[0, 0] <= 1e-12
