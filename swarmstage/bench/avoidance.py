"""Avoidance figures: holonomic ORCA and NH-ORCA beside RVO2 (pyrvo's do_step) on the same
moving crowd, in the same run; the compiled kernels' first-call (compile) time.

The crowd: n robots on a jittered 0.15 m grid, random headings, driving to goals on a
hexagonal lattice filling a disk (robot diameter + 2 eps_max apart, assigned once by the
Hungarian method), in closed loop: eq. 5, NH-ORCA, exact unicycle integration. The first five
ticks (robots starting up) are not timed; on each timed tick, ORCA, NH-ORCA and RVO2 step the
same state (RVO2 gets the positions, last holonomic velocities and preferred velocities), in
turn, so load on the machine hits the three alike; the ratios are medians of per-tick ratios.
"""

from __future__ import annotations

import math
import os
import subprocess
import sys
import tempfile
import time
from typing import Any

import numpy as np

from planner.control import preferred_velocity
from planner.nhorca import nh_orca
from planner.orca import orca_velocities
from swarmstage.config import load_robot_type

SIZES = (200, 1000, 2000)
WARMUP_TICKS = 5


def crowd(n: int, robot, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """(poses (n, 3), goals (n, 2)): a jittered grid that is to form a disk."""
    from scipy.optimize import linear_sum_assignment

    rng = np.random.default_rng(seed)
    side = int(math.ceil(math.sqrt(n)))
    grid = np.stack(np.meshgrid(np.arange(side), np.arange(side)), -1).reshape(-1, 2)[:n] * 0.15
    start = grid - grid.mean(axis=0) + rng.uniform(-0.02, 0.02, (n, 2))
    s = robot.min_goal_spacing
    reach = int(math.sqrt(n) * 1.2) + 2
    i, j = np.meshgrid(np.arange(-reach, reach + 1), np.arange(-reach, reach + 1))
    lattice = np.stack([(i + 0.5 * (j % 2)) * s, j * s * math.sqrt(3) / 2], -1).reshape(-1, 2)
    lattice = lattice[np.argsort(np.hypot(lattice[:, 0], lattice[:, 1]), kind="stable")][:n]
    cost = ((start[:, None, :] - lattice[None, :, :]) ** 2).sum(axis=2)
    _, cols = linear_sum_assignment(cost)
    heading = rng.uniform(-np.pi, np.pi, n)
    return np.column_stack([start, heading]), lattice[cols]


def unicycle(poses: np.ndarray, v: np.ndarray, w: np.ndarray, dt: float) -> np.ndarray:
    """Exact integration of constant (v, w) over dt."""
    x, y, th = poses.T
    straight = np.abs(w) < 1e-12
    ws = np.where(straight, 1.0, w)
    th2 = th + w * dt
    dx = np.where(straight, v * dt * np.cos(th), v / ws * (np.sin(th2) - np.sin(th)))
    dy = np.where(straight, v * dt * np.sin(th), -v / ws * (np.cos(th2) - np.cos(th)))
    return np.column_stack([x + dx, y + dy, np.arctan2(np.sin(th2), np.cos(th2))])


def _stats(samples: list[float]) -> dict[str, float]:
    a = np.asarray(samples) * 1e3
    return {
        "median_ms": float(np.median(a)),
        "p10_ms": float(np.percentile(a, 10)),
        "p90_ms": float(np.percentile(a, 90)),
        "repeat": int(a.size),
    }


def crowd_row(n: int, ticks: int, robot=None) -> dict[str, Any]:
    """ORCA, NH-ORCA and RVO2 on `ticks` timed ticks of the moving crowd of n robots."""
    robot = robot or load_robot_type("epuck")
    dt = robot.control_period
    poses, goals = crowd(n, robot)
    vel = np.zeros((n, 2))
    radii = np.full(n, robot.radius)
    kw = dict(
        max_speed=robot.linear_speed_limit,
        tau=robot.time_horizon,
        dt=dt,
        neighbor_dist=robot.neighbor_dist,
        max_neighbors=robot.max_neighbors,
    )
    sim = rvo_simulator(robot, n, dt)
    t_orca: list[float] = []
    t_nh: list[float] = []
    t_rvo: list[float] = []
    fallback = 0
    speed = []
    for tick in range(WARMUP_TICKS + ticks):
        pref = preferred_velocity(
            poses[:, :2], goals, vp=robot.preferred_speed, ka=robot.slowdown_distance
        )
        timed = tick >= WARMUP_TICKS
        t0 = time.perf_counter()
        orca_velocities(poses[:, :2], vel, pref, radii, **kw)
        t1 = time.perf_counter()
        res = nh_orca(poses, vel, pref, robot, dt=dt)
        t2 = time.perf_counter()
        if sim is not None:
            for k in range(n):
                sim.set_agent_position(k, (float(poses[k, 0]), float(poses[k, 1])))
                sim.set_agent_velocity(k, (float(vel[k, 0]), float(vel[k, 1])))
                sim.set_agent_pref_velocity(k, (float(pref[k, 0]), float(pref[k, 1])))
            t3 = time.perf_counter()
            sim.do_step()
            if timed:
                t_rvo.append(time.perf_counter() - t3)
        if timed:
            t_orca.append(t1 - t0)
            t_nh.append(t2 - t1)
            fallback += int(res.fallback.sum())
            speed.append(float(np.hypot(res.holonomic[:, 0], res.holonomic[:, 1]).mean()))
        vel = res.holonomic
        poses = unicycle(poses, res.v, res.w, dt)
    row: dict[str, Any] = {
        "holonomic_orca": _stats(t_orca),
        "nh_orca": _stats(t_nh),
        "mean_speed_m_s": float(np.mean(speed)),
        "fallback_fraction": fallback / (n * ticks),
    }
    if t_rvo:
        row["rvo2_do_step"] = _stats(t_rvo)
        rvo = np.asarray(t_rvo)
        row["orca_over_rvo2"] = float(np.median(np.asarray(t_orca) / rvo))
        row["nh_orca_over_rvo2"] = float(np.median(np.asarray(t_nh) / rvo))
    else:
        row["rvo2_do_step"] = None
        row["rvo2"] = "pyrvo not installed (test extra)"
    return row


_FIRST_CALL = """
import json, time
t0 = time.perf_counter()
import numpy as np
from planner.nhorca import nh_orca
from planner.orca import orca_velocities
from planner.tracking import polygon_table
from swarmstage.config import load_robot_type
t1 = time.perf_counter()
robot = load_robot_type("epuck")
poses = np.array([[0.0, 0.0, 0.0], [0.3, 0.0, 3.0]])
pref = np.array([[0.1, 0.0], [-0.1, 0.0]])
box = [np.array([[0.1, 0.2], [0.2, 0.2], [0.2, 0.3], [0.1, 0.3]])]
orca_velocities(poses[:, :2], np.zeros((2, 2)), pref, np.full(2, 0.045), max_speed=0.13,
                tau=2.0, dt=0.1, neighbor_dist=0.7, max_neighbors=10, obstacles=box)
t2 = time.perf_counter()
polygon_table(robot)
t3 = time.perf_counter()
nh_orca(poses, np.zeros((2, 2)), pref, robot, dt=0.1, obstacles=box)
t4 = time.perf_counter()
print(json.dumps({"import_s": t1 - t0, "orca_first_call_s": t2 - t1,
                  "ahv_table_s": t3 - t2, "nh_orca_first_call_s": t4 - t3}))
"""


def first_call_seconds(cache_dir: str | None) -> dict[str, float]:
    """A fresh interpreter's import, first ORCA call (with an obstacle), the P_AHV table and
    the first NH-ORCA call, s: with an empty numba cache directory (cache_dir: every kernel
    compiles) or the usual cache (None: kernels and table load from disk)."""
    import json

    env = dict(os.environ)
    if cache_dir is not None:
        env["NUMBA_CACHE_DIR"] = cache_dir
    out = subprocess.run(
        [sys.executable, "-c", _FIRST_CALL],
        env=env,
        capture_output=True,
        text=True,
        check=True,
        cwd=os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__)))),
    )
    return json.loads(out.stdout.strip().splitlines()[-1])


