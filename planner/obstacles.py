"""Obstacles for ORCA and NH-ORCA (docs/architecture.md section 13).

Static obstacles: ``ObstacleSet.from_polygons`` does once per obstacle set what RVO2 does in
RVOSimulator::addObstacle and processObstacles: the vertex ring of every polygon (next and
previous vertex, unit direction of the edge leaving each vertex, convexity), then RVO2's obstacle
k-d tree (KdTree::buildObstacleTree), which splits the edges that straddle a splitting line. The
split vertices are part of the set, exactly as in RVO2, because the avoidance lines are built per
(split) edge and RVO2's agreement depends on it; the tree is kept because RVO2's obstacle
neighbours are ordered by distance and, at equal distance (both edges at a vertex), by the order
of the tree walk.

Moving obstacles (a person, a cart, a robot nobody controls): discs with a known velocity that
do not react; every robot takes the whole avoidance against them (u, not u/2).

Conventions: metres, float64. A polygon is (k, 2) vertices in counter-clockwise order (RVO2's
addObstacle; the inside is on the left of every edge); two vertices are a wall segment, avoided
from both sides.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

RVO_EPSILON = 1e-5  # RVO2's tolerance when sorting edges to the sides of a splitting line


def _readonly(a: np.ndarray) -> np.ndarray:
    a = np.ascontiguousarray(a)
    a.setflags(write=False)
    return a


def _left_of(a, b, c) -> float:
    """RVO2's leftOf: det(a - c, b - a), > 0 when c lies to the left of the line a -> b."""
    return (a[0] - c[0]) * (b[1] - a[1]) - (a[1] - c[1]) * (b[0] - a[0])


@dataclass(frozen=True)
class ObstacleSet:
    """Static polygon obstacles, preprocessed as RVO2 does.

    polygons: the input polygons, (k, 2) m each, counter-clockwise (2 points: a wall).
    point (V, 2) m: the vertices, the input ones first (polygon by polygon, in order), then the
        vertices RVO2's tree construction added where it split an edge.
    next, prev (V,) int64: the following and the preceding vertex along the obstacle.
    direction (V, 2): unit direction of the edge from a vertex to its next.
    convex (V,) bool: RVO2's isConvex_ (walls and split vertices are convex).
    node_vertex, node_left, node_right (N,) int64: RVO2's obstacle k-d tree, node 0 the root,
        -1 for no child; every node holds one edge, given by its first vertex.
    """

    polygons: tuple[np.ndarray, ...]
    point: np.ndarray
    next: np.ndarray
    prev: np.ndarray
    direction: np.ndarray
    convex: np.ndarray
    node_vertex: np.ndarray
    node_left: np.ndarray
    node_right: np.ndarray

    def __len__(self) -> int:
        return len(self.polygons)

    @property
    def num_edges(self) -> int:
        """Edges after RVO2's splits (= vertices V)."""
        return int(self.point.shape[0])

    @classmethod
    def empty(cls) -> ObstacleSet:
        return _EMPTY

    @classmethod
    def from_polygons(
        cls, polygons: Sequence[np.ndarray], *, names: Sequence[str] | None = None
    ) -> ObstacleSet:
        """Validate and preprocess polygons ((k, 2) m each, counter-clockwise, k >= 2).

        Raises ValueError naming the obstacle (by ``names[i]`` where given, else its index)
        for fewer than 2 vertices, a wrong shape, non-finite coordinates, repeated consecutive
        vertices (a zero-length edge), clockwise order or a self-intersecting outline.
        """
        polys = []
        for i, raw in enumerate(polygons):
            label = f"obstacle {i}" + (f" ({names[i]!r})" if names is not None else "")
            polys.append(_validated(raw, label))
        if not polys:
            return _EMPTY
        return _build(tuple(polys))

    def distance(self, points: np.ndarray) -> np.ndarray:
        """Distance (n,) m from points (n, 2) to the nearest obstacle edge (inf if none)."""
        pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        if self.num_edges == 0:
            return np.full(pts.shape[0], np.inf)
        a = self.point
        b = self.point[self.next]
        ab = b - a
        ap = pts[:, None, :] - a[None]
        t = np.clip(np.einsum("nvc,vc->nv", ap, ab) / np.einsum("vc,vc->v", ab, ab), 0.0, 1.0)
        closest = a[None] + t[..., None] * ab[None]
        return np.linalg.norm(pts[:, None, :] - closest, axis=2).min(axis=1)

    def contains(self, points: np.ndarray) -> np.ndarray:
        """(n,) bool: inside one of the polygons (walls have no inside)."""
        import shapely

        pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        inside = np.zeros(pts.shape[0], bool)
        for poly in self.polygons:
            if poly.shape[0] >= 3:
                inside |= shapely.contains_xy(shapely.Polygon(poly), pts[:, 0], pts[:, 1])
        return inside


