"""Preferred velocity towards the assigned goal (seed paper eq. 5)."""

from __future__ import annotations

import math

import numba
import numpy as np


def check_gain(vp: float, ka: float, dt: float) -> None:
    """Raise ValueError unless Ka >= Vp * dt (else the P-controller overshoots and oscillates).

    vp: preferred speed Vp, m/s. ka: slowdown distance Ka, m. dt: control period, s.
    """
    if not (vp > 0 and ka > 0 and dt > 0):
        raise ValueError(f"need Vp > 0, Ka > 0, dt > 0 (got Vp={vp}, Ka={ka}, dt={dt})")
    if ka < vp * dt:
        raise ValueError(
            f"slowdown distance Ka={ka} m must be >= Vp*dt = {vp * dt} m "
            f"(Vp={vp} m/s, dt={dt} s) or the robots oscillate around their goals"
        )


def preferred_velocity(
    positions: np.ndarray, targets: np.ndarray, *, vp: float, ka: float
) -> np.ndarray:
    """v_pref = Vp * min(1, d / Ka) * (g - p) / d, d = ||g - p||  (eq. 5).

    positions, targets: (n, 2), m. vp: m/s. ka: m. Returns (n, 2) m/s; exactly zero where a
    robot sits on its target (no division by zero, no NaN). Written as
    (g - p) * min(Vp / d, Vp / Ka) so d = 0 needs no special case beyond the division guard.
    """
    p = np.asarray(positions, dtype=np.float64)
    g = np.asarray(targets, dtype=np.float64)
    if p.shape != g.shape or p.ndim != 2 or p.shape[1] != 2:
        raise ValueError(f"positions and targets must both be (n, 2), got {p.shape}, {g.shape}")
    if not (vp > 0 and ka > 0):
        raise ValueError(f"need Vp > 0 and Ka > 0 (got Vp={vp}, Ka={ka})")
    delta = g - p
    d = np.hypot(delta[:, 0], delta[:, 1])
    # Vp/d for d >= Ka, Vp/Ka inside the slowdown disc (covers d == 0 without dividing).
    gain = np.where(d > ka, vp / np.where(d > ka, d, 1.0), vp / ka)
    return delta * gain[:, None]


V_PREF_PERTURBATION = 0.01  # m/s, the largest symmetry-breaking perturbation (mean 5 mm/s)


def perturb_preferred(
    preferred: np.ndarray,
    rng: np.random.Generator,
    *,
    vp: float,
    magnitude: float = V_PREF_PERTURBATION,
) -> np.ndarray:
    """v_pref plus a small random vector, as RVO2's examples do to break the livelock of exactly
    symmetric situations (two robots head-on, a swap across a ring): per robot a uniform angle
    and a magnitude uniform in [0, magnitude] m/s, scaled by min(1, |v_pref| / vp) so that it
    fades out as a robot reaches its goal (no jitter at rest).

    preferred (n, 2) m/s; rng: a seeded Generator (2 n draws per call, whatever the values,
    so a run is deterministic for a seed); vp: the preferred speed Vp, m/s. Returns (n, 2).
    """
    pref = np.asarray(preferred, dtype=np.float64)
    if pref.ndim != 2 or pref.shape[1] != 2:
        raise ValueError(f"preferred must be (n, 2), got {pref.shape}")
    if not (vp > 0 and magnitude >= 0):
        raise ValueError(f"need vp > 0 and magnitude >= 0 (got vp={vp}, magnitude={magnitude})")
    draws = rng.random((pref.shape[0], 2))
    angle = 2.0 * np.pi * draws[:, 0]
    speed = np.hypot(pref[:, 0], pref[:, 1])
    size = magnitude * draws[:, 1] * np.minimum(1.0, speed / vp)
    out = pref.copy()  # the same sums as pref + size (cos, sin), without an (n, 2) stack
    out[:, 0] += size * np.cos(angle)
    out[:, 1] += size * np.sin(angle)
    return out


