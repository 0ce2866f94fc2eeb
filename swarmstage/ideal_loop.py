"""The ideal loop (``swarmstage sim --loop ideal``): the planner reads the simulated true poses
and its commands go straight to the simulated world (no camera, no radio, no bus).

The show advances as on the bus (planner.showrun.ShowRunner, the step timeouts included): when
every controlled robot is within 0.01 m of its goal and the step's hold time has passed; a
robot that leaves 0.02 m (hysteresis) restarts the hold, so a perturbation during a hold is
noticed. The figures come from the same Meter the bus listener runs, on the true poses, and
the world's referee (100 Hz) gives the contacts.

``SimOptions.lose`` makes robots invisible to the planner from a time on, as the planner node
sees a robot the tracker lost for good: its pose is the last one seen, it is stopped at once
(not fresh) and loses its goal after LOST_GOAL_AFTER (1 s); it stays alive in the world, so
the meter counts it out of the pattern.
"""

from __future__ import annotations

import time

import numpy as np

from planner.failures import LOST_GOAL_AFTER
from planner.planner import Planner
from planner.robot import RobotType
from planner.showrun import ShowRunner
from simrobots.intruders import Intruders
from swarmstage.measure import (
    Meter,
    Referee,
    RunResult,
    TraceRecorder,
    animation_figures,
    build_result,
)
from swarmstage.progress import Progress
from swarmstage.shows import LoadedShow
from swarmstage.simulation import Events, SimOptions, add_obstacle_figures, make_world


def run_ideal(
    robot: RobotType,
    show: LoadedShow,
    robots: int,
    options: SimOptions,
    *,
    progress: Progress | None = None,
) -> RunResult:
    """Run a show on ``robots`` simulated robots with the planner in the loop."""
    n = robots
    ids = np.arange(1, n + 1, dtype=np.int64)
    world, rng = make_world(robot, show, robots, options)
    events = Events(options, ids)
    planner = Planner(
        robot,
        seed=options.seed,
        ids=ids,
        obstacles=show.show.obstacle_polygons,
        arena_half=show.arena.half_extent,
    )
    intruders = Intruders(options.intruders)
    runner = ShowRunner(
        show.show,
        max_speed=robot.max_speed,
        timeout_factor=options.step_timeout_factor,
        timeout_pad=options.step_timeout_pad,
    )
    meter = Meter(robot, world.radii, ids)
    trace = TraceRecorder(ids, world.radii)
    dt = robot.control_period
    active = np.ones(n, bool)
    losses = sorted(options.lose)
    unknown = {i for _, group in losses for i in group} - set(ids.tolist())
    if unknown:
        raise ValueError(f"lose: no robot with id {sorted(unknown)[0]} (ids are 1..{n})")
    lost_at = np.full(n, np.inf)  # s: when the planner last saw each robot
    seen = world.poses.copy()  # (n, 3) the poses the planner is given
    steps = len(show.show.steps)
    wall0 = time.monotonic()
    cpu0 = time.process_time()
    runner.start(world.time)
    planner.set_patterns(runner.patterns())
    tick = 0
    names: dict[int, str] = {}
    while runner.state != "finished":
        t = world.time
        if options.duration is not None and t >= options.duration - 1e-9:
            break
        events.at_step(runner.step, t)  # events timed from a step's start (campaigns)
        events.apply(t, world, show.arena.half_extent, rng, robot, active, meter.event)
        # the planner is given the intruders directly (in the full loop: the obstacles key)
        _, pos, vel, rad = intruders.at(t)
        while losses and losses[0][0] <= t + 1e-9:
            lost_at[np.searchsorted(ids, np.asarray(losses.pop(0)[1]))] = t
        visible = t < lost_at
        seen[visible] = world.poses[visible]
        cmds = planner.step(
            seen,
            t,
            active=active & (t - lost_at <= LOST_GOAL_AFTER + 1e-9),
            fresh=visible,
            moving=(pos, vel, rad),
            goal_motion=runner.goal_motion,
        )
        step = runner.step
        names[step] = runner.step_name
        meter.tick(
            t,
            world.positions,
            cmds.goal,
            step,
            runner.step_name,
            cmds.v,
            cmds.w,
            alive=world.alive,
        )
        anim = runner.anim_time(t)
        trace.add(t, world.poses, cmds.goal, cmds.v, cmds.w, step, world.alive, anim=anim)
        world.set_command(cmds.v, cmds.w)
        change = runner.update(t, cmds.distance, cmds.goal_index >= 0, clearing=planner.clearing)
        if change is not None:
            if change.reason == "timeout":
                meter.stuck()
            planner.set_patterns(runner.patterns())
        world.advance(dt)
        tick += 1
        if progress is not None:
            progress.update(world.time, runner.step, steps, runner.step_name)
        if options.realtime:
            lag = (wall0 + world.time) - time.monotonic()
            if lag > 0:
                time.sleep(lag)
    meter.close()
    ref = world.referee
    extra = {
        "loop": "ideal",
        "reassignments": planner.reassignments,
        "ticks": tick,
        "cpu_time": time.process_time() - cpu0,  # s of CPU the loop took (a shared machine)
    }
    animated = animation_figures(trace.arrays(), names, robot.min_goal_spacing)
    if animated:
        extra["animated"] = animated
    result = build_result(
        meter,
        trace,
        sim_time=world.time,
        wall_time=time.monotonic() - wall0,
        finished=runner.state == "finished",
        extra=extra,
        referee=Referee(ref.contacts, ref.wheel_limit_breaches, float(ref.min_separation)),
    )
    add_obstacle_figures(result, world, show, options)
    return result
