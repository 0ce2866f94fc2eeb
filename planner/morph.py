"""Frame sequences that morph (docs/architecture.md section 12, ``shape = "frames"``).

A frame sequence is a list of PNG masks (``files``, each read as :func:`planner.patterns.image`
reads one: grey above ``threshold`` and not transparent is inside) or the frames of an animated
GIF (``file``), shown at ``fps`` frames per second: frame k is the drawing at animation time
a = k / fps. All frames are fitted into the box with one transform (the union of their bounds),
so that the drawing moves within the box as it moves within the frames, and frames must be the
same size.

Goals (:func:`frame_goals`): frame 0's goals are generated as for a static pattern; each next
frame's goals come from :func:`warm_lloyd` started from the previous frame's goals, and are put
in correspondence with them by optimal assignment (minimum sum of squared distances, the same
criterion as the robot-goal assignment), so that goal slot i stays in the same part of the
drawing. Between frames the goals move linearly in animation time (they never jump); the goal
velocity is the difference quotient (G_{k+1} - G_k) fps. After the last frame they hold; with
``loop`` the last frame runs on to frame 0 (period m / fps for m frames), and the slot order
that the wrap-around assignment gives is carried into the next cycle, so slots stay continuous.

Interpolated goals may come closer than either frame's: :meth:`FrameGoals.closest_approach`
gives the exact minimum (for two slots moving linearly the distance is smallest where the
derivative of the squared distance vanishes, clamped to the segment).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.optimize import linear_sum_assignment

from planner.goals import CapacityError, generate_goals
from planner.patterns import Pattern, PatternError
from planner.raster import fit_into, mask_geometry, read_gif, read_image, threshold_mask

# (pattern, count, initial goals (count, 2) or None, seed, min_spacing) -> goals (count, 2)
LloydHook = Callable[[Pattern, int, "np.ndarray | None", int, float], np.ndarray]


class MorphError(ValueError):
    """A frame sequence cannot be built or animated; ``frame`` names the frame (or None)."""

    def __init__(self, reason: str, frame: int | None = None) -> None:
        super().__init__(reason)
        self.reason = reason
        self.frame = frame


@dataclass(frozen=True)
class FrameSequence:
    """The frames of a morphing drawing.

    patterns: one filled pattern per frame, m, all fitted with one transform
    fps:      animation frames per second (frame k at a = k / fps)
    duration: animation length, s (default: the last frame's time, (m - 1) / fps)
    loop:     the last frame runs on to frame 0 and the sequence repeats (period m / fps)
    """

    patterns: tuple[Pattern, ...]
    fps: float
    duration: float
    loop: bool = False

    def __post_init__(self) -> None:
        if not self.patterns:
            raise MorphError("a frame sequence needs at least one frame")
        for k, p in enumerate(self.patterns):
            if p.is_line:
                raise MorphError(f"frame {k} is a line; frames must be filled shapes", frame=k)
        if isinstance(self.fps, bool) or not (math.isfinite(self.fps) and self.fps > 0):
            raise MorphError(f"fps must be a finite number > 0, got {self.fps!r}")
        if not (math.isfinite(self.duration) and self.duration >= 0):
            raise MorphError(f"duration must be a finite number >= 0 s, got {self.duration!r}")
        if self.loop and len(self.patterns) < 2:
            raise MorphError("loop needs at least two frames")
        object.__setattr__(self, "patterns", tuple(self.patterns))
        object.__setattr__(self, "fps", float(self.fps))
        object.__setattr__(self, "duration", float(self.duration))

    def __len__(self) -> int:
        return len(self.patterns)

    @property
    def period(self) -> float:
        """The loop period m / fps, s (inf without loop)."""
        return len(self.patterns) / self.fps if self.loop else math.inf


def make_sequence(
    patterns: Sequence[Pattern], fps: float, *, duration: float | None = None, loop: bool = False
) -> FrameSequence:
    """A FrameSequence with the show file's defaults: ``duration`` defaults to the last frame's
    time (m - 1) / fps and is required with ``loop``."""
    if duration is None:
        if loop:
            raise MorphError("loop needs a duration (how long to repeat the frames, s)")
        duration = (len(patterns) - 1) / fps if fps > 0 else 0.0
    return FrameSequence(tuple(patterns), fps, duration, loop)


# --------------------------------------------------------------------------------------------
# loading


def frames_from_masks(
    masks: Sequence[np.ndarray],
    fit_box: Sequence[float],
    color: Sequence[int],
    *,
    names: Sequence[str] | None = None,
) -> tuple[Pattern, ...]:
    """One pattern per boolean mask (h, w) (all the same size), fitted into ``fit_box`` =
    [x_min, y_min, x_max, y_max] m by one transform for all frames."""
    rgb = _rgb(color)
    if not masks:
        raise MorphError("a frame sequence needs at least one frame")
    names = list(names) if names is not None else [f"frame {k}" for k in range(len(masks))]
    shape = np.asarray(masks[0]).shape
    geoms = []
    for k, mask in enumerate(masks):
        mask = np.asarray(mask, dtype=bool)
        if mask.shape != shape:
            raise MorphError(
                f"{names[k]} is {mask.shape[1]} x {mask.shape[0]} px but {names[0]} is "
                f"{shape[1]} x {shape[0]} px: frames must be the same size",
                frame=k,
            )
        geom = mask_geometry(mask)
        if geom.is_empty:
            raise MorphError(f"{names[k]} is empty: no pixel inside", frame=k)
        geoms.append(geom)
    fit = fit_into(geoms, fit_box)
    return tuple(Pattern("image", fit.apply(g), rgb) for g in geoms)


def load_frames(
    files: Sequence[str | Path], threshold: float, fit_box: Sequence[float], color: Sequence[int]
) -> tuple[Pattern, ...]:
    """The frames of PNG masks ``files`` (module docstring)."""
    if not files:
        raise MorphError("files must list at least one frame")
    masks = [threshold_mask(read_image(f), threshold) for f in files]
    return frames_from_masks(masks, fit_box, color, names=[str(f) for f in files])


def load_gif(
    file: str | Path, threshold: float, fit_box: Sequence[float], color: Sequence[int]
) -> tuple[Pattern, ...]:
    """The frames of an animated GIF ``file`` as masks (module docstring)."""
    frames = read_gif(file)
    masks = [threshold_mask(f, threshold) for f in frames]
    return frames_from_masks(
        masks, fit_box, color, names=[f"{file} frame {k}" for k in range(len(masks))]
    )


# --------------------------------------------------------------------------------------------
# goals


def warm_lloyd(
    pattern: Pattern,
    count: int,
    initial: np.ndarray | None,
    seed: int = 0,
    min_spacing: float = 0.0,
) -> np.ndarray:
    """(count, 2) m goals for one frame: weighted Lloyd iterations on the frame's density (the
    quadrature of planner.goals: 1 inside, a Gaussian fall-off outside) started from
    ``initial`` (count, 2) m, the previous frame's goals, so that each goal stays in its part of
    the drawing by construction (plain Lloyd steps, not over-relaxed, which would shuffle
    them). Goals left outside are snapped inside as planner.goals does. Without ``initial``
    (the first frame) the goals are generated cold (planner.goals.generate_goals).

    CapacityError when ``min_spacing`` > 0 m and two goals end closer than it.
    """
    if initial is None:
        return generate_goals([pattern], count, seed=seed, min_spacing=min_spacing).positions
    from planner import goals as G

    start = np.asarray(initial, dtype=np.float64).reshape(-1, 2)
    if start.shape[0] != count:
        raise ValueError(f"initial has {start.shape[0]} goals, expected {count}")
    if count == 0:
        return start.copy()
    geom = pattern.geometry
    area = geom.area
    s = math.sqrt(area / (G.HEX * count))
    per_goal = G._POINTS_PER_GOAL_FEW if count <= G._FEW else G._POINTS_PER_GOAL
    h = math.sqrt(area / max(per_goal * count, G._MIN_POINTS))
    sigma = G._SIGMA * s
    pts, weight = G._quadrature(geom, h, sigma, 3.0 * sigma)
    gen = G._iterate(start, pts, weight, WARM_ITERATIONS, G._TOLERANCE * s)
    gen = G._snap_inside(pattern, gen, 0.02 * s)
    if min_spacing > 0 and count > 1:
        pair = G._closest_pair(gen)
        if pair is not None and pair[2] < min_spacing - 1e-12:
            raise CapacityError(
                f"{count} goals in this frame come {pair[2]:.3f} m apart, below the minimum "
                f"goal spacing {min_spacing:.3f} m"
            )
    return gen


WARM_ITERATIONS = 40  # Lloyd steps per frame from the previous frame's goals


def match(previous: np.ndarray, goals: np.ndarray) -> np.ndarray:
    """(n,) int: the order of goals (n, 2) that follows previous (n, 2): goals[order][i] is the
    successor of previous[i] (minimum sum of squared distances)."""
    prev = np.asarray(previous, dtype=np.float64)
    nxt = np.asarray(goals, dtype=np.float64)
    if prev.shape != nxt.shape:
        raise ValueError(f"goal sets differ in shape: {prev.shape} vs {nxt.shape}")
    cost = ((prev[:, None, :] - nxt[None, :, :]) ** 2).sum(axis=-1)
    rows, cols = linear_sum_assignment(cost)
    order = np.empty(len(prev), dtype=np.int64)
    order[rows] = cols
    return order


@dataclass(frozen=True, eq=False)
class FrameGoals:
    """Goals of a frame sequence, slot by slot (module docstring).

    positions: (m, n, 2) m, goal slot i at frame k (slots follow each other between frames)
    fps:       frames per second
    duration:  animation length, s
    loop:      whether the last frame runs on to frame 0
    wrap:      (n,) int, with loop: slot i at the end of a cycle (after frame m-1) is at frame 0's
               goal wrap[i]; without loop the identity
    """

    positions: np.ndarray
    fps: float
    duration: float
    loop: bool
    wrap: np.ndarray
    _cycles: np.ndarray = field(repr=False, compare=False, default=None)  # type: ignore[assignment]

    def __post_init__(self) -> None:
        m, n = self.positions.shape[:2]
        # slot order per cycle: cycle c + 1 follows cycle c's order through the wrap
        cycles = 1 if not self.loop else int(math.floor(self.duration * self.fps / m)) + 2
        order = np.empty((cycles, n), dtype=np.int64)
        order[0] = np.arange(n)
        for c in range(1, cycles):
            order[c] = self.wrap[order[c - 1]]
        object.__setattr__(self, "_cycles", order)

    @property
    def frame_count(self) -> int:
        return int(self.positions.shape[0])

    def __len__(self) -> int:
        return int(self.positions.shape[1])

    def _where(self, a: float) -> tuple[int, int, float, bool]:
        """(cycle, frame k, fraction u to the next frame, moving) at animation time a."""
        m = self.frame_count
        a = min(max(float(a), 0.0), self.duration)
        moving = float(a) < self.duration
        f = a * self.fps
        if not self.loop:
            if f >= m - 1:
                return 0, m - 1, 0.0, False
            k = int(math.floor(f))
            return 0, k, f - k, moving
        c = int(math.floor(f / m))
        f -= c * m
        k = min(int(math.floor(f)), m - 1)
        return c, k, f - k, moving

    def _frame(self, cycle: int, k: int) -> np.ndarray:
        """(n, 2) frame k's goals in slot order of cycle ``cycle`` (k == m: the next frame 0)."""
        m = self.frame_count
        if k == m:
            return self.positions[0][self.wrap][self._cycles[cycle]]
        return self.positions[k][self._cycles[cycle]]

    def positions_at(self, a: float) -> np.ndarray:
        """(n, 2) m goal positions at animation time a s (held before 0 and after the end)."""
        c, k, u, _ = self._where(a)
        g0 = self._frame(c, k)
        if u == 0.0:
            return g0.copy()
        return (1.0 - u) * g0 + u * self._frame(c, k + 1)

    def velocity_at(self, a: float) -> np.ndarray:
        """(n, 2) m/s goal velocities at animation time a s: (G_{k+1} - G_k) fps between
        frames k and k + 1, zero while holding."""
        c, k, _, moving = self._where(a)
        n = len(self)
        if not moving or (not self.loop and k >= self.frame_count - 1):
            return np.zeros((n, 2))
        return (self._frame(c, k + 1) - self._frame(c, k)) * self.fps

    def steps(self) -> np.ndarray:
        """(s, n) m: how far each slot moves from each frame to the next (s = m - 1, or m
        with loop: the wrap from the last frame to frame 0 last)."""
        pos = self.positions
        nxt = pos[1:]
        if self.loop:
            nxt = np.concatenate([nxt, pos[0][self.wrap][None]], axis=0)
        d = nxt - pos[: len(nxt)]
        return np.hypot(d[..., 0], d[..., 1])

    def mean_step(self) -> np.ndarray:
        """(s,) m: the mean goal displacement from each frame to the next."""
        return self.steps().mean(axis=1) if len(self) else np.zeros(0)

    def max_speed(self) -> tuple[float, int, int]:
        """(largest goal speed m/s, the frame it leaves, the slot)."""
        steps = self.steps()
        if steps.size == 0:
            return 0.0, 0, 0
        k, i = np.unravel_index(int(np.argmax(steps)), steps.shape)
        return float(steps[k, i] * self.fps), int(k), int(i)

    def closest_approach(self) -> tuple[float, float]:
        """(smallest distance m between two goals at any animation time, the time s): exact
        for goals moving linearly between frames."""
        pos = self.positions
        n = pos.shape[1]
        if n < 2:
            return math.inf, 0.0
        iu, ju = np.triu_indices(n, k=1)
        frames = [pos[k] for k in range(len(pos))]
        if self.loop:
            frames.append(pos[0][self.wrap])
        best, when = math.inf, 0.0
        for k in range(len(frames) - 1):
            d0 = frames[k][iu] - frames[k][ju]
            d1 = frames[k + 1][iu] - frames[k + 1][ju]
            dd = d1 - d0
            den = (dd**2).sum(axis=1)
            u = np.where(den > 0, -(d0 * dd).sum(axis=1) / np.where(den > 0, den, 1.0), 0.0)
            u = np.clip(u, 0.0, 1.0)
            dist = np.hypot(*(d0 + u[:, None] * dd).T)
            j = int(np.argmin(dist))
            if dist[j] < best:
                best, when = float(dist[j]), (k + float(u[j])) / self.fps
        return best, when


