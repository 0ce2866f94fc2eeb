"""Keyframed motion of a pattern (docs/architecture.md section 12).

An :class:`Animation` is a list of :class:`Key` s, each a transform (translate m, rotate rad CCW
about the pivot, scale about the pivot) at an animation time t (s). At animation time a the
transform is interpolated linearly between the keys around a, held at the first key before it and
at the last key after it; with ``loop`` the time wraps at the last key's t (the last key must then
repeat the first key's transform, up to whole turns, or the goals would jump at the wrap). The
animation runs for ``duration`` s and then holds the transform it reached.

A point p of the pattern goes to

    x(a) = pivot + T(a) + S(a) R(theta(a)) (p - pivot)

and, with q = p - pivot and J the rotation by +90 deg, its velocity is

    x'(a) = T' + R(theta) (S' q + S theta' J q)

(the right-hand derivative at a key; T', S', theta' are the constant rates of the segment).

Maximum goal speed, exact per linear segment. On a segment of length h let c = T', sigma = S',
omega = theta' and S(s) = S0 + sigma s, theta(s) = theta0 + omega s for local time s in [0, h].
Because q and J q are orthogonal and of equal length,

    |v(s)|^2 = |c|^2 + (sigma^2 + S(s)^2 omega^2) |q|^2
               + 2 c . R(theta(s)) (sigma q + S(s) omega J q)

- omega = 0 (translation and/or scale): v = c + sigma R(theta0) q is constant on the segment.
- c = 0 (rotation and/or scale about the pivot): |v| = |q| sqrt(sigma^2 + S^2 omega^2) grows with
  S (S > 0), so it is largest at the end of the segment with the larger scale.
- sigma = 0, omega != 0 (translation and rotation): |v|^2 = |c|^2 + S^2 omega^2 |q|^2 +
  2 S omega |c| |q| cos(theta + pi/2 + angle(q) - angle(c)), a sinusoid of theta: the maximum is
  |c| + S |omega| |q| where the swept angle reaches theta* = angle(c) - angle(q) - pi/2 (+ pi when
  omega < 0), else at an end.
- all three changing: the stationarity condition is transcendental (a linear function of theta
  times a sinusoid plus a sinusoid); |v|^2 is sampled at most pi/32 rad of rotation apart and
  each point's best sample is refined by golden-section search (the sinusoid's maxima are ~2 pi
  apart and the S^2 term is convex, so the sampled bracket holds the maximum).

The speed is a convex function of p for a fixed a (the norm of an affine map), so over a filled
pattern it is largest at a vertex of the pattern's convex hull (:func:`hull_points`): the maximum
over those vertices bounds the speed of any goal inside the pattern.

Scale is linear between keys, so its minimum over the animation is at a key (or at the end of a
cut-short segment): :meth:`Animation.min_scale`. Goals generated at scale 1 with closest distance
d come S d apart at scale S.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from shapely import affinity
from shapely.geometry.base import BaseGeometry

# max_goal_speed defaults to this fraction of vmax (docs/architecture.md section 12)
MAX_GOAL_SPEED_FRACTION = 0.5

_SAMPLE_ROTATION = math.pi / 32  # rad of rotation between samples in the general case
_MIN_SAMPLES = 17  # samples per segment in the general case at least
_MAX_SAMPLES = 4097
_GOLDEN_STEPS = 60  # golden-section steps: the bracket shrinks by 0.618^60 ~ 3e-13
_TURN_TOLERANCE = 1e-9  # rad: a loop's last rotate may differ from the first by whole turns


class AnimationError(ValueError):
    """An animation is invalid or too fast / too dense; ``reason`` is a plain message and
    ``key`` the offending key's index (None when the error is not about one key)."""

    def __init__(self, reason: str, key: int | None = None) -> None:
        super().__init__(reason)
        self.reason = reason
        self.key = key


