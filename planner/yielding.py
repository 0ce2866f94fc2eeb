"""Making way for a blocked robot: robots at rest on their goals step aside (docs/control.md,
"Making way"; docs/architecture.md section 3).

A robot resting on its goal has v_pref = 0 (planner.control.GoalHold) and moves only as far as
its ORCA half-planes force it. In a tight formation that is not enough: a robot that must pass
between two neighbours resting 0.21 m apart (NH-ORCA needs 2 x 2 (r + eps_max) = 0.22 m for
the e-puck) creeps at a few mm/s, its reciprocal push on them is as small, and whenever they
are pushed out of the hold eq. 5 pulls them back (a 200-episode campaign had a robot 13 cm
from its goal for 20 s, and a step that timed out). So:

- **Blocked**: a robot with a goal, more than SETTLE_DISTANCE from it, that has not come
  BLOCKED_PROGRESS closer to it for BLOCKED_TICKS ticks in a row. It stays blocked (asking
  for way) until it is within SETTLE_DISTANCE, its goal changes, or YIELD_TICKS have passed
  (then it must stall again to ask again).
- **Making way**: a robot that has arrived (holding on its goal, or making way last tick) and
  lies in a blocked robot's corridor -- ahead of it along its preferred velocity, at most
  min(distance to goal, YIELD_LOOKAHEAD) ahead, less than the clearance c = 2 (r + eps_max) +
  eps_max to the side -- gets v_pref = (Vp / Ka) (c - |q|) away from the corridor's axis (q its
  signed offset from it, eq. 5 towards the corridor's edge), at most YIELD_SPEED. NH-ORCA runs on
  it as on everyone (no contact is traded for it). Out of every corridor it heads home by
  eq. 5 and holds again.

A robot that makes way does not count as stalled itself. All arrays are batched over the n
robots in the planner's order; positions in m, velocities in m/s.
"""

from __future__ import annotations

import numpy as np

from planner.control import SETTLE_DISTANCE

BLOCKED_TICKS = 20  # control ticks (2 s at 10 Hz) without progress before a robot asks for way
BLOCKED_PROGRESS = 0.02  # m: coming this much closer to its goal is progress (1 cm/s over 2 s,
# a twelfth of Vp: a robot creeping into a gap too narrow for it makes less)
YIELD_TICKS = 100  # control ticks (10 s): the longest a blocked robot is made way for at a time
YIELD_LOOKAHEAD = 0.3  # m: how far ahead of a blocked robot its corridor reaches
YIELD_SPEED = 0.03  # m/s: the fastest a robot makes way (a quarter of Vp)