# ----------------------------------------------------------------------------- at rest
# A robot on its goal sees v_pref = (Vp / Ka) d in the direction of the pose noise: at d = 1 mm
# that is 1.2 mm/s pointing anywhere, and the unicycle law w = theta / T_o turns it at up to
# w_lim (4.9 rad/s) towards it. Two remedies, both inside NH-ORCA's guarantee
# (docs/control.md, "At rest"):
#  1. GoalHold: within HOLD_ENTER_DISTANCE of its goal a robot's preferred velocity is 0 until
#     it is HOLD_EXIT_DISTANCE away (hysteresis). NH-ORCA still runs: v_cf = argmin ||v|| over
#     the robot's half-planes, exactly 0 while 0 is collision-free and the least motion that
#     makes way when a neighbour's constraint excludes 0, so a held robot still yields.
#  2. settle_controls: near the goal, a small v_cf is tracked forwards or backwards, whichever
#     end faces it, with a turn rate scaled down so that the tracking error is exactly the bound
#     eps_i NH-ORCA granted (instead of turning at full rate for a velocity of a few mm/s).
HOLD_ENTER_DISTANCE = 0.004  # m: ~ the tracker's position noise (3 mm RMS on real frames) and
# well inside the arrival radius CONVERGED_DISTANCE (0.01 m), so a held robot has arrived
HOLD_EXIT_DISTANCE = 0.008  # m: released only when pushed or drifted this far (2x the enter
# radius: pose noise alone does not toggle it), still inside the arrival radius
HOLD_RELEASE_TICKS = 3  # control ticks (0.3 s at 10 Hz) beyond HOLD_EXIT_DISTANCE in a row
# before the release: a single noisy pose is not a push (the release only decides when the
# robot heads home again; yielding never waits for it, NH-ORCA moves a held robot at once)
SETTLE_DISTANCE = 0.02  # m: robots this close to their goal (the show runner's hysteresis
# radius UNCONVERGED_DISTANCE) track with the settling law (settle_controls)
SETTLE_TRACKING_ERROR = 0.002  # m: the tracking error the settling law spends near a goal, at
# most eps_i: half the hold radius, so a robot cannot orbit its goal outside the hold (with the
# whole eps_i = 1 cm a robot 4-7 mm off circled it at 5 mm/s instead of arriving)
SMOOTH_TRACKING_ERROR = 0.004  # m: the most a driving robot's slowed turn spends (of eps_i).
# Spending the whole eps_i (1 cm) slowed every turn below 27 deg at full speed (more at lower
# speeds): the 50-robot paper show's worst transition went from 1.49-1.54 x its bound to
# 1.78-2.64 (issue 17); 4 mm still turns a 3 deg heading noise at 0.12 m/s at 0.04 rad/s
SETTLE_DIRECTION_HYSTERESIS = np.pi / 6  # rad: a settling robot reverses its driving direction
# only when the other end faces v_cf this much better (|theta| then stays <= 105 deg)


class GoalHold:
    """Which robots hold still on their goals: a per-robot latch with hysteresis.

    A robot enters the hold at a distance < ``enter`` m to its goal and leaves it after
    ``release_ticks`` ticks in a row at a distance > ``exit`` m, or at once when its goal
    changes (re-assignment, a new step) or when it has no goal (distance NaN, goal index -1).
    The planner then gives held robots v_pref = 0.
    """

    def __init__(
        self,
        *,
        enter: float = HOLD_ENTER_DISTANCE,
        exit: float = HOLD_EXIT_DISTANCE,
        release_ticks: int = HOLD_RELEASE_TICKS,
    ) -> None:
        if not 0.0 < enter <= exit:
            raise ValueError(f"need 0 < enter <= exit (got enter={enter} m, exit={exit} m)")
        if release_ticks < 1:
            raise ValueError(f"need release_ticks >= 1 (got {release_ticks})")
        self.enter = float(enter)
        self.exit = float(exit)
        self.release_ticks = int(release_ticks)
        self.reset()

    def reset(self) -> None:
        """Release every robot (a new step: goals are regenerated)."""
        self.holding = np.zeros(0, bool)
        self._goal = np.zeros(0, np.int64)
        self._far = np.zeros(0, np.int64)  # consecutive ticks beyond ``exit`` while held

    def update(self, distance: np.ndarray, goal_index: np.ndarray) -> np.ndarray:
        """distance (n,) m to the assigned goal (NaN without), goal_index (n,) int (-1: none).
        Returns holding (n,) bool for this tick (a copy)."""
        d = np.asarray(distance, np.float64).reshape(-1)
        g = np.asarray(goal_index, np.int64).reshape(-1)
        if d.shape != g.shape:
            raise ValueError(f"distance {d.shape} and goal_index {g.shape} must match")
        if self.holding.shape != d.shape:
            self.holding = np.zeros(d.shape, bool)
            self._goal = np.full(d.shape, -1, np.int64)
            self._far = np.zeros(d.shape, np.int64)
        same = (g >= 0) & (g == self._goal) & np.isfinite(d)
        far = d > self.exit  # NaN compares False, and `same` excludes it
        self._far = np.where(self.holding & same & far, self._far + 1, 0)
        stay = self.holding & same & (self._far < self.release_ticks)
        start = np.isfinite(d) & (g >= 0) & (d < self.enter)
        self.holding = stay | start
        self._far[~self.holding] = 0
        self._goal = g.copy()
        return self.holding.copy()