@dataclass(frozen=True)
class Key:
    """One key frame: at animation time ``t`` s the pattern is translated by ``translate`` (2,)
    m, rotated by ``rotate`` rad CCW about the pivot and scaled by ``scale`` (> 0) about it."""

    t: float
    translate: tuple[float, float] = (0.0, 0.0)
    rotate: float = 0.0
    scale: float = 1.0

    def __post_init__(self) -> None:
        t = _finite(self.t, "key t")
        if t < 0:
            raise AnimationError(f"key t must be >= 0 s, got {t:g}")
        try:
            tr = tuple(float(v) for v in self.translate)
        except (TypeError, ValueError):
            raise AnimationError(
                f"key translate must be [x, y] m, got {self.translate!r}"
            ) from None
        if len(tr) != 2 or not all(math.isfinite(v) for v in tr):
            raise AnimationError(
                f"key translate must be two finite numbers, got {list(self.translate)!r}"
            )
        rotate = _finite(self.rotate, "key rotate")
        scale = _finite(self.scale, "key scale")
        if not scale > 0:
            raise AnimationError(f"key scale must be > 0, got {scale:g}")
        object.__setattr__(self, "t", t)
        object.__setattr__(self, "translate", tr)
        object.__setattr__(self, "rotate", rotate)
        object.__setattr__(self, "scale", scale)


@dataclass(frozen=True)
class GoalSpeed:
    """The fastest goal of an animation: ``speed`` m/s at animation time ``time`` s, reached by
    point ``index`` of the points given."""

    speed: float
    time: float
    index: int


