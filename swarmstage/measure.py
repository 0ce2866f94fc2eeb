"""Measuring a show: the figures of docs/architecture.md section 10, from any pose source.

:class:`Meter` is pure: fed once per control tick with the robots' positions (the simulated
truth in simulation, the tracker's poses on the lab PC), each robot's assigned goal, the show
step and the commanded (v, w), it measures

- safety: contacts (a pair that starts touching, r_i + r_j apart or closer), the minimum
  separation (centre distance minus r_i + r_j), commands beyond the wheels' motor limit;
- convergence: a transition (one show step) ends when every robot that is alive has a goal
  and is within CONVERGED_DISTANCE of it (a live robot without a goal -- lost, unassigned --
  keeps the step from converging); its time against the bound max_i(assigned distance_i) /
  vmax; the live robots without a goal at the step's last tick are its ``out_of_pattern``;
- smoothness: path length / straight-line distance, sign changes of w per metre driven,
  re-assignments within a step;
- recoveries: after a perturbation or failure, the time until every robot has converged again;
- rest: of the ticks of robots within AT_REST_DISTANCE of their goals, the fraction turning
  faster than SPIN_TURN_RATE, and per robot the reversals of the turn rate over a step
  (:class:`AtRest`; the monitor logs the same figures per tick).

Sampled at the control rate (10 Hz) it can miss a touch shorter than a tick; the simulator's
referee counts contacts at its 100 Hz sub-steps and is the ground truth of a simulated run (the
run's result carries both). The ideal loop calls a Meter directly; every run on the bus runs it
in a listener (``swarmstage.nodes.measure_node``), so a lab run gets the same summary.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np
from scipy.spatial import cKDTree
from scipy.spatial.distance import pdist

from planner.robot import RobotType
from planner.showrun import CONVERGED_DISTANCE
from simrobots.pairs import close_pairs

NO_STEP = -1
MOVING_DISTANCE = 0.05  # m: a robot that moved less than this has no meaningful path ratio
_GAP_PAD = 0.05  # m: the least gap is searched among pairs out to 2 r_max + this (simrobots.pairs)
W_SIGN_THRESHOLD = 0.1  # rad/s: smaller turn rates do not count as a turn (noise near goals)
AT_REST_DISTANCE = CONVERGED_DISTANCE  # m: a robot this close to its goal has arrived: at rest
SPIN_TURN_RATE = 0.5  # rad/s: an arrived robot turning faster than this spins (issue bar:
# at most 1 % of at-rest ticks); a third of a turn in 2 s is plainly visible on a stage
REVERSAL_TURN_RATE = 0.05  # rad/s: turn rates below this are no turn when counting reversals
# (wheel-step quantisation and pose noise give a few hundredths of a rad/s)


class AtRest:
    """At-rest figures of one show step, fed once per control tick (pure, vectorised).

    spin: of the robot-ticks within AT_REST_DISTANCE of their goal, those with |w| >
    SPIN_TURN_RATE; reversals: per robot, the sign changes of w over the step, turn rates
    below REVERSAL_TURN_RATE ignored (a turn, a pause, the same turn is no reversal).
    """

    def __init__(self, n: int) -> None:
        self.n = int(n)
        self.start()

    def start(self) -> None:
        """A new step: every count back to zero."""
        self.at_rest_ticks = 0
        self.spinning_ticks = 0
        self.reversals = np.zeros(self.n, np.int64)
        self.had_goal = np.zeros(self.n, bool)
        self.tick_at_rest = 0  # robots at rest in the latest tick
        self.tick_spinning = 0  # of them, turning faster than SPIN_TURN_RATE
        self._last_turn = np.zeros(self.n)

    def tick(self, distance: np.ndarray, w: np.ndarray) -> None:
        """distance (n,) m of each robot to its goal (NaN: no goal or not seen), w (n,) rad/s
        the tick's turn-rate commands."""
        d = np.asarray(distance, np.float64).reshape(self.n)
        w = np.asarray(w, np.float64).reshape(self.n)
        rest = d < AT_REST_DISTANCE  # NaN compares False
        spin = rest & (np.abs(w) > SPIN_TURN_RATE)
        self.tick_at_rest = int(np.count_nonzero(rest))
        self.tick_spinning = int(np.count_nonzero(spin))
        self.at_rest_ticks += self.tick_at_rest
        self.spinning_ticks += self.tick_spinning
        has = np.isfinite(d)
        self.had_goal |= has
        turn = has & (np.abs(w) > REVERSAL_TURN_RATE)
        self.reversals += turn & (np.sign(w) * np.sign(self._last_turn) < 0)
        self._last_turn = np.where(turn, w, self._last_turn)

    @property
    def spin_fraction(self) -> float:
        """Spinning robot-ticks / at-rest robot-ticks of the step so far (0 when none)."""
        return self.spinning_ticks / self.at_rest_ticks if self.at_rest_ticks else 0.0

    @property
    def tick_spin_fraction(self) -> float:
        """The latest tick's share of at-rest robots that spin (0 when none is at rest)."""
        return self.tick_spinning / self.tick_at_rest if self.tick_at_rest else 0.0

    def step_reversals(self) -> np.ndarray:
        """(k,) reversals of the robots that had a goal in the step."""
        return self.reversals[self.had_goal].copy()

    @property
    def reversals_median(self) -> float:
        """Median reversals per robot of the step so far (0 when no robot had a goal)."""
        r = self.step_reversals()
        return float(np.median(r)) if r.size else 0.0


