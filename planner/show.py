"""Shows: an ordered list of steps, each a set of non-intersecting patterns held for a while."""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
import shapely
from shapely.geometry import box

from planner.animation import Animation, Key
from planner.morph import FrameSequence
from planner.patterns import Pattern, PatternError

# the motion of one pattern of a step (docs/architecture.md section 12): keyframes, a frame
# sequence (the step's pattern is then its frame 0), or None (static)
Motion = Animation | FrameSequence | None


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

    def scaled(self, factor: float) -> Show:
        """Every pattern scaled by ``factor`` about the arena origin."""
        steps = tuple(s.scaled(factor) for s in self.steps)
        return Show(self.name, self.robots, steps, self.bands)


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
