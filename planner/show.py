"""Shows: an ordered list of steps, each a set of non-intersecting patterns held for a while."""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
import shapely
from shapely.geometry import LineString, Polygon, box
from shapely.geometry.base import BaseGeometry

from planner.animation import Animation, Key
from planner.morph import FrameSequence
from planner.patterns import Pattern, PatternError

# the motion of one pattern of a step (docs/architecture.md section 12): keyframes, a frame
# sequence (the step's pattern is then its frame 0), or None (static)
Motion = Animation | FrameSequence | None


@dataclass(frozen=True, eq=False)
class Obstacle:
    """A static obstacle (docs/architecture.md section 13): ``points`` (k, 2) m, counter-
    clockwise, k >= 3 a polygon, k == 2 a wall segment (avoided from both sides)."""

    name: str
    points: np.ndarray

    def scaled(self, factor: float) -> Obstacle:
        return Obstacle(self.name, np.asarray(self.points, np.float64) * float(factor))

    @property
    def geometry(self) -> BaseGeometry:
        pts = np.asarray(self.points, np.float64)
        return LineString(pts) if pts.shape[0] == 2 else Polygon(pts)


@dataclass(frozen=True)
class Step:
    """One formation: the patterns drawn at once and how long to hold it after convergence.

    name:     shown in logs and the monitor
    hold:     seconds to hold once every robot is at its goal
    patterns: non-intersecting patterns, in file order (Goals.pattern indexes into this)
    """

    name: str
    hold: float
    patterns: tuple[Pattern, ...]
    # dynamic steps (docs/architecture.md section 12): one motion per pattern (empty: static),
    # the animation length s, whether the keys repeat, and for each pattern the index of the
    # show file's [[step.pattern]] it came from (a colour image gives several patterns)
    motions: tuple[Motion, ...] = ()
    duration: float = 0.0
    loop: bool = False
    origin: tuple[int, ...] = ()

    @property
    def dynamic(self) -> bool:
        """The step animates (some pattern has keys or frames)."""
        return any(m is not None for m in self.motions)

    def source_index(self, pattern: int) -> int:
        """The show file's pattern index of pattern ``pattern`` (for error messages)."""
        return self.origin[pattern] if pattern < len(self.origin) else pattern

    def scaled(self, factor: float) -> Step:
        return replace(
            self,
            patterns=tuple(p.scaled(factor) for p in self.patterns),
            motions=tuple(scale_motion(m, factor) for m in self.motions),
        )


@dataclass(frozen=True)
class Show:
    """A named sequence of steps, drawn for ``robots`` robots (built-in shows scale with
    sqrt(N / robots), see swarmstage.shows). ``bands``: lines too crowded for the robots are
    drawn as bands (planner.goals.fit_lines) rather than refused."""

    name: str
    robots: int
    steps: tuple[Step, ...]
    bands: bool = True
    # static obstacles (docs/architecture.md section 13): the show file's own before loading;
    # once loaded (swarmstage.shows.prepare_show) every obstacle of the run, the arena's too
    obstacles: tuple[Obstacle, ...] = ()

    def scaled(self, factor: float) -> Show:
        """Every pattern and obstacle scaled by ``factor`` about the arena origin."""
        steps = tuple(s.scaled(factor) for s in self.steps)
        obstacles = tuple(o.scaled(factor) for o in self.obstacles)
        return Show(self.name, self.robots, steps, self.bands, obstacles)

    @property
    def obstacle_polygons(self) -> tuple[np.ndarray, ...]:
        """The obstacles as (k, 2) CCW vertex arrays, m (what ORCA and the pathing take)."""
        return tuple(o.points for o in self.obstacles)


def scale_motion(motion: Motion, factor: float) -> Motion:
    """A pattern's motion for the pattern scaled by ``factor`` about the arena origin: key
    translations and the pivot scale with it, a frame sequence's frames too."""
    if motion is None or factor == 1.0:
        return motion
    if isinstance(motion, FrameSequence):
        return replace(motion, patterns=tuple(p.scaled(factor) for p in motion.patterns))
    keys = tuple(
        Key(k.t, (k.translate[0] * factor, k.translate[1] * factor), k.rotate, k.scale)
        for k in motion.keys
    )
    pivot = (motion.pivot[0] * factor, motion.pivot[1] * factor)
    return Animation(keys, pivot, motion.duration, motion.loop)


def validate_step(step: Step, arena_half_extent: np.ndarray) -> None:
    """Raise PatternError (with ``pattern_index``) when a pattern of the step leaves the arena
    [-hx, hx] x [-hy, hy] (arena_half_extent (2,) m) or touches another pattern of the step."""
    if not step.patterns:
        raise PatternError("step has no pattern")
    hx, hy = (float(v) for v in np.asarray(arena_half_extent, dtype=np.float64).reshape(2))
    arena = box(-hx, -hy, hx, hy)
    for i, p in enumerate(step.patterns):
        if not arena.covers(p.geometry):
            x0, y0, x1, y1 = p.geometry.bounds
            raise PatternError(
                f"pattern leaves the arena [{-hx:g}, {hx:g}] x [{-hy:g}, {hy:g}] m "
                f"(pattern spans x {x0:.3f}..{x1:.3f}, y {y0:.3f}..{y1:.3f})",
                pattern_index=i,
            )
    for i, a in enumerate(step.patterns):
        for j in range(i):
            b = step.patterns[j]
            if a.geometry.intersects(b.geometry):
                where = shapely.intersection(a.geometry, b.geometry).representative_point()
                raise PatternError(
                    f"pattern overlaps pattern[{j}] of the same step near "
                    f"({where.x:.3f}, {where.y:.3f}); patterns of a step must not intersect",
                    pattern_index=i,
                )