def _validated(raw, label: str) -> np.ndarray:
    try:
        poly = np.array(raw, dtype=np.float64)
    except (TypeError, ValueError) as e:
        raise ValueError(f"{label}: vertices must be numbers, (k, 2) m ({e})") from None
    if poly.ndim != 2 or poly.shape[1] != 2:
        raise ValueError(f"{label}: vertices must have shape (k, 2), got {poly.shape}")
    k = poly.shape[0]
    if k < 2:
        raise ValueError(f"{label}: needs at least 2 vertices (2 = a wall segment), got {k}")
    if not np.all(np.isfinite(poly)):
        raise ValueError(f"{label}: vertices must be finite")
    edges = np.roll(poly, -1, axis=0) - poly
    if k == 2:
        edges = edges[:1]
    if np.any(np.hypot(edges[:, 0], edges[:, 1]) <= 1e-9):
        raise ValueError(f"{label}: two consecutive vertices coincide (a zero-length edge)")
    if k >= 3:
        import shapely

        x, y = poly[:, 0], poly[:, 1]
        area = 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))
        if not shapely.LinearRing(poly).is_simple:
            raise ValueError(f"{label}: the outline intersects itself")
        if area <= 0.0:
            raise ValueError(
                f"{label}: vertices are clockwise (signed area {area:.4g} m^2); "
                "give them counter-clockwise, as RVO2's addObstacle"
            )
    return _readonly(poly)


def _build(polys: tuple[np.ndarray, ...]) -> ObstacleSet:
    """RVO2's addObstacle for every polygon, then buildObstacleTree (with its edge splits)."""
    point: list[np.ndarray] = []
    nxt: list[int] = []
    prv: list[int] = []
    direction: list[np.ndarray] = []
    convex: list[bool] = []
    for poly in polys:
        k = poly.shape[0]
        first = len(point)
        for i in range(k):
            point.append(poly[i])
            prv.append(first + (i - 1) % k)
            nxt.append(first + (i + 1) % k)
            d = poly[(i + 1) % k] - poly[i]
            direction.append(d / np.hypot(d[0], d[1]))
            if k == 2:
                convex.append(True)
            else:
                convex.append(_left_of(poly[(i - 1) % k], poly[i], poly[(i + 1) % k]) >= 0.0)
    node_vertex: list[int] = []
    node_left: list[int] = []
    node_right: list[int] = []

    def build(edges: list[int]) -> int:
        """KdTree::buildObstacleTreeRecursive; returns the node index (-1: empty)."""
        if not edges:
            return -1
        size = len(edges)
        optimal = 0
        min_left = min_right = size
        for i, ei in enumerate(edges):
            left_size = right_size = 0
            a, b = point[ei], point[nxt[ei]]
            for j, ej in enumerate(edges):
                if i == j:
                    continue
                j1 = _left_of(a, b, point[ej])
                j2 = _left_of(a, b, point[nxt[ej]])
                if j1 >= -RVO_EPSILON and j2 >= -RVO_EPSILON:
                    left_size += 1
                elif j1 <= RVO_EPSILON and j2 <= RVO_EPSILON:
                    right_size += 1
                else:
                    left_size += 1
                    right_size += 1
                if (max(left_size, right_size), min(left_size, right_size)) >= (
                    max(min_left, min_right),
                    min(min_left, min_right),
                ):
                    break
            if (max(left_size, right_size), min(left_size, right_size)) < (
                max(min_left, min_right),
                min(min_left, min_right),
            ):
                min_left, min_right = left_size, right_size
                optimal = i
        ei = edges[optimal]
        a, b = point[ei], point[nxt[ei]]
        left: list[int] = []
        right: list[int] = []
        for j, ej in enumerate(edges):
            if j == optimal:
                continue
            j1v, j2v = ej, nxt[ej]
            j1 = _left_of(a, b, point[j1v])
            j2 = _left_of(a, b, point[j2v])
            if j1 >= -RVO_EPSILON and j2 >= -RVO_EPSILON:
                left.append(ej)
            elif j1 <= RVO_EPSILON and j2 <= RVO_EPSILON:
                right.append(ej)
            else:
                # Split edge j where it crosses the line of edge i.
                ab = b - a
                p1, p2 = point[j1v], point[j2v]
                t = (ab[0] * (p1[1] - a[1]) - ab[1] * (p1[0] - a[0])) / (
                    ab[0] * (p1[1] - p2[1]) - ab[1] * (p1[0] - p2[0])
                )
                new = len(point)
                point.append(p1 + t * (p2 - p1))
                direction.append(direction[j1v])
                nxt.append(j2v)
                prv.append(j1v)
                convex.append(True)
                nxt[j1v] = new
                prv[j2v] = new
                if j1 > 0.0:
                    left.append(ej)
                    right.append(new)
                else:
                    right.append(ej)
                    left.append(new)
        node = len(node_vertex)
        node_vertex.append(ei)
        node_left.append(-1)
        node_right.append(-1)
        lchild = build(left)
        rchild = build(right)
        node_left[node] = lchild
        node_right[node] = rchild
        return node

    build(list(range(len(point))))
    return ObstacleSet(
        polygons=polys,
        point=_readonly(np.array(point, dtype=np.float64).reshape(-1, 2)),
        next=_readonly(np.array(nxt, dtype=np.int64)),
        prev=_readonly(np.array(prv, dtype=np.int64)),
        direction=_readonly(np.array(direction, dtype=np.float64).reshape(-1, 2)),
        convex=_readonly(np.array(convex, dtype=bool)),
        node_vertex=_readonly(np.array(node_vertex, dtype=np.int64)),
        node_left=_readonly(np.array(node_left, dtype=np.int64)),
        node_right=_readonly(np.array(node_right, dtype=np.int64)),
    )