def run(quick: bool) -> dict[str, Any]:
    robot = load_robot_type("epuck")
    out: dict[str, Any] = {"crowd": {}}
    sizes = (50,) if quick else SIZES
    for n in sizes:
        ticks = 3 if quick else (20 if n >= 1000 else 40)
        out["crowd"][str(n)] = crowd_row(n, ticks, robot)
    if quick:
        out["compile"] = None
    else:
        with tempfile.TemporaryDirectory() as empty:
            cold = first_call_seconds(empty)
        warm = first_call_seconds(None)
        out["compile"] = {"cold_cache": cold, "warm_cache": warm}
    if "1000" in out["crowd"] and out["crowd"]["1000"]["rvo2_do_step"] is not None:
        row = out["crowd"]["1000"]
        out["at_1000"] = {
            "orca_over_rvo2": row["orca_over_rvo2"],
            "orca_target": 1.5,
            "nh_orca_over_rvo2": row["nh_orca_over_rvo2"],
            "nh_orca_target": 3.0,
        }
    return out


def rvo_simulator(robot: Any, n: int, dt: float) -> Any:
    """pyrvo's RVOSimulator with ``n`` agents of the robot type's ORCA parameters (positions and
    velocities set by the caller each step), or None when pyrvo is not installed."""
    try:
        import pyrvo
    except ImportError:
        return None
    sim = pyrvo.RVOSimulator(
        dt,
        robot.neighbor_dist,
        robot.max_neighbors,
        robot.time_horizon,
        robot.time_horizon,
        robot.radius,
        robot.linear_speed_limit,
    )
    for _ in range(n):
        sim.add_agent((0.0, 0.0))
    return sim
