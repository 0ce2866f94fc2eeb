"""Planner figures: goal generation and the control tick split into its stages."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from planner.assign import assign_goals
from planner.goals import clear_cache, generate_goals
from planner.nhorca import bench_scene, nh_orca
from planner.orca import orca_velocities
from planner.patterns import disk
from planner.planner import Planner
from swarmstage.bench.timing import median_ms
from swarmstage.config import load_robot_type

SIZES = (10, 50, 200, 1000)
RVO2_MS_AT_1000 = 2.0  # RVO2 (C++) per step for 1000 agents on this class of machine (issue 2)


def run(quick: bool) -> dict[str, Any]:
    robot = load_robot_type("epuck")
    sizes = SIZES[:2] if quick else SIZES
    out: dict[str, Any] = {"goal_generation": {}, "tick": {}}
    for n in sizes:
        # a disk holding n goals at ~0.2 m spacing, like the paper show's density
        radius = math.sqrt(n * 0.2**2 / math.pi)
        pattern = disk((0.0, 0.0), radius, (255, 0, 0))
        reps = 2 if quick else (5 if n >= 1000 else 10)
        out["goal_generation"][str(n)] = median_ms(
            lambda p=pattern, n=n: _uncached_goals(p, n), repeat=reps, warmup=0
        )
    for n in sizes:
        out["tick"][str(n)] = _tick_row(robot, n, quick)
    if "1000" in out["tick"]:
        full = out["tick"]["1000"]["planner_step"]["median_ms"]
        orca = out["tick"]["1000"]["holonomic_orca"]["median_ms"]
        out["vs_rvo2_at_1000"] = {
            "rvo2_reference_ms": RVO2_MS_AT_1000,
            "holonomic_orca_ratio": orca / RVO2_MS_AT_1000,
            "planner_step_ratio": full / RVO2_MS_AT_1000,
            "planner_step_target_ms": 50.0,
        }
        out["vs_rvo2_at_1000"].update(_pyrvo_at(1000, robot, quick))
    return out


def _uncached_goals(pattern, n: int):
    # generate_goals memoises on (patterns, n, seed, spacing): time the real work
    clear_cache()
    return generate_goals([pattern], n, seed=0)


def _tick_row(robot, n: int, quick: bool) -> dict[str, Any]:
    """The control tick's stages on a random crowd of n robots (0.2 m apart on average)."""
    poses, velocities, preferred = bench_scene(n, 0)
    goals = poses[:, :2] + preferred * 5.0
    radii = np.full(n, robot.radius)
    reps = 3 if quick else (20 if n >= 1000 else 50)
    row = {
        "assignment": median_ms(lambda: assign_goals(poses[:, :2], goals), repeat=reps),
        "holonomic_orca": median_ms(
            lambda: orca_velocities(
                poses[:, :2],
                velocities,
                preferred,
                radii,
                max_speed=robot.linear_speed_limit,
                tau=robot.time_horizon,
                dt=robot.control_period,
                neighbor_dist=robot.neighbor_dist,
                max_neighbors=robot.max_neighbors,
            ),
            repeat=reps,
        ),
        "nh_orca": median_ms(
            lambda: nh_orca(poses, velocities, preferred, robot, dt=robot.control_period),
            repeat=reps,
        ),
    }
    planner = Planner(robot, seed=0)
    radius = math.sqrt(n * 0.2**2 / math.pi)
    planner.set_patterns([disk((0.0, 0.0), radius, (255, 0, 0))])
    planner.step(poses, 0.0)  # goals are generated once, outside the timed tick
    row["planner_step"] = median_ms(lambda: planner.step(poses, 0.0), repeat=reps)
    return row


def _pyrvo_at(n: int, robot, quick: bool) -> dict[str, Any]:
    """RVO2 itself (C++, through the pyrvo bindings) stepping the same crowd, if installed."""
    try:
        import pyrvo
    except ImportError:
        return {"pyrvo_ms": None, "pyrvo": "not installed (test extra)"}
    poses, velocities, preferred = bench_scene(n, 0)
    nd, mn, tau, r, vmax = (
        robot.neighbor_dist,
        robot.max_neighbors,
        robot.time_horizon,
        robot.radius,
        robot.linear_speed_limit,
    )
    sim = pyrvo.RVOSimulator(robot.control_period, nd, mn, tau, tau, r, vmax)
    for i in range(n):
        pos = (float(poses[i, 0]), float(poses[i, 1]))
        vel = (float(velocities[i, 0]), float(velocities[i, 1]))
        sim.add_agent(pos, nd, mn, tau, tau, r, vmax, vel)
        sim.set_agent_pref_velocity(i, (float(preferred[i, 0]), float(preferred[i, 1])))
    timing = median_ms(sim.do_step, repeat=3 if quick else 20)
    return {"pyrvo_ms": timing["median_ms"], "pyrvo_timing": timing}