@dataclass
class Transition:
    """Figures of one show step, from its start to convergence (docs/architecture.md
    section 10)."""

    step: int
    name: str
    start: float  # s
    robots: int  # robots with a goal at the step's first tick
    time: float | None = None  # s to convergence (None: never converged)
    bound: float = 0.0  # s, max_i(assigned distance_i) / vmax at the step's first tick
    min_separation: float = math.inf  # m, min over ticks and pairs of distance - (r_i + r_j)
    path_ratio_mean: float = 1.0  # path length / straight distance, robots moving > 5 cm
    path_ratio_max: float = 1.0
    w_sign_changes_per_m: float = 0.0  # sign changes of the turn rate per metre driven
    reassignments: int = 0
    stuck: bool = False  # the show runner timed the step out before it converged
    # at rest, over the whole step (arrival and hold; AtRest):
    at_rest_ticks: int = 0  # robot-ticks within AT_REST_DISTANCE of the goal
    spinning_ticks: int = 0  # of them, |w| > SPIN_TURN_RATE
    reversals_median: float = 0.0  # median per robot of the turn rate's sign reversals
    reversals_max: int = 0
    # ids of the robots alive but without a goal at the step's last tick (lost, unassigned)
    out_of_pattern: list[int] = field(default_factory=list)

    @property
    def spin_fraction(self) -> float:
        """Spinning / at-rest robot-ticks (0 when no robot was at rest)."""
        return self.spinning_ticks / self.at_rest_ticks if self.at_rest_ticks else 0.0

    @property
    def ratio(self) -> float | None:
        return None if self.time is None or self.bound <= 0 else self.time / self.bound


@dataclass
class Recovery:
    """A perturbation or failure and how long the swarm took to re-form."""

    kind: str  # "perturb" | "fail"
    time: float
    robots: list[int]
    recovered_after: float | None = None  # s until converged again


