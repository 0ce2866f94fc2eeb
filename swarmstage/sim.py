"""`swarmstage sim`, ideal loop: the planner reads the simulated true poses and its commands go
straight to the simulated world (no camera, no radio, no bus).

The show advances when every controlled robot is within 0.01 m of its goal and the step's hold
time has passed. A robot that leaves 0.02 m (hysteresis) restarts the hold, so a perturbation
during a hold is noticed. A step that does not converge within its timeout is recorded as stuck
and the show moves on.
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from planner.planner import Planner
from planner.robot import RobotType
from planner.showrun import CONVERGED_DISTANCE, ShowRunner
from simrobots.world import World, WorldConfig, random_free_poses
from swarmstage.shows import LoadedShow


@dataclass(frozen=True)
class SimOptions:
    """What to simulate. Times in seconds of simulated time."""

    seed: int = 0
    duration: float | None = None  # stop after this much simulated time (None: end of show)
    perturb: tuple[tuple[float, float], ...] = ()  # (time, fraction of robots moved)
    fail: tuple[tuple[float, tuple[int, ...]], ...] = ()  # (time, robot ids that stop dead)
    wheel_noise_rel: float = 0.01  # 1-sigma relative wheel speed error
    wheel_noise_abs: float = 0.0005  # m/s 1-sigma
    step_timeout_factor: float = 4.0  # a step is stuck after factor * bound + step_timeout_pad
    step_timeout_pad: float = 30.0  # s
    realtime: bool = False


@dataclass
class Transition:
    """Figures of one show step, from its start to convergence (docs/architecture.md section 10)."""

    step: int
    name: str
    start: float  # s
    robots: int  # controlled robots
    time: float | None = None  # s to convergence (None: stuck)
    bound: float = 0.0  # s, max_i(assigned distance_i) / vmax at the step's first tick
    min_separation: float = math.inf  # m, min over pairs of centre distance - (r_i + r_j)
    path_ratio_mean: float = 1.0  # path length / straight distance, robots moving > 5 cm
    path_ratio_max: float = 1.0
    w_sign_changes_per_m: float = 0.0  # sign changes of the turn rate per metre driven
    reassignments: int = 0
    stuck: bool = False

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


@dataclass
class SimResult:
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
    completed: bool  # every step converged and held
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


class Meter:
    """Measures the show on the ground truth, tick by tick (both loops use it).

    Feed :meth:`tick` with the true poses, each robot's assigned goal (NaN when none), the show
    step index and the commanded turn rates; it opens a Transition when the step changes and
    closes it when every robot with a goal is within CONVERGED_DISTANCE of it (by the truth).
    """

    def __init__(self, world: World, robot: RobotType) -> None:
        self.world = world
        self.robot = robot
        self.transitions: list[Transition] = []
        self.recoveries: list[Recovery] = []
        self._pending: list[Recovery] = []
        self._current: Transition | None = None
        self._open = False
        self._prev_w = np.zeros(world.n)
        self._w_changes = 0
        # the open transition's starting odometer, positions, and last assigned goals
        self._odo0 = world.odometer.copy()
        self._pos0 = world.positions.copy()
        self._prev_goal = np.full((world.n, 2), np.nan)
        self._bound_set = False

    @property
    def bound(self) -> float:
        """The current transition's bound, s (0 before its first tick with goals)."""
        return 0.0 if self._current is None else self._current.bound

    def event(self, kind: str, t: float, robots: list[int]) -> None:
        rec = Recovery(kind, t, robots)
        self.recoveries.append(rec)
        self._pending.append(rec)

    def tick(self, t: float, step: int, name: str, goal: np.ndarray, w: np.ndarray) -> None:
        world = self.world
        has = np.all(np.isfinite(goal), axis=1)
        if self._current is None or step != self._current.step:
            self.close()
            self._current = Transition(step=step, name=name, start=t, robots=int(has.sum()))
            self._open = True
            world.referee.reset_window()
            self._odo0 = world.odometer.copy()
            self._pos0 = world.positions.copy()
            self._w_changes = 0
            self._bound_set = False
            self._prev_goal = np.full_like(goal, np.nan)
        tr = self._current
        # a robot whose goal moved within the step was re-assigned (goals of a step are fixed)
        both = has & np.all(np.isfinite(self._prev_goal), axis=1)
        if self._open:
            moved = np.any(goal[both] != self._prev_goal[both], axis=1)
            tr.reassignments += int(np.count_nonzero(moved))
        self._prev_goal = goal.copy()
        if not has.any():
            return
        dist = np.linalg.norm(goal[has] - world.positions[has], axis=1)
        if not self._bound_set:
            tr.bound = float(dist.max() / self.robot.max_speed)
            self._bound_set = True
        big = np.abs(w) > 0.1
        self._w_changes += int(np.count_nonzero(big & (np.sign(w) * np.sign(self._prev_w) < 0)))
        self._prev_w = np.where(big, w, self._prev_w)
        if np.all(dist < CONVERGED_DISTANCE):
            if self._open:
                tr.time = t - tr.start
                self._finish(tr)
            for rec in self._pending:
                rec.recovered_after = t - rec.time
            self._pending.clear()

    def stuck(self) -> None:
        if self._current is not None and self._open:
            self._current.stuck = True
            self._finish(self._current)

    def close(self) -> None:
        if self._current is not None:
            if self._open:
                self._finish(self._current)
            self.transitions.append(self._current)
            self._current = None

    def _finish(self, tr: Transition) -> None:
        self._open = False
        world = self.world
        tr.min_separation = float(world.referee.window_min_separation)
        path = world.odometer - self._odo0
        straight = np.linalg.norm(world.positions - self._pos0, axis=1)
        moving = straight > 0.05
        if moving.any():
            ratio = path[moving] / straight[moving]
            tr.path_ratio_mean = float(ratio.mean())
            tr.path_ratio_max = float(ratio.max())
        total = float(path.sum())
        tr.w_sign_changes_per_m = self._w_changes / total if total > 0 else 0.0


