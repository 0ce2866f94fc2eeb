"""Robots that fail (commanded to move, not moving) and robots that are lost (not detected),
docs/architecture.md section 13.

The rule: a robot commanded |v| >= ``min_speed`` (0.02 m/s) for ``window`` (1 s) on end whose
tracked position moved less than ``min_travel`` (0.01 m) over that time is *failed*. The
planner then treats it as it treats a lost robot: it loses its goal, the goals are regenerated
for the others and NH-ORCA avoids it as a static obstacle. A failed robot is *re-admitted* when
it moves under command again: while failed it is commanded, now and then, to turn on the spot
(``probe_rate`` rad/s for ``probe_time`` s every ``probe_every`` s: its disc does not move, so
the probe cannot hit anyone), and one that turns by ``min_turn`` (0.1 rad) in a probe, or whose
position leaves ``min_travel`` of where it failed, is controllable again. A robot commanded to
turn on the spot is judged by its heading: commanded |w| >= ``min_turn_rate`` (1 rad/s) for
``window`` on end while its tracked heading turned less than ``min_turn`` in all is failed too
(a stalled robot facing away from its goal is commanded to turn, v ~ 0, and would otherwise
never be declared: campaign default seed 0 episode 32 stood 25 s so, its step stuck). And a
robot commanded more slowly than ``min_speed`` is judged by where the commands should have taken
it: commanded |v| >= ``creep_speed`` (4 mm/s) on end, the commanded displacement (the sum of
v dt along its tracked heading, so commands back and forth cancel) reaching ``creep_travel``
(5 cm) while its tracked position moved less than ``min_travel`` is failed too (a robot that
fails 11 mm from its goal is commanded eq. 5's 13 mm/s and would otherwise never be declared:
campaign default seed 0 episode 231 stood so for 22 s, its step stuck).

The loss rule (:class:`LostRobots`): a robot not detected for more than ``lost_goal_after``
(1 s) of stamp time loses its goal (the planner treats it as inactive: goals regenerated for
the others, a static obstacle at its last pose); until then it keeps its goal (the planner
node stops it while its pose is not fresh). It is active again from its first detection, and
that change of the active set regenerates the goals: it joins at that regeneration.

A lost robot is *searched for* (:meth:`LostRobots.search`): lost for ``lost_goal_after`` +
``SEARCH_REST`` (2 s, about 1 s after its goal was dropped) it is commanded, like a failed
robot, to turn on the spot (``probe_rate`` for ``probe_time`` every ``probe_every``). The
tracker finds robots by their LEDs, and a robot that stands still where an LED merges with a
reflection, or with its neighbour's, stays unseen for as long as it stands (issue 17): turning
moves its R and F LEDs 18 mm per radian, off the reflection, and the tracker sees it again.
Its disc does not move, so the turn can hit no one wherever the robot really is; the planner
node asks for it only while poses come in (a dead camera stops every robot). For up to
``SEARCH_FOR`` (20 s) after the drop the step waits for it (:meth:`LostRobots.awaited`,
planner.showrun): it neither converges nor times out without the robot.

Pure and vectorised: one call of :meth:`FailureDetector.update` per control tick, (n,) arrays in
the planner's robot order.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

MIN_SPEED = 0.02  # m/s: a command that should move a robot
WINDOW = 1.0  # s of such commands ...
MIN_TRAVEL = 0.01  # m ... over which a working robot moves at least this far
MIN_TURN_RATE = 1.0  # rad/s: a turn command that should visibly turn a robot within WINDOW
CREEP_SPEED = 0.004  # m/s: slower commands than MIN_SPEED still move a working robot ...
CREEP_TRAVEL = 0.05  # m: ... which covers more than MIN_TRAVEL of this commanded displacement
CREEP_GAP = 0.5  # s: a longer gap between ticks breaks a stretch (no evidence across it)
STALE_AFTER = 0.25  # s: a robot not detected for longer stands still, keeping its goal
LOST_GOAL_AFTER = 1.0  # s: a robot not detected for longer loses its goal
SEARCH_REST = 1.0  # s after the goal is dropped before a lost robot's first search turn
SEARCH_FOR = 20.0  # s after the goal is dropped during which the step waits for a lost robot


@dataclass(frozen=True)
class FailureRule:
    """The thresholds of the rule (module docstring): m/s, s, m, rad/s, s, s, rad."""

    min_speed: float = MIN_SPEED
    window: float = WINDOW
    min_travel: float = MIN_TRAVEL
    probe_rate: float = 1.0
    probe_time: float = 1.0
    probe_every: float = 4.0
    min_turn: float = 0.1
    min_turn_rate: float = MIN_TURN_RATE
    creep_speed: float = CREEP_SPEED
    creep_travel: float = CREEP_TRAVEL


class FailureDetector:
    """Per-robot state of the failure rule.

    ``update(stamp, poses, tracked, v_commanded, w_commanded)`` is called at the start of a
    tick with the poses (n, 3) of that tick, ``tracked`` (n,) bool (a pose is known now) and the
    forward speeds (n,) m/s and turn rates (n,) rad/s commanded on the previous tick; it returns
    ``failed`` (n,) bool. After the
    tick's commands are made, :meth:`probe` gives the turn rates (n,) rad/s for failed robots.
    ``detected`` lists (stamp, row) of every failure declared, ``readmitted`` every re-admission.
    """

    def __init__(self, rule: FailureRule | None = None) -> None:
        self.rule = rule or FailureRule()
        self.failed: np.ndarray | None = None
        self.detected: list[tuple[float, int]] = []
        self.readmitted: list[tuple[float, int]] = []

    def _reset(self, n: int) -> None:
        self.failed = np.zeros(n, bool)
        self._since = np.full(n, np.nan)  # start of the current stretch of commands, s
        self._anchor = np.zeros((n, 2))  # position where that stretch started, m
        self._failed_at = np.zeros((n, 3))  # pose when declared failed
        self._failed_stamp = np.zeros(n)  # s
        self._probe_heading = np.zeros(n)  # heading at the start of the current probe, rad
        self._turn_since = np.full(n, np.nan)  # start of the current stretch of turn commands, s
        self._turned = np.zeros(n)  # rad turned (|heading change| summed) in that stretch
        self._heading = np.full(n, np.nan)  # heading at the previous update, rad (NaN: untracked)
        self._prev_stamp = np.nan  # s, the previous update's
        self._creeping = np.zeros(n, bool)  # in a stretch of slow commands
        self._creep_anchor = np.zeros((n, 2))  # position where that stretch started, m
        self._creep_expected = np.zeros((n, 2))  # the displacement commanded since, m

    def update(
        self,
        stamp: float,
        poses: np.ndarray,
        tracked: np.ndarray,
        v_commanded: np.ndarray,
        w_commanded: np.ndarray | None = None,
    ) -> np.ndarray:
        rule = self.rule
        poses = np.asarray(poses, np.float64).reshape(-1, 3)
        n = poses.shape[0]
        if self.failed is None or self.failed.shape[0] != n:
            self._reset(n)
        assert self.failed is not None
        tracked = np.asarray(tracked, bool) & np.all(np.isfinite(poses), axis=1)
        xy = np.where(np.isfinite(poses[:, :2]), poses[:, :2], 0.0)
        commanded = (np.abs(np.asarray(v_commanded, np.float64)) >= rule.min_speed) & tracked
        commanded &= ~self.failed
        # a stretch of commands starts, or stops (not commanded, or not tracked: no evidence)
        start = commanded & np.isnan(self._since)
        self._since[start] = stamp
        self._anchor[start] = xy[start]
        self._since[~commanded & ~self.failed] = np.nan
        moved = np.linalg.norm(xy - self._anchor, axis=1) >= rule.min_travel
        restart = commanded & moved  # it moves: the window starts again from here
        self._since[restart] = stamp
        self._anchor[restart] = xy[restart]
        stuck = commanded & (stamp - self._since >= rule.window - 1e-9)
        stuck |= self._creep(stamp, xy, tracked, np.asarray(v_commanded, np.float64))
        # turn commands: the heading must follow (summed |change|, so a full turn counts)
        heading_now = np.where(tracked, poses[:, 2], np.nan)
        step = np.abs(_wrap(heading_now - self._heading))
        self._heading = heading_now
        w = np.zeros(n) if w_commanded is None else np.asarray(w_commanded, np.float64)
        spin = (np.abs(w) >= rule.min_turn_rate) & tracked & ~commanded & ~self.failed
        spin &= np.isfinite(step)  # no heading change known: no evidence
        start = spin & np.isnan(self._turn_since)
        # the stretch began when the command was given: this tick's change is its effect
        self._turn_since[start] = self._prev_stamp if np.isfinite(self._prev_stamp) else stamp
        self._turned[start] = 0.0
        self._turn_since[~spin] = np.nan
        self._turned[spin] += step[spin]
        turned_enough = spin & (self._turned >= rule.min_turn)
        self._turn_since[turned_enough] = np.nan  # it turns: the window starts again
        stuck |= spin & ~turned_enough & (stamp - self._turn_since >= rule.window - 1e-9)
        self._turn_since[stuck] = np.nan
        self._prev_stamp = float(stamp)
        for i in np.flatnonzero(stuck):
            self.detected.append((float(stamp), int(i)))
        self.failed |= stuck
        self._failed_at[stuck] = poses[stuck]
        self._failed_stamp[stuck] = stamp
        self._probe_heading[stuck] = poses[stuck, 2]
        self._since[stuck] = np.nan
        # re-admission: turned during a probe, or moved away from where it failed
        phase = self._phase(stamp)
        heading = poses[:, 2]
        turned = np.abs(_wrap(heading - self._probe_heading)) >= rule.min_turn
        away = np.linalg.norm(xy - self._failed_at[:, :2], axis=1) >= rule.min_travel
        probing = phase > 0.0
        back = self.failed & tracked & ((turned & probing) | away)
        for i in np.flatnonzero(back):
            self.readmitted.append((float(stamp), int(i)))
        self.failed &= ~back
        # the heading a probe is measured from: the last one before it starts
        resting = self.failed & tracked & ~probing
        self._probe_heading[resting] = heading[resting]
        return self.failed.copy()

    def _creep(
        self, stamp: float, xy: np.ndarray, tracked: np.ndarray, v: np.ndarray
    ) -> np.ndarray:
        """(n,) bool: robots failed by the creep rule this tick (module docstring). v (n,) m/s,
        the previous tick's commands, taken along the heading of the previous update."""
        rule = self.rule
        assert self.failed is not None
        dt = stamp - self._prev_stamp
        on = (np.abs(v) >= rule.creep_speed) & tracked & ~self.failed
        on &= np.isfinite(self._heading)  # the heading the command was driven along
        if not (np.isfinite(dt) and 0.0 < dt <= CREEP_GAP):
            on[:] = False
        go = on & self._creeping
        h = np.where(go, self._heading, 0.0)
        step = np.where(go, v * dt, 0.0)
        self._creep_expected[:, 0] += step * np.cos(h)
        self._creep_expected[:, 1] += step * np.sin(h)
        start = on & ~self._creeping
        self._creep_anchor[start] = xy[start]
        self._creep_expected[~go] = 0.0
        self._creeping = on
        d = xy - self._creep_anchor
        moved = on & (np.hypot(d[:, 0], d[:, 1]) >= rule.min_travel)
        self._creep_anchor[moved] = xy[moved]  # it moves: the stretch starts again from here
        self._creep_expected[moved] = 0.0
        e = self._creep_expected
        out = on & ~moved & (np.hypot(e[:, 0], e[:, 1]) >= rule.creep_travel)
        self._creeping &= ~out
        self._creep_expected[out] = 0.0
        return out

    def _phase(self, stamp: float) -> np.ndarray:
        """(n,) s into the current probe of each failed robot (< 0: not probing now)."""
        rule = self.rule
        assert self.failed is not None
        age = stamp - self._failed_stamp - rule.window  # rest a while before the first probe
        cycle = np.mod(age, rule.probe_every)
        out = np.where((age >= 0) & (cycle < rule.probe_time), cycle, -1.0)
        return np.where(self.failed, out, -1.0)

    def probe(self, stamp: float) -> np.ndarray:
        """(n,) rad/s: the turn on the spot commanded to failed robots this tick (0 else)."""
        if self.failed is None:
            return np.zeros(0)
        return np.where(self._phase(stamp) >= 0.0, self.rule.probe_rate, 0.0)


