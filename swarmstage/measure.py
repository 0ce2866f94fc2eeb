"""Measuring a show: the figures of docs/architecture.md section 10, from any pose source.

:class:`Meter` is pure: fed once per control tick with the robots' positions (the simulated
truth in simulation, the tracker's poses on the lab PC), each robot's assigned goal, the show
step and the commanded (v, w), it measures

- safety: contacts (a pair that starts touching, r_i + r_j apart or closer), the minimum
  separation (centre distance minus r_i + r_j), commands beyond the wheels' motor limit;
- convergence: a transition (one show step) ends when every robot with a goal is within
  CONVERGED_DISTANCE of it; its time against the bound max_i(assigned distance_i) / vmax;
- smoothness: path length / straight-line distance, sign changes of w per metre driven,
  re-assignments within a step;
- recoveries: after a perturbation or failure, the time until every robot has converged again.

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

from planner.robot import RobotType
from planner.showrun import CONVERGED_DISTANCE

NO_STEP = -1
MOVING_DISTANCE = 0.05  # m: a robot that moved less than this has no meaningful path ratio
W_SIGN_THRESHOLD = 0.1  # rad/s: smaller turn rates do not count as a turn (noise near goals)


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
    radius: (n,) m, each robot's radius in fleet order."""

    def __init__(self, robot: RobotType, radius: np.ndarray) -> None:
        self.robot = robot
        self.radius = np.asarray(radius, np.float64)
        n = self.radius.shape[0]
        self.n = n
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
    ) -> None:
        """One control tick at time t (s). positions (n, 2) m, NaN where unknown; goal (n, 2)
        each robot's assigned goal, NaN where none; step: show step index (NO_STEP: none);
        v (n,) m/s, w (n,) rad/s the tick's commands (zeros when there were none)."""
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
        tr = self._current
        self._window_sep = min(self._window_sep, self._separation)
        # a robot whose goal moved within the step was re-assigned (goals of a step are fixed)
        both = has & np.all(np.isfinite(self._prev_goal), axis=1)
        if self._open:
            moved = np.any(goal[both] != self._prev_goal[both], axis=1)
            tr.reassignments += int(np.count_nonzero(moved))
        self._prev_goal = goal.copy()
        if not has.any():
            return
        dist = np.linalg.norm(goal[has] - pos[has], axis=1)  # NaN for an unseen robot
        if not self._bound_set:
            tr.bound = float(np.nanmax(dist, initial=0.0) / self.robot.max_speed)
            self._bound_set = True
        big = np.abs(w) > W_SIGN_THRESHOLD
        self._w_changes += int(np.count_nonzero(big & (np.sign(w) * np.sign(self._prev_w) < 0)))
        self._prev_w = np.where(big, w, self._prev_w)
        if np.all(dist < CONVERGED_DISTANCE):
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
            self.transitions.append(self._current)
            self._current = None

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
        tree = cKDTree(xy)
        dist, nearest = tree.query(xy, k=2)
        gaps = dist[:, 1] - (r + r[nearest[:, 1]])
        self._separation = float(gaps.min())
        self.min_separation = min(self.min_separation, self._separation)
        if self._separation >= 0.0:
            self._touching = set()
            return
        pairs = tree.query_pairs(r=2.0 * float(r.max()), output_type="ndarray")
        i, j = pairs[:, 0], pairs[:, 1]
        touch = np.linalg.norm(xy[i] - xy[j], axis=1) < r[i] + r[j]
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

    def add(self, t, pose, goal, v, w, step, alive) -> None:
        r = self.rows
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
    completed: bool  # the show ended with every step converged, none timed out
    extra: dict[str, Any] = field(default_factory=dict)

    def summary(self) -> dict[str, Any]:
        """The --summary JSON."""
        trans = []
        for t in self.transitions:
            d = asdict(t)
            d["ratio"] = t.ratio
            trans.append(d)
        return {
            "robots": int(self.ids.shape[0]),
            "sim_time": self.sim_time,
            "wall_time": self.wall_time,
            "speedup": self.sim_time / self.wall_time if self.wall_time > 0 else None,
            "completed": self.completed,
            "contacts": self.contacts,
            "wheel_limit_breaches": self.wheel_limit_breaches,
            "min_separation": self.min_separation,
            "transitions": trans,
            "recoveries": [asdict(r) for r in self.recoveries],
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
        completed=finished and not stuck,
        extra=extra,
        **safety,
    )
