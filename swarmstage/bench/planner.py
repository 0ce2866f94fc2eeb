"""Planner figures: goal generation, show loading, the assignment (cold, warm and scipy's) and the
control tick split into its stages."""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np

from planner.assign import WarmAssignment, assign_goals, assignment_cost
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
    out["goal_generation_large"] = goal_generation_large(500 if quick else 10000)
    out["assignment"] = _assignment_section(quick)
    out["planner_step_crowd"] = {
        str(n): planner_step_crowd(n, 3 if quick else CROWD_TICKS[n], robot)
        for n in ((50,) if quick else CROWD_SIZES)
    }
    out["show_load"] = _show_loads(quick)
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


def goal_generation_large(n: int, shows: tuple[str, ...] = ("paper",)) -> dict[str, Any]:
    """Seconds (wall and CPU, one run each from a cold goal cache) to generate n goals in a disk
    (room for them at 1.3 times the hexagonal packing of min_goal_spacing) and for every step of
    the shows (loaded for n robots; lines drawn as bands where they must be, as the planner
    does); target 1 s (issue 21)."""
    from planner.goals import fit_lines
    from swarmstage.shows import load_show

    robot = load_robot_type("epuck")
    generate_goals([disk((0.0, 0.0), 1.0, (255, 0, 0))], 300, seed=0)  # kernels compiled
    cases = [("disk", (disk((0.0, 0.0), crowd_disk_radius(n, robot), (255, 0, 0)),))]
    for name in shows:
        show = load_show(name, robots=n, check_goals=False)
        for k, step in enumerate(show.show.steps):
            patterns = fit_lines(step.patterns, n, robot.min_goal_spacing, check=False)
            cases.append((f"{name} step {k}", tuple(patterns)))
    out: dict[str, Any] = {"goals": n, "target_s": 1.0}
    for label, patterns in cases:
        clear_cache()
        c0, t0 = time.process_time(), time.perf_counter()
        generate_goals(patterns, n, seed=0)
        out[label] = {"wall_s": time.perf_counter() - t0, "cpu_s": time.process_time() - c0}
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


# ------------------------------------------------------------------------------------------
# Assignment: cold and warm WarmAssignment beside scipy, random and transition instances

ASSIGN_SIZES = (200, 1000, 2000)


def _assignment_section(quick: bool) -> dict[str, Any]:
    """Per n: a random instance (cold, warm after a 3 mm jitter, scipy) and the tick sequence
    of a transition (robots on a jittered grid moving straight to goals on a disk at 12 mm per
    tick with 2 mm noise, as a 10 Hz crowd at 0.12 m/s): warm median over the ticks after the
    first, the cold first tick, scipy on a sample of the same ticks, goal changes per robot,
    and the worst relative cost difference to scipy."""
    sizes = (200,) if quick else ASSIGN_SIZES
    out: dict[str, Any] = {}
    for n in sizes:
        out[str(n)] = {"random": _random_row(n, quick), "transition": _transition_row(n, quick)}
    return out


def _random_row(n: int, quick: bool) -> dict[str, Any]:
    rng = np.random.default_rng(n)
    p = rng.uniform(-1.0, 1.0, (n, 2)) * math.sqrt(n) * 0.1
    g = rng.uniform(-1.0, 1.0, (n, 2)) * math.sqrt(n) * 0.1
    reps = 1 if quick or n >= 2000 else 3

    def cold():
        WarmAssignment().solve(p, g)

    solver = WarmAssignment()
    solver.solve(p, g)
    moved = [p + rng.normal(0.0, 0.003, p.shape) for _ in range(8 if quick else 20)]
    k = iter(range(10**9))

    def warm():
        solver.solve(moved[next(k) % len(moved)], g)

    return {
        "cold": median_ms(cold, repeat=reps, warmup=0),
        "warm": median_ms(warm, repeat=len(moved), warmup=0),
        "scipy": median_ms(lambda: assign_goals(p, g), repeat=reps, warmup=0),
    }