class LostRobots:
    """Per-robot state of the loss rule (module docstring) for ``n`` robots.

    :meth:`detected` is given, per poses message, the rows of the robots detected (ID verified,
    on a live track) and the stamp (s) of each one's last detection (the message's stamp minus
    the row's age: a coasting row does not renew it); :meth:`active` gives, at a tick's stamp
    (s), (n,) bool: detected at most ``lost_goal_after`` s before. Never detected: inactive.
    ``dropped`` lists (stamp, row) of every goal dropped by the rule, ``rejoined`` (stamp, row)
    of every robot active again after a drop.
    """

    def __init__(self, n: int, lost_goal_after: float = LOST_GOAL_AFTER) -> None:
        if not lost_goal_after >= 0.0:
            raise ValueError(f"lost_goal_after must be >= 0 s, got {lost_goal_after}")
        self.lost_goal_after = float(lost_goal_after)
        self.last_detected = np.full(n, -np.inf)  # (n,) s, stamp of the last detection
        self._active = np.zeros(n, bool)
        self._ever = np.zeros(n, bool)  # active at some tick
        self.dropped: list[tuple[float, int]] = []
        self.rejoined: list[tuple[float, int]] = []

    def detected(self, rows: np.ndarray, stamps: np.ndarray | float) -> None:
        """Robots ``rows`` (k,) int (unique) were last detected at ``stamps`` (k,) s."""
        rows = np.asarray(rows, np.int64)
        at = np.broadcast_to(np.asarray(stamps, np.float64), rows.shape)
        # fmax: a stamp never goes back (a late message), a NaN age renews nothing
        self.last_detected[rows] = np.fmax(self.last_detected[rows], at)

    def lost_for(self, stamp: float) -> np.ndarray:
        """(n,) s since each robot's last detection at ``stamp`` (inf: never detected)."""
        return np.maximum(stamp - self.last_detected, 0.0)

    def search(self, stamp: float, rule: FailureRule | None = None) -> np.ndarray:
        """(n,) rad/s: the turn on the spot commanded this tick to each robot lost for more
        than ``lost_goal_after + search_rest`` s (``rule.probe_rate`` for ``rule.probe_time``
        s every ``rule.probe_every`` s, counted from the loss; 0 for the others). A robot never
        detected is searched for on the stamp's own cycle."""
        rule = rule or FailureRule()
        lost_for = self.lost_for(stamp)
        age = np.where(
            np.isfinite(lost_for), lost_for - self.lost_goal_after - SEARCH_REST, float(stamp)
        )
        cycle = np.mod(age, rule.probe_every)
        turning = (age >= 0.0) & (cycle < rule.probe_time)
        return np.where(turning, rule.probe_rate, 0.0)

    def awaited(self, stamp: float, search_for: float = SEARCH_FOR) -> np.ndarray:
        """(n,) bool: robots that had a goal, lost now (their goal dropped) for at most
        ``search_for`` s more: the step waits for them while the search turns them
        (planner.showrun). Lost for longer, a robot is left out of the pattern (the run's
        summary says so); never detected, it was never in the pattern."""
        lost_for = self.lost_for(stamp)
        dropped = lost_for > self.lost_goal_after + 1e-9
        return self._ever & dropped & (lost_for <= self.lost_goal_after + search_for)

    def active(self, stamp: float) -> np.ndarray:
        """(n,) bool: robots that keep (or get) a goal at the tick stamped ``stamp`` (s)."""
        # 1e-9 s: a tick exactly lost_goal_after after a detection is not "more than" it
        active = self.lost_for(stamp) <= self.lost_goal_after + 1e-9
        for i in np.flatnonzero(self._active & ~active):
            self.dropped.append((float(stamp), int(i)))
        for i in np.flatnonzero(~self._active & active & self._ever):
            self.rejoined.append((float(stamp), int(i)))
        self._ever |= active
        self._active = active
        return active.copy()


def _wrap(a: np.ndarray) -> np.ndarray:
    return np.pi - np.mod(np.pi - a, 2.0 * np.pi)