@dataclass(frozen=True)
class Animation:
    """Keyframed motion of one pattern (module docstring).

    keys:     strictly increasing in t (s)
    pivot:    (x, y) m, the centre of rotation and scale
    duration: s of animation time; then the reached transform is held
    loop:     repeat the keys, time wrapping at the last key's t
    """

    keys: tuple[Key, ...]
    pivot: tuple[float, float]
    duration: float
    loop: bool = False

    def __post_init__(self) -> None:
        keys = tuple(self.keys)
        if not keys:
            raise AnimationError("an animation needs at least one key")
        if not all(isinstance(k, Key) for k in keys):
            raise AnimationError("animation keys must be Key objects")
        for i in range(1, len(keys)):
            if keys[i].t == keys[i - 1].t:
                raise AnimationError(
                    f"key[{i}] repeats t = {keys[i].t:g} s of key[{i - 1}]; key times must differ",
                    key=i,
                )
            if keys[i].t < keys[i - 1].t:
                raise AnimationError(
                    f"key[{i}] t = {keys[i].t:g} s comes before key[{i - 1}] t = "
                    f"{keys[i - 1].t:g} s; keys must be in order of t",
                    key=i,
                )
        try:
            pivot = tuple(float(v) for v in self.pivot)
        except (TypeError, ValueError):
            raise AnimationError(f"pivot must be [x, y] m, got {self.pivot!r}") from None
        if len(pivot) != 2 or not all(math.isfinite(v) for v in pivot):
            raise AnimationError(f"pivot must be two finite numbers, got {self.pivot!r}")
        duration = _finite(self.duration, "duration")
        if duration < 0:
            raise AnimationError(f"duration must be >= 0 s, got {duration:g}")
        if not isinstance(self.loop, bool):
            raise AnimationError(f"loop must be true or false, got {self.loop!r}")
        if self.loop:
            first, last = keys[0], keys[-1]
            if not last.t > 0:
                raise AnimationError("loop needs a last key at t > 0 s (the loop period)")
            turns = (last.rotate - first.rotate) / (2 * math.pi)
            if (
                last.translate != first.translate
                or last.scale != first.scale
                or abs(turns - round(turns)) * 2 * math.pi > _TURN_TOLERANCE
            ):
                raise AnimationError(
                    f"loop: the last key (t = {last.t:g} s) must repeat the first key's "
                    "translate and scale, and its rotate up to whole turns, or the goals jump "
                    "when the time wraps",
                    key=len(keys) - 1,
                )
        object.__setattr__(self, "keys", keys)
        object.__setattr__(self, "pivot", pivot)
        object.__setattr__(self, "duration", duration)

    # ----------------------------------------------------------------------------------------
    # the transform

    @property
    def times(self) -> np.ndarray:
        """(k,) key times, s."""
        return np.array([k.t for k in self.keys], dtype=np.float64)

    @property
    def period(self) -> float:
        """The loop period (the last key's t), s; inf when not looping."""
        return self.keys[-1].t if self.loop else math.inf

    @property
    def end(self) -> float:
        """The last animation time at which goals move, s: the duration, cut to the last key
        when not looping."""
        return self.duration if self.loop else min(self.duration, self.keys[-1].t)

    def local_time(self, a: float) -> float:
        """Animation time a (s) clamped to [0, duration] and wrapped into one loop period."""
        a = min(max(float(a), 0.0), self.duration)
        if self.loop and a >= self.keys[-1].t:
            a = math.fmod(a, self.keys[-1].t)
        return a

    def transform_at(self, a: float) -> tuple[np.ndarray, float, float]:
        """(translate (2,) m, rotate rad, scale) at animation time a s."""
        t = self.local_time(a)
        i, u = self._segment(t)
        k0 = self.keys[i]
        if u == 0.0:
            return np.array(k0.translate), k0.rotate, k0.scale
        k1 = self.keys[i + 1]
        tr = (1 - u) * np.array(k0.translate) + u * np.array(k1.translate)
        return tr, (1 - u) * k0.rotate + u * k1.rotate, (1 - u) * k0.scale + u * k1.scale

    def rates_at(self, a: float) -> tuple[np.ndarray, float, float]:
        """(dT/da (2,) m/s, dtheta/da rad/s, dS/da 1/s) at animation time a: the rates of the
        segment that starts at or before a (right-hand derivative), zero while holding (a < 0,
        a >= duration, before the first key, after the last key without loop)."""
        if not 0.0 <= a < self.duration:
            return np.zeros(2), 0.0, 0.0
        t = self.local_time(a)
        ts = self.times
        i = int(np.searchsorted(ts, t, side="right")) - 1
        if i < 0 or i >= len(self.keys) - 1:
            return np.zeros(2), 0.0, 0.0
        return self._rates(i)

    def apply(self, points: np.ndarray, a: float) -> np.ndarray:
        """(n, 2) m: points (n, 2) m of the pattern at rest moved to animation time a s."""
        pts = _as_points(points)
        tr, theta, scale = self.transform_at(a)
        pivot = np.array(self.pivot)
        return pivot + tr + scale * (pts - pivot) @ _rot(theta).T

    def velocity(self, points: np.ndarray, a: float) -> np.ndarray:
        """(n, 2) m/s: d/da of :meth:`apply` for points (n, 2) m at animation time a s."""
        pts = _as_points(points)
        c, omega, sigma = self.rates_at(a)
        if omega == 0.0 and sigma == 0.0 and not np.any(c):
            return np.zeros_like(pts)
        _, theta, scale = self.transform_at(a)
        q = pts - np.array(self.pivot)
        jq = np.column_stack([-q[:, 1], q[:, 0]])
        return c + (sigma * q + scale * omega * jq) @ _rot(theta).T

    def apply_geometry(self, geometry: BaseGeometry, a: float) -> BaseGeometry:
        """A shapely geometry (m) moved to animation time a s (outlines for the monitor, arena
        and overlap checks)."""
        tr, theta, scale = self.transform_at(a)
        px, py = self.pivot
        ca, sa = scale * math.cos(theta), scale * math.sin(theta)
        xoff = px + tr[0] - ca * px + sa * py
        yoff = py + tr[1] - sa * px - ca * py
        return affinity.affine_transform(geometry, [ca, -sa, sa, ca, xoff, yoff])

    # ----------------------------------------------------------------------------------------
    # load-time checks

    def min_scale(self) -> tuple[float, float]:
        """(smallest scale over the animation, the animation time s where it is reached)."""
        return self._scale_extreme(min)

    def max_scale(self) -> tuple[float, float]:
        """(largest scale over the animation, the animation time s where it is reached)."""
        return self._scale_extreme(max)

    def sample_times(self, max_rotation: float = math.radians(5.0)) -> np.ndarray:
        """(m,) increasing animation times s over [0, end]: the key times and enough times
        between them that no interval turns more than ``max_rotation`` rad (for checking that
        the moving pattern stays in the arena and clear of the step's other patterns)."""
        if not max_rotation > 0:
            raise ValueError("max_rotation must be > 0")
        out = [0.0]
        for i, t0, h in self._segments():
            omega = self._rates(i)[1]
            m = max(1, math.ceil(abs(omega) * h / max_rotation))
            out.extend((t0 + h * np.arange(1, m + 1) / m).tolist())
        return np.unique(np.array(out, dtype=np.float64))

    def peak_speed(self, points: np.ndarray) -> GoalSpeed:
        """The fastest of points (n, 2) m over the whole animation (module docstring: exact
        per segment where the extremum is analytic, refined numerically where it is not)."""
        pts = _as_points(points)
        best = GoalSpeed(0.0, 0.0, 0)
        if len(pts) == 0:
            return best
        q = pts - np.array(self.pivot)
        for i, t0, h in self._segments():
            speed, s, index = self._segment_peak(i, q, h)
            if speed > best.speed:
                best = GoalSpeed(speed, t0 + s, index)  # in the first cycle of a loop
        return best

    def max_speed(self, points: np.ndarray) -> float:
        """The largest speed (m/s) of points (n, 2) m over the animation."""
        return self.peak_speed(points).speed

    # ----------------------------------------------------------------------------------------
    # internals

    def _segment(self, t: float) -> tuple[int, float]:
        """(key index i, fraction u in [0, 1)) of local time t: between key i and i + 1."""
        ts = self.times
        i = int(np.searchsorted(ts, t, side="right")) - 1
        if i < 0:
            return 0, 0.0
        if i >= len(ts) - 1:
            return len(ts) - 1, 0.0
        return i, (t - ts[i]) / (ts[i + 1] - ts[i])

    def _rates(self, i: int) -> tuple[np.ndarray, float, float]:
        k0, k1 = self.keys[i], self.keys[i + 1]
        h = k1.t - k0.t
        c = (np.array(k1.translate) - np.array(k0.translate)) / h
        return c, (k1.rotate - k0.rotate) / h, (k1.scale - k0.scale) / h

    def _segments(self) -> list[tuple[int, float, float]]:
        """(key index i, local start time, local length h) of every segment (part) the animation
        runs through in [0, end]; a loop's last, partial cycle is part of a full one."""
        end = self.end
        if self.loop and self.duration >= self.keys[-1].t:
            end = self.keys[-1].t
        out = []
        for i in range(len(self.keys) - 1):
            t0, t1 = self.keys[i].t, self.keys[i + 1].t
            if t0 >= end:
                break
            out.append((i, t0, min(t1, end) - t0))
        return out

    def _scale_extreme(self, pick: Any) -> tuple[float, float]:
        candidates = [(self.keys[0].scale, 0.0)]
        for i, t0, h in self._segments():
            candidates.append((self.keys[i].scale, t0))
            candidates.append((self.keys[i].scale + self._rates(i)[2] * h, t0 + h))
        value = pick(c[0] for c in candidates)
        return float(value), float(next(t for v, t in candidates if v == value))

    def _segment_peak(self, i: int, q: np.ndarray, h: float) -> tuple[float, float, int]:
        """(speed m/s, local time s into the segment, point index) of the fastest point q
        (n, 2), relative to the pivot, on segment i over local times [0, h]."""
        c, omega, sigma = self._rates(i)
        k0 = self.keys[i]
        s0, th0 = k0.scale, k0.rotate
        qn = np.hypot(q[:, 0], q[:, 1])
        has_c = bool(np.any(c))

        def speeds(s: np.ndarray) -> np.ndarray:  # s (n, m) local times -> (n, m) m/s
            th, sc = th0 + omega * s, s0 + sigma * s
            ct, st = np.cos(th), np.sin(th)
            # w = sigma q + S omega J q, then R(theta) w
            wx = sigma * q[:, :1] - sc * omega * q[:, 1:]
            wy = sigma * q[:, 1:] + sc * omega * q[:, :1]
            return np.hypot(c[0] + ct * wx - st * wy, c[1] + st * wx + ct * wy)

        ends = np.array([[0.0, h]])
        if omega == 0.0:
            v = speeds(np.zeros((len(q), 1)))[:, 0]
            j = int(np.argmax(v))
            return float(v[j]), 0.0, j
        if not has_c:
            s_at = h if sigma > 0 else 0.0
            s_big = s0 + sigma * s_at
            v = qn * math.sqrt(sigma**2 + (s_big * omega) ** 2)
            j = int(np.argmax(v))
            return float(v[j]), s_at, j
        if sigma == 0.0:
            # theta* where R(theta) J q points along c (omega > 0) or against it (omega < 0)
            phase = math.atan2(c[1], c[0]) - np.arctan2(q[:, 1], q[:, 0]) - math.pi / 2
            if omega < 0:
                phase = phase + math.pi
            lo, hi = sorted((th0, th0 + omega * h))
            k = np.ceil((lo - phase) / (2 * math.pi))
            star = phase + 2 * math.pi * k  # the first theta* >= lo
            reached = (star <= hi) & (qn > 0)
            s_star = np.where(reached, (star - th0) / omega, 0.0)
            cand = np.concatenate([np.broadcast_to(ends, (len(q), 2)), s_star[:, None]], axis=1)
            v = speeds(cand)
            v[:, 2] = np.where(reached, v[:, 2], -np.inf)
        else:
            m = int(
                np.clip(
                    math.ceil(abs(omega) * h / _SAMPLE_ROTATION) + 1, _MIN_SAMPLES, _MAX_SAMPLES
                )
            )
            grid = np.linspace(0.0, h, m)
            sampled = speeds(np.broadcast_to(grid, (len(q), m)))
            best = np.argmax(sampled, axis=1)
            lo = grid[np.maximum(best - 1, 0)]
            hi = grid[np.minimum(best + 1, m - 1)]
            refined = _golden_max(speeds, lo, hi)
            cand = np.concatenate([np.broadcast_to(ends, (len(q), 2)), refined[:, None]], axis=1)
            v = speeds(cand)
        flat = int(np.argmax(v))
        j, col = divmod(flat, v.shape[1])
        return float(v[j, col]), float(cand[j, col]), j