# ------------------------------------------------------------------------------ obstacles
def check_obstacle(points: np.ndarray, arena_half_extent: np.ndarray) -> None:
    """Raise ValueError (the problem, in words) unless ``points`` (k, 2) m is a valid obstacle
    of docs/architecture.md section 13: k >= 2 distinct consecutive vertices; for k >= 3 a
    closed simple outline (no self-intersection) in counter-clockwise order; every vertex inside
    the arena [-hx, hx] x [-hy, hy]. A ring given closed (last point = first) is refused: the
    closing edge is implied, as in RVO2's addObstacle."""
    pts = np.asarray(points, np.float64)
    if pts.ndim != 2 or pts.shape[1] != 2 or pts.shape[0] < 2:
        raise ValueError(f"need at least 2 [x, y] points, got shape {pts.shape}")
    k = pts.shape[0]
    step = np.linalg.norm(np.diff(pts, axis=0, append=pts[:1] if k > 2 else pts[:0]), axis=1)
    if np.any(step < 1e-9):
        i = int(np.argmax(step < 1e-9))
        if k > 2 and i == k - 1:
            raise ValueError(
                "the last point repeats the first: list each vertex once (the outline is "
                "closed by the edge from the last point back to the first)"
            )
        raise ValueError(f"points {i} and {(i + 1) % k} coincide (a zero-length edge)")
    if k >= 3:
        ring = Polygon(pts)
        if not ring.is_valid:
            raise ValueError(
                f"the outline is not a simple closed polygon ({shapely.is_valid_reason(ring)})"
            )
        x, y = pts[:, 0], pts[:, 1]
        signed = 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))
        if signed <= 0:
            raise ValueError(
                "points must be counter-clockwise (RVO2's addObstacle; the inside on the left "
                "of every edge): reverse their order"
            )
    hx, hy = (float(v) for v in np.asarray(arena_half_extent, np.float64).reshape(2))
    outside = (np.abs(pts[:, 0]) > hx + 1e-9) | (np.abs(pts[:, 1]) > hy + 1e-9)
    if outside.any():
        i = int(np.argmax(outside))
        raise ValueError(
            f"point {i} {pts[i].tolist()} lies outside the arena "
            f"[{-hx:g}, {hx:g}] x [{-hy:g}, {hy:g}] m"
        )


def border_walls(arena_half_extent: np.ndarray) -> tuple[Obstacle, ...]:
    """The arena border as four wall segments (``[arena] walls = true``)."""
    hx, hy = (float(v) for v in np.asarray(arena_half_extent, np.float64).reshape(2))
    corners = np.array([[-hx, -hy], [hx, -hy], [hx, hy], [-hx, hy]])
    names = ("wall south", "wall east", "wall north", "wall west")
    return tuple(Obstacle(names[i], np.array([corners[i], corners[(i + 1) % 4]])) for i in range(4))


def inflated_obstacles(obstacles: tuple[Obstacle, ...], clearance: float) -> BaseGeometry:
    """The union of the obstacles grown by ``clearance`` m (robot radius + eps_max): no goal
    may lie in it."""
    if not obstacles:
        return Polygon()
    return shapely.unary_union([o.geometry.buffer(clearance) for o in obstacles])


def clip_step(step: Step, obstacles: tuple[Obstacle, ...], clearance: float) -> Step:
    """The step with every pattern minus the obstacles inflated by ``clearance`` m, so no goal
    lies within a robot radius + eps_max of an obstacle. Raises PatternError (with
    ``pattern_index``) for a pattern the obstacles cover entirely, naming the obstacle."""
    if not obstacles:
        return step
    solid = inflated_obstacles(obstacles, clearance)
    out = []
    for i, p in enumerate(step.patterns):
        if not p.geometry.intersects(solid):
            out.append(p)
            continue
        rest = p.geometry.difference(solid)
        if p.is_line:
            rest = shapely.line_merge(rest) if not rest.is_empty else rest
            rest = _only(rest, ("LineString", "MultiLineString"))
        else:
            rest = _only(rest, ("Polygon", "MultiPolygon"))
        if rest.is_empty or (rest.length if p.is_line else rest.area) < 1e-12:
            names = [
                o.name for o in obstacles if o.geometry.buffer(clearance).intersects(p.geometry)
            ]
            raise PatternError(
                f"pattern lies wholly inside obstacle {', '.join(map(repr, names))} inflated by "
                f"{clearance:.3f} m (robot radius + eps_max): nothing left to draw",
                pattern_index=i,
            )
        out.append(Pattern(p.kind, rest, p.color))
    return Step(step.name, step.hold, tuple(out))


def _only(geom: BaseGeometry, kinds: tuple[str, ...]) -> BaseGeometry:
    """The parts of ``geom`` of the given geometry types (a difference can leave points)."""
    if geom.is_empty or geom.geom_type in kinds:
        return geom
    parts = [g for g in getattr(geom, "geoms", []) if g.geom_type in kinds and not g.is_empty]
    if not parts:
        return Polygon() if "Polygon" in kinds else LineString()
    return shapely.unary_union(parts)