class Meter:
    """Measures a show tick by tick. Args: robot: the robot type (vmax, wheel limit);
    radius: (n,) m, each robot's radius in fleet order; ids: (n,) the robots' ids (what
    ``out_of_pattern`` lists; default 0..n-1)."""

    def __init__(self, robot: RobotType, radius: np.ndarray, ids: np.ndarray | None = None) -> None:
        self.robot = robot
        self.radius = np.asarray(radius, np.float64)
        n = self.radius.shape[0]
        self.n = n
        self.ids = np.arange(n, dtype=np.int64) if ids is None else np.asarray(ids, np.int64)
        if self.ids.shape != (n,):
            raise ValueError(f"ids: expected shape ({n},), got {self.ids.shape}")
        self._missing = np.zeros(n, bool)  # alive without a goal at the step's latest tick
        self.transitions: list[Transition] = []
        self.recoveries: list[Recovery] = []
        self.converged_at: list[float] = []  # every tick at which every robot had converged
        self.contacts = 0
        self.min_separation = math.inf
        self.wheel_limit_breaches = 0
        self.ticks = 0
        self.first_time: float | None = None
        self.last_time: float | None = None
        self.odometer = np.zeros(n)  # m, path driven per robot (sum of per-tick chords)
        self._touching: set[tuple[int, int]] = set()
        self._last_pos = np.full((n, 2), np.nan)
        self._pending: list[Recovery] = []
        self._current: Transition | None = None
        self._open = False
        self._window_sep = math.inf
        self._separation = math.inf  # this tick's minimum separation, m
        self._prev_w = np.zeros(n)
        self._w_changes = 0
        self._odo0 = np.zeros(n)
        self._pos0 = np.full((n, 2), np.nan)
        self._prev_goal = np.full((n, 2), np.nan)
        self._bound_set = False
        self.rest = AtRest(n)  # the current step's at-rest figures
        self.reversals: list[np.ndarray] = []  # per closed step: reversals per robot

    @property
    def bound(self) -> float:
        """The current transition's bound, s (0 before its first tick with goals)."""
        return 0.0 if self._current is None else self._current.bound

    @property
    def step(self) -> int:
        """The show step being measured (NO_STEP before the first)."""
        return NO_STEP if self._current is None else self._current.step

    # ----------------------------------------------------------------------------- inputs
    def event(self, kind: str, t: float, robots: list[int]) -> Recovery:
        """A perturbation or failure at time t (s). Its recovery is the first tick at or after
        t at which every robot has converged, whether that tick was measured already or not."""
        rec = Recovery(kind, t, list(robots))
        self.recoveries.append(rec)
        later = [c for c in self.converged_at if c >= t - 1e-9]
        if later:
            rec.recovered_after = later[0] - t
        else:
            self._pending.append(rec)
        return rec

    def tick(
        self,
        t: float,
        positions: np.ndarray,
        goal: np.ndarray,
        step: int,
        name: str,
        v: np.ndarray,
        w: np.ndarray,
        alive: np.ndarray | None = None,
    ) -> None:
        """One control tick at time t (s). positions (n, 2) m, NaN where unknown; goal (n, 2)
        each robot's assigned goal, NaN where none; step: show step index (NO_STEP: none);
        v (n,) m/s, w (n,) rad/s the tick's commands (zeros when there were none); alive (n,)
        bool: the robots that belong in the pattern (not failed; default every robot): one
        of them without a goal keeps the step from converging and, at the step's last tick,
        is out of the pattern."""
        pos = np.asarray(positions, np.float64)
        goal = np.asarray(goal, np.float64)
        w = np.asarray(w, np.float64)
        self._geometry(t, pos)
        self._wheels(np.asarray(v, np.float64), w)
        if step == NO_STEP:
            return
        has = np.all(np.isfinite(goal), axis=1)
        if self._current is None or step != self._current.step:
            self.close()
            self._current = Transition(step=step, name=name, start=t, robots=int(has.sum()))
            self._open = True
            self._window_sep = math.inf
            self._odo0 = self.odometer.copy()
            self._pos0 = pos.copy()
            self._w_changes = 0
            self._bound_set = False
            self._prev_goal = np.full_like(goal, np.nan)
            self.rest.start()
        tr = self._current
        live = np.ones(self.n, bool) if alive is None else np.asarray(alive, bool).reshape(self.n)
        self._missing = live & ~has
        self._window_sep = min(self._window_sep, self._separation)
        # a robot whose goal moved within the step was re-assigned (goals of a step are fixed)
        both = has & np.all(np.isfinite(self._prev_goal), axis=1)
        if self._open:
            moved = np.any(goal[both] != self._prev_goal[both], axis=1)
            tr.reassignments += int(np.count_nonzero(moved))
        self._prev_goal = goal.copy()
        every = np.linalg.norm(goal - pos, axis=1)  # NaN: no goal or not seen
        self.rest.tick(every, w)
        if not has.any():
            return
        dist = every[has]
        if not self._bound_set:
            tr.bound = float(np.nanmax(dist, initial=0.0) / self.robot.max_speed)
            self._bound_set = True
        big = np.abs(w) > W_SIGN_THRESHOLD
        self._w_changes += int(np.count_nonzero(big & (np.sign(w) * np.sign(self._prev_w) < 0)))
        self._prev_w = np.where(big, w, self._prev_w)
        if np.all(dist < CONVERGED_DISTANCE) and not self._missing.any():
            self.converged_at.append(t)
            if self._open:
                tr.time = t - tr.start
                self._finish(tr)
            for rec in self._pending:
                rec.recovered_after = t - rec.time
            self._pending.clear()

    def stuck(self) -> None:
        """The show runner timed the current step out: stuck, if it never converged (a step
        that converged and timed out while it re-formed after a perturbation is not)."""
        if self._current is not None and self._open:
            self._current.stuck = True
            self._finish(self._current)

    def stuck_after(self, step: int) -> bool:
        """The show runner timed out ``step``, whose transition the meter has closed already
        (the news came late): stuck, if it never converged. False when there is none."""
        for tr in reversed(self.transitions):
            if tr.step == step:
                tr.stuck = tr.stuck or tr.time is None
                return True
        return False

    def close(self) -> None:
        """End the current transition (the step changed, or the run ends)."""
        if self._current is not None:
            if self._open:
                self._finish(self._current)
            tr, rest = self._current, self.rest
            tr.out_of_pattern = self.ids[self._missing].tolist()
            tr.at_rest_ticks = rest.at_rest_ticks
            tr.spinning_ticks = rest.spinning_ticks
            reversals = rest.step_reversals()
            tr.reversals_median = float(np.median(reversals)) if reversals.size else 0.0
            tr.reversals_max = int(reversals.max(initial=0))
            self.reversals.append(reversals)
            self.transitions.append(tr)
            self._current = None

    def at_rest(self) -> dict[str, float | int]:
        """The run's at-rest figures over the closed steps: spin_fraction (spinning / at-rest
        robot-ticks), reversals_median (over every robot and step), and the counts."""
        at_rest = sum(t.at_rest_ticks for t in self.transitions)
        spinning = sum(t.spinning_ticks for t in self.transitions)
        rev = np.concatenate(self.reversals) if self.reversals else np.zeros(0, np.int64)
        return {
            "spin_fraction": spinning / at_rest if at_rest else 0.0,
            "reversals_median": float(np.median(rev)) if rev.size else 0.0,
            "reversals_max": int(rev.max(initial=0)),
            "at_rest_ticks": int(at_rest),
            "spinning_ticks": int(spinning),
        }

    # ----------------------------------------------------------------------------- figures
    def _geometry(self, t: float, pos: np.ndarray) -> None:
        self.ticks += 1
        if self.first_time is None:
            self.first_time = t
        self.last_time = t
        seen = np.all(np.isfinite(pos), axis=1)
        both = seen & np.all(np.isfinite(self._last_pos), axis=1)
        self.odometer[both] += np.linalg.norm(pos[both] - self._last_pos[both], axis=1)
        self._last_pos = np.where(seen[:, None], pos, self._last_pos)
        self._separation = math.inf
        idx = np.flatnonzero(seen)
        if idx.size < 2:
            self._touching = set()
            return
        xy, r = pos[idx], self.radius[idx]
        # the pairs out to 2 r_max + _GAP_PAD hold every gap below _GAP_PAD, so the least of
        # theirs is the least of all once it is below that (a k-d tree otherwise: a sparse swarm)
        pairs = close_pairs(xy, 2.0 * float(r.max()) + _GAP_PAD)
        i, j = pairs[:, 0], pairs[:, 1]
        delta = xy[i] - xy[j]
        gaps = np.sqrt(np.einsum("pk,pk->p", delta, delta)) - (r[i] + r[j])
        low = float(gaps.min()) if gaps.size else math.inf
        if not low <= _GAP_PAD:
            dist, nearest = cKDTree(xy).query(xy, k=2)
            low = float((dist[:, 1] - (r + r[nearest[:, 1]])).min())
        self._separation = low
        self.min_separation = min(self.min_separation, self._separation)
        if self._separation >= 0.0:
            self._touching = set()
            return
        touch = gaps < 0.0
        now = {(int(idx[a]), int(idx[b])) for a, b in pairs[touch]}
        self.contacts += len(now - self._touching)
        self._touching = now

    def _wheels(self, v: np.ndarray, w: np.ndarray) -> None:
        """Commands whose wheel speed, in whole motor steps, is beyond the motor limit."""
        robot = self.robot
        half = 0.5 * robot.wheel_base
        wheels = np.stack([v - w * half, v + w * half], axis=1) / robot.metres_per_step
        self.wheel_limit_breaches += int(
            np.count_nonzero(np.abs(np.round(wheels)) > robot.max_wheel_steps)
        )

    def _finish(self, tr: Transition) -> None:
        self._open = False
        tr.min_separation = float(self._window_sep)
        path = self.odometer - self._odo0
        straight = np.linalg.norm(self._last_pos - self._pos0, axis=1)
        moving = straight > MOVING_DISTANCE  # NaN (never seen) compares False
        if moving.any():
            ratio = path[moving] / straight[moving]
            tr.path_ratio_mean = float(ratio.mean())
            tr.path_ratio_max = float(ratio.max())
        total = float(path.sum())
        tr.w_sign_changes_per_m = self._w_changes / total if total > 0 else 0.0