def settle_controls(
    holonomic: np.ndarray,
    heading: np.ndarray,
    eps: np.ndarray,
    v: np.ndarray,
    w: np.ndarray,
    settle: np.ndarray,
    *,
    orientation_time: float,
    angular_limit: float,
    speed_limit: float,
    wheel_base: float,
    backward: np.ndarray | None = None,
    budget: np.ndarray | float | None = None,
    reverse: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The settling controls for the robots in ``settle``; the others keep (v, w).

    NH-ORCA's controls (planner.tracking) turn at w0 = sign(theta) min(|theta| / T_o, w_lim)
    whatever the speed |v_H| of the velocity to track, forward only: a v_cf of 2 mm/s behind
    the robot turns it on the spot at 4.9 rad/s. Near its goal a robot's heading does not
    matter, so the settling law changes two things, each inside the bound eps_i that NH-ORCA's
    collision-freedom assumes:

    - direction (robots in ``reverse``, default all of ``settle``): a v_cf behind the robot is
      tracked driving backwards (v < 0), measuring theta
      from the tail. The unicycle driving backwards with heading phi moves exactly like one
      driving forwards with heading phi + pi, so the tracking model and its error carry over.
      The direction changes only when the other one is SETTLE_DIRECTION_HYSTERESIS closer to
      v_cf (pose noise around the sideways direction does not flip it every tick).
    - turn rate: the nominal error is e0 = |v_H| T |sin(theta / 2)|, T = |theta| / |w0|;
      turning at k w0 (0 < k <= 1, the same arc speed v*) aligns at T / k with the error
      e0 / k, and k = e0 / b spends exactly b = min(budget, eps_i) (default eps_i):
      w = theta |sin(theta / 2)| |v_H| / b, proportional to the speed to track and quadratic
      in small heading errors (a smooth deadband: heading noise of a few degrees at full
      speed turns at a few hundredths of a rad/s instead of a tenth or two).

    Every settled command's error is checked with planner.tracking.tracking_error (the speed
    clamp included); where it would exceed eps_i, or eps_i = 0, the nominal controls stay.

    holonomic (n, 2) m/s v_cf; heading (n,) rad; eps (n,) m; v (n,) m/s, w (n,) rad/s the
    nominal controls; settle (n,) bool; backward (n,) bool the direction each robot drove last
    tick (None: forward); budget (n,) or scalar m, the error to spend (<= eps_i); reverse (n,)
    bool, who may drive backwards. orientation_time T_o s, angular_limit w_lim rad/s,
    speed_limit v_lim m/s, wheel_base lw m. Returns new arrays (v (n,), w (n,), backward (n,) bool).
    """
    vh = np.ascontiguousarray(np.asarray(holonomic, np.float64).reshape(-1, 2))
    n = vh.shape[0]
    v_out = np.array(v, np.float64, copy=True).reshape(n)
    w_out = np.array(w, np.float64, copy=True).reshape(n)
    back_out = np.zeros(n, bool)
    sel = np.flatnonzero(np.asarray(settle, bool).reshape(n))
    if sel.size == 0:
        return v_out, w_out, back_out
    bound = np.ascontiguousarray(np.asarray(eps, np.float64).reshape(n))
    spend = bound
    if budget is not None:
        spend = np.minimum(np.broadcast_to(np.asarray(budget, np.float64), (n,)), bound)
    _settle_kernel(
        vh,
        np.ascontiguousarray(np.asarray(heading, np.float64).reshape(n)),
        bound,
        np.ascontiguousarray(spend),
        sel,
        np.zeros(n, bool) if backward is None else np.ascontiguousarray(backward, bool).reshape(n),
        np.ones(n, bool) if reverse is None else np.ascontiguousarray(reverse, bool).reshape(n),
        float(orientation_time),
        float(angular_limit),
        float(speed_limit),
        float(wheel_base),
        v_out,
        w_out,
        back_out,
    )
    return v_out, w_out, back_out


@numba.njit(cache=True, inline="always")
def _wrap(a: float) -> float:
    """planner.tracking.wrap_angle of one angle: (-pi, pi]."""
    w = (a + math.pi) % (2.0 * math.pi) - math.pi
    return math.pi if w == -math.pi else w


@numba.njit(cache=True, inline="always")
def _sign(x: float) -> float:
    return 1.0 if x > 0.0 else (-1.0 if x < 0.0 else 0.0)


@numba.njit(cache=True)
def _settle_kernel(
    vh, heading, bound, spend, sel, prev, may, t_o, w_lim, v_lim, wheel_base, v_out, w_out, back_out
):
    """settle_controls robot by robot (one pass, no (n,) temporaries: 8 ms of numpy at 10,000
    robots before). The error check is planner.tracking.tracking_error written for one robot;
    tests/planner/test_at_rest.py holds the array version against it."""
    for i in sel:
        speed = math.sqrt(vh[i, 0] * vh[i, 0] + vh[i, 1] * vh[i, 1])  # hypot: 40 ns a call
        moving = speed > 1e-12
        ahead = _wrap(math.atan2(vh[i, 1], vh[i, 0]) - heading[i]) if moving else 0.0
        behind = _wrap(ahead - math.pi)
        if prev[i]:
            back = abs(behind) <= abs(ahead) + SETTLE_DIRECTION_HYSTERESIS
        else:
            back = abs(behind) + SETTLE_DIRECTION_HYSTERESIS < abs(ahead)
        back = back and moving and may[i]
        theta = behind if back else ahead
        w0 = _sign(theta) * min(abs(theta) / t_o, w_lim)
        align = max(t_o, abs(theta) / w_lim)  # T, s
        # every trigonometric term from the half angle's sine and cosine (two libm calls, not
        # seven: scalar libm, 30-70 ns a call, is where the kernel's time goes)
        sh = math.sin(0.5 * theta)
        ch = math.cos(0.5 * theta)
        e0 = speed * align * abs(sh)  # m, the nominal tracking error
        k = min(e0 / spend[i], 1.0) if spend[i] > 0.0 else 1.0
        w_new = k * w0
        h = 0.5 * abs(theta)
        ratio = 1.0 if h < 1e-6 else h * ch / abs(sh)  # (theta/2) / tan(theta/2)
        v_cap = max(v_lim - abs(w_new) * 0.5 * wheel_base, 0.0)
        v_new = min(speed * max(ratio, 0.0), v_cap)
        # tracking_error(speed, theta, v_new, w_new, t_o)
        if theta == 0.0:
            t_a = t_o
        elif w_new == 0.0 or _sign(w_new) != _sign(theta):
            continue  # never aligns: the nominal controls stay
        else:
            t_a = abs(theta) / abs(w_new)
        sinc = 1.0 - h * h / 6.0 if h < 1e-6 else abs(sh) / h
        chord = v_new * t_a * sinc
        ex = speed * t_a * (1.0 - 2.0 * sh * sh) - chord * ch
        ey = speed * t_a * (2.0 * sh * ch) - chord * sh
        if bound[i] > 0.0 and math.sqrt(ex * ex + ey * ey) <= bound[i] * (1.0 + 1e-9):
            v_out[i] = -v_new if back else v_new
            w_out[i] = w_new
            back_out[i] = back


def feed_forward(preferred: np.ndarray, goal_velocity: np.ndarray, *, vmax: float) -> np.ndarray:
    """v_pref = v_goal + eq. 5, clipped to vmax: a moving goal's velocity fed forward
    (docs/architecture.md section 12; eq. 5 alone lags a goal moving at v by |v| Ka / Vp).

    preferred (n, 2) m/s (eq. 5), goal_velocity (n, 2) m/s, vmax m/s. Returns (n, 2) m/s.
    """
    out = np.asarray(preferred, dtype=np.float64) + np.asarray(goal_velocity, dtype=np.float64)
    speed = np.hypot(out[:, 0], out[:, 1])
    over = speed > vmax
    out[over] *= (vmax / speed[over])[:, None]
    return out
