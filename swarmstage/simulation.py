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


EventSink = Callable[[str, float, list[int]], object]  # (kind, time s, robot ids)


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
        record: EventSink,
    ) -> bool:
        """Apply the events due at time t inside an arena of half extent ``half`` (2,) m, each
        reported to ``record(kind, t, robot ids)``; True when something happened. ``active``
        (n,) is cleared for failed robots."""
        happened = False
        while self.perturbs and self.perturbs[0][0] <= t + 1e-9:
            _, fraction = self.perturbs.pop(0)
            moved = perturb(world, fraction, rng, half, robot, active)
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
) -> np.ndarray:
    """Move round(fraction * n) controlled robots to random free places (the paper's
    perturbation by hand); returns their indices."""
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
