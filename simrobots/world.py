"""The simulated world: differential-drive robots integrated at sub-steps, with a referee.

Poses are (n, 3) float64 [x m, y m, theta rad] in the arena frame, one row per robot in fleet
order. The world takes wheel rim speeds (m/s) or (v, w) commands, clamps them to the motor limit
(counting every breach, like the Robotarium's referee), adds actuation noise, integrates the exact
unicycle arc over each sub-step and counts every contact (centre distance < r_i + r_j).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Protocol

import numba
import numpy as np
from scipy.spatial import cKDTree

from simrobots.pairs import close_pairs

# The referee's pair list reaches this far beyond contact plus the sub-steps' motion, m: the
# smallest separation is measured exactly from the list whenever it is below this.
_PAIR_PAD = 0.05


class DiffDriveRobot(Protocol):
    wheel_base: float
    wheel_diameter: float
    diameter: float
    steps_per_revolution: int
    max_wheel_steps: int
    control_period: float

    @property
    def max_wheel_speed(self) -> float: ...

    @property
    def metres_per_step(self) -> float: ...


@dataclass(frozen=True)
class WorldConfig:
    """Simulation settings.

    ``substep`` is the integration step (s); 0.01 s = 100 Hz. Noise is resampled every control
    period per wheel: actual = commanded * (1 + N(0, wheel_noise_rel)) + N(0, wheel_noise_abs).
    """

    substep: float = 0.01  # s
    wheel_noise_rel: float = 0.0  # fraction of the commanded rim speed (1-sigma)
    wheel_noise_abs: float = 0.0  # m/s (1-sigma)
    quantize_steps: bool = True  # firmware takes integer steps/s


@dataclass
class Referee:
    """Counts what must never happen."""

    contacts: int = 0  # new contact events: a pair that starts touching
    contact_substeps: int = 0  # sub-steps with at least one pair touching
    wheel_limit_breaches: int = 0  # wheel commands beyond the motor limit (then clamped)
    min_separation: float = np.inf  # smallest centre distance minus r_i + r_j seen, m
    min_center_distance: float = np.inf  # smallest centre distance seen, m
    window_min_separation: float = np.inf  # like min_separation, since reset_window()
    touching: set[tuple[int, int]] = field(default_factory=set)

    def reset_window(self) -> None:
        self.window_min_separation = np.inf


class World:
    """n differential-drive robots on a plane.

    Args:
        robot: the robot type (wheel base, wheel diameter, motor limits).
        poses: (n, 3) initial poses.
        config: integration and noise settings.
        seed: seeds the actuation noise.
    """

    def __init__(
        self,
        robot: DiffDriveRobot,
        poses: np.ndarray,
        config: WorldConfig | None = None,
        *,
        seed: int = 0,
        radii: np.ndarray | None = None,
    ) -> None:
        self.robot = robot
        self.config = config or WorldConfig()
        self.poses = np.array(poses, dtype=np.float64).reshape(-1, 3)
        n = self.poses.shape[0]
        self.radii = (
            np.full(n, 0.5 * robot.diameter) if radii is None else np.asarray(radii, np.float64)
        )
        self.alive = np.ones(n, dtype=bool)  # False: stopped dead (failed), never moves again
        self.time = 0.0
        self.wheels = np.zeros((n, 2))  # commanded rim speeds after clamping, m/s (left, right)
        self._actual = np.zeros((n, 2))  # with noise
        self.referee = Referee()
        self.odometer = np.zeros(n)  # (n,) path length travelled by each robot, m
        self._rng = np.random.default_rng(seed)
        self.obstacle_referee = None  # simrobots.intruders.ObstacleReferee, see watch_obstacles
        self._check_contacts()

    @property
    def n(self) -> int:
        return self.poses.shape[0]

    @property
    def positions(self) -> np.ndarray:
        return self.poses[:, :2]

    # ----------------------------------------------------------------------------- commands
    def set_wheel_steps(self, left: np.ndarray, right: np.ndarray) -> None:
        """Command motor speeds in steps/s, (n,) each, as the firmware does."""
        mps = self.robot.metres_per_step
        self.set_wheel_speeds(np.asarray(left) * mps, np.asarray(right) * mps)

    def set_command(self, v: np.ndarray, w: np.ndarray) -> None:
        """Command forward speed v (n,) m/s and turn rate w (n,) rad/s."""
        half = 0.5 * self.robot.wheel_base
        v = np.asarray(v, np.float64)
        w = np.asarray(w, np.float64)
        self.set_wheel_speeds(v - w * half, v + w * half)

    def set_wheel_speeds(self, left: np.ndarray, right: np.ndarray) -> None:
        """Command wheel rim speeds (n,) m/s; beyond the motor limit they are clamped and each
        offending wheel counts as a breach."""
        wheels = np.stack([np.asarray(left, np.float64), np.asarray(right, np.float64)], axis=1)
        if self.config.quantize_steps:
            mps = self.robot.metres_per_step
            wheels = np.round(wheels / mps) * mps
        limit = self.robot.max_wheel_speed
        over = np.abs(wheels) > limit * (1.0 + 1e-9)
        self.referee.wheel_limit_breaches += int(np.count_nonzero(over & self.alive[:, None]))
        wheels = np.clip(wheels, -limit, limit)
        wheels[~self.alive] = 0.0
        self.wheels = wheels
        cfg = self.config
        noisy = wheels
        if cfg.wheel_noise_rel > 0 or cfg.wheel_noise_abs > 0:
            noisy = wheels * (1.0 + cfg.wheel_noise_rel * self._rng.standard_normal(wheels.shape))
            noisy = noisy + cfg.wheel_noise_abs * self._rng.standard_normal(wheels.shape)
            # a motor cannot exceed its limit, noise or not
            noisy = np.clip(noisy, -limit, limit)
            noisy[~self.alive] = 0.0
        self._actual = noisy

    # ----------------------------------------------------------------------------- events
    def fail(self, indices: np.ndarray | list[int]) -> None:
        """Robots stop dead (a flat battery, a stuck wheel): they never move again."""
        idx = np.asarray(indices, dtype=np.int64)
        self.alive[idx] = False
        self.wheels[idx] = 0.0
        self._actual[idx] = 0.0

    def teleport(self, indices: np.ndarray, poses: np.ndarray) -> None:
        """Move robots by hand (the paper's perturbation experiment)."""
        self.poses[np.asarray(indices, np.int64)] = poses
        self._check_contacts()
        if self.obstacle_referee is not None:
            self.obstacle_referee.check(self.time, self.poses[:, :2], self.radii, self.alive)

    # ----------------------------------------------------------------------------- physics
    def advance(self, duration: float) -> None:
        """Integrate the current wheel speeds for ``duration`` seconds in sub-steps.

        The wheel speeds are constant over the call, so every sub-step's pose is the exact arc
        from the start pose (the same as stepping arc by arc, to round-off), computed for all
        sub-steps at once; the referee then checks every sub-step."""
        steps = max(1, int(round(duration / self.config.substep)))
        dt = duration / steps
        half_base = 0.5 * self.robot.wheel_base
        v = 0.5 * (self._actual[:, 0] + self._actual[:, 1])
        w = (self._actual[:, 1] - self._actual[:, 0]) / (2.0 * half_base)
        xs, ys, theta = _arcs(self.poses, v, w, dt, steps)  # (n, steps), (n, steps), (n,)
        self.odometer += np.abs(v) * (dt * steps)  # arc length, not chord
        self._check_contacts_along(xs, ys, float(np.abs(v).max(initial=0.0)) * duration)
        if self.obstacle_referee is not None:  # robots against obstacles and intruders
            for k in range(steps):
                xy = np.column_stack([xs[:, k], ys[:, k]])
                self.obstacle_referee.check(self.time + dt * (k + 1), xy, self.radii, self.alive)
        self.poses[:, 0] = xs[:, -1]
        self.poses[:, 1] = ys[:, -1]
        self.poses[:, 2] = wrap_angle(theta)
        for _ in range(steps):
            self.time += dt

    def watch_obstacles(self, referee) -> None:
        """Let ``referee`` (a simrobots.intruders.ObstacleReferee) count robots touching
        static obstacles and intruders at every sub-step, as contacts between robots are."""
        self.obstacle_referee = referee
        referee.check(self.time, self.poses[:, :2], self.radii, self.alive)

    def _check_contacts_along(self, xs: np.ndarray, ys: np.ndarray, reach: float) -> None:
        """The referee over sub-steps: xs, ys (n, steps) m, the positions after each sub-step;
        reach, m: how far any robot moves during them (bounds how close a pair can get).

        Pairs are listed once, at the start, out to r_i + r_j + 2 reach + _PAIR_PAD (a Verlet
        list): a pair outside it stays more than _PAIR_PAD apart (surface to surface) through
        every sub-step, so every contact, and every separation below _PAIR_PAD, is among the
        listed pairs, and so are the least separation and centre distance over the call once a
        listed pair comes that close at any sub-step. When none does (a sparse swarm), the
        sub-steps are checked exactly one by one, as the initial pose is."""
        n = self.n
        steps = xs.shape[1]
        if n < 2:
            return
        r = self.radii
        start = self.poses[:, :2]
        r_max = float(r.max())
        pairs = close_pairs(start, 2.0 * r_max + 2.0 * reach + _PAIR_PAD)
        if pairs.shape[0] == 0:
            for k in range(steps):
                self._check_contacts(np.column_stack([xs[:, k], ys[:, k]]))
            return
        closest, nearest, touch = _pair_gaps(xs, ys, r, pairs)
        if closest.min() > _PAIR_PAD or nearest.min() > 2.0 * r_max + _PAIR_PAD:
            # no listed pair comes close enough to be sure the least is among them (an unlisted
            # one stays beyond _PAIR_PAD, 2 r_max + _PAIR_PAD centre to centre, all along)
            for k in range(steps):
                self._check_contacts(np.column_stack([xs[:, k], ys[:, k]]))
            return
        ref = self.referee
        low = float(closest.min())
        ref.min_separation = min(ref.min_separation, low)
        ref.window_min_separation = min(ref.window_min_separation, low)
        ref.min_center_distance = min(ref.min_center_distance, float(nearest.min()))
        if not touch.any():
            ref.touching = set()
            return
        for k in range(steps):
            now = {(int(a), int(b)) for a, b in pairs[touch[k]]}
            if now:
                ref.contact_substeps += 1
                ref.contacts += len(now - ref.touching)
            ref.touching = now

    def _check_contacts(self, xy: np.ndarray | None = None) -> None:
        """The referee at one configuration (the current poses unless xy (n, 2) is given)."""
        n = self.n
        if n < 2:
            return
        ref = self.referee
        xy = self.poses[:, :2] if xy is None else xy
        tree = cKDTree(xy)
        dist, nearest = tree.query(xy, k=2)
        gaps = dist[:, 1] - (self.radii + self.radii[nearest[:, 1]])
        closest = float(gaps.min())
        ref.min_separation = min(ref.min_separation, closest)
        ref.window_min_separation = min(ref.window_min_separation, closest)
        ref.min_center_distance = min(ref.min_center_distance, float(dist[:, 1].min()))
        if closest >= 0.0:
            ref.touching = set()
            return
        # someone touches: list the pairs (radii may differ, so search the largest reach)
        pairs = tree.query_pairs(r=2.0 * float(self.radii.max()), output_type="ndarray")
        i, j = pairs[:, 0], pairs[:, 1]
        d = np.linalg.norm(xy[i] - xy[j], axis=1)
        touch = d < self.radii[i] + self.radii[j]
        now = {(int(a), int(b)) for a, b in pairs[touch]}
        if now:
            ref.contact_substeps += 1
            ref.contacts += len(now - ref.touching)
        ref.touching = now


@numba.njit(cache=True)
def _arcs(poses, v, w, dt, steps):
    """Exact unicycle arcs from poses (n, 3) at constant v (n,) m/s, w (n,) rad/s: the
    positions after each of ``steps`` sub-steps of dt s, xs and ys (n, steps) m, and the final
    heading (n,) rad, unwrapped. The chord after time t is 2 (v/w) sin(w t / 2) along
    theta + w t / 2, i.e. v t sinc(w t / 2)."""
    n = poses.shape[0]
    xs = np.empty((n, steps))
    ys = np.empty((n, steps))
    theta = np.empty(n)
    for i in range(n):
        x0 = poses[i, 0]
        y0 = poses[i, 1]
        th = poses[i, 2]
        for k in range(steps):
            t = dt * (k + 1)
            half = 0.5 * w[i] * t
            sinc = np.sin(half) / half if half != 0.0 else 1.0
            chord = v[i] * t * sinc
            xs[i, k] = x0 + chord * np.cos(th + half)
            ys[i, k] = y0 + chord * np.sin(th + half)
        theta[i] = th + w[i] * dt * steps
    return xs, ys, theta


@numba.njit(cache=True)
def _pair_gaps(xs, ys, r, pairs):
    """Over the listed pairs (p, 2) and the sub-steps: xs, ys (n, steps) m, radii r (n,) m.
    Returns the least gap (centre distance - r_i - r_j) per sub-step (steps,), the least centre
    distance per sub-step (steps,) and which pairs touch at which sub-step (steps, p) bool."""
    steps = xs.shape[1]
    m = pairs.shape[0]
    closest = np.full(steps, np.inf)
    nearest = np.full(steps, np.inf)
    touch = np.zeros((steps, m), np.bool_)
    for q in range(m):
        i = pairs[q, 0]
        j = pairs[q, 1]
        reach = r[i] + r[j]
        for k in range(steps):
            dx = xs[i, k] - xs[j, k]
            dy = ys[i, k] - ys[j, k]
            d = np.sqrt(dx * dx + dy * dy)
            gap = d - reach
            if gap < closest[k]:
                closest[k] = gap
            if d < nearest[k]:
                nearest[k] = d
            if gap < 0.0:
                touch[k, q] = True
    return closest, nearest, touch


def wrap_angle(a: np.ndarray) -> np.ndarray:
    """Wrap angles to (-pi, pi]."""
    return np.pi - np.mod(np.pi - np.asarray(a), 2.0 * np.pi)


@numba.njit(cache=True)
def _accept_free(placed, count, limit, cand, clearance):
    """Offer the candidates (c, 2) m in order: one at least ``clearance`` m from the first
    ``count`` rows of placed (and from every one accepted before it) becomes the next row,
    until ``limit`` rows. Returns the new count. The distance is np.linalg.norm's
    sqrt(dx^2 + dy^2), so the accepted set is the one the first sequential version drew (a
    loop in Python with a vstack per accepted robot: 12 s for 10,000 robots)."""
    for c in range(cand.shape[0]):
        if count >= limit:
            break
        x = cand[c, 0]
        y = cand[c, 1]
        free = True
        for k in range(count):
            dx = placed[k, 0] - x
            dy = placed[k, 1] - y
            if not math.sqrt(dx * dx + dy * dy) >= clearance:  # NaN rejects, as np.min did
                free = False
                break
        if free:
            placed[count, 0] = x
            placed[count, 1] = y
            count += 1
    return count


def random_free_poses(
    n: int,
    half_extent: np.ndarray,
    clearance: float,
    rng: np.random.Generator,
    *,
    occupied: np.ndarray | None = None,
    margin: float = 0.0,
    max_tries: int = 200,
) -> np.ndarray:
    """(n, 3) random poses inside [-half_extent + margin, half_extent - margin] whose centres are
    at least ``clearance`` apart from each other and from ``occupied`` (k, 2) positions.

    Rejection sampling in batches; raises ValueError when the arena is too crowded.
    """
    lo = -np.asarray(half_extent, np.float64) + margin
    hi = np.asarray(half_extent, np.float64) - margin
    occ = np.empty((0, 2)) if occupied is None else np.asarray(occupied, np.float64).reshape(-1, 2)
    fixed = occ.shape[0]
    placed = np.empty((fixed + n, 2))
    placed[:fixed] = occ
    count = fixed
    for _ in range(max_tries):
        need = n - (count - fixed)
        if need <= 0:
            break
        cand = rng.uniform(lo, hi, size=(4 * need + 8, 2))
        count = _accept_free(placed, count, fixed + n, cand, float(clearance))
    placed = placed[:count]
    if placed.shape[0] - fixed < n:
        raise ValueError(
            f"cannot place {n} robots {clearance:.3f} m apart in an arena of "
            f"{2 * half_extent[0]:.2f} x {2 * half_extent[1]:.2f} m"
        )
    xy = placed[fixed:]
    theta = rng.uniform(-np.pi, np.pi, size=n)
    return np.column_stack([xy, theta])