class TraceRecorder:
    """The --trace arrays of docs/architecture.md section 9, one row per control tick."""

    def __init__(self, ids: np.ndarray, radius: np.ndarray) -> None:
        self.ids = ids
        self.radius = radius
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


def make_world(robot: RobotType, show: LoadedShow, robots: int, options: SimOptions):
    """The simulated world with random, non-overlapping starts; returns (world, rng)."""
    rng = np.random.default_rng(options.seed)
    start = random_free_poses(
        robots, show.arena.half_extent, robot.min_goal_spacing + 0.01, rng, margin=robot.diameter
    )
    world = World(
        robot,
        start,
        WorldConfig(
            wheel_noise_rel=options.wheel_noise_rel, wheel_noise_abs=options.wheel_noise_abs
        ),
        seed=options.seed + 1,
    )
    return world, rng


class Events:
    """The scheduled --perturb and --fail events, applied to the world as time passes."""

    def __init__(self, options: SimOptions, ids: np.ndarray) -> None:
        self.perturbs = sorted(options.perturb)
        self.fails = sorted(options.fail)
        self.ids = ids
        unknown = {i for _, group in self.fails for i in group} - set(ids.tolist())
        if unknown:
            raise ValueError(
                f"--fail: no robot with id {sorted(unknown)[0]} (ids are 1..{ids.shape[0]})"
            )

    def apply(
        self,
        t: float,
        world: World,
        half: np.ndarray,
        rng: np.random.Generator,
        robot: RobotType,
        active: np.ndarray,
        meter: Meter,
    ) -> bool:
        """Apply the events due at time t inside an arena of half extent ``half`` (2,) m; True
        when something happened. ``active`` (n,) is cleared for failed robots."""
        happened = False
        while self.perturbs and self.perturbs[0][0] <= t + 1e-9:
            _, fraction = self.perturbs.pop(0)
            moved = _perturb(world, fraction, rng, half, robot, active)
            meter.event("perturb", t, self.ids[moved].tolist())
            happened = True
        while self.fails and self.fails[0][0] <= t + 1e-9:
            _, group = self.fails.pop(0)
            idx = np.searchsorted(self.ids, np.asarray(group))
            world.fail(idx)
            active[idx] = False
            meter.event("fail", t, list(group))
            happened = True
        return happened