class TraceRecorder:
    """The --trace arrays of docs/architecture.md section 9, one row per control tick."""

    def __init__(self, ids: np.ndarray, radius: np.ndarray) -> None:
        self.ids = np.asarray(ids, np.int64)
        self.radius = np.asarray(radius, np.float64)
        self.rows: dict[str, list] = {k: [] for k in ("t", "pose", "goal", "cmd", "step", "alive")}
        self.rows["anim"] = []  # the step's animation time, s, NaN outside (section 12)

    def add(self, t, pose, goal, v, w, step, alive, anim: float = math.nan) -> None:
        r = self.rows
        r["anim"].append(float(anim))
        r["t"].append(float(t))
        r["pose"].append(np.array(pose, np.float64))
        r["goal"].append(np.array(goal, np.float64))
        r["cmd"].append(np.column_stack([v, w]).astype(np.float64))
        r["step"].append(int(step))
        r["alive"].append(np.array(alive, bool))

    def arrays(self) -> dict[str, np.ndarray]:
        n = self.ids.shape[0]
        r = self.rows
        return {
            "t": np.asarray(r["t"], np.float64),
            "pose": np.asarray(r["pose"], np.float64).reshape(-1, n, 3),
            "goal": np.asarray(r["goal"], np.float64).reshape(-1, n, 2),
            "cmd": np.asarray(r["cmd"], np.float64).reshape(-1, n, 2),
            "step": np.asarray(r["step"], np.int64),
            "alive": np.asarray(r["alive"], bool).reshape(-1, n),
            "anim": np.asarray(r["anim"], np.float64),
            "id": self.ids.copy(),
            "radius": self.radius.copy(),
        }