def frame_goals(
    sequence: FrameSequence,
    n: int,
    *,
    seed: int = 0,
    min_spacing: float = 0.0,
    lloyd: LloydHook = warm_lloyd,
    first: np.ndarray | None = None,
) -> FrameGoals:
    """Goals for n robots on every frame of the sequence, slot-continuous (module docstring).
    ``lloyd`` is the per-frame goal hook (default :func:`warm_lloyd`); CapacityError from it is
    re-raised as MorphError naming the frame. ``first`` (n, 2) m: frame 0's goals as given
    (the planner's goals of the step's formation), in their order."""
    m = len(sequence)
    out = np.empty((m, n, 2), dtype=np.float64)
    previous: np.ndarray | None = None
    for k, pattern in enumerate(sequence.patterns):
        if k == 0 and first is not None:
            previous = out[0] = np.asarray(first, dtype=np.float64).reshape(n, 2)
            continue
        try:
            goals = np.asarray(lloyd(pattern, n, previous, seed, min_spacing), dtype=np.float64)
        except (CapacityError, PatternError) as e:
            raise MorphError(f"frame {k}: {e}", frame=k) from None
        if goals.shape != (n, 2):
            raise MorphError(f"frame {k}: the goal hook gave {goals.shape}, not ({n}, 2)", frame=k)
        if previous is not None:
            goals = goals[match(previous, goals)]
        out[k] = goals
        previous = goals
    wrap = match(out[-1], out[0]) if sequence.loop else np.arange(n)
    return FrameGoals(out, sequence.fps, sequence.duration, sequence.loop, wrap)


def _rgb(color: Sequence[int]) -> tuple[int, int, int]:
    try:
        c = [float(v) for v in color]
    except (TypeError, ValueError):
        raise MorphError(f"color must be [r, g, b], got {color!r}") from None
    if len(c) != 3 or any(v != int(v) or not 0 <= v <= 255 for v in c):
        raise MorphError(f"color must be three integers 0..255, got {list(color)}")
    return (int(c[0]), int(c[1]), int(c[2]))