def run_ideal(robot: RobotType, show: LoadedShow, robots: int, options: SimOptions) -> SimResult:
    """Run a show on ``robots`` simulated robots with the planner in the loop."""
    n = robots
    ids = np.arange(1, n + 1, dtype=np.int64)
    world, rng = make_world(robot, show, robots, options)
    events = Events(options, ids)
    planner = Planner(robot, seed=options.seed, ids=ids)
    runner = ShowRunner(show.show)
    meter = Meter(world, robot)
    trace = TraceRecorder(ids, world.radii)
    dt = robot.control_period
    active = np.ones(n, bool)
    wall0 = time.monotonic()
    cpu0 = time.process_time()
    runner.start(world.time)
    planner.set_patterns(runner.patterns())
    timeout = None
    tick = 0
    while runner.state != "finished":
        t = world.time
        if options.duration is not None and t >= options.duration - 1e-9:
            break
        events.apply(t, world, show.arena.half_extent, rng, robot, active, meter)
        cmds = planner.step(world.poses, t, active=active)
        step = runner.step
        meter.tick(t, step, runner.step_name, cmds.goal, cmds.w)
        trace.add(t, world.poses, cmds.goal, cmds.v, cmds.w, step, world.alive)
        world.set_command(cmds.v, cmds.w)
        has = cmds.goal_index >= 0
        if timeout is None and has.any():
            timeout = options.step_timeout_factor * meter.bound + options.step_timeout_pad
        change = runner.update(t, cmds.distance, has)
        if change is None and timeout is not None and t - runner.step_started > timeout:
            meter.stuck()
            change = runner.next(t)
        if change is not None:
            planner.set_patterns(runner.patterns())
            timeout = None
        world.advance(dt)
        tick += 1
        if options.realtime:
            lag = (wall0 + world.time) - time.monotonic()
            if lag > 0:
                time.sleep(lag)
    meter.close()
    wall = time.monotonic() - wall0
    extra = {
        "loop": "ideal",
        "reassignments": planner.reassignments,
        "ticks": tick,
        "cpu_time": time.process_time()
        - cpu0,  # s of CPU the loop took (the machine may be shared)
    }
    return build_result(world, meter, trace, ids, wall, runner.state == "finished", extra)


def build_result(
    world: World,
    meter: Meter,
    trace: TraceRecorder,
    ids: np.ndarray,
    wall: float,
    finished: bool,
    extra: dict[str, Any],
) -> SimResult:
    """The run's result from the world's referee and the meter's transitions."""
    ref = world.referee
    stuck = any(tr.stuck for tr in meter.transitions)
    return SimResult(
        ids=ids,
        radius=world.radii.copy(),
        trace=trace.arrays(),
        transitions=meter.transitions,
        recoveries=meter.recoveries,
        contacts=ref.contacts,
        wheel_limit_breaches=ref.wheel_limit_breaches,
        min_separation=float(ref.min_separation),
        sim_time=world.time,
        wall_time=wall,
        completed=finished and not stuck,
        extra=extra,
    )


def _perturb(
    world: World,
    fraction: float,
    rng: np.random.Generator,
    half: np.ndarray,
    robot: RobotType,
    active: np.ndarray,
) -> np.ndarray:
    """Move round(fraction * n) controlled robots to random free places."""
    candidates = np.flatnonzero(active)
    k = int(round(fraction * world.n))
    k = max(1, min(k, candidates.size)) if fraction > 0 else 0
    moved = np.sort(rng.choice(candidates, size=k, replace=False))
    stay = np.setdiff1d(np.arange(world.n), moved)
    poses = random_free_poses(
        k,
        half,
        robot.min_goal_spacing + 0.01,
        rng,
        occupied=world.positions[stay],
        margin=robot.diameter,
    )
    world.teleport(moved, poses)
    return moved