def transition_ticks(n: int, ticks: int, seed: int = 0) -> tuple[list[np.ndarray], np.ndarray]:
    """Positions (n, 2) per tick of a kinematic crowd moving from a jittered grid (0.16 m)
    to uniform goals on a disk of the same density, each robot straight to its optimal goal
    (recomputed every tick) at 12 mm per tick plus 2 mm noise; and the goals (n, 2)."""
    rng = np.random.default_rng(seed)
    side = int(math.ceil(math.sqrt(n)))
    gx, gy = np.meshgrid(np.arange(side), np.arange(side))
    p = np.column_stack([gx.ravel(), gy.ravel()])[:n] * 0.16
    p = p - p.mean(axis=0) + rng.normal(0.0, 0.005, p.shape)
    radius = math.sqrt(n * 0.16**2 * math.sqrt(3) / 2 / math.pi)
    r = radius * np.sqrt(rng.uniform(0, 1, n))
    t = rng.uniform(0, 2 * math.pi, n)
    g = np.column_stack([r * np.cos(t), r * np.sin(t)])
    solver = WarmAssignment()
    out = []
    for _ in range(ticks):
        out.append(p)
        d = g[solver.solve(p, g)] - p
        dist = np.linalg.norm(d, axis=1, keepdims=True)
        p = p + d / np.maximum(dist, 1e-12) * np.minimum(dist, 0.012)
        p = p + rng.normal(0.0, 0.002, p.shape)
    return out, g