def make_animation(
    keys: Sequence[Key],
    *,
    pivot: Sequence[float] | None = None,
    centroid: Sequence[float] | None = None,
    duration: float | None = None,
    loop: bool = False,
) -> Animation:
    """An Animation with the show file's defaults: ``pivot`` defaults to ``centroid`` (the
    pattern's centroid, m), ``duration`` to the last key's t (required with ``loop``)."""
    keys = tuple(keys)
    if not keys:
        raise AnimationError("an animation needs at least one key")
    if pivot is None:
        if centroid is None:
            raise AnimationError("pivot missing and no pattern centroid to default to")
        pivot = centroid
    if duration is None:
        if loop:
            raise AnimationError("loop needs a duration (how long to repeat the keys, s)")
        duration = max(k.t for k in keys)
    return Animation(keys, tuple(pivot), duration, loop)  # type: ignore[arg-type]


def hull_points(geometry: BaseGeometry) -> np.ndarray:
    """(k, 2) m: the vertices of a geometry's convex hull. A goal anywhere in the geometry moves
    no faster than the fastest of these (speed is convex in the point, module docstring)."""
    hull = geometry.convex_hull
    coords = np.asarray(
        hull.exterior.coords if hasattr(hull, "exterior") else hull.coords, dtype=np.float64
    )
    return coords[:, :2].reshape(-1, 2)


