"""Shortest paths around inflated static obstacles (planner.pathing).

Hand-computed paths use the geometry of the module docstring: with quad_segs = 2 a right-angled
corner (and each quarter of a wall's end cap) is inflated by three waypoints 45 degrees apart on
a circle of radius R = clearance / cos(22.5 deg) + margin about the corner, so a path round it
runs along chords of length 2 R sin(22.5 deg).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import shapely
from shapely.geometry import LineString, Point, Polygon

from planner.control import preferred_velocity
from planner.pathing import AT_WAYPOINT, Paths

RADIUS = 0.045  # e-puck body radius, m
CLEARANCE = RADIUS + 0.01  # + eps_max
HALF = (0.75, 0.75)
MARGIN = 1e-3
R = CLEARANCE / math.cos(math.pi / 8) + MARGIN  # waypoint radius about a corner
CHORD = 2 * R * math.sin(math.pi / 8)  # between neighbouring waypoints of a corner
S45 = R / math.sqrt(2)  # x and y offset of a 45-degree waypoint
VP, KA, DT = 0.12, 0.1, 0.1

SQUARE = np.array([[-0.1, -0.1], [0.1, -0.1], [0.1, 0.1], [-0.1, 0.1]])
U_SHAPE = np.array(
    [(-0.2, -0.2), (0.2, -0.2), (0.2, 0.2), (0.1, 0.2), (0.1, -0.1), (-0.1, -0.1), (-0.1, 0.2)]
    + [(-0.2, 0.2)]
)
L_SHAPE = np.array([[-0.1, 0.35], [0.4, 0.35], [0.4, 0.6], [0.3, 0.6], [0.3, 0.45], [-0.1, 0.45]])
ARENA_OBSTACLES = [
    np.array([[0.1, -0.1], [0.3, -0.1], [0.3, 0.1], [0.1, 0.1]]),  # pillar
    np.array([[-0.4, -0.5], [-0.4, 0.2]]),  # wall
    L_SHAPE,
    np.array([[-0.6, 0.4], [-0.5, 0.4], [-0.5, 0.5], [-0.6, 0.5]]),
    np.array([[0.2, -0.6], [0.6, -0.35]]),  # a slanted wall
]


def build(obstacles) -> Paths:
    return Paths.build(obstacles, clearance=CLEARANCE, arena_half=HALF)


def length_of(path: np.ndarray) -> float:
    return float(np.sum(np.hypot(*np.diff(path, axis=0).T)))


def geometry(ob: np.ndarray):
    return LineString(ob) if len(ob) == 2 else Polygon(ob)


def free_points(paths: Paths, n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    pts = rng.uniform(-0.72, 0.72, (8 * n, 2))
    return pts[~paths.inside(pts)][:n]


# ------------------------------------------------------------------------------ inflation
def test_inflation_circumscribes_the_round_offset():
    paths = build([SQUARE])
    # right angles: every chord spans 45 degrees, so the distance is exactly c / cos(22.5)
    assert paths.inflation == pytest.approx(CLEARANCE / math.cos(math.pi / 8), rel=1e-12)
    square = Polygon(SQUARE)
    boundary = paths.inflated.boundary
    assert shapely.distance(square, boundary) == pytest.approx(CLEARANCE, rel=1e-9)
    assert shapely.hausdorff_distance(square.exterior, boundary) == pytest.approx(
        paths.inflation, rel=1e-9
    )
    # 3 waypoints per corner, each R from the pillar, none at an edge's middle
    assert paths.vertices.shape == (12, 2)
    d = shapely.distance(square, shapely.points(paths.vertices))
    np.testing.assert_allclose(d, R, rtol=1e-9)
    assert paths.edge_start.shape == (12, 2)
    finer = Paths.build([SQUARE], clearance=CLEARANCE, arena_half=HALF, quad_segs=4)
    assert finer.inflation == pytest.approx(CLEARANCE / math.cos(math.pi / 16), rel=1e-12)
    assert finer.vertices.shape == (20, 2)


def test_inflation_of_acute_and_slanted_shapes_keeps_the_clearance():
    thin = np.array([[0.0, 0.0], [0.4, 0.05], [0.0, 0.12]])  # 17 and 75 degree corners
    slanted = np.array([[-0.5, -0.5], [-0.2, -0.35]])
    paths = build([thin, slanted])
    for ob in (thin, slanted):
        d = shapely.distance(geometry(ob), paths.inflated.boundary)
        assert d >= CLEARANCE * (1 - 1e-9)
    # the correction is tight: some chord sits at exactly the clearance
    assert min(
        shapely.distance(geometry(ob), paths.inflated.boundary) for ob in (thin, slanted)
    ) == pytest.approx(CLEARANCE, rel=1e-9)
    assert paths.inflation > CLEARANCE / math.cos(math.pi / 8)  # GEOS rounded a fillet count


def test_overlapping_inflations_merge_and_lose_the_seam():
    left = np.array([[-0.3, -0.1], [-0.03, -0.1], [-0.03, 0.1], [-0.3, 0.1]])
    right = (left * [-1.0, 1.0])[::-1]  # the mirror image, counter-clockwise again
    paths = build([left, right])  # 0.06 m apart: less than two inflations
    assert paths.inflated.geom_type == "Polygon"
    # 12 waypoints at the outer corners, 4 where the inner corners' fillets start (the
    # rest of those fillets is inside the other's inflation); none in the gap
    assert paths.vertices.shape == (16, 2)
    assert np.all(np.abs(paths.vertices[:, 0]) >= 0.03 - 1e-12)
    assert np.count_nonzero(np.abs(paths.vertices[:, 0]) < 0.25) == 4
    table = paths.for_goals(np.array([[0.0, 0.4]]))
    # straight up is closed: round an end, touching its corners' 45-degree waypoints
    # (direction 36.9 deg from the start, against 38.6 and 39.8 for their neighbours)
    (length,) = table.path_length(np.array([[0.0, -0.4]]), [0])
    expected = 2 * math.hypot(0.3 + S45, 0.3 - S45) + 2 * CHORD + 0.2
    assert length == pytest.approx(expected, rel=1e-12)


def test_clipped_to_the_arena():
    wall = np.array([[-0.9, 0.0], [0.2, 0.0]])  # runs out of the arena on the left
    paths = build([wall])
    assert np.all(np.abs(paths.vertices) <= 0.75)
    assert paths.inflated.bounds[0] == pytest.approx(-0.75)
    # an obstacle wholly outside the arena changes nothing
    paths = build([np.array([[0.9, 0.9], [1.2, 0.9], [1.2, 1.2]])])
    assert paths.vertices.shape == (0, 2) and paths.edge_start.shape == (0, 2)
    robots, goals = np.array([[0.5, 0.5], [-0.2, 0.1]]), np.array([[-0.5, 0.5], [0.3, 0.3]])
    np.testing.assert_array_equal(
        paths.for_goals(goals).preferred_velocity(robots, [0, 1], vp=VP, ka=KA),
        preferred_velocity(robots, goals, vp=VP, ka=KA),
    )


def test_bad_obstacles_are_refused_by_index():
    with pytest.raises(ValueError, match=r"obstacle\[1\].*k >= 2"):
        build([SQUARE, np.array([[0.0, 0.0]])])
    with pytest.raises(ValueError, match=r"obstacle\[0\]: not a simple polygon"):
        build([np.array([[0, 0], [1, 1], [1, 0], [0, 1]]) * 0.2])
    with pytest.raises(ValueError, match=r"obstacle\[0\].*finite"):
        build([np.array([[0.0, 0.0], [np.nan, 1.0]])])
    with pytest.raises(ValueError, match="clearance"):
        Paths.build([SQUARE], clearance=0.0, arena_half=HALF)
    with pytest.raises(ValueError, match="arena_half"):
        Paths.build([SQUARE], clearance=CLEARANCE, arena_half=(0.75,))


def test_both_visibility_tests_agree_with_shapely():
    paths = build(ARENA_OBSTACLES + [U_SHAPE * 0.5 + [0.45, -0.05]])
    rng = np.random.default_rng(2)
    a = rng.uniform(-0.75, 0.75, (3000, 2))
    b = rng.uniform(-0.75, 0.75, (3000, 2))
    solid = paths.inflated
    shapely.prepare(solid)
    # blocked iff the segment's interior meets the inflated obstacles' interior
    lines = shapely.linestrings(np.stack([a, b], axis=1))
    truth = ~shapely.relate_pattern(lines, solid, "T********")
    assert 0.1 < truth.mean() < 0.9
    np.testing.assert_array_equal(paths.visible(a, b), truth)
    v = paths.vertices.shape[0]
    q = free_points(paths, 100, seed=12)
    qi, vi = np.divmod(np.arange(100 * v), v)
    lines = shapely.linestrings(np.stack([q[qi], paths.vertices[vi]], axis=1))
    truth = ~shapely.relate_pattern(lines, solid, "T********")
    np.testing.assert_array_equal(paths.sees_vertex(q[qi], vi), truth)
    np.testing.assert_array_equal(paths.visible(q[qi], paths.vertices[vi]), truth)
    with pytest.raises(ValueError):
        paths.vertices[0, 0] = 1.0  # read-only, like the dataclass


# ------------------------------------------------------------------------------ path lengths
def test_around_a_square_pillar():
    paths = build([SQUARE])
    table = paths.for_goals(np.array([[0.5, 0.0]]))
    start = np.array([[-0.5, 0.0]])
    # the tangent from the start touches the waypoint straight above (or below) the corner:
    # slope 0.1605 / 0.4 beats the 45-degree one's 0.1428 / 0.3572
    expected = 2 * math.hypot(0.4, 0.1 + R) + 0.2
    (length,) = table.path_length(start, [0])
    assert length == pytest.approx(expected, rel=1e-12)
    path = table.path(start[0], 0)
    assert length_of(path) == pytest.approx(expected, rel=1e-12)
    np.testing.assert_allclose(np.abs(path[1:3]), [[0.1, 0.1 + R], [0.1, 0.1 + R]], atol=1e-12)
    # against the exact shortest path round discs of radius c at the corners (tangent + arc
    # + top + arc + tangent): the polygonal inflation is longer by a few mm, never shorter
    to_centre = math.hypot(0.4, 0.1)
    tangent = math.sqrt(to_centre**2 - CLEARANCE**2)
    touch = math.pi + math.atan2(0.1, 0.4) - math.acos(CLEARANCE / to_centre)  # angle at C
    exact = 2 * (tangent + CLEARANCE * (touch - math.pi / 2)) + 0.2
    assert exact == pytest.approx(1.05892, abs=1e-5)
    assert 0.0 < length - exact < 0.004


def test_through_the_gap_between_two_walls():
    left = np.array([[-0.75, 0.0], [-0.1, 0.0]])
    right = np.array([[0.1, 0.0], [0.75, 0.0]])
    paths = build([left, right])
    # round the end cap of the left wall at (-0.1, 0): in at -45 deg, over 0, out at 45
    start, goal = np.array([-0.4, -0.3]), np.array([-0.4, 0.3])
    v_m45 = np.array([-0.1 + S45, -S45])
    expected = 2 * math.hypot(*(start - v_m45)) + 2 * CHORD
    table = paths.for_goals(goal[None])
    assert table.path_length(start[None], [0])[0] == pytest.approx(expected, rel=1e-12)
    np.testing.assert_allclose(
        table.path(start, 0),
        [start, v_m45, [-0.1 + R, 0.0], [-0.1 + S45, S45], goal],
        atol=1e-12,
    )
    # right beside the border the way round the wall's far end lies outside the arena: the
    # path goes through the gap, in at -90 deg (the tangent from far left)
    start, goal = np.array([-0.7, -0.1]), np.array([-0.7, 0.1])
    expected = 2 * math.hypot(*(start - [-0.1, -R])) + 4 * CHORD
    table = paths.for_goals(goal[None])
    assert table.path_length(start[None], [0])[0] == pytest.approx(expected, rel=1e-12)
    assert expected > 1.38  # against 0.2 + 2 R round the cut-off end


def test_out_of_a_concave_u():
    paths = build([U_SHAPE])
    # from inside the pocket (free: |x| < 0.1 - inflation = 0.0405) up the inner face, over
    # the right prong (two corners, three waypoints each), down its outside, round the
    # bottom corner's 45-degree waypoint to the goal below. The left prong is as long.
    table = paths.for_goals(np.array([[0.0, -0.4]]))
    expected = (
        math.hypot(0.1 - R, 0.2)
        + 2 * CHORD
        + 0.1
        + 2 * CHORD
        + 0.4
        + CHORD
        + math.hypot(0.2 + S45, 0.2 - S45)
    )
    (length,) = table.path_length(np.zeros((1, 2)), [0])
    assert length == pytest.approx(expected, rel=1e-12)
    path = table.path(np.zeros(2), 0)
    assert path.shape == (10, 2)
    np.testing.assert_allclose(np.abs(path[1]), [0.1 - R, 0.2], atol=1e-12)
    # no waypoint in the pocket's concave bottom corners
    assert not np.any(np.all(np.abs(paths.vertices - [0.0, -0.1]) < [0.11, 0.06], axis=1))


def test_goal_directly_visible():
    paths = build([SQUARE])
    table = paths.for_goals(np.array([[0.5, 0.4]]))
    start = np.array([[-0.5, 0.4]])
    assert table.path_length(start, [0])[0] == pytest.approx(1.0, abs=1e-15)
    np.testing.assert_array_equal(table.waypoints(start, [0]), [[0.5, 0.4]])
    np.testing.assert_array_equal(table.path(start[0], 0), [[-0.5, 0.4], [0.5, 0.4]])


def test_waypoints_on_either_side_of_a_wall():
    paths = build([np.array([[0.0, -0.3], [0.0, 0.3]])])
    table = paths.for_goals(np.array([[0.25, -0.1]]))
    robots = np.array([[0.3, 0.0], [-0.3, 0.0], [-0.3, 0.28]])
    w = table.waypoints(robots, [0, 0, 0])
    np.testing.assert_array_equal(w[0], [0.25, -0.1])  # same side: the goal itself
    # far side: round the bottom end, first touching the 225-degree waypoint of its cap
    # (direction -53.1 deg from the robot, against -51.4 and -50.2 for its neighbours)
    np.testing.assert_allclose(w[1], [-S45, -0.3 - S45], atol=1e-12)
    # high up, the top end is shorter; with the wall on its right the robot touches the
    # cap's 90-degree waypoint first (direction 15.0 deg, against 13.7 for the 135-degree one)
    np.testing.assert_allclose(w[2], [0.0, 0.3 + R], atol=1e-12)
    v = table.preferred_velocity(robots, [0, 0, 0], vp=VP, ka=KA)
    np.testing.assert_allclose(np.hypot(*v.T), VP, rtol=1e-12)
    np.testing.assert_allclose(v[1] / VP, (w[1] - robots[1]) / np.hypot(*(w[1] - robots[1])))


# ------------------------------------------------------------------------------ free space
def test_every_path_segment_keeps_the_clearance():
    paths = build(ARENA_OBSTACLES)
    originals = [geometry(ob) for ob in ARENA_OBSTACLES]
    goals = free_points(paths, 40, seed=3)
    starts = free_points(paths, 40, seed=4)
    table = paths.for_goals(goals)
    lengths = table.path_length(starts, np.arange(40))
    detours = 0
    for i in range(40):
        path = table.path(starts[i], i)
        assert length_of(path) == pytest.approx(lengths[i], rel=1e-9, abs=1e-12)
        line = LineString(path)
        nearest = min(shapely.distance(line, ob) for ob in originals)
        # the robot's disc stays clear (> radius), with its eps_max too (>= clearance)
        assert nearest > RADIUS
        assert nearest >= CLEARANCE * (1 - 1e-9)
        assert np.all(np.abs(path) <= 0.75)
        detours += path.shape[0] > 2
    assert detours >= 10  # the check saw many paths bend round obstacles


def test_no_nan_on_waypoints_inside_or_at_goals():
    paths = build(ARENA_OBSTACLES)
    goals = free_points(paths, 10, seed=5)
    table = paths.for_goals(goals)
    v_count = paths.vertices.shape[0]
    rng = np.random.default_rng(6)
    band, cores = [], []
    for ob in ARENA_OBSTACLES:  # inside the inflated band and inside the obstacles themselves
        g = geometry(ob)
        ring = g.buffer(0.5 * CLEARANCE).boundary
        at = shapely.line_interpolate_point(ring, rng.random(8), normalized=True)
        band.append(shapely.get_coordinates(at))
        cores.append(np.asarray(g.representative_point().coords))
    n_band = 8 * len(ARENA_OBSTACLES)
    band = np.vstack(band + cores)
    robots = np.vstack([paths.vertices, band, goals, [[0.1, -0.1]]])  # last: a pillar corner
    index = rng.integers(0, 10, robots.shape[0])
    index[v_count + band.shape[0] : -1] = np.arange(10)  # robots on their own goals
    route = table.route(robots, index)
    v = table.preferred_velocity(robots, index, vp=VP, ka=KA)
    assert np.all(np.isfinite(v)) and np.all(np.isfinite(route.waypoint))
    speed = np.hypot(*v.T)
    assert np.all(speed <= VP * (1 + 1e-12))
    on_goal = slice(v_count + band.shape[0], -1)
    np.testing.assert_array_equal(v[on_goal], 0.0)
    inside = paths.inside(robots)
    assert inside[v_count : v_count + band.shape[0]].all() and inside[-1]
    np.testing.assert_array_equal(route.inside, inside)
    # a robot on a waypoint moves on (to the next one), at full speed unless near its goal
    moving = route.length[:v_count] > KA
    assert moving.sum() > v_count // 2
    np.testing.assert_allclose(speed[:v_count][moving], VP, rtol=1e-12)
    assert np.all(np.hypot(*(route.waypoint[:v_count] - paths.vertices).T) > AT_WAYPOINT)
    # robots inside are led out: a small step along v_pref moves them away from the obstacle
    solid = shapely.unary_union([geometry(ob) for ob in ARENA_OBSTACLES])
    rows = v_count + np.arange(n_band)
    step = robots[rows] + 0.005 * v[rows] / speed[rows, None]
    before = shapely.distance(solid, shapely.points(robots[rows]))
    after = shapely.distance(solid, shapely.points(step))
    assert np.all(after > before)
    assert np.all(speed[rows] > 0.5 * VP)


def test_equal_to_eq5_without_obstacles():
    paths = Paths.build([], clearance=CLEARANCE, arena_half=HALF)
    rng = np.random.default_rng(7)
    goals = rng.uniform(-0.7, 0.7, (50, 2))
    robots = np.vstack([rng.uniform(-0.7, 0.7, (49, 2)), goals[:1] + [KA / 3, 0.0], goals[2:3]])
    index = rng.integers(0, 50, 51)
    index[-2:] = [0, 2]
    table = paths.for_goals(goals)
    expected = preferred_velocity(robots, goals[index], vp=VP, ka=KA)
    np.testing.assert_array_equal(table.preferred_velocity(robots, index, vp=VP, ka=KA), expected)
    np.testing.assert_array_equal(table.waypoints(robots, index), goals[index])
    np.testing.assert_array_equal(
        paths.preferred_velocity(robots, goals[index], vp=VP, ka=KA), expected
    )
    # with obstacles, robots that see their goal get exactly eq. 5 too
    paths = build(ARENA_OBSTACLES)
    robots = free_points(paths, 60, seed=8)
    goals = free_points(paths, 60, seed=9)
    table = paths.for_goals(goals)
    route = table.route(robots, np.arange(60))
    sees = route.direct & ~route.inside
    assert 10 < sees.sum() < 60
    v = table.preferred_velocity(robots, np.arange(60), vp=VP, ka=KA)
    np.testing.assert_array_equal(
        v[sees], preferred_velocity(robots[sees], goals[sees], vp=VP, ka=KA)
    )


def test_moving_goal_fallback_equals_the_goal_table():
    paths = build(ARENA_OBSTACLES)
    robots = free_points(paths, 80, seed=10)
    targets = free_points(paths, 80, seed=11)
    table = paths.for_goals(targets)
    np.testing.assert_allclose(
        paths.preferred_velocity(robots, targets, vp=VP, ka=KA),
        table.preferred_velocity(robots, np.arange(80), vp=VP, ka=KA),
        rtol=0,
        atol=1e-15,
    )


# ------------------------------------------------------------------------------ closed loop
def integrate(table, start, goal_index, steps):
    p = np.array([start], dtype=np.float64)
    trajectory = [p[0].copy()]
    for k in range(steps):
        v = table.preferred_velocity(p, [goal_index], vp=VP, ka=KA)
        assert np.all(np.isfinite(v))
        p = p + DT * v
        trajectory.append(p[0].copy())
        if np.hypot(*(p[0] - table.targets[goal_index])) < 0.01:
            return np.array(trajectory), (k + 1) * DT
    return np.array(trajectory), math.inf


def test_closed_loop_from_behind_a_wall():
    wall = np.array([[-0.3, 0.0], [0.3, 0.0]])
    paths = build([wall])
    start, goal = np.array([0.1, -0.3]), np.array([0.05, 0.3])
    table = paths.for_goals(goal[None])
    # round the right end cap: in at -45 deg, over 0 deg, out at 45 deg
    shortest = (
        math.hypot(*(start - [0.3 + S45, -S45]))
        + 2 * CHORD
        + math.hypot(*([0.3 + S45, S45] - goal))
    )
    assert table.path_length(start[None], [0])[0] == pytest.approx(shortest, rel=1e-12)
    trajectory, arrival = integrate(table, start, 0, 400)
    # eq. 5 inside Ka: the distance shrinks by (1 - Vp dt / Ka) per tick from Ka to 0.01 m
    slowdown = DT * math.ceil(math.log(0.01 / KA) / math.log(1 - VP * DT / KA))
    assert arrival <= 1.05 * shortest / VP + slowdown
    assert arrival >= (shortest - KA) / VP  # no shortcut through the wall
    assert shapely.distance(LineString(trajectory), LineString(wall)) >= CLEARANCE * (1 - 1e-9)


def test_closed_loop_through_the_typical_arena():
    paths = build(ARENA_OBSTACLES)
    originals = shapely.unary_union([geometry(ob) for ob in ARENA_OBSTACLES])
    goals = np.array([[0.6, 0.5], [-0.65, -0.6], [0.0, 0.0]])
    table = paths.for_goals(goals)
    starts = np.array([[0.3, -0.3], [-0.3, 0.5], [-0.6, 0.0]])
    for i in range(3):
        shortest = table.path_length(starts[i : i + 1], [i])[0]
        trajectory, arrival = integrate(table, starts[i], i, 600)
        slowdown = DT * math.ceil(math.log(0.01 / KA) / math.log(1 - VP * DT / KA))
        assert arrival <= 1.05 * shortest / VP + slowdown
        assert shapely.distance(LineString(trajectory), originals) >= CLEARANCE * (1 - 1e-9)


# ------------------------------------------------------------------------------ odd goals
def test_goal_inside_an_inflated_obstacle_leads_to_the_nearest_free_point():
    paths = build([SQUARE])
    goals = np.array([[0.12, 0.0], [0.0, 0.0], [0.5, 0.5]])  # in the band, in the pillar, free
    table = paths.for_goals(goals)
    np.testing.assert_array_equal(table.goal_inside, [True, True, False])
    np.testing.assert_allclose(table.targets[0], [0.1 + paths.inflation + MARGIN, 0.0])
    assert Point(table.targets[1]).distance(Polygon(SQUARE)) == pytest.approx(
        paths.inflation + MARGIN
    )
    np.testing.assert_array_equal(table.targets[2], goals[2])
    assert np.all(np.isfinite(table.distance))
    start = np.array([-0.5, 0.05])
    trajectory, arrival = integrate(table, start, 0, 400)
    assert arrival < math.inf  # stops at the free point beside the goal
    assert shapely.distance(LineString(trajectory), Polygon(SQUARE)) >= CLEARANCE * (1 - 1e-9)


def test_unreachable_goal_falls_back_to_the_straight_line():
    box_walls = [
        np.array([[-0.3, -0.3], [0.3, -0.3]]),
        np.array([[0.3, -0.3], [0.3, 0.3]]),
        np.array([[0.3, 0.3], [-0.3, 0.3]]),
        np.array([[-0.3, 0.3], [-0.3, -0.3]]),
    ]
    paths = build(box_walls)
    assert len(paths.inflated.interiors) == 1  # the enclosed room is a hole
    goals = np.array([[0.0, 0.0], [0.6, 0.6]])
    table = paths.for_goals(goals)
    robots = np.array([[0.6, -0.6], [0.05, 0.05]])  # outside -> room, room -> outside
    index = np.array([0, 1])
    route = table.route(robots, index)
    np.testing.assert_array_equal(route.reachable, [False, False])
    np.testing.assert_array_equal(route.length, [math.inf, math.inf])
    np.testing.assert_array_equal(route.waypoint, goals)
    np.testing.assert_array_equal(
        table.preferred_velocity(robots, index, vp=VP, ka=KA),
        preferred_velocity(robots, goals, vp=VP, ka=KA),
    )
    # inside the room a goal in the room is reached straight, one outside the room is not
    inner = paths.for_goals(np.array([[0.1, -0.1]]))
    assert inner.path_length(np.array([[-0.1, 0.1]]), [0])[0] == pytest.approx(math.hypot(0.2, 0.2))


def test_bad_goal_indices_are_refused():
    table = build([SQUARE]).for_goals(np.array([[0.5, 0.0]]))
    with pytest.raises(ValueError, match="goal_index"):
        table.waypoints(np.zeros((1, 2)), [1])
    with pytest.raises(ValueError, match="one goal index per robot"):
        table.waypoints(np.zeros((2, 2)), [0])