class MakeWay:
    """Which robots are blocked, and the preferred velocity of the ones that make way for them.

    Args:
        radius: robot radius r, m. eps_max: the largest tracking error, m (the corridor's
            half width is 2 (r + eps_max) + eps_max). vp: preferred speed Vp, m/s. ka:
            slowdown distance Ka, m. The other parameters default to the module constants.
    """

    def __init__(
        self,
        *,
        radius: float,
        eps_max: float,
        vp: float,
        ka: float,
        blocked_ticks: int = BLOCKED_TICKS,
        progress: float = BLOCKED_PROGRESS,
        yield_ticks: int = YIELD_TICKS,
        lookahead: float = YIELD_LOOKAHEAD,
        speed: float = YIELD_SPEED,
    ) -> None:
        if not (radius > 0 and eps_max >= 0 and vp > 0 and ka > 0):
            raise ValueError("need radius > 0, eps_max >= 0, vp > 0, ka > 0")
        if blocked_ticks < 1 or yield_ticks < 1 or not (progress > 0 and lookahead > 0):
            raise ValueError("need blocked_ticks, yield_ticks >= 1, progress, lookahead > 0")
        self.clearance = 2.0 * (radius + eps_max) + eps_max  # m, the corridor's half width
        self.gain = vp / ka  # 1/s, eq. 5 inside the slowdown disc
        self.blocked_ticks = int(blocked_ticks)
        self.progress = float(progress)
        self.yield_ticks = int(yield_ticks)
        self.lookahead = float(lookahead)
        self.speed = float(speed)
        self.reset()

    def reset(self) -> None:
        """Forget every robot's progress (a new step)."""
        self._goal = np.zeros(0, np.int64)
        self._best = np.zeros(0)  # m, each robot's distance at its last progress
        self._stall = np.zeros(0, np.int64)  # ticks since the last progress
        self._asking = np.zeros(0, np.int64)  # ticks each robot has been blocked (0: not)
        self.blocked = np.zeros(0, bool)  # (n,) asking for way this tick
        self.yielding = np.zeros(0, bool)  # (n,) making way this tick
        self.events = 0  # times a robot became blocked

    def _resize(self, n: int) -> None:
        if self._goal.shape[0] != n:
            self._goal = np.full(n, -1, np.int64)
            self._best = np.full(n, np.inf)
            self._stall = np.zeros(n, np.int64)
            self._asking = np.zeros(n, np.int64)
            self.blocked = np.zeros(n, bool)
            self.yielding = np.zeros(n, bool)

    def update(
        self,
        positions: np.ndarray,
        preferred: np.ndarray,
        distance: np.ndarray,
        goal_index: np.ndarray,
        holding: np.ndarray,
        drive: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray]:
        """One tick. positions (n, 2) m; preferred (n, 2) m/s, eq. 5 (or the path's) before the
        hold; distance (n,) m to the goal (NaN without); goal_index (n,) (-1: none); holding
        (n,) bool, GoalHold's latch this tick; drive (n,) bool, robots that may move.

        Returns (velocity (n, 2) m/s, yielding (n,) bool): the preferred velocity of each robot
        that makes way (zero elsewhere) and which robots do."""
        p = np.asarray(positions, np.float64).reshape(-1, 2)
        n = p.shape[0]
        self._resize(n)
        d = np.asarray(distance, np.float64).reshape(n)
        g = np.asarray(goal_index, np.int64).reshape(n)
        pref = np.asarray(preferred, np.float64).reshape(n, 2)
        move = np.asarray(drive, bool).reshape(n) & (g >= 0) & np.isfinite(d)
        arrived = move & (np.asarray(holding, bool).reshape(n) | self.yielding)

        # progress: the distance at the last progress, and the ticks since then
        same = move & (g == self._goal)
        fresh = ~same | (d < self._best - self.progress) | self.yielding | (d < SETTLE_DISTANCE)
        self._best = np.where(fresh, np.where(move, d, np.inf), self._best)
        self._stall = np.where(fresh, 0, self._stall + 1)
        self._goal = np.where(move, g, -1)
        # blocked: latched from the stall until it is close, its goal changes or time is up
        keep = same & (self._asking > 0) & (d >= SETTLE_DISTANCE)
        keep &= self._asking < self.yield_ticks
        start = move & ~arrived & (self._stall >= self.blocked_ticks) & (d >= SETTLE_DISTANCE)
        start &= ~keep
        self.events += int(np.count_nonzero(start))
        self._asking = np.where(keep, self._asking + 1, np.where(start, 1, 0))
        blocked = self._asking > 0
        self._stall[blocked] = 0  # timed out, it must stall BLOCKED_TICKS again to ask again
        velocity = np.zeros((n, 2))
        yielding = np.zeros(n, bool)
        speed = np.hypot(pref[:, 0], pref[:, 1])
        askers = np.flatnonzero(blocked & (speed > 0.0))
        helpers = np.flatnonzero(arrived)
        if askers.size and helpers.size:
            u = pref[askers] / speed[askers, None]  # (a, 2) the corridor's direction
            normal = np.column_stack([-u[:, 1], u[:, 0]])
            rel = p[None, helpers, :] - p[askers, None, :]  # (a, h, 2)
            along = np.einsum("ahk,ak->ah", rel, u)
            side = np.einsum("ahk,ak->ah", rel, normal)
            reach = np.minimum(d[askers], self.lookahead)[:, None]
            inside = (along > 0.0) & (along <= reach) & (np.abs(side) < self.clearance)
            inside &= askers[:, None] != helpers[None, :]
            if inside.any():
                sign = np.where(side >= 0.0, 1.0, -1.0)
                push = np.where(inside, self.gain * (self.clearance - np.abs(side)) * sign, 0.0)
                total = np.einsum("ah,ak->hk", push, normal)  # (h, 2), summed over the askers
                mag = np.hypot(total[:, 0], total[:, 1])
                scale = np.where(mag > self.speed, self.speed / np.maximum(mag, 1e-12), 1.0)
                on = inside.any(axis=0)
                velocity[helpers[on]] = (total * scale[:, None])[on]
                yielding[helpers[on]] = True
        self.blocked = blocked
        self.yielding = yielding
        return velocity, yielding.copy()