def default_max_goal_speed(max_speed: float) -> float:
    """max_goal_speed when the robot type does not set it: 0.5 vmax, m/s."""
    return MAX_GOAL_SPEED_FRACTION * float(max_speed)


def check_goal_speed(
    animation: Animation,
    points: np.ndarray,
    max_goal_speed: float,
    *,
    step: str,
    pattern: int,
) -> GoalSpeed:
    """The fastest of points (n, 2) m (goals, or :func:`hull_points` of the pattern); raises
    AnimationError naming the step, the pattern and the speed when it exceeds max_goal_speed
    m/s."""
    peak = animation.peak_speed(points)
    if peak.speed > max_goal_speed + 1e-12:
        raise AnimationError(
            f"step {step!r} pattern[{pattern}]: goals move at up to {peak.speed:.3g} m/s "
            f"(animation time {peak.time:.2f} s), faster than max_goal_speed "
            f"{max_goal_speed:.3g} m/s; give the keys more time"
        )
    return peak


def check_goal_spacing(
    animation: Animation,
    spacing: float,
    min_spacing: float,
    *,
    step: str,
    pattern: int,
) -> float:
    """The closest goal distance (m) over the animation for goals ``spacing`` m apart at rest
    (scale 1); raises AnimationError naming the step, the pattern, the scale and the distance
    when it falls below min_spacing m."""
    scale, when = animation.min_scale()
    closest = scale * float(spacing)
    if closest < min_spacing - 1e-12:
        raise AnimationError(
            f"step {step!r} pattern[{pattern}]: scale {scale:.3g} (animation time {when:.2f} s) "
            f"brings goals {closest:.3f} m apart, below the minimum goal spacing "
            f"{min_spacing:.3f} m; use a scale of at least {min_spacing / spacing:.3g} or "
            "fewer robots"
        )
    return closest


