"""Goals of a dynamic step while it animates (docs/architecture.md section 12).

The planner makes a step's goals once, at rest (animation time a = 0), as for a static step.
:class:`StepMotion` moves them: the goals of a keyframed pattern by that pattern's transform
(rigidly: no Lloyd per tick), those of a frame sequence along the sequence's frame goals
(:func:`planner.morph.frame_goals`, each frame's Lloyd started from the previous frame's goals,
frame 0 being the planner's own goals), interpolated between frames. Goal slots keep their index,
so the planner's assignment (every tick) sees goals that move continuously and never jump.

The frame goals of a sequence are computed once per (sequence, frame-0 goals) and cached
(:func:`sequence_goals`): at the step's first tick, together with the step's own Lloyd, or ahead
of time by :meth:`StepMotion.prepare` (the planner node primes every step at load).
"""

from __future__ import annotations

from collections import OrderedDict

import numpy as np

from planner.animation import Animation
from planner.goals import Goals
from planner.morph import FrameGoals, FrameSequence, frame_goals
from planner.show import Step

_CACHE: OrderedDict[tuple, FrameGoals] = OrderedDict()
_CACHE_SIZE = 64


def sequence_goals(sequence: FrameSequence, first: np.ndarray, seed: int = 0) -> FrameGoals:
    """The frame goals of ``sequence`` started from frame-0 goals ``first`` (k, 2) m, cached."""
    first = np.ascontiguousarray(first, dtype=np.float64).reshape(-1, 2)
    key = (sequence, first.tobytes(), int(seed))
    hit = _CACHE.get(key)
    if hit is not None:
        _CACHE.move_to_end(key)
        return hit
    goals = frame_goals(sequence, first.shape[0], seed=seed, first=first)
    _CACHE[key] = goals
    while len(_CACHE) > _CACHE_SIZE:
        _CACHE.popitem(last=False)
    return goals


class StepMotion:
    """The goal motion of one dynamic step: :meth:`at` gives positions (m, 2) m and velocities
    (m, 2) m/s of the step's goals at animation time a s (goals as the planner made them at rest,
    ``Goals.pattern`` saying which pattern each belongs to)."""

    def __init__(self, step: Step, seed: int = 0) -> None:
        if not step.dynamic:
            raise ValueError(f"step {step.name!r} does not animate")
        self.step = step
        self.seed = seed
        self._frames: dict[int, tuple[Goals, FrameGoals]] = {}  # pattern: (rest goals, frames)

    def _frame_goals(self, index: int, goals: Goals, rest: np.ndarray) -> FrameGoals:
        hit = self._frames.get(index)
        if hit is not None and hit[0] is goals:
            return hit[1]
        motion = self.step.motions[index]
        assert isinstance(motion, FrameSequence)
        fg = sequence_goals(motion, rest, self.seed)
        self._frames[index] = (goals, fg)
        return fg

    def prepare(self, goals: Goals) -> None:
        """Compute (and cache) every frame sequence's frame goals for these rest goals."""
        for index, motion in enumerate(self.step.motions):
            if isinstance(motion, FrameSequence):
                sel = goals.pattern == index
                if np.any(sel):
                    sequence_goals(motion, goals.positions[sel], self.seed)

    def at(self, goals: Goals, a: float) -> tuple[np.ndarray, np.ndarray]:
        """(positions (m, 2) m, velocities (m, 2) m/s) of ``goals`` at animation time a s."""
        positions = np.array(goals.positions, dtype=np.float64, copy=True)
        velocities = np.zeros_like(positions)
        for index, motion in enumerate(self.step.motions):
            if motion is None:
                continue
            sel = goals.pattern == index
            if not np.any(sel):
                continue
            rest = goals.positions[sel]
            if isinstance(motion, Animation):
                positions[sel] = motion.apply(rest, a)
                velocities[sel] = motion.velocity(rest, a)
            else:
                fg = self._frame_goals(index, goals, rest)
                positions[sel] = fg.positions_at(a)
                velocities[sel] = fg.velocity_at(a)
        return positions, velocities
