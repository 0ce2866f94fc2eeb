"""Shortest paths around static obstacles: the preferred velocity of a goal behind an obstacle.

docs/architecture.md section 13: "a goal behind an obstacle is reached: v_pref follows the
shortest path around the inflated obstacles (visibility graph), not the straight line". This
module is the pure geometry of that sentence; ORCA's obstacle half-planes (which keep robots off
the obstacles whatever v_pref says) are elsewhere.

Geometry (all in arena metres, arena frame of section 2)
---------------------------------------------------------
*Obstacles* are (k, 2) vertex arrays, counter-clockwise (either orientation is accepted), as
RVO2's addObstacle; 2 points are a wall segment.

*Inflation.* A robot of radius r keeps its disc ``clearance`` = r + eps_max clear of an obstacle
iff its centre stays outside the obstacle's Minkowski sum with a disc of that radius -- a shape
with round corners. It is approximated by shapely's round-join buffer, with two choices that
make the approximation err on the safe side and stay cheap:

- The buffer distance ``inflation`` is enlarged until the polygon *circumscribes* the round
  corners (every boundary point at least ``clearance`` from the obstacle; GEOS puts the fillet
  vertices on the circle, so its chords would otherwise cut up to clearance (1 - cos) inside).
  With ``quad_segs`` = 2 (45 degree chords) that is clearance / cos(22.5 deg): the chords touch
  the clearance circle at their middles, their ends stand 8 % (4.5 mm for the e-puck) beyond.
- Mitre joins were not chosen: a mitre corner sticks out by clearance (sqrt(2) - 1) at a right
  angle and up to the mitre limit at acute ones, which lengthens every path round a corner and
  can close gaps between obstacles that a robot fits through. Round joins with 2 chords per
  quarter turn cost 3 vertices per right-angled corner instead of 1; the per-tick cost grows
  with the edge count, and stays at a few ms (see :meth:`GoalPaths.waypoints`).

Overlapping inflated obstacles are merged (unary union; a closed-off pocket becomes a hole).

*Visibility graph.* Waypoints are the vertices of the obstacles inflated by ``inflation +
margin`` (same construction, ``margin`` 1 mm further out) where the inflated obstacle is convex,
i.e. where free space is reflex -- the only corners a shortest path bends at -- and that lie in
the arena box ``|x| <= arena_half``. A robot standing on a waypoint is outside the inflated
obstacle by the margin, not touching it. A segment is *visible* iff it does not cross the
interior of the ``inflation``-inflated obstacles. Two tests, both exact up to rounding:

- any segment (:meth:`Paths.visible`, robot to goal): against all E edges at once, blocked
  where the segment's interior meets a closed edge while its end points lie strictly on either
  side of the edge's line (conservative when a segment grazes a vertex exactly; it catches a
  segment that enters and leaves exactly through two vertices);
- a point to a waypoint (:meth:`Paths.sees_vertex`), O(log E): each waypoint's *view* is
  precomputed -- the angles to all edge end points cut the circle into intervals within which
  the nearest edge along a ray is always the same one -- and a point sees the waypoint iff it
  lies on the waypoint's side of the nearest edge in its direction.

Vertex-to-vertex shortest distances come from scipy.sparse.csgraph.dijkstra over the pairs that
see each other, once per obstacle set (:meth:`Paths.build`).

*Goals* (:meth:`Paths.for_goals`, once per goal set): the shortest distance from every waypoint
to every goal, min over the waypoints u that see the goal of |goal - u| + graph(u, v), as an
(m, V) table.

*Per tick* (:meth:`GoalPaths.route`, vectorised over robots, no loop): the goal itself when the
straight segment is visible, else, among the waypoints v the robot sees, the one minimising
|p - v| + dist(v, goal) (a lower bound of the path through v: the waypoints are tested in that
order, 4 per robot, then twice as many per round for robots that have seen none yet). A robot
at (within 0.1 um of) a waypoint skips it, which makes the next waypoint of the path the choice.

Special cases, none of which gives a NaN
-----------------------------------------
- A robot *inside* the inflated obstacles (pushed there by a neighbour, or tracker noise) is
  routed from its *exit point*, the nearest free point (on the margin-inflated boundary); its
  v_pref points halfway between the way out (to the exit point) and the path direction there,
  so it leaves the band while making progress instead of stepping sideways first.
- A *goal inside* an inflated obstacle (goals are kept out of them elsewhere; this must not
  crash) is replaced by its exit point: robots assigned to it are led to, and stop at, the free
  point nearest to it (``GoalPaths.targets``, ``GoalPaths.goal_inside``).
- A goal *unreachable* from a robot (enclosed pocket, or the arena cut in two): no path exists;
  v_pref is eq. 5 along the straight line as without obstacles (the avoidance keeps the robot
  off the obstacle) and :meth:`GoalPaths.path_length` is inf.

Preferred velocity: eq. 5 (``planner.control.preferred_velocity``, identical numbers) when the
waypoint is the goal; towards an intermediate waypoint, Vp min(1, L / Ka) along the segment,
with L the remaining path length -- full speed through the corners (L > Ka), and the same speed
as eq. 5 where the waypoint becomes the goal (L = d there), so the speed has no step.

Goals that move every tick (animations with obstacles, rare): :meth:`Paths.preferred_velocity`
takes per-robot targets, gives the robots that see their target eq. 5 at once and builds the
goal table only for the targets of the others, so the per-tick cost grows with the number of
blocked robots (about one ``for_goals`` of that many goals).

Use::

    paths = Paths.build(obstacles, clearance=robot.radius + robot.max_tracking_error,
                        arena_half=half_extent)                # once per obstacle set
    table = paths.for_goals(goals.positions)                    # when the goals change
    v_pref = table.preferred_velocity(positions, goal_index,    # every tick
                                      vp=robot.preferred_speed, ka=robot.slowdown_distance)
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np
import shapely
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra
from shapely.geometry import LineString, Polygon, box
from shapely.geometry.base import BaseGeometry
from shapely.geometry.polygon import orient

from planner.control import preferred_velocity as straight_preferred_velocity

DEFAULT_MARGIN = 1e-3  # m: waypoints this far outside the inflated obstacles
DEFAULT_QUAD_SEGS = 2  # chords per quarter circle of the round inflation
AT_WAYPOINT = 1e-7  # m: a robot this close to a waypoint has reached it
_FIRST = 4  # waypoints per robot in the first batch of visibility tests (doubling after)
_CHUNK = 1 << 20  # elements of one (segments x edges) block of the visibility test


@dataclass(frozen=True, eq=False)
class Paths:
    """The inflated obstacles and their visibility graph, for one obstacle set.

    obstacles:  the obstacles as given, each (k, 2) float64 m
    clearance:  robot radius + eps_max, m: the distance the robot's centre keeps from obstacles
    arena_half: (2,) m, arena half extent; waypoints lie in |x| <= arena_half
    inflation:  buffer distance actually used, m (>= clearance: the circumscribing polygon)
    margin:     waypoints lie this far outside the inflated obstacles, m
    inflated:   the merged inflated obstacles, clipped to the arena (for drawing, tests)
    vertices:   (V, 2) m, the waypoints (convex corners of the margin-inflated obstacles)
    graph_distance: (V, V) m, shortest path between waypoints (inf when disconnected)
    edge_start, edge_end: (E, 2) m, the edges a visible segment may not cross: the inflated
                obstacles' rings (obstacle on their left), clipped a clearance beyond the arena
    """

    obstacles: tuple[np.ndarray, ...]
    clearance: float
    arena_half: np.ndarray
    inflation: float
    margin: float
    inflated: BaseGeometry
    vertices: np.ndarray
    graph_distance: np.ndarray
    edge_start: np.ndarray
    edge_end: np.ndarray
    _solid: BaseGeometry = field(repr=False)  # unclipped inflated union (prepared)
    _free: BaseGeometry = field(repr=False)  # arena box minus the margin-inflated union
    _chain: np.ndarray = field(repr=False)  # (W, 2) ring vertices, each ring closed
    _chain_edge: np.ndarray = field(repr=False)  # (W - 1,) bool: chain[k] -> chain[k+1] an edge
    _view_events: np.ndarray = field(repr=False)  # (V (E + 2),) sorted angles + 8 j, rad
    _view_lines: np.ndarray = field(repr=False)  # (V (E + 1), 3) nearest edge's line per interval

    def __post_init__(self) -> None:
        _freeze(self)

    @classmethod
    def build(
        cls,
        obstacles: Sequence[np.ndarray],
        *,
        clearance: float,
        arena_half: np.ndarray | Sequence[float],
        margin: float = DEFAULT_MARGIN,
        quad_segs: int = DEFAULT_QUAD_SEGS,
    ) -> Paths:
        """Inflate, merge and clip the obstacles and build their visibility graph.

        obstacles: sequence of (k, 2) vertex arrays, m (k >= 3 a polygon, k == 2 a wall).
        clearance: robot radius + eps_max, m (> 0). arena_half: (2,) m (> 0).
        margin: m (>= 0). quad_segs: chords per quarter circle (>= 1).
        Raises ValueError naming the obstacle (its index) for a malformed one.
        """
        half = np.asarray(arena_half, dtype=np.float64).reshape(-1)
        if half.shape != (2,) or not np.all(np.isfinite(half)) or np.any(half <= 0):
            raise ValueError(f"arena_half must be two positive numbers (m), got {arena_half!r}")
        if not (math.isfinite(clearance) and clearance > 0):
            raise ValueError(f"clearance must be > 0 m, got {clearance!r}")
        if not (math.isfinite(margin) and margin >= 0):
            raise ValueError(f"margin must be >= 0 m, got {margin!r}")
        if int(quad_segs) < 1:
            raise ValueError(f"quad_segs must be >= 1, got {quad_segs!r}")
        shapes, arrays = [], []
        for i, ob in enumerate(obstacles):
            pts = np.asarray(ob, dtype=np.float64)
            if pts.ndim != 2 or pts.shape[1] != 2 or pts.shape[0] < 2:
                raise ValueError(f"obstacle[{i}]: need a (k, 2) array with k >= 2, got {pts.shape}")
            if not np.all(np.isfinite(pts)):
                raise ValueError(f"obstacle[{i}]: coordinates must be finite")
            geom = LineString(pts) if pts.shape[0] == 2 else Polygon(pts)
            if geom.is_empty or geom.length == 0 or not geom.is_valid:
                why = shapely.is_valid_reason(geom) if not geom.is_empty else "empty"
                raise ValueError(f"obstacle[{i}]: not a simple polygon or wall ({why})")
            shapes.append(geom)
            arrays.append(pts.copy())
        arena = box(-half[0], -half[1], half[0], half[1])
        empty = np.zeros((0, 2))
        if not shapes:
            return cls(
                obstacles=(),
                clearance=float(clearance),
                arena_half=half,
                inflation=float(clearance),
                margin=float(margin),
                inflated=Polygon(),
                vertices=empty,
                graph_distance=np.zeros((0, 0)),
                edge_start=empty,
                edge_end=empty,
                _solid=Polygon(),
                _free=arena,
                _chain=empty,
                _chain_edge=np.zeros(0, dtype=bool),
                _view_events=np.zeros(0),
                _view_lines=np.zeros((0, 3)),
            )
        shapes_arr = np.array(shapes, dtype=object)
        inflation = _circumscribing_distance(shapes_arr, clearance, int(quad_segs))
        solid = shapely.unary_union(shapely.buffer(shapes_arr, inflation, quad_segs=quad_segs))
        outer = shapely.unary_union(
            shapely.buffer(shapes_arr, inflation + margin, quad_segs=quad_segs)
        )
        shapely.prepare(solid)
        # Edges: clipped a little outside the arena, so that parts of walls beyond it add none.
        reach = box(
            -half[0] - clearance, -half[1] - clearance, half[0] + clearance, half[1] + clearance
        )
        rings = _rings(_orient(solid.intersection(reach)))
        edge_start = np.vstack(rings) if rings else empty
        edge_end = np.vstack([np.roll(r, -1, axis=0) for r in rings]) if rings else empty
        # the same edges as one chain of closed rings, for the segment test
        chain = np.vstack([np.vstack([r, r[:1]]) for r in rings]) if rings else empty
        chain_edge = np.ones(max(chain.shape[0] - 1, 0), dtype=bool)
        ends_of_rings = np.cumsum([r.shape[0] + 1 for r in rings], dtype=np.int64)
        chain_edge[ends_of_rings[:-1] - 1] = False

        vertices = np.vstack([_convex_vertices(r) for r in _rings(_orient(outer))] or [empty])
        keep = np.all(np.abs(vertices) <= half, axis=1)
        keep &= ~shapely.contains_xy(solid, vertices[:, 0], vertices[:, 1])
        vertices = vertices[keep]
        view_events, view_lines = _views(vertices, edge_start, edge_end)
        v = vertices.shape[0]
        graph_distance = np.zeros((v, v))
        if v:
            i, j = np.triu_indices(v, k=1)
            view = (vertices, view_events, view_lines)
            # both ways, so that a pair on the edge of visibility counts only when it is clear
            vis = _sees(vertices[i], j, *view) & _sees(vertices[j], i, *view)
            i, j = i[vis], j[vis]
            w = np.hypot(*(vertices[i] - vertices[j]).T)
            # csgraph takes an explicit 0 for no edge; coincident vertices get a tiny weight
            graph = csr_matrix((np.maximum(w, 1e-15), (i, j)), shape=(v, v))
            graph_distance = dijkstra(graph, directed=False)
        return cls(
            obstacles=tuple(arrays),
            clearance=float(clearance),
            arena_half=half,
            inflation=float(inflation),
            margin=float(margin),
            inflated=solid.intersection(arena),
            vertices=vertices,
            graph_distance=graph_distance,
            edge_start=edge_start,
            edge_end=edge_end,
            _solid=solid,
            _free=arena.difference(outer),
            _chain=chain,
            _chain_edge=chain_edge,
            _view_events=view_events,
            _view_lines=view_lines,
        )

    # ------------------------------------------------------------------------------ queries
    def visible(self, starts: np.ndarray, ends: np.ndarray) -> np.ndarray:
        """(n,) bool: segment starts[i] -> ends[i] ((n, 2) m each) does not meet the interior
        of the inflated obstacles (touching their boundary is allowed)."""
        a = np.asarray(starts, dtype=np.float64).reshape(-1, 2)
        b = np.asarray(ends, dtype=np.float64).reshape(-1, 2)
        if a.shape != b.shape:
            raise ValueError(f"starts and ends must both be (n, 2), got {a.shape}, {b.shape}")
        return _clear(a, b, self._chain, self._chain_edge) & ~self.inside(a) & ~self.inside(b)

    def sees_vertex(self, points: np.ndarray, vertex: np.ndarray) -> np.ndarray:
        """(n,) bool: points (n, 2) m see waypoint ``vertex`` (n,) int (the segment between them
        is visible), from the waypoints' precomputed views: O(log E) per pair."""
        q = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        j = np.asarray(vertex, dtype=np.int64).reshape(-1)
        return _sees(q, j, self.vertices, self._view_events, self._view_lines)

    def inside(self, points: np.ndarray) -> np.ndarray:
        """(n,) bool: points (n, 2) m strictly inside the inflated obstacles."""
        pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        if self._solid.is_empty or pts.shape[0] == 0:
            return np.zeros(pts.shape[0], dtype=bool)
        return shapely.contains_xy(self._solid, pts[:, 0], pts[:, 1])

    def exit_points(self, points: np.ndarray) -> np.ndarray:
        """(n, 2) m: the nearest free point (outside the margin-inflated obstacles, in the
        arena) to each of points (n, 2); a free point is its own. Without free space, the
        points themselves."""
        pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        if self._free.is_empty or pts.shape[0] == 0:
            return pts.copy()
        lines = shapely.shortest_line(self._free, shapely.points(pts))
        return shapely.get_coordinates(lines).reshape(-1, 2, 2)[:, 0]

    def for_goals(self, goals: np.ndarray) -> GoalPaths:
        """The shortest-path table for a goal set, goals (m, 2) m: m V view look-ups and an
        (m, V, V) min-plus product (V waypoints), once per step, not per tick."""
        g = np.asarray(goals, dtype=np.float64).reshape(-1, 2)
        if not np.all(np.isfinite(g)):
            raise ValueError("goals must be finite")
        inside = self.inside(g)
        targets = g.copy()
        if inside.any():
            targets[inside] = self.exit_points(g[inside])
        m, v = targets.shape[0], self.vertices.shape[0]
        if v == 0 or m == 0:
            distance = np.full((m, v), np.inf)
        else:
            gi, vi = np.divmod(np.arange(m * v), v)
            seen = self.sees_vertex(targets[gi], vi)
            direct = np.full(m * v, np.inf)
            direct[seen] = np.hypot(*(targets[gi[seen]] - self.vertices[vi[seen]]).T)
            direct = direct.reshape(m, v)
            # distance[j, v] = min_u direct[j, u] + graph[u, v], in blocks of goals
            distance = np.empty((m, v))
            step = max(1, _CHUNK // (v * v))
            for s in range(0, m, step):
                block = direct[s : s + step, :, None] + self.graph_distance[None, :, :]
                distance[s : s + step] = block.min(axis=1)
        return GoalPaths(self, g, targets, inside, distance)

    def preferred_velocity(
        self, positions: np.ndarray, targets: np.ndarray, *, vp: float, ka: float
    ) -> np.ndarray:
        """v_pref (n, 2) m/s for robots at positions (n, 2) m with per-robot targets (n, 2) m
        that change every tick (the fallback for moving goals; module docstring): eq. 5 for
        robots that see their target, a goal table only for the targets of the others."""
        p = np.asarray(positions, dtype=np.float64).reshape(-1, 2)
        t = np.asarray(targets, dtype=np.float64).reshape(-1, 2)
        if p.shape != t.shape:
            raise ValueError(f"positions and targets must both be (n, 2), got {p.shape}, {t.shape}")
        if self.edge_start.shape[0] == 0:
            return straight_preferred_velocity(p, t, vp=vp, ka=ka)
        easy = self.visible(p, t)
        out = np.empty_like(p)
        out[easy] = straight_preferred_velocity(p[easy], t[easy], vp=vp, ka=ka)
        hard = np.flatnonzero(~easy)
        if hard.size:
            table = self.for_goals(t[hard])
            out[hard] = table.preferred_velocity(p[hard], np.arange(hard.size), vp=vp, ka=ka)
        return out


class Route(NamedTuple):
    """Where each robot heads this tick (all (n,) or (n, 2), one row per robot).

    waypoint:  (n, 2) m, the next point of the path (the target when it is in sight)
    start:     (n, 2) m, where the path starts: the robot's position, or its exit point
               when it is inside an inflated obstacle
    length:    (n,) m, remaining path length from the robot (inf when unreachable)
    direct:    (n,) bool, the waypoint is the target
    inside:    (n,) bool, the robot is inside an inflated obstacle
    reachable: (n,) bool, a path exists (else the waypoint is the target, straight)
    """

    waypoint: np.ndarray
    start: np.ndarray
    length: np.ndarray
    direct: np.ndarray
    inside: np.ndarray
    reachable: np.ndarray


@dataclass(frozen=True, eq=False)
class GoalPaths:
    """Shortest paths to one goal set (from :meth:`Paths.for_goals`).

    goals:       (m, 2) m, as given
    targets:     (m, 2) m, the goals, except that a goal inside an inflated obstacle is
                 replaced by its nearest free point (robots are led there)
    goal_inside: (m,) bool, which goals were inside
    distance:    (m, V) m, shortest path length from each waypoint to each target (inf:
                 unreachable)
    """

    paths: Paths
    goals: np.ndarray
    targets: np.ndarray
    goal_inside: np.ndarray
    distance: np.ndarray

    def __post_init__(self) -> None:
        _freeze(self)

    def route(self, positions: np.ndarray, goal_index: np.ndarray) -> Route:
        """The next waypoint of robots at positions (n, 2) m towards targets[goal_index]
        ((n,) int in [0, m)), vectorised over robots (module docstring)."""
        p = np.asarray(positions, dtype=np.float64).reshape(-1, 2)
        gi = np.asarray(goal_index, dtype=np.int64).reshape(-1)
        if gi.shape[0] != p.shape[0]:
            raise ValueError(f"need one goal index per robot, got {gi.shape[0]} for {p.shape[0]}")
        m = self.targets.shape[0]
        if gi.size and (gi.min() < 0 or gi.max() >= m):
            raise ValueError(f"goal_index must lie in [0, {m}), got {gi.min()}..{gi.max()}")
        paths = self.paths
        t = self.targets[gi]
        inside = paths.inside(p)
        start = p.copy()
        if inside.any():
            start[inside] = paths.exit_points(p[inside])
        direct = _clear(start, t, paths._chain, paths._chain_edge)  # both ends are free
        waypoint = t.copy()
        length = np.hypot(*(t - start).T)
        reachable = direct.copy()
        blocked = np.flatnonzero(~direct)
        verts = paths.vertices
        if blocked.size and verts.shape[0]:
            sb = start[blocked]
            to_vertex = np.hypot(
                sb[:, None, 0] - verts[None, :, 0], sb[:, None, 1] - verts[None, :, 1]
            )
            cost = to_vertex + self.distance[gi[blocked]]
            cost[to_vertex < AT_WAYPOINT] = np.inf  # reached: the next waypoint is the choice
            choice = _best_seen(paths, sb, cost)
            ok = choice >= 0
            best = cost[np.arange(blocked.size), choice]
            rows = blocked[ok]
            waypoint[rows] = verts[choice[ok]]
            length[rows] = best[ok]
            reachable[rows] = True
        length = np.where(reachable, length, np.inf)
        length = length + np.where(inside, np.hypot(*(start - p).T), 0.0)
        return Route(waypoint, start, length, direct, inside, reachable)

    def waypoints(self, positions: np.ndarray, goal_index: np.ndarray) -> np.ndarray:
        """(n, 2) m: each robot's next waypoint (see :meth:`route`)."""
        return self.route(positions, goal_index).waypoint

    def path_length(self, positions: np.ndarray, goal_index: np.ndarray) -> np.ndarray:
        """(n,) m: length of the shortest path from each robot to its target (inf when none)."""
        return self.route(positions, goal_index).length

    def preferred_velocity(
        self, positions: np.ndarray, goal_index: np.ndarray, *, vp: float, ka: float
    ) -> np.ndarray:
        """(n, 2) m/s: v_pref along the path (module docstring). vp: Vp m/s, ka: Ka m.

        Equal to planner.control.preferred_velocity(positions, targets) for every robot that
        is in free space and sees its target (all of them without obstacles)."""
        if not (vp > 0 and ka > 0):
            raise ValueError(f"need Vp > 0 and Ka > 0 (got Vp={vp}, Ka={ka})")
        p = np.asarray(positions, dtype=np.float64).reshape(-1, 2)
        r = self.route(p, goal_index)
        out = np.empty_like(p)
        straight = (r.direct & ~r.inside) | ~r.reachable
        out[straight] = straight_preferred_velocity(p[straight], r.waypoint[straight], vp=vp, ka=ka)
        via = ~straight
        if via.any():
            onward = _unit(r.waypoint[via] - r.start[via])
            out_of = _unit(r.start[via] - p[via])  # zero for robots in free space
            heading = _unit(onward + out_of)
            # onward + out_of cancel only if the path led back in, which a visible segment
            # from the exit point cannot; fall back to the way out all the same
            lost = ~np.any(heading != 0.0, axis=1)
            heading[lost] = out_of[lost]
            speed = vp * np.minimum(1.0, r.length[via] / ka)
            out[via] = heading * speed[:, None]
        return out

    def path(self, position: np.ndarray, goal: int) -> np.ndarray:
        """(k, 2) m: the whole path of one robot, from its position (and exit point, when it
        is inside an inflated obstacle) through the waypoints to its target; just the straight
        line when the target is unreachable. For tests and drawing (a Python loop over the
        waypoints, not for the control tick)."""
        here = np.asarray(position, dtype=np.float64).reshape(1, 2)
        idx = np.array([int(goal)])
        points = [here[0].copy()]
        for _ in range(self.paths.vertices.shape[0] + 2):
            r = self.route(here, idx)
            if r.inside[0]:
                points.append(r.start[0].copy())
            points.append(r.waypoint[0].copy())
            if r.direct[0] or not r.reachable[0]:
                break
            here = r.waypoint.copy()
        return np.array(points)


# ------------------------------------------------------------------------------------ helpers
def standing_robot_obstacles(
    positions: np.ndarray,
    *,
    radius: float,
    eps_max: float,
    obstacles: Sequence[np.ndarray] = (),
    quad_segs: int = DEFAULT_QUAD_SEGS,
    slack: float = 5e-3,
) -> list[np.ndarray]:
    """Path obstacles for robots that stand (failed, or lost with their goal dropped).

    NH-ORCA keeps a driving robot's centre 2 (radius + eps_max) from a standing one, and
    radius + eps_max from a polygon. A v_pref straight through a gap that this closes ends in
    a local minimum: the two half-planes of the gap's sides leave only velocities that back
    out (campaign default seed 0 episode 11: a robot stood 27 s between two failed robots
    0.21 m apart, its goal 0.2 m beyond). A lone standing robot is a convex disc NH-ORCA
    slides round, so only the robots that close a gap become path obstacles: the paths' cost
    grows with the cube of their edges (:func:`_views`), and a lost robot moves its disc.

    positions: (k, 2) m, the standing robots. radius, eps_max: m, the robot's (Table I).
    obstacles: the static polygons ((j, 2) m each). A standing robot closes a gap with another
    whose centre is closer than 4 (radius + eps_max) + ``slack``, or with a polygon closer than
    3 (radius + eps_max) + ``slack``. Returns, for :meth:`Paths.build` with clearance
    radius + eps_max:

    - each such robot a regular octagon whose inflation reaches 2 (radius + eps_max) - 3 mm at
      most (its edges' middles 7 mm less), so that a goal kept min_goal_spacing =
      2 (radius + eps_max) from it (the goal generator's rule) is never inside (it would then
      be replaced by an exit point); the path is up to ~10 mm optimistic there, NH-ORCA's
      constraint is the hard one;
    - a wall across every such gap (centre to centre, or centre to the polygon's nearest
      point): the octagons alone would leave it open by the optimism above.
    """
    pts = np.asarray(positions, dtype=np.float64).reshape(-1, 2)
    pts = pts[np.all(np.isfinite(pts), axis=1)]
    if pts.shape[0] == 0:
        return []
    enlarged = radius + eps_max
    walls: list[np.ndarray] = []
    closing = np.zeros(pts.shape[0], dtype=bool)
    if pts.shape[0] > 1:
        i, j = np.triu_indices(pts.shape[0], k=1)
        gap = np.hypot(*(pts[i] - pts[j]).T)
        near = (gap < 4.0 * enlarged + slack) & (gap > 1e-6)
        walls += [np.vstack([pts[a], pts[b]]) for a, b in zip(i[near], j[near], strict=True)]
        closing[i[near]] = closing[j[near]] = True
    if len(obstacles):
        shapes = np.array(
            [LineString(o) if len(o) == 2 else Polygon(o) for o in map(np.asarray, obstacles)],
            dtype=object,
        )
        points = shapely.points(pts)
        d = shapely.distance(points[:, None], shapes[None, :])  # (k, j)
        for a, b in zip(*np.nonzero(d < 3.0 * enlarged + slack), strict=True):
            near_point = np.asarray(shapely.shortest_line(points[a], shapes[b]).coords)[-1]
            if np.hypot(*(near_point - pts[a])) > 1e-9:
                walls.append(np.vstack([pts[a], near_point]))
                closing[a] = True
    # the octagon's corners are inflated by one chord each, at the buffer distance Paths.build
    # uses for clearance = enlarged (the circumscribing distance); its farthest points lie
    # sqrt(R^2 + d^2 + 2 R d cos(22.5 deg)) from the centre
    d = enlarged / math.cos(math.pi / (4 * quad_segs))
    reach = 2.0 * enlarged - 3e-3
    c = math.cos(math.pi / 8)
    circum = -d * c + math.sqrt(d * d * c * c - (d * d - reach * reach))
    angle = np.arange(8) * (2 * math.pi / 8)
    ring = circum * np.column_stack([np.cos(angle), np.sin(angle)])
    return [p + ring for p in pts[closing]] + walls


def _circumscribing_distance(shapes: np.ndarray, clearance: float, quad_segs: int) -> float:
    """The buffer distance whose round-join polygons keep every boundary point >= clearance
    from their obstacle. GEOS places fillet vertices on the circle and the chords' angles do
    not depend on the distance, so the chord midpoints scale with it: one correction of
    clearance / cos(pi / (4 quad_segs)) by the measured shortfall is exact."""
    distance = clearance / math.cos(math.pi / (4 * quad_segs))
    for _ in range(3):
        rings = shapely.boundary(shapely.buffer(shapes, distance, quad_segs=quad_segs))
        closest = float(np.min(shapely.distance(shapes, rings)))
        if closest >= clearance * (1 - 1e-12):
            break
        distance *= clearance / closest * (1 + 1e-12)
    return distance


def _orient(geom: BaseGeometry) -> list[Polygon]:
    """The polygons of geom, exteriors counter-clockwise and holes clockwise, so that the
    obstacle lies to the left of every ring."""
    out = []
    for part in shapely.get_parts(geom):
        if isinstance(part, Polygon) and not part.is_empty:
            out.append(orient(part, sign=1.0))
    return out


def _rings(polygons: list[Polygon]) -> list[np.ndarray]:
    """Each ring of the polygons as (k, 2) vertices without the closing repeat."""
    rings = []
    for poly in polygons:
        for ring in (poly.exterior, *poly.interiors):
            xy = np.asarray(ring.coords, dtype=np.float64)[:-1, :2]
            if xy.shape[0] >= 3:
                rings.append(xy)
    return rings


def _convex_vertices(ring: np.ndarray) -> np.ndarray:
    """The vertices of a ring (obstacle to its left) where it turns left: convex corners of
    the obstacle, reflex corners of free space."""
    before = ring - np.roll(ring, 1, axis=0)
    after = np.roll(ring, -1, axis=0) - ring
    cross = before[:, 0] * after[:, 1] - before[:, 1] * after[:, 0]
    norm = np.hypot(*before.T) * np.hypot(*after.T)
    return ring[cross > 1e-9 * np.maximum(norm, 1e-300)]


def _clear(a: np.ndarray, b: np.ndarray, chain: np.ndarray, chain_edge: np.ndarray) -> np.ndarray:
    """(n,) bool: segment a[i] -> b[i] ((n, 2) each) crosses no edge chain[k] -> chain[k+1]
    (where chain_edge[k]) into an obstacle: blocked where the closed edge meets the segment's
    line while a and b lie strictly on either side of the edge's line. The side of every chain
    vertex against each segment's line is one (n, W) block; the few edges that straddle a
    line are then tested against the segment. Blocks of at most _CHUNK pairs."""
    n, w = a.shape[0], chain.shape[0]
    out = np.ones(n, dtype=bool)
    if n == 0 or w == 0:
        return out
    step = max(1, _CHUNK // w)
    for s in range(0, n, step):
        pa, pb = a[s : s + step], b[s : s + step]
        d = pb - pa
        c0 = (d[:, 0] * pa[:, 1] - d[:, 1] * pa[:, 0])[:, None]
        side = d[:, 0, None] * chain[None, :, 1] - d[:, 1, None] * chain[None, :, 0] - c0
        straddle = (side[:, :-1] * side[:, 1:] <= 0.0) & chain_edge[None, :]
        rows, cols = np.nonzero(straddle)
        if rows.size == 0:
            continue
        ea, ed = chain[cols], chain[cols + 1] - chain[cols]
        qa, qb = pa[rows] - ea, pb[rows] - ea
        t1 = ed[:, 0] * qa[:, 1] - ed[:, 1] * qa[:, 0]
        t2 = ed[:, 0] * qb[:, 1] - ed[:, 1] * qb[:, 0]
        hit = t1 * t2 < 0.0
        out[s + rows[hit]] = False
    return out


def _views(points: np.ndarray, ea: np.ndarray, eb: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """What each of points (P, 2) sees, for O(log E) visibility queries (:func:`_sees`).

    The angles from a point to all edge end points cut the circle into intervals in which a
    ray from the point crosses the same edges in the same order (edges do not cross), so the
    nearest one, found with a ray at the interval's middle, is the nearest for every ray in
    it. Returns the sorted angles per point with -pi and pi added, offset by 8 j for point j
    and flattened ((P (E + 2),) rad: one searchsorted serves all points), and per interval
    the nearest edge's line (a, b, c), (P (E + 1), 3), scaled so that a x + b y + c >= 0 on
    the point's side ((0, 0, 1) where the rays meet no edge)."""
    p_count, e = points.shape[0], ea.shape[0]
    events = np.empty((p_count, e + 2))
    lines = np.zeros((p_count, e + 1, 3))
    lines[:, :, 2] = 1.0
    if e == 0 or p_count == 0:
        events[:, 0], events[:, 1:] = -np.pi, np.pi
        offset = 8.0 * np.arange(p_count)[:, None]
        return (events + offset).ravel(), lines.reshape(-1, 3)
    ed = eb - ea
    # edge lines: ed x (q - ea) = ed_x q_y - ed_y q_x - (ed_x ea_y - ed_y ea_x)
    coef = np.column_stack([-ed[:, 1], ed[:, 0], ed[:, 1] * ea[:, 0] - ed[:, 0] * ea[:, 1]])
    step = max(1, _CHUNK // ((e + 1) * e))
    for s in range(0, p_count, step):
        p = points[s : s + step]
        wx = ea[None, :, 0] - p[:, None, 0]  # (P, E) edge starts from the point
        wy = ea[None, :, 1] - p[:, None, 1]
        ang = np.sort(np.arctan2(wy, wx), axis=1)
        ev = np.concatenate(
            [np.full((p.shape[0], 1), -np.pi), ang, np.full((p.shape[0], 1), np.pi)], axis=1
        )
        events[s : s + step] = ev
        mid = 0.5 * (ev[:, :-1] + ev[:, 1:])  # (P, E + 1)
        ux, uy = np.cos(mid)[:, :, None], np.sin(mid)[:, :, None]
        # ray p + r u against edge ea + t ed (Cramer): den = u x ed, r = w x ed / den,
        # t = w x u / den
        den = ux * ed[None, None, :, 1] - uy * ed[None, None, :, 0]  # (P, E + 1, E)
        r_num = (wx * ed[None, :, 1] - wy * ed[None, :, 0])[:, None, :]
        t_num = wx[:, None, :] * uy - wy[:, None, :] * ux
        with np.errstate(divide="ignore", invalid="ignore"):
            r = r_num / den
            t = t_num / den
        hits = (den != 0.0) & (r > 0.0) & (t >= 0.0) & (t <= 1.0)
        r = np.where(hits, r, np.inf)
        first = np.argmin(r, axis=2)  # (P, E + 1)
        seen = np.isfinite(np.take_along_axis(r, first[:, :, None], axis=2)[:, :, 0])
        line = coef[first]  # (P, E + 1, 3)
        own = line[..., 0] * p[:, None, 0] + line[..., 1] * p[:, None, 1] + line[..., 2]
        line = line * np.where(own < 0.0, -1.0, 1.0)[..., None]
        lines[s : s + step] = np.where(seen[..., None], line, lines[s : s + step])
    offset = 8.0 * np.arange(p_count)[:, None]
    return (events + offset).ravel(), lines.reshape(-1, 3)


def _sees(
    q: np.ndarray, j: np.ndarray, vertices: np.ndarray, events: np.ndarray, lines: np.ndarray
) -> np.ndarray:
    """(n,) bool: point q[i] sees vertices[j[i]]: it lies on the vertex's side of the nearest
    edge in its direction (on that edge's line counts as seen: touching is not crossing)."""
    n, v = q.shape[0], vertices.shape[0]
    if n == 0 or v == 0:
        return np.ones(n, dtype=bool)
    per = lines.shape[0] // v  # E + 1 intervals per vertex
    w = vertices[j]
    alpha = np.arctan2(q[:, 1] - w[:, 1], q[:, 0] - w[:, 0])
    pos = np.searchsorted(events, alpha + 8.0 * j, side="right") - 1 - (per + 1) * j
    line = lines[per * j + np.clip(pos, 0, per - 1)]
    return line[:, 0] * q[:, 0] + line[:, 1] * q[:, 1] + line[:, 2] >= 0.0


def _best_seen(paths: Paths, starts: np.ndarray, cost: np.ndarray) -> np.ndarray:
    """(k,) int: the waypoint of least cost (k, V) that each of starts (k, 2) sees, -1 when
    it sees none of finite cost. The cost is a lower bound of the path through a waypoint, so
    the first seen in cost order is the best: candidates are tested in batches of _FIRST,
    then twice as many each round, only for the starts that have seen none yet."""
    k, v = cost.shape
    choice = np.full(k, -1, dtype=np.int64)
    order = np.argsort(cost, axis=1, kind="stable")
    ranked = np.take_along_axis(cost, order, axis=1)
    pending = np.arange(k)
    lo, batch = 0, _FIRST
    while pending.size and lo < v:
        hi = min(v, lo + batch)
        cols = order[pending, lo:hi]
        finite = np.isfinite(ranked[pending, lo:hi])
        rows, cand = np.nonzero(finite)
        seen = np.zeros(cols.shape, dtype=bool)
        seen[rows, cand] = paths.sees_vertex(starts[pending[rows]], cols[rows, cand])
        hit = seen.any(axis=1)
        choice[pending[hit]] = cols[hit, np.argmax(seen[hit], axis=1)]
        # ranks are sorted: a batch that ends in inf leaves no finite candidate behind it
        pending = pending[~hit & finite[:, -1]]
        lo, batch = hi, 2 * batch
    return choice


def _freeze(obj: object) -> None:
    """Make the arrays of a frozen dataclass read-only too (they are shared, never copied)."""
    for value in vars(obj).values():
        for arr in value if isinstance(value, tuple) else (value,):
            if isinstance(arr, np.ndarray):
                arr.setflags(write=False)


def _unit(vec: np.ndarray) -> np.ndarray:
    """Rows of vec (n, 2) scaled to unit length; zero rows stay zero."""
    norm = np.hypot(vec[:, 0], vec[:, 1])
    return vec / np.where(norm > 0.0, norm, 1.0)[:, None]