@dataclass(frozen=True)
class Referee:
    """A simulator's ground-truth safety figures (its world's referee, at the physics
    sub-steps): they replace the meter's 10 Hz figures in the result."""

    contacts: int
    wheel_limit_breaches: int
    min_separation: float


@dataclass
class RunResult:
    """What a run measured. ``sim_time``: s of the run's clock (simulated time in simulation,
    the lab's monotonic time span on the lab PC); ``wall_time``: wall s it took."""

    ids: np.ndarray
    radius: np.ndarray
    trace: dict[str, np.ndarray]
    transitions: list[Transition]
    recoveries: list[Recovery]
    contacts: int
    wheel_limit_breaches: int
    min_separation: float
    sim_time: float
    wall_time: float
    # the show ended, no step timed out, and at every step's end every robot the run started
    # with was in the pattern or had failed (no step's out_of_pattern lists a robot)
    completed: bool
    extra: dict[str, Any] = field(default_factory=dict)
    at_rest: dict[str, Any] = field(default_factory=dict)  # Meter.at_rest()

    def summary(self) -> dict[str, Any]:
        """The --summary JSON."""
        trans = []
        for t in self.transitions:
            d = asdict(t)
            d["ratio"] = t.ratio
            d["at_rest"] = {
                "spin_fraction": t.spin_fraction,
                "reversals_median": t.reversals_median,
            }
            trans.append(d)
        return {
            "robots": int(self.ids.shape[0]),
            "sim_time": self.sim_time,
            "wall_time": self.wall_time,
            "speedup": self.sim_time / self.wall_time if self.wall_time > 0 else None,
            "completed": self.completed,
            # steps that ended with robots alive but out of the pattern (no goal)
            "out_of_pattern_steps": sum(1 for t in self.transitions if t.out_of_pattern),
            "contacts": self.contacts,
            "wheel_limit_breaches": self.wheel_limit_breaches,
            "min_separation": self.min_separation,
            "transitions": trans,
            "recoveries": [asdict(r) for r in self.recoveries],
            "at_rest": self.at_rest,
            **self.extra,
        }