# --------------------------------------------------------------------------------------------
# helpers


def _finite(value: Any, what: str) -> float:
    if isinstance(value, bool):
        raise AnimationError(f"{what} must be a number, got {value!r}")
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise AnimationError(f"{what} must be a number, got {value!r}") from None
    if not math.isfinite(v):
        raise AnimationError(f"{what} must be finite, got {value!r}")
    return v


def _as_points(points: Any) -> np.ndarray:
    pts = np.asarray(points, dtype=np.float64)
    if pts.ndim == 1 and pts.shape == (2,):
        pts = pts.reshape(1, 2)
    if pts.ndim != 2 or pts.shape[1] != 2:
        raise ValueError(f"points must have shape (n, 2), got {pts.shape}")
    return pts


def _rot(theta: float) -> np.ndarray:
    c, s = math.cos(theta), math.sin(theta)
    return np.array([[c, -s], [s, c]])


def _golden_max(f: Any, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """(n,) arg max of f over [lo_i, hi_i] per row i (f maps (n, m) times to (n, m) values),
    by golden-section search; f is unimodal on the brackets it is given."""
    g = (math.sqrt(5.0) - 1.0) / 2.0
    a, b = lo.astype(np.float64).copy(), hi.astype(np.float64).copy()
    x1, x2 = b - g * (b - a), a + g * (b - a)
    f1, f2 = f(x1[:, None])[:, 0], f(x2[:, None])[:, 0]
    for _ in range(_GOLDEN_STEPS):
        left = f1 >= f2  # the maximum is in [a, x2]
        b = np.where(left, x2, b)
        a = np.where(left, a, x1)
        nx1 = np.where(left, b - g * (b - a), x2)
        nx2 = np.where(left, x1, a + g * (b - a))
        fn = f(np.where(left, nx1, nx2)[:, None])[:, 0]
        f1, f2 = np.where(left, fn, f2), np.where(left, f1, fn)
        x1, x2 = nx1, nx2
    return 0.5 * (a + b)