def _transition_row(n: int, quick: bool) -> dict[str, Any]:
    ticks = 6 if quick else (40 if n >= 2000 else 80)
    seq, g = transition_ticks(n, ticks)
    solver = WarmAssignment()
    times, cpu, changes, freed, chosen = [], [], 0, [], []
    worst = 0.0
    for k, p in enumerate(seq):
        c0 = time.process_time()
        t0 = time.perf_counter()
        chosen.append(solver.solve(p, g))
        times.append((time.perf_counter() - t0) * 1e3)
        cpu.append((time.process_time() - c0) * 1e3)
        if k > 0:
            changes += solver.stats.changed
            freed.append(solver.stats.freed)
    sample = range(0, len(seq), max(1, len(seq) // (2 if quick or n >= 2000 else 5)))
    scipy_ms = []
    for k in sample:
        p = seq[k]
        t0 = time.perf_counter()
        ref = assign_goals(p, g)
        scipy_ms.append((time.perf_counter() - t0) * 1e3)
        a, b = assignment_cost(p, g, chosen[k]), assignment_cost(p, g, ref)
        worst = max(worst, abs(a - b) / max(b, 1e-300))
    warm = np.asarray(times[1:])
    return {
        "ticks": len(seq),
        "cold_first_tick_ms": times[0],
        "warm_median_ms": float(np.median(warm)),
        "warm_cpu_median_ms": float(np.median(cpu[1:])),
        "cold_first_tick_cpu_ms": cpu[0],
        "warm_p90_ms": float(np.percentile(warm, 90)),
        "warm_max_ms": float(warm.max()),
        "scipy_median_ms": float(np.median(scipy_ms)),
        "scipy_ticks_timed": len(sample),
        "goal_changes": changes,
        "goal_changes_per_robot": changes / n,
        "freed_median": float(np.median(freed)),
        "worst_relative_cost_difference": worst,
    }


def _show_loads(quick: bool) -> dict[str, Any]:
    """Seconds to load (and capacity-check) each built-in show for 1000 robots, from a cold
    goal cache (numba's kernels already compiled)."""
    from swarmstage.config import ConfigError
    from swarmstage.shows import builtin_shows, load_show

    out: dict[str, Any] = {}
    robots = 100 if quick else 1000
    for name in builtin_shows():
        clear_cache()
        c0 = time.process_time()
        t0 = time.perf_counter()
        try:
            load_show(name, robots=robots)
            out[name] = {"robots": robots, "seconds": time.perf_counter() - t0, "loads": True}
        except ConfigError as e:
            out[name] = {"robots": robots, "seconds": time.perf_counter() - t0, "loads": False}
            out[name]["error"] = str(e)
        out[name]["cpu_seconds"] = time.process_time() - c0
    return out


# ------------------------------------------------------------------------------------------
# Planner.step beside RVO2 on the avoidance bench's moving crowd

CROWD_SIZES = (1000, 3000, 10000)
CROWD_TICKS = {1000: 60, 3000: 40, 10000: 25}  # timed ticks after the first five


def crowd_start(n: int, seed: int = 0) -> np.ndarray:
    """(n, 3) poses of the avoidance bench's crowd (swarmstage.bench.avoidance.crowd: a
    jittered 0.15 m grid, random headings) without its goals (which it assigns densely)."""
    rng = np.random.default_rng(seed)
    side = int(math.ceil(math.sqrt(n)))
    grid = np.stack(np.meshgrid(np.arange(side), np.arange(side)), -1).reshape(-1, 2)[:n] * 0.15
    start = grid - grid.mean(axis=0) + rng.uniform(-0.02, 0.02, (n, 2))
    heading = rng.uniform(-np.pi, np.pi, n)
    return np.column_stack([start, heading])


def crowd_disk_radius(n: int, robot) -> float:
    """m: a disk with room for n goals at the robot type's minimum spacing (hexagonal packing,
    30 % spare), the pattern the bench's crowd forms."""
    return 1.3 * math.sqrt(n * robot.min_goal_spacing**2 * math.sqrt(3) / 2 / math.pi)


def crowd_planner(n: int, robot, seed: int = 0) -> tuple[np.ndarray, Planner]:
    """The bench's moving crowd before its first tick: (n, 3) start poses (:func:`crowd_start`)
    and a Planner (seed 0) given the disk of :func:`crowd_disk_radius`, the goal cache cleared
    (the first tick generates its goals cold). The diagnosis scripts of issue 21 start here."""
    planner = Planner(robot, seed=0)
    planner.set_patterns([disk((0.0, 0.0), crowd_disk_radius(n, robot), (255, 0, 0))])
    clear_cache()
    return crowd_start(n, seed), planner


def planner_step_crowd(
    n: int, ticks: int, robot, *, assigner=None, check_ticks: tuple[int, ...] = (0, 10)
) -> dict[str, Any]:
    """Planner.step (goals from a disk pattern, exact assignment, eq. 5, NH-ORCA) driving the
    avoidance bench's crowd (a jittered grid that is to form a disk) in closed loop by exact
    unicycle integration; RVO2 (pyrvo's do_step) steps the same state on every tick
    (positions, the planner's velocities going into the tick, its preferred velocities).

    The first tick (goals generated from a cold cache, the cold assignment, control) is timed
    on its own; of the rest, the first five (start-up) are not timed; the ratio is the median
    of per-tick ratios. On ``check_ticks`` the tick's assignment is checked: its cost against
    scipy's linear_sum_assignment on the same positions and goals (n <= 3000; its time too),
    and against the dense certificate over all n^2 pairs (planner.assign.dense_violation) at
    every n. ``assigner``: a factory for the planner's assignment solver (default its own)."""
    from swarmstage.bench.avoidance import WARMUP_TICKS, rvo_simulator, unicycle

    dt = robot.control_period
    poses, planner = crowd_planner(n, robot)
    if assigner is not None:
        planner.assigner = assigner()
    sim = rvo_simulator(robot, n, dt)
    t_step: list[float] = []
    c_step: list[float] = []
    t_rvo: list[float] = []
    c_rvo: list[float] = []
    checks: list[dict[str, Any]] = []
    changes = 0
    first: dict[str, float] = {}
    clear_cache()
    for tick in range(1 + WARMUP_TICKS + ticks):
        vel = np.zeros((n, 2)) if planner.velocities is None else planner.velocities.copy()
        before = planner.reassignments
        c0 = time.process_time()
        t0 = time.perf_counter()
        cmds = planner.step(poses, tick * dt)
        t1 = time.perf_counter()
        if tick == 0:
            first = {"wall_s": t1 - t0, "cpu_s": time.process_time() - c0}
        timed = tick > WARMUP_TICKS
        if timed:
            t_step.append(t1 - t0)
            c_step.append(time.process_time() - c0)
            changes += planner.reassignments - before
        if tick in check_ticks:
            checks.append(_check_tick(tick, poses[:, :2], planner))
        if sim is not None:
            for k in range(n):
                sim.set_agent_position(k, (float(poses[k, 0]), float(poses[k, 1])))
                sim.set_agent_velocity(k, (float(vel[k, 0]), float(vel[k, 1])))
                pref = cmds.preferred[k]
                sim.set_agent_pref_velocity(k, (float(pref[0]), float(pref[1])))
            c2 = time.process_time()
            t2 = time.perf_counter()
            sim.do_step()
            if timed:
                t_rvo.append(time.perf_counter() - t2)
                c_rvo.append(time.process_time() - c2)
        poses = unicycle(poses, cmds.v, cmds.w, dt)
    step = np.asarray(t_step) * 1e3
    row: dict[str, Any] = {
        "robots": n,
        "first_tick": first,
        "first_tick_target_s": 2.0,
        "planner_step": {
            "median_ms": float(np.median(step)),
            "p90_ms": float(np.percentile(step, 90)),
            "max_ms": float(step.max()),
            "cpu_median_ms": float(np.median(c_step) * 1e3),
            "cpu_max_ms": float(np.max(c_step) * 1e3),
            "repeat": int(step.size),
        },
        "goal_changes_per_robot_per_tick": changes / (n * ticks),
        "checked_ticks": checks,
        "every_checked_tick_optimal": all(c["optimal"] for c in checks),
    }
    if t_rvo:
        rvo = np.asarray(t_rvo) * 1e3
        row["rvo2_do_step"] = {
            "median_ms": float(np.median(rvo)),
            "p90_ms": float(np.percentile(rvo, 90)),
            "cpu_median_ms": float(np.median(c_rvo) * 1e3),
            "repeat": int(rvo.size),
        }
        row["planner_step_over_rvo2"] = float(np.median(step / rvo))
        row["planner_step_over_rvo2_cpu"] = float(np.median(c_step) / np.median(c_rvo))
        row["planner_step_over_rvo2_target"] = 1.5
    else:
        row["rvo2_do_step"] = None
        row["rvo2"] = "pyrvo not installed (test extra)"
    return row


def _check_tick(tick: int, positions: np.ndarray, planner: Planner) -> dict[str, Any]:
    """The tick's assignment against the references (planner_step_crowd's docstring)."""
    from planner.assign import dense_violation

    goals = planner.goal_positions
    chosen = planner.assignment
    prices = getattr(planner.assigner, "prices", None)
    assert goals is not None and chosen is not None
    cost = assignment_cost(positions, goals, chosen)
    out: dict[str, Any] = {"tick": tick, "cost_m2": cost}
    optimal = True
    if prices is not None:
        t0 = time.perf_counter()
        out["dense_certificate_violation_m2"] = dense_violation(positions, goals, chosen, prices)
        out["dense_certificate_s"] = time.perf_counter() - t0
        optimal = out["dense_certificate_violation_m2"] <= 1e-10
    if positions.shape[0] <= 3000:
        t0 = time.perf_counter()
        ref = assign_goals(positions, goals)
        out["scipy_s"] = time.perf_counter() - t0
        out["scipy_cost_m2"] = assignment_cost(positions, goals, ref)
        out["relative_cost_difference"] = abs(cost - out["scipy_cost_m2"]) / max(
            out["scipy_cost_m2"], 1e-300
        )
        optimal = optimal and out["relative_cost_difference"] <= 1e-12
    out["optimal"] = bool(optimal)
    return out