def build_result(
    meter: Meter,
    trace: TraceRecorder,
    *,
    sim_time: float,
    wall_time: float,
    finished: bool,
    extra: dict[str, Any],
    referee: Referee | None = None,
) -> RunResult:
    """The run's result from a closed meter. With a ``referee`` (simulation) the safety
    figures are the referee's and the meter's own go to ``extra["measured"]``."""
    stuck = any(tr.stuck for tr in meter.transitions)
    stranded = any(tr.out_of_pattern for tr in meter.transitions)
    measured = {
        "contacts": meter.contacts,
        "wheel_limit_breaches": meter.wheel_limit_breaches,
        "min_separation": float(meter.min_separation),
    }
    if referee is None:
        safety = measured
    else:
        safety = {
            "contacts": referee.contacts,
            "wheel_limit_breaches": referee.wheel_limit_breaches,
            "min_separation": float(referee.min_separation),
        }
        extra = {**extra, "measured": measured}
    return RunResult(
        ids=trace.ids.copy(),
        radius=trace.radius.copy(),
        trace=trace.arrays(),
        transitions=meter.transitions,
        recoveries=meter.recoveries,
        sim_time=sim_time,
        wall_time=wall_time,
        completed=finished and not stuck and not stranded,
        extra=extra,
        at_rest=meter.at_rest(),
        **safety,
    )


# --------------------------------------------------------------------------------------------
# animated steps (docs/architecture.md section 12)

TRACKING_SETTLE = 0.5  # s of animation time before tracking errors count


def animation_figures(
    trace: dict[str, np.ndarray], names: dict[int, str], min_goal_spacing: float
) -> list[dict[str, Any]]:
    """Per animated step of a trace (ticks where ``anim`` is finite): tracking error |p - g|
    (RMS over robots and ticks, and max, m) while anim >= TRACKING_SETTLE s; goal changes per
    robot while animating (a robot's goal moving more than half the minimum goal spacing in one
    tick: goals of a step are at least that far apart, and move far less per tick); contacts
    (robot pairs touching at a tick, counted once per touch) and the minimum separation
    (centre distance minus both radii, m) at the ticks of the animation."""
    anim = np.asarray(trace.get("anim", np.zeros(0)), np.float64)
    if anim.size == 0:
        return []
    out = []
    steps = np.asarray(trace["step"])
    pose, goal, radius = trace["pose"], trace["goal"], trace["radius"]
    t = trace["t"]
    for step in np.unique(steps[np.isfinite(anim)]):
        rows = np.flatnonzero((steps == step) & np.isfinite(anim))
        late = rows[anim[rows] >= TRACKING_SETTLE - 1e-9]
        err = np.linalg.norm(pose[late, :, :2] - goal[late], axis=2)
        err = err[np.isfinite(err)]
        jumps = np.linalg.norm(np.diff(goal[rows], axis=0), axis=2)
        changes = np.nansum(jumps > 0.5 * min_goal_spacing, axis=0)
        # per tick (a post-run figure, not a hot path): pairs touching, counted when they start
        iu = np.triu_indices(pose.shape[1], k=1)
        reach = (radius[:, None] + radius[None, :])[iu]
        touching = np.zeros(len(reach), bool)
        starts, closest = 0, math.inf
        for r in rows:
            gap = np.nan_to_num(pdist(pose[r, :, :2]) - reach, nan=math.inf)
            now = gap < 0
            starts += int(np.count_nonzero(now & ~touching))
            touching = now
            if gap.size:
                closest = min(closest, float(gap.min()))
        seconds = float(anim[rows].max() - anim[rows].min()) if rows.size else 0.0
        out.append(
            {
                "step": int(step),
                "name": names.get(int(step), ""),
                "anim_time": seconds,
                "tracking_rms": float(np.sqrt(np.mean(err**2))) if err.size else None,
                "tracking_max": float(err.max()) if err.size else None,
                "goal_changes_max": int(changes.max()) if changes.size else 0,
                "goal_changes_total": int(changes.sum()),
                "contacts": int(starts),
                "min_separation": closest if math.isfinite(closest) else None,
                "start_time": float(t[rows[0]]),
            }
        )
    return out
