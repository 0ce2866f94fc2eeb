"""The simulated world both simulations run (the ideal loop and the full-loop sim backend):
what to simulate, the random start, and the scheduled perturbations and failures.

Issue-style extensions of the simulated world (moving intruders, static obstacles, failures in
the full loop) belong here, once, for both loops.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from planner.robot import RobotType
from simrobots.intruders import Intruder, Intruders, ObstacleReferee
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
    step_timeout_factor: float = 4.0  # the show runner's: a step times out after
    step_timeout_pad: float = 30.0  # factor * bound + pad s (planner.showrun)
    realtime: bool = False
    camera: str = "realistic"  # the simulated camera's profile (full loop): realistic | ideal
    intruders: tuple[Intruder, ...] = ()  # --intruder: disks walking through (section 13)
    # (time, robot ids) the planner stops seeing from that time (the ideal loop: a robot the
    # tracker lost for good; planner.failures.LostRobots drops its goal after 1 s)
    lose: tuple[tuple[float, tuple[int, ...]], ...] = ()
    # events timed from the start of a show step (campaigns: "mid-transition"), see StepEvent
    step_events: tuple[StepEvent, ...] = ()
    place: str = "anywhere"  # where --perturb puts robots down (PLACES)


PLACES = ("anywhere", "beside-robot", "beside-reflection")
# gaps at the put-down (m): robot edge to robot edge beside a robot, robot edge to the
# reflection's centre beside a reflection (a lab's hand puts robots right there)
BESIDE_ROBOT_GAP = (0.005, 0.03)
BESIDE_REFLECTION_GAP = (0.0, 0.03)
# a hand puts a robot down beside others, never in a moving robot's way: a "beside" place keeps
# the diameter + 5 mm from every robot's straight path over the next BESIDE_CLEAR_AHEAD s
BESIDE_CLEAR_AHEAD = 0.5


@dataclass(frozen=True)
class StepEvent:
    """An event ``after`` s after show step ``step`` (0-based) started, as the run sees it
    (the ideal loop: its show runner; the full loop: the measurement listener's step).
    ``kind``: "perturb" (``fraction`` of the controlled robots picked up and put down at
    ``place``, one of PLACES) or "fail" (the robots ``robots``, ids, stop dead)."""

    step: int
    after: float
    kind: str
    fraction: float = 0.0
    place: str = "anywhere"
    robots: tuple[int, ...] = ()

    def __post_init__(self) -> None:
        if self.kind not in ("perturb", "fail"):
            raise ValueError(f"step event kind must be perturb or fail, got {self.kind!r}")
        if self.step < 0 or not self.after >= 0:
            raise ValueError(f"need step >= 0 and after >= 0, got {self.step}, {self.after}")
        if self.kind == "perturb" and not 0 < self.fraction <= 1:
            raise ValueError(f"need 0 < fraction <= 1, got {self.fraction}")
        if self.kind == "fail" and not self.robots:
            raise ValueError("a fail event needs robot ids")
        if self.place not in PLACES:
            raise ValueError(f"place must be one of {PLACES}, got {self.place!r}")


def make_world(robot: RobotType, show: LoadedShow, robots: int, options: SimOptions):
    """The simulated world with random, non-overlapping starts clear of the static obstacles,
    its referee counting robots that touch an obstacle or an intruder; returns (world, rng)."""
    rng = np.random.default_rng(options.seed)
    start = free_start(robot, show, robots, rng)
    world = World(
        robot,
        start,
        WorldConfig(
            wheel_noise_rel=options.wheel_noise_rel, wheel_noise_abs=options.wheel_noise_abs
        ),
        seed=options.seed + 1,
    )
    polygons = show.show.obstacle_polygons
    if polygons or options.intruders:
        world.watch_obstacles(ObstacleReferee(polygons, Intruders(options.intruders)))
    return world, rng


def free_start(
    robot: RobotType, show: LoadedShow, robots: int, rng: np.random.Generator
) -> np.ndarray:
    """(robots, 3) random starts, apart, each at least radius + eps_max + 1 cm from every
    static obstacle (docs/architecture.md section 13). Without obstacles the draw is the one
    of before (same starts for a seed)."""
    half = show.arena.half_extent
    spacing = robot.min_goal_spacing + 0.01
    polygons = show.show.obstacle_polygons
    if not polygons:
        return random_free_poses(robots, half, spacing, rng, margin=robot.diameter)
    from planner.show import inflated_obstacles

    solid = inflated_obstacles(show.show.obstacles, robot.radius + robot.max_tracking_error + 0.01)
    import shapely

    for _ in range(50):
        cand = random_free_poses(4 * robots + 8, half, spacing, rng, margin=robot.diameter)
        ok = ~shapely.contains_xy(solid, cand[:, 0], cand[:, 1])
        ok &= shapely.distance(solid, shapely.points(cand[:, :2])) > 0
        if np.count_nonzero(ok) >= robots:
            return cand[ok][:robots]
    raise ValueError(f"cannot place {robots} robots clear of the obstacles")


def intruder_trace(options: SimOptions, times: np.ndarray) -> np.ndarray:
    """The trace key ``intruder``: (T, k, 3) x, y, radius at ``times`` (T,), NaN while absent."""
    return Intruders(options.intruders).trace(times)


def obstacle_trace(show: LoadedShow) -> np.ndarray:
    """The trace key ``obstacles``: an object array of the (m, 2) CCW polygons the run used."""
    polys = show.show.obstacle_polygons
    out = np.empty(len(polys), dtype=object)
    for i, p in enumerate(polys):
        out[i] = np.asarray(p, np.float64)
    return out


EventSink = Callable[[str, float, list[int]], object]  # (kind, time s, robot ids)


class Events:
    """The scheduled --perturb and --fail events, applied to the world as time passes."""

    def __init__(self, options: SimOptions, ids: np.ndarray) -> None:
        # (time, fraction, place)
        self.perturbs = sorted((t, f, options.place) for t, f in options.perturb)
        self.fails = sorted(options.fail)
        self.ids = ids
        self.pending = list(options.step_events)  # StepEvents whose step has not started
        self.steps_seen: set[int] = set()
        # (k, 2) arena m of the camera's static reflections (the full loop sets them; none
        # in the ideal loop: "beside-reflection" then puts robots down anywhere)
        self.reflections = np.zeros((0, 2))
        self.placements: list[tuple[float, str, int]] = []  # (t, place used, robots) applied
        groups = [g for _, g in self.fails] + [e.robots for e in self.pending]
        unknown = {i for group in groups for i in group} - set(ids.tolist())
        if unknown:
            raise ValueError(
                f"--fail: no robot with id {sorted(unknown)[0]} (ids are 1..{ids.shape[0]})"
            )

    def at_step(self, step: int, t: float) -> None:
        """The run is in show step ``step`` at time t: the step events of a step seen for
        the first time are scheduled at t + after."""
        if step < 0 or step in self.steps_seen:
            return
        self.steps_seen.add(step)
        due = [e for e in self.pending if e.step == step]
        self.pending = [e for e in self.pending if e.step != step]
        for e in due:
            if e.kind == "perturb":
                self.perturbs.append((t + e.after, e.fraction, e.place))
            else:
                self.fails.append((t + e.after, tuple(e.robots)))
        self.perturbs.sort()
        self.fails.sort()

    def apply(
        self,
        t: float,
        world: World,
        half: np.ndarray,
        rng: np.random.Generator,
        robot: RobotType,
        active: np.ndarray,
        record: EventSink,
    ) -> bool:
        """Apply the events due at time t inside an arena of half extent ``half`` (2,) m, each
        reported to ``record(kind, t, robot ids)``; True when something happened. ``active``
        (n,) is cleared for failed robots."""
        happened = False
        while self.perturbs and self.perturbs[0][0] <= t + 1e-9:
            entry = self.perturbs.pop(0)  # (t, fraction[, place]): a hook may add pairs
            fraction = entry[1]
            place = entry[2] if len(entry) > 2 else "anywhere"
            moved, used = perturb(
                world, fraction, rng, half, robot, active, place=place, reflections=self.reflections
            )
            self.placements.append((t, used, int(moved.size)))
            record("perturb", t, self.ids[moved].tolist())
            happened = True
        while self.fails and self.fails[0][0] <= t + 1e-9:
            _, group = self.fails.pop(0)
            idx = np.searchsorted(self.ids, np.asarray(group))
            world.fail(idx)
            active[idx] = False
            record("fail", t, list(group))
            happened = True
        return happened


def perturb(
    world: World,
    fraction: float,
    rng: np.random.Generator,
    half: np.ndarray,
    robot: RobotType,
    active: np.ndarray,
    *,
    place: str = "anywhere",
    reflections: np.ndarray | None = None,
) -> tuple[np.ndarray, str]:
    """Move round(fraction * n) controlled robots (at least one) by hand, the paper's
    perturbation: put down at random free places (``place`` "anywhere"), each right beside
    another robot ("beside-robot": BESIDE_ROBOT_GAP edge to edge) or beside one of the
    camera's static ``reflections`` (k, 2) m ("beside-reflection": BESIDE_REFLECTION_GAP
    from the robot's edge), never touching a robot or a static obstacle. Returns the moved
    indices and the place used ("anywhere" when no place beside was free, or no reflection)."""
    candidates = np.flatnonzero(active)
    k = int(round(fraction * world.n))
    k = max(1, min(k, candidates.size)) if fraction > 0 else 0
    moved = np.sort(rng.choice(candidates, size=k, replace=False))
    stay = np.setdiff1d(np.arange(world.n), moved)
    anchors = None
    if place == "beside-robot" and stay.size:
        anchors = world.positions[stay]
    elif place == "beside-reflection" and reflections is not None and len(reflections):
        anchors = np.asarray(reflections, np.float64)
    poses = None
    if anchors is not None:
        gap = BESIDE_ROBOT_GAP if place == "beside-robot" else BESIDE_REFLECTION_GAP
        reach = robot.diameter if place == "beside-robot" else robot.radius
        theta = world.poses[stay, 2]
        speed = world.wheels[stay].mean(axis=1)  # m/s forward, the commanded rim speeds
        velocity = speed[:, None] * np.column_stack([np.cos(theta), np.sin(theta)])
        own = world.wheels[moved].mean(axis=1)  # the moved robots keep their last command
        poses = _beside(
            world, k, anchors, reach, gap, world.positions[stay], velocity, own, rng, half, robot
        )
    used = place if poses is not None else "anywhere"
    if poses is None:
        poses = _anywhere(world, k, world.positions[stay], rng, half, robot)
    world.teleport(moved, poses)
    return moved, used


def _keep_out(world: World, xy: np.ndarray, clearance: float) -> np.ndarray:
    """(m,) bool: the points (m, 2) lie within ``clearance`` m of a static obstacle."""
    ref = world.obstacle_referee
    if ref is None or not ref.geoms.size:
        return np.zeros(xy.shape[0], bool)
    import shapely

    pts = shapely.points(xy)
    d = np.min([shapely.distance(g, pts) for g in ref.geoms], axis=0)
    inside = np.any([shapely.contains_xy(g, xy[:, 0], xy[:, 1]) for g in ref.geoms], axis=0)
    return inside | (d < clearance)


def _anywhere(world, k, occupied, rng, half, robot) -> np.ndarray:
    """(k, 3) random free poses apart from ``occupied`` (m, 2) and clear of the obstacles
    (without obstacles: one draw, the draw of before)."""
    clearance = robot.radius + 0.01
    spacing = robot.min_goal_spacing + 0.01
    taken = np.asarray(occupied, np.float64).reshape(-1, 2)
    kept = np.zeros((0, 3))
    for _ in range(100):
        poses = random_free_poses(
            k - kept.shape[0], half, spacing, rng, occupied=taken, margin=robot.diameter
        )
        poses = poses[~_keep_out(world, poses[:, :2], clearance)]
        kept = np.vstack([kept, poses])
        taken = np.vstack([taken, poses[:, :2]])
        if kept.shape[0] == k:
            return kept
    raise ValueError(f"cannot put {k} robots down clear of the obstacles")


def _beside(
    world, k, anchors, reach, gap, occupied, velocity, own, rng, half, robot
) -> np.ndarray | None:
    """(k, 3) poses each ``reach`` + U(gap) m from a random anchor (m, 2), inside the arena (a
    diameter from its edge), clear of the obstacles, and at least the diameter + 5 mm from
    every other robot (``occupied`` (m, 2), moving at ``velocity`` (m, 2) m/s) now and for the
    next BESIDE_CLEAR_AHEAD s if everyone kept going straight, the put-down robot too (at its
    own last speed ``own`` (k,) m/s along its new heading): nobody can be in anybody's way
    before the loop sees the robot. None when some robot found no such place (200 tries each).
    """
    lo = -np.asarray(half, np.float64) + robot.diameter
    hi = np.asarray(half, np.float64) - robot.diameter
    placed = np.asarray(occupied, np.float64).reshape(-1, 2)
    vel = np.asarray(velocity, np.float64).reshape(-1, 2)
    out = []
    for i in range(k):  # a handful of robots, once per event: not a control path
        a = anchors[rng.integers(anchors.shape[0], size=200)]
        phi = rng.uniform(-np.pi, np.pi, 200)
        d = reach + rng.uniform(gap[0], gap[1], 200)
        heading = rng.uniform(-np.pi, np.pi, 200)
        cand = a + d[:, None] * np.column_stack([np.cos(phi), np.sin(phi)])
        u = float(own[i]) * np.column_stack([np.cos(heading), np.sin(heading)])  # (200, 2)
        ok = np.all((cand >= lo) & (cand <= hi), axis=1)
        if placed.shape[0]:
            # the closest approach of each candidate and each robot over the next seconds:
            # relative position rel + s * w, s in [0, 1]
            rel = placed[None, :, :] - cand[:, None, :]  # (200, m, 2)
            w = (vel[None, :, :] - u[:, None, :]) * BESIDE_CLEAR_AHEAD
            len2 = np.maximum(np.sum(w**2, axis=2), 1e-12)
            s = np.clip(-np.sum(rel * w, axis=2) / len2, 0.0, 1.0)  # (200, m)
            dist = np.linalg.norm(rel + s[..., None] * w, axis=2).min(axis=1)
            ok &= dist >= robot.diameter + 0.005
        ok &= ~_keep_out(world, cand, robot.radius + 0.01)
        hits = np.flatnonzero(ok)
        if hits.size == 0:
            return None
        h = hits[0]
        placed = np.vstack([placed, cand[h]])
        vel = np.vstack([vel, u[h]])
        out.append([cand[h, 0], cand[h, 1], heading[h]])
    return np.asarray(out, np.float64)


def add_obstacle_figures(result, world: World, show: LoadedShow, options: SimOptions) -> None:
    """Put what section 13 adds into a run's result: the trace keys ``obstacles`` and
    ``intruder`` and, when the run had either, the referee's counts under ``obstacles`` in
    the summary (contacts with obstacles and intruders, closest approaches, m)."""
    result.trace["obstacles"] = obstacle_trace(show)
    result.trace["intruder"] = intruder_trace(options, result.trace["t"])
    ref = world.obstacle_referee
    if ref is not None:
        result.extra["obstacles"] = ref.summary()