_EMPTY = ObstacleSet(
    polygons=(),
    point=_readonly(np.zeros((0, 2))),
    next=_readonly(np.zeros(0, np.int64)),
    prev=_readonly(np.zeros(0, np.int64)),
    direction=_readonly(np.zeros((0, 2))),
    convex=_readonly(np.zeros(0, bool)),
    node_vertex=_readonly(np.zeros(0, np.int64)),
    node_left=_readonly(np.zeros(0, np.int64)),
    node_right=_readonly(np.zeros(0, np.int64)),
)


@lru_cache(maxsize=32)
def _from_key(key: tuple[tuple[tuple[int, int], bytes], ...]) -> ObstacleSet:
    return ObstacleSet.from_polygons(
        [np.frombuffer(data, dtype=np.float64).reshape(shape) for shape, data in key]
    )


def as_obstacle_set(obstacles: ObstacleSet | Sequence[np.ndarray] | None) -> ObstacleSet:
    """An ObstacleSet from an ObstacleSet, None / () (no obstacles) or a sequence of (k, 2)
    CCW vertex arrays (preprocessed once per distinct set: the result is memoised)."""
    if obstacles is None:
        return _EMPTY
    if isinstance(obstacles, ObstacleSet):
        return obstacles
    polys = list(obstacles)
    if not polys:
        return _EMPTY
    key = []
    for p in polys:
        a = np.asarray(p, dtype=np.float64)
        if a.ndim != 2 or a.shape[1] != 2:  # let from_polygons word the error
            return ObstacleSet.from_polygons(polys)
        key.append((a.shape, np.ascontiguousarray(a).tobytes()))
    return _from_key(tuple(key))


@dataclass(frozen=True)
class MovingObstacles:
    """Discs that move with a known velocity and do not react to the robots.

    positions (k, 2) m, velocities (k, 2) m/s, radii (k,) m (> 0), arena frame.
    """

    positions: np.ndarray
    velocities: np.ndarray
    radii: np.ndarray

    def __post_init__(self) -> None:
        pos = np.array(self.positions, dtype=np.float64).reshape(-1, 2)
        k = pos.shape[0]
        vel = np.array(self.velocities, dtype=np.float64)
        rad = np.array(self.radii, dtype=np.float64)
        if vel.shape != (k, 2):
            raise ValueError(
                f"moving obstacles: velocities must have shape ({k}, 2), got {vel.shape}"
            )
        if rad.shape != (k,):
            raise ValueError(f"moving obstacles: radii must have shape ({k},), got {rad.shape}")
        for name, a in (("positions", pos), ("velocities", vel), ("radii", rad)):
            if not np.all(np.isfinite(a)):
                raise ValueError(f"moving obstacles: {name} must be finite")
        if np.any(rad <= 0.0):
            raise ValueError("moving obstacles: radii must be > 0 m")
        object.__setattr__(self, "positions", _readonly(pos))
        object.__setattr__(self, "velocities", _readonly(vel))
        object.__setattr__(self, "radii", _readonly(rad))

    def __len__(self) -> int:
        return int(self.positions.shape[0])

    @classmethod
    def empty(cls) -> MovingObstacles:
        return cls(np.zeros((0, 2)), np.zeros((0, 2)), np.zeros(0))


def as_moving(
    moving: MovingObstacles | tuple[np.ndarray, np.ndarray, np.ndarray] | None,
) -> MovingObstacles:
    """A MovingObstacles from itself, None (none) or a (positions, velocities, radii) tuple."""
    if moving is None:
        return _NO_MOVING
    if isinstance(moving, MovingObstacles):
        return moving
    positions, velocities, radii = moving
    return MovingObstacles(positions, velocities, radii)


_NO_MOVING = MovingObstacles.empty()
