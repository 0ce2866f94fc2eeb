"""The central planner: goals, assignment every tick, preferred velocity, NH-ORCA.

One call to :meth:`Planner.step` is one control tick (docs/architecture.md section 3). The planner
keeps the state the maths needs between ticks: the current goals, the set of controllable robots,
and each robot's last collision-free holonomic velocity (what its neighbours' ORCA half-planes
use).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from planner.assign import WarmAssignment
from planner.clearing import clear_the_way
from planner.control import (
    SETTLE_DISTANCE,
    V_PREF_PERTURBATION,
    GoalHold,
    check_gain,
    feed_forward,
    perturb_preferred,
    preferred_velocity,
)
from planner.failures import FailureDetector
from planner.goals import CapacityError, Goals, generate_goals
from planner.nhorca import nh_orca, warm_up
from planner.obstacles import MovingObstacles, ObstacleSet, as_moving, as_obstacle_set
from planner.pathing import GoalPaths, Paths, standing_robot_obstacles
from planner.patterns import Pattern
from planner.robot import RobotType
from planner.showrun import CONVERGED_DISTANCE
from planner.yielding import MakeWay

# m: a standing robot that moved this far (its tracked pose, a lost robot's coast) gets its
# paths rebuilt; below it the paths of the last build stand (they are a few mm optimistic anyway)
STANDING_MOVED = 5e-3
# the most standing robots the paths go round: their cost grows with the cube of the edges (16
# per robot), and a camera that drops out at 1000 robots stands them all at once; beyond it
# NH-ORCA alone keeps robots off them, as before the paths knew of them
STANDING_PATHS_MAX = 24

# (goals at rest, stamp s) -> (positions (m, 2) m, velocities (m, 2) m/s) or None
GoalMotion = Callable[[Goals, float], "tuple[np.ndarray, np.ndarray] | None"]


@dataclass(frozen=True)
class Commands:
    """One tick's output, one row per robot in the order of the poses given to step().

    ``v`` (n,) m/s and ``w`` (n,) rad/s are the wheel-feasible controls; ``leds`` (n, 3, 3, 3)
    uint8 the LED matrix (rows x columns x RGB). ``goal_index`` (n,) is -1 and ``goal`` (n, 2)
    NaN for robots without a goal (stopped, failed, or no pattern loaded).
    """

    stamp: float
    ids: np.ndarray  # (n,) int64
    v: np.ndarray  # (n,) m/s
    w: np.ndarray  # (n,) rad/s
    leds: np.ndarray  # (n, 3, 3, 3) uint8
    holonomic: np.ndarray  # (n, 2) m/s, v_cf
    preferred: np.ndarray  # (n, 2) m/s, v_pref
    goal: np.ndarray  # (n, 2) m
    goal_index: np.ndarray  # (n,) int64 into the current Goals
    distance: np.ndarray  # (n,) m to the assigned goal (NaN without)
    eps: np.ndarray  # (n,) m, tracking error bound NH-ORCA used

    @property
    def converged(self) -> bool:
        """Every robot with a goal is within CONVERGED_DISTANCE of it."""
        d = self.distance[self.goal_index >= 0]
        return bool(d.size) and bool(np.all(d < CONVERGED_DISTANCE))


class Planner:
    """The central controller for n robots of one type.

    Args:
        robot: the robot type (Table I).
        seed: seeds goal generation (deterministic for a seed).
        ids: (n,) robot ids in pose order; defaults to 0..n-1 on the first step.
        obstacles: static obstacles ((k, 2) CCW vertex arrays or an ObstacleSet) NH-ORCA avoids.
        v_pref_perturbation: m/s, the largest random perturbation of v_pref that breaks the
            livelock of exactly symmetric situations (planner.control.perturb_preferred;
            seeded by ``seed``, so a run is deterministic); 0 switches it off.
        arena_half: (2,) m, the arena's half extent: given, with obstacles, v_pref follows the
            shortest path around them inflated by radius + eps_max (planner.pathing) through
            waypoints inside the arena (both simulated loops and the planner node give it);
            None: v_pref is eq. 5's straight line, the obstacles only in NH-ORCA.
        failures: detect failed robots from their motion (planner.failures, the rule of
            docs/architecture.md section 13); None: only robots told inactive are.
    """

    def __init__(
        self,
        robot: RobotType,
        *,
        seed: int = 0,
        ids: Sequence[int] | None = None,
        obstacles: ObstacleSet | Sequence[np.ndarray] = (),
        v_pref_perturbation: float = V_PREF_PERTURBATION,
        arena_half: np.ndarray | Sequence[float] | None = None,
        failures: FailureDetector | None = None,
    ) -> None:
        check_gain(robot.preferred_speed, robot.slowdown_distance, robot.control_period)
        self.robot = robot
        self.seed = seed
        self.obstacles = as_obstacle_set(obstacles)
        self.v_pref_perturbation = float(v_pref_perturbation)
        self._rng = np.random.default_rng((seed, 0x5EED))  # its own stream, not the goals' one
        warm_up(robot)  # compiled avoidance kernels and P_AHV now, not on the first tick
        self.ids = None if ids is None else np.asarray(ids, dtype=np.int64)
        self.patterns: tuple[Pattern, ...] = ()
        self.goals: Goals | None = None
        self.goal_positions: np.ndarray | None = None  # (m, 2) the goals this tick (moved)
        self.active: np.ndarray | None = None  # (n,) bool: robots the planner controls
        self.velocities: np.ndarray | None = None  # (n, 2) last holonomic velocities
        self.assignment: np.ndarray | None = None  # (n,) goal per robot, -1 none
        self.reassignments = 0  # goal changes of robots between consecutive ticks
        self.assigner = WarmAssignment()  # eq. 4 every tick, warm-started from the last one
        self.stopped = False
        self._goals_for: np.ndarray | None = None  # (n,) bool, the active set of the goals
        self._leds_for: tuple[Goals, np.ndarray] | None = None
        self.hold = GoalHold()  # robots at rest on their goals: v_pref = 0 (still yield)
        # robots at rest step aside for a blocked neighbour (planner.yielding)
        self.clearing = np.zeros(0, dtype=bool)  # robots clearing a moving obstacle's way
        self.make_way = MakeWay(
            radius=robot.radius,
            eps_max=robot.max_tracking_error,
            vp=robot.preferred_speed,
            ka=robot.slowdown_distance,
        )
        self.backward: np.ndarray | None = None  # (n,) bool: settling robots driving backwards
        self.failures = failures
        self._last_v: np.ndarray | None = None  # (n,) m/s commanded on the previous tick
        self._last_w: np.ndarray | None = None  # (n,) rad/s commanded on the previous tick
        self._arena_half = arena_half
        self._paths = _paths_for(self.obstacles, robot, arena_half)
        self._goal_paths: tuple[Goals, GoalPaths] | None = None  # the table of self.goals
        self._standing_at = np.zeros((0, 2))  # (k, 2) m: standing robots self._paths holds
        self._known = np.zeros(0, bool)  # (n,) robots with a pose this tick

    # ----------------------------------------------------------------------------- control
    def set_patterns(self, patterns: Sequence[Pattern]) -> None:
        """Start a new step: goals are regenerated on the next tick."""
        self.patterns = tuple(patterns)
        if self.assignment is not None:
            self.assignment[:] = -1  # a new step's first assignment is not a re-assignment
        self.goals = None
        self.goal_positions = None
        self._goals_for = None
        self.stopped = False
        self.hold.reset()
        self.make_way.reset()

    def set_obstacles(self, obstacles: ObstacleSet | Sequence[np.ndarray]) -> None:
        """New static obstacles (another show loaded): avoidance and paths from the next tick."""
        self.obstacles = as_obstacle_set(obstacles)
        self._paths = _paths_for(self.obstacles, self.robot, self._arena_half)
        self._goal_paths = None
        self._standing_at = np.zeros((0, 2))

    def failed_mask(self, n: int) -> np.ndarray:
        """(n,) bool: robots declared failed now (planner.failures; none without the rule or
        before its first tick)."""
        failed = None if self.failures is None else self.failures.failed
        if failed is None or failed.shape[0] != n:
            return np.zeros(n, bool)
        return failed.copy()

    def stop(self) -> None:
        """Operator stop: every robot gets v = w = 0 until set_patterns() is called again."""
        self.stopped = True

    def step(
        self,
        poses: np.ndarray,
        stamp: float,
        *,
        active: np.ndarray | None = None,
        fresh: np.ndarray | None = None,
        moving: MovingObstacles | tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
        obstacles: ObstacleSet | Sequence[np.ndarray] | None = None,
        goal_motion: GoalMotion | None = None,
        keep_clear: np.ndarray | None = None,
        search: np.ndarray | None = None,
    ) -> Commands:
        """One control tick.

        Args:
            poses: (n, 3) [x, y, theta] of every robot, arena frame, in id order.
            stamp: time of the poses, s.
            active: (n,) bool, False for robots the planner cannot control (failed, or lost
                for more than 1 s: planner.failures.LostRobots): they get no goal, v = w = 0,
                and the others avoid them as static obstacles; a change of the active set
                regenerates the goals.
            fresh: (n,) bool, False for robots whose pose is not fresh (not detected in the
                latest frame beyond a short coast, or an ID not verified; docs/architecture.md
                section 13): they keep their goal but get v = w = 0 this tick, and the others
                avoid them as static obstacles at their last pose until they are fresh again.
            moving: discs that do not react (people, carts, unidentified robots): positions
                (k, 2) m, velocities (k, 2) m/s, radii (k,) m; every robot avoids them alone.
            obstacles: static obstacles for this tick instead of the planner's own.
            goal_motion: for a dynamic step, (goals at rest, stamp) -> (positions (m, 2) m,
                velocities (m, 2) m/s) of the goals now, or None (planner.showrun.ShowRunner.
                goal_motion): assignment runs on the moved goals, their velocity is fed forward.
            keep_clear: (k, 2) m, more places where an inactive robot may stand (the planner
                node's coast paths of lost robots: between where each was last detected and its
                coasted pose); goals made on this tick keep min_goal_spacing from them as from
                the inactive robots' poses (a goal cleared only of the coasted pose lay 75 mm
                from a lost robot's coast path and could never be reached).
            search: (n,) rad/s, a turn on the spot for robots not controlled this tick (the
                planner node's lost robots: planner.failures.LostRobots.search), so that the
                tracker sees them again; their disc does not move. Applied while a step runs.
        """
        poses = np.asarray(poses, dtype=np.float64).reshape(-1, 3)
        n = poses.shape[0]
        if self.ids is None or self.ids.shape[0] != n:
            self.ids = np.arange(n, dtype=np.int64)
        active = np.ones(n, bool) if active is None else np.asarray(active, bool).copy()
        active &= _finite_rows(poses)
        if self.failures is not None:
            known = self._last_v is not None and self._last_v.shape[0] == n
            last_v = self._last_v if known else np.zeros(n)
            last_w = self._last_w if known else np.zeros(n)
            active &= ~self.failures.update(stamp, poses, active, last_v, last_w)
        if self.velocities is None or self.velocities.shape[0] != n:
            self.velocities = np.zeros((n, 2))
            self.assignment = np.full(n, -1, dtype=np.int64)
            self.backward = np.zeros(n, bool)
        # robots that may move this tick: controlled and on a fresh pose
        drive = active if fresh is None else active & np.asarray(fresh, bool)
        self.velocities[~drive] = 0.0
        self.active = active

        self._known = _finite_rows(poses[:, :2])
        positions = poses[:, :2].copy()
        positions[~self._known] = 0.0  # a row is finite or not as a whole (no pose at all)
        goal_pos = np.full((n, 2), np.nan)
        goal_index = np.full(n, -1, dtype=np.int64)
        leds = np.zeros((n, 3, 3, 3), dtype=np.uint8)
        goal_vel: np.ndarray | None = None
        moved = None
        if self.patterns and not self.stopped and active.any():
            self._ensure_goals(positions, active, keep_clear)
            assert self.goals is not None
            act = _rows(active)
            moved = None if goal_motion is None else goal_motion(self.goals, stamp)
            self.goal_positions = self.goals.positions if moved is None else moved[0]
            sel = self.assigner.solve(positions[act], self.goal_positions)
            goal_index[act] = sel
            goal_pos[act] = self.goal_positions[sel]
            if moved is not None:
                goal_vel = np.zeros((n, 2))
                goal_vel[act] = moved[1][sel]
            prev = self.assignment
            self.reassignments += int(np.count_nonzero((prev[act] >= 0) & (prev[act] != sel)))
        self.assignment = goal_index
        if self.goals is not None:
            leds = self._led_rows()[goal_index].reshape(n, 3, 3, 3)  # -1: the dark last row

        has_goal = goal_index >= 0
        hg = _rows(has_goal)
        if obstacles is None:
            self._route_round_standing(positions[~active & self._known])
        preferred = np.zeros((n, 2))
        if has_goal.any() and self._paths is not None and obstacles is None:
            table = self._path_table()
            preferred[hg] = table.preferred_velocity(
                positions[hg],
                goal_index[hg],
                vp=self.robot.preferred_speed,
                ka=self.robot.slowdown_distance,
            )
            if table.goal_inside.any() and moved is None:
                # a goal inside the inflated obstacles (beside a standing robot, at the mouth
                # of a gap NH-ORCA closes) is its exit point: the robot is led there, and
                # arrives, holds and converges there rather than short of the goal
                goal_pos[hg] = table.targets[goal_index[hg]]
        elif has_goal.any():
            preferred[hg] = preferred_velocity(
                positions[hg],
                goal_pos[hg],
                vp=self.robot.preferred_speed,
                ka=self.robot.slowdown_distance,
            )
        if goal_vel is not None and has_goal.any():  # moving goals (docs/architecture.md s. 12)
            preferred[hg] = feed_forward(
                preferred[hg], goal_vel[hg], vmax=self.robot.linear_speed_limit
            )
        to_goal = goal_pos - positions  # NaN without a goal
        distance = np.hypot(to_goal[:, 0], to_goal[:, 1])
        # at rest on its goal a robot prefers to stand still; NH-ORCA may still move it. A goal
        # that moves (an animated step) is never rested on: its velocity is fed forward.
        holding = self.hold.update(distance, goal_index)
        if goal_vel is not None:
            holding &= np.hypot(goal_vel[:, 0], goal_vel[:, 1]) == 0.0
        # Robots with no pose at all (never seen) cannot be avoided where they are unknown;
        # the rest, controlled or not, go into NH-ORCA, the uncontrolled ones as static.
        known = _finite_rows(poses)
        v = np.zeros(n)
        w = np.zeros(n)
        holonomic = np.zeros((n, 2))
        eps = np.zeros(n)
        # robots that have arrived step aside for a blocked neighbour (planner.yielding)
        aside, yielding = self.make_way.update(
            positions, preferred, distance, goal_index, holding, drive
        )
        # Commands.preferred keeps eq. 5; NH-ORCA gets it perturbed (symmetry breaking).
        perturbed = np.where(holding[:, None], 0.0, preferred)
        perturbed = np.where(yielding[:, None], aside, perturbed)
        # the robots in a moving obstacle's way ahead part as a group (planner.clearing)
        clearing = np.zeros(n, dtype=bool)
        if moving is not None and self.patterns and not self.stopped:
            mv = as_moving(moving)
            if mv.positions.shape[0]:
                away, clearing = clear_the_way(
                    positions,
                    mv.positions,
                    mv.velocities,
                    mv.radii,
                    radius=self.robot.radius,
                    eps_max=self.robot.max_tracking_error,
                    vp=self.robot.preferred_speed,
                    ka=self.robot.slowdown_distance,
                )
                clearing &= drive & self._known
                perturbed = np.where(clearing[:, None], away, perturbed)
        self.clearing = clearing
        if self.v_pref_perturbation > 0.0:
            perturbed = perturb_preferred(
                perturbed,
                self._rng,
                vp=self.robot.preferred_speed,
                magnitude=self.v_pref_perturbation,
            )
        if known.any():
            kn = _rows(known)
            result = nh_orca(
                poses[kn],
                self.velocities[kn],
                perturbed[kn],
                self.robot,
                dt=self.robot.control_period,
                static=~drive[kn],
                obstacles=self.obstacles if obstacles is None else obstacles,
                moving=moving,
                settle=(distance < SETTLE_DISTANCE)[kn],  # NaN (no goal) compares False
                backward=self.backward[kn],
                smooth_turns=True,  # no turn-rate chatter on heading noise (docs/control.md)
            )
            self.backward[:] = False
            self.backward[kn] = result.backward
            v[kn] = result.v
            w[kn] = result.w
            holonomic[kn] = result.holonomic
            eps[kn] = result.eps
        v[~drive] = 0.0
        w[~drive] = 0.0
        holonomic[~drive] = 0.0
        if self.failures is not None:
            self._last_v, self._last_w = v.copy(), w.copy()
            if not self.stopped:  # failed robots turn on the spot now and then (re-admission)
                probe = self.failures.probe(stamp)
                w = np.where(probe != 0.0, probe, w)
        if search is not None and self.patterns and not self.stopped:
            # lost robots turn on the spot now and then, to be seen again (planner.failures)
            search = np.asarray(search, np.float64).reshape(n)
            w = np.where((search != 0.0) & ~active, search, w)
        self.velocities = holonomic.copy()
        return Commands(
            stamp=float(stamp),
            ids=self.ids.copy(),
            v=v,
            w=w,
            leds=leds,
            holonomic=holonomic,
            preferred=preferred,
            goal=goal_pos,
            goal_index=goal_index,
            distance=distance,
            eps=eps,
        )

    # ----------------------------------------------------------------------------- goals
    def _route_round_standing(self, standing: np.ndarray) -> None:
        """Paths round the standing robots (failed, or lost with their goal dropped) as well
        as the static obstacles: positions (k, 2) m. NH-ORCA alone keeps robots off them, but
        a v_pref straight through a gap they close is a local minimum (planner.pathing.
        standing_robot_obstacles). Rebuilt when the set changes or one moves by more than
        STANDING_MOVED (a failed robot's tracked pose jitters by a millimetre or so)."""
        if self._arena_half is None:
            return
        if standing.shape[0] > STANDING_PATHS_MAX:
            standing = np.zeros((0, 2))
        last = self._standing_at
        if last.shape == standing.shape and (
            standing.shape[0] == 0 or float(np.max(np.hypot(*(standing - last).T))) < STANDING_MOVED
        ):
            return
        self._standing_at = standing.copy()
        extra = standing_robot_obstacles(
            standing,
            radius=self.robot.radius,
            eps_max=self.robot.max_tracking_error,
            obstacles=self.obstacles.polygons,
        )
        self._paths = _paths_for(self.obstacles, self.robot, self._arena_half, extra)
        self._goal_paths = None

    def _path_table(self) -> GoalPaths:
        """The shortest-path table of the current goals (built when the goals change)."""
        assert self.goals is not None and self._paths is not None
        if self._goal_paths is None or self._goal_paths[0] is not self.goals:
            self._goal_paths = (self.goals, self._paths.for_goals(self.goals.positions))
        return self._goal_paths[1]

    def _led_rows(self) -> np.ndarray:
        """(m + 1, 27) uint8: the 3x3 RGB LEDs of goal j's pattern colour in row j, all dark
        in the last row (goal index -1). Made once per set of goals: a (n, 3, 3, 3) broadcast
        write was 2 ms a tick at 10,000 robots, a row gather is a tenth of that."""
        assert self.goals is not None
        if self._leds_for is None or self._leds_for[0] is not self.goals:
            colors = np.asarray(self.goals.colors, np.uint8).reshape(-1, 3)
            rows = np.zeros((colors.shape[0] + 1, 27), np.uint8)
            rows[:-1] = np.tile(colors, 9)
            self._leds_for = (self.goals, rows)
        return self._leds_for[1]

    def _ensure_goals(
        self, positions: np.ndarray, active: np.ndarray, keep_clear: np.ndarray | None = None
    ) -> None:
        """Goals for the active set (regenerated when it changes), clear of the inactive robots
        and of ``keep_clear`` (k, 2) m. Between regenerations an inactive robot's pose can still
        move (the tracker coasts a lost track on) and a coast path can grow: goals that come
        closer than the spacing to any of them, by more than 1 mm, are pushed clear again."""
        key = np.array(active, bool)
        # robots never seen have no pose (positions holds 0 for them): nothing to clear or draw
        static = positions[~active & self._known]
        clear = static[:, :2]
        if keep_clear is not None:
            clear = np.vstack([clear, np.asarray(keep_clear, np.float64).reshape(-1, 2)])
        spacing = self.robot.min_goal_spacing
        if self.goals is not None and _same_set(key, self._goals_for):
            if clear.shape[0] and _closest(self.goals.positions, clear) < spacing - 1e-3:
                self.goals = Goals(
                    _clear_of(self.goals.positions, clear, spacing),
                    self.goals.pattern,
                    self.goals.colors,
                    self.goals.spacing,
                )
            return
        n_active = int(np.count_nonzero(key))
        inside = self._static_in_patterns(static)
        # Robots that died inside a pattern take part in drawing it: make goals for them too,
        # hand them the goals nearest to where they stand, and give the rest to the others.
        need = n_active + int(inside.sum())
        goals = self._goals_for_count(need, positions.shape[0])
        if goals.positions.shape[0] > need:
            # more goals than robots (the count asked for did not fit): the robots that draw
            # keep the goals nearest to them
            drawing = np.vstack([positions[active, :2], static[inside, :2]])
            keep = np.sort(assign_goals_partial(drawing, goals.positions))
            goals = Goals(goals.positions[keep], goals.pattern[keep], goals.colors[keep])
        if inside.any():
            taken = assign_goals_partial(static[inside], goals.positions)
            keep = np.setdiff1d(np.arange(goals.positions.shape[0]), taken)
            goals = Goals(goals.positions[keep], goals.pattern[keep], goals.colors[keep])
        if clear.shape[0]:
            goals = Goals(
                _clear_of(goals.positions, clear, spacing),
                goals.pattern,
                goals.colors,
            )
        self.goals = goals
        self._goals_for = key

    def _goals_for_count(self, count: int, fleet: int) -> Goals:
        """Goals for ``count`` robots at the minimum spacing. A Lloyd run's capacity is not
        monotonic in the count (a campaign disk held 22, 24 and 26 robots but not 23, and the
        planner tick that regenerated goals for 23 after a loss raised): when ``count`` does
        not fit, the goals of the next count up to the fleet's (+ 2) that does (the caller
        keeps ``count`` of them)."""
        spacing = self.robot.min_goal_spacing
        last = max(count, fleet) + 2
        for k in range(count, last + 1):
            try:
                return generate_goals(self.patterns, k, seed=self.seed, min_spacing=spacing)
            except CapacityError:
                if k == last:
                    raise
        raise AssertionError("unreachable")

    def _static_in_patterns(self, static: np.ndarray) -> np.ndarray:
        if static.shape[0] == 0:
            return np.zeros(0, bool)
        tol = 0.5 * self.robot.min_goal_spacing
        inside = np.zeros(static.shape[0], bool)
        for pattern in self.patterns:
            inside |= pattern.contains(static, tol=tol)
        return inside


def _paths_for(
    obstacles: ObstacleSet,
    robot: RobotType,
    arena_half: np.ndarray | Sequence[float] | None,
    extra: Sequence[np.ndarray] = (),
) -> Paths | None:
    """The visibility graph of the static obstacles and ``extra`` path obstacles ((k, 2) m
    each: the standing robots', planner.pathing.standing_robot_obstacles); None without any."""
    if (len(obstacles) == 0 and not extra) or arena_half is None:
        return None
    return Paths.build(
        [*obstacles.polygons, *extra],
        clearance=robot.radius + robot.max_tracking_error,
        arena_half=arena_half,
    )


def assign_goals_partial(robots: np.ndarray, goals: np.ndarray) -> np.ndarray:
    """Indices of the goals taken by ``robots`` (k, 2) out of ``goals`` (m, 2), k <= m,
    minimising the sum of squared distances."""
    from scipy.optimize import linear_sum_assignment

    cost = ((robots[:, None, :] - goals[None, :, :]) ** 2).sum(axis=2)
    _, cols = linear_sum_assignment(cost)
    return cols


def _closest(points: np.ndarray, others: np.ndarray) -> float:
    """The smallest distance, m, between ``points`` (m, 2) and ``others`` (k, 2) (inf if empty)."""
    if points.shape[0] == 0 or others.shape[0] == 0:
        return float("inf")
    delta = points[:, None, :] - others[None, :, :]
    return float(np.sqrt((delta**2).sum(axis=2).min()))


def _clear_of(goals: np.ndarray, obstacles: np.ndarray, clearance: float) -> np.ndarray:
    """Goals (m, 2) m moved at least ``clearance`` m from the static robots ``obstacles``
    (k, 2) and from one another.

    Each goal within ``clearance`` of a static robot is pushed radially out to it; a push can
    bring two goals closer than ``clearance`` (a campaign goal pushed 0.093 m from its
    neighbour's, below the 0.11 m spacing: two robots that could not both reach their goals),
    so pairs that are too close are then spread apart symmetrically, and the static pushes
    applied again, for up to 50 rounds (a few suffice: the overlaps are millimetres)."""
    from scipy.spatial import cKDTree

    out = _push_out(goals.copy(), obstacles, clearance)
    for _ in range(50):
        pairs = cKDTree(out).query_pairs(clearance * (1.0 - 1e-9), output_type="ndarray")
        if pairs.shape[0] == 0:
            break
        i, j = pairs[:, 0], pairs[:, 1]
        delta = out[i] - out[j]
        dist = np.maximum(np.linalg.norm(delta, axis=1), 1e-9)
        # each goal of a pair moves half the shortfall, plus 1 % so the round makes progress
        shift = delta / dist[:, None] * (0.505 * (clearance - dist))[:, None]
        move = np.zeros_like(out)
        np.add.at(move, i, shift)
        np.add.at(move, j, -shift)
        out = _push_out(out + move, obstacles, clearance)
    return out


def _push_out(goals: np.ndarray, obstacles: np.ndarray, clearance: float) -> np.ndarray:
    """Push goals radially out of ``clearance`` around static obstacles (k, 2)."""
    out = goals
    delta = out[:, None, :] - obstacles[None, :, :]
    dist = np.linalg.norm(delta, axis=2)
    close = dist < clearance
    if not close.any():
        return out
    gi, oi = np.nonzero(close)
    d = np.maximum(dist[gi, oi], 1e-9)
    out = out.copy()
    out[gi] = obstacles[oi] + delta[gi, oi] / d[:, None] * clearance
    return out


def _finite_rows(a: np.ndarray) -> np.ndarray:
    """(n,) bool: every entry of row i of a (n, k) is finite (np.all(..., axis=1) reduces
    over the short axis at 80 ns a row: 0.8 ms a call at 10,000 robots)."""
    ok = np.isfinite(a[:, 0])
    for k in range(1, a.shape[1]):
        ok &= np.isfinite(a[:, k])
    return ok


def _rows(mask: np.ndarray) -> slice | np.ndarray:
    """The rows a (n,) bool mask selects, as an index: the whole slice when it selects every
    row (the usual tick: then a[rows] is a view, not a copy), else their indices."""
    return slice(None) if mask.all() else np.flatnonzero(mask)


def _same_set(active: np.ndarray, before: np.ndarray | None) -> bool:
    """The same (n,) bool active set as the goals were made for."""
    return before is not None and before.shape == active.shape and np.array_equal(before, active)
