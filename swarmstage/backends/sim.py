"""The sim backend (``swarmstage sim``, the full loop): the stack's nodes around a simulator.

The simulator (swarmstage.nodes.sim_node.SimNode, on the run's listening session) renders the
camera frames onto the bus, plays the robots' firmware behind a pty that the radio node writes
SSR1 to, publishes the true poses on ``sim/truth`` and drives the lockstep clock on simulated
time (docs/architecture.md section 7). The tracker, planner and radio are the stack's, on
threads of this process or as ``swarmstage node`` processes; the measurement listener runs here
and measures on the truth, and the world's referee (100 Hz) gives the contacts.
"""

from __future__ import annotations

import dataclasses
import logging
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from swarmstage.measure import Referee, RunResult
from swarmstage.node import Node
from swarmstage.progress import Progress
from swarmstage.runner import NodeThread, Run
from swarmstage.simulation import SimOptions, add_obstacle_figures, make_world
from swarmstage.stack import Stack
from swarmstage.warm import start_timeout

log = logging.getLogger(__name__)

LOOP_NODES = ("tracker", "planner", "radio")  # the nodes the lockstep clock waits for
WHERE = ("threads", "processes", "elsewhere")


@dataclass
class SimContext:
    """What an ``on_tick`` hook may touch: the stack, the simulator, the run (its threads and
    processes) and the measurement listener; tests stop and restart nodes through it."""

    stack: Stack
    sim: Any
    run: Run

    @property
    def measure(self) -> Any:
        return self.run.core("measure")

    def thread(self, name: str) -> NodeThread:
        return self.run.threads[name]

    def restart(self, name: str, **options: Any) -> NodeThread:
        """Start node ``name`` again on a thread (after it was stopped)."""
        return self.run.start(name, **options)


def run_sim(
    stack: Stack,
    options: SimOptions,
    *,
    nodes: str = "threads",
    record: str | None = None,
    serve_port: int | None = None,
    log_dir: str | Path | None = None,
    on_tick: Callable[[SimContext, int, float], None] | None = None,
    lockstep_timeout: float = 5.0,
    progress: Progress | None = None,
) -> RunResult:
    """Run ``stack`` (a sim stack, Stack.for_sim) until the show ends, ``options.duration`` or
    a hard time limit. ``nodes``: where the tracker, planner and radio run: "threads" of this
    process, "processes" (``swarmstage node``), or "elsewhere" (started by hand: the radio pty
    is printed). ``on_tick(ctx, tick, t)`` is called before each tick. The camera profile is
    ``options.camera``: the stack follows it (its tracker is told the profile's exposure)."""
    if nodes not in WHERE:
        raise ValueError(f"nodes must be one of {WHERE}, got {nodes!r}")
    with one_blas_thread():
        return _run_sim(
            stack,
            options,
            nodes=nodes,
            record=record,
            serve_port=serve_port,
            log_dir=log_dir,
            on_tick=on_tick,
            lockstep_timeout=lockstep_timeout,
            progress=progress,
        )


def one_blas_thread() -> Any:
    """A context in which this process's BLAS (numpy's OpenBLAS) runs on the calling thread
    only (``threadpoolctl``). The loop's nodes share the cores and call BLAS on small arrays,
    where OpenBLAS's worker threads only spin: the tracker took 46 ms of CPU per 3695x2956
    frame at 200 robots with them, 17.5 ms without (docs/benchmarks.md)."""
    from threadpoolctl import threadpool_limits

    return threadpool_limits(limits=1, user_api="blas")


def _run_sim(
    stack: Stack,
    options: SimOptions,
    *,
    nodes: str,
    record: str | None,
    serve_port: int | None,
    log_dir: str | Path | None,
    on_tick: Callable[[SimContext, int, float], None] | None,
    lockstep_timeout: float,
    progress: Progress | None,
) -> RunResult:
    from swarmstage.nodes.sim_node import SimNode

    if stack.sim_camera != options.camera:
        stack = dataclasses.replace(stack, sim_camera=options.camera)
    robot, show = stack.robot, stack.show
    world, rng = make_world(robot, show, len(stack.fleet.robots), options)
    camera = sim_camera(stack, options)
    run = Run(stack, log_dir=log_dir)
    wall0 = time.monotonic()
    session = run.open(join_router=nodes == "elsewhere")  # `swarmstage node sim` + a router
    reason = "error"
    sim = None
    try:
        node = Node("sim", session, stack.keys)
        sim = SimNode(
            node,
            robot,
            world,
            camera,
            stack.ids,
            stack.addresses,
            options=options,
            arena_half=show.arena.half_extent,
            rng=rng,
            fps=stack.arena.camera.fps,
            lockstep_timeout=lockstep_timeout,
        )
        run.start("measure")
        if nodes == "elsewhere":
            print(f"sim: radio pty {sim.radio_port}", flush=True)
        for name in LOOP_NODES:
            port = sim.radio_port if name == "radio" else None
            if nodes == "threads":
                run.start(name, radio_port=port)
            elif nodes == "processes":
                run.spawn(name, *(["--port", port] if port else []))
        if record or serve_port:
            run.start("monitor", record=record, serve=serve_port)
        run.wait_ready(start_timeout())
        monitor = run.core("monitor")
        if monitor is not None:
            sim.monitor = monitor.monitor
        if nodes == "threads":
            sim.timings = _timings(run)
        ctx = SimContext(stack, sim, run)
        steps = len(show.show.steps)

        sim.events.reflections = reflection_points(camera)  # "beside-reflection" put-downs

        def hook(tick: int, t: float) -> None:
            m = ctx.measure
            if m is not None:  # events timed from a step's start, as the listener sees it
                sim.events.at_step(m.step, t)
            if on_tick is not None:
                on_tick(ctx, tick, t)
            if progress is not None:
                step = m.step if m is not None else -1
                progress.update(t, step, steps, m.names.get(step, "") if m is not None else "")

        sim.wait_ready((*LOOP_NODES, "measure"), timeout=start_timeout())
        node.wait_matched(stack.keys.truth, 10.0)  # the listener hears tick 0
        sim.run(max_time=max_time(options, show), responder_timeout=start_timeout(), on_tick=hook)
        _wait_measured(run, sim.last_tick)
        reason = "show over" if sim.finished else "time up"
    finally:
        if progress is not None:
            progress.close()
        run.shutdown(reason)  # the radio's all-stop goes to the pty, so it closes after
        if sim is not None:
            sim.close()
            sim.node.close()
    measure = run.threads["measure"].core
    measure.finish()
    lock = sim.clock.stats
    extra = {
        "loop": "full",
        "processes": nodes == "processes",
        "lockstep": {
            "ticks": lock.ticks,
            "answered": lock.answered,
            "missed": lock.missed,
            "missed_ticks": sim.missed_ticks[:20],
            "late": lock.late,
            "radio_missed": sim.radio_missed,
            "goals_missed": sim.goals_missed,
            "loop_ms_median": float(np.median(sim.loop_ms)) if sim.loop_ms else None,
        },
        # wall ms per stage: the simulator's ("render", "publish", "world" per frame;
        # "commands", "radio", "goals" per tick) and, in-process, the nodes' own per tick
        # ("tracker node": the tick's last frame, "planner node", "radio node")
        "stages": sim.stage_ms(),
        "loop_timing": sim.loop_timing(),
        "camera": {"width": camera.width, "height": camera.height, "profile": options.camera},
        "frames_shared_memory": sum(p.shm_puts for p in sim.payloads),
        "frames_plain": sum(p.plain_puts for p in sim.payloads),
        "latency_ms": _latencies(sim, run),
        "safety": _safety(run),
        "firmware_frames": sim.bank.parser.frames,
        "firmware_rejected": sim.bank.parser.rejected,
    }
    ref = world.referee
    result = measure.result(
        wall_time=time.monotonic() - wall0,
        sim_time=world.time,
        extra=extra,
        referee=Referee(ref.contacts, ref.wheel_limit_breaches, float(ref.min_separation)),
        events=sim.events_applied,
    )
    add_obstacle_figures(result, world, show, options)
    return result


def sim_camera(stack: Stack, options: SimOptions) -> Any:
    """The simulated overhead camera of a run (the one place its model is chosen): the
    profile ``options.camera`` (docs/architecture.md section 14), the stack's (scaled)
    calibration, the fleet's LED codes, seeded from the run's seed. Under the realistic
    profile the frames are rendered by a camera that differs from that calibration by the
    profile's calibration error (1 px RMS, ``perturbed_camera`` seeded like the camera): the
    tracker keeps the nominal calibration, as a lab's tracker keeps its calibration file."""
    from simrobots.camera import SimCamera
    from simrobots.camera_effects import profile_named
    from simrobots.intruders import Intruders

    profile = profile_named(options.camera)
    # a bank of noise frames (~84 MB at 1280x1024), fewer of them for larger sensors
    bank = max(2, int(16 / stack.show.scale**2))
    if not profile.is_ideal:
        bank = min(bank, profile.noise_bank_frames)
    camera = SimCamera.from_config(
        stack.arena.camera, stack.fleet, profile=profile, seed=options.seed + 2, noise_bank=bank
    )
    # the static obstacles and the intruders, dark in every frame (section 13)
    camera.set_scene(stack.show.show.obstacle_polygons, Intruders(options.intruders))
    return camera


def reflection_points(camera: Any) -> np.ndarray:
    """(k, 2) arena m (the LED plane) of the simulated camera's static reflections (its hot
    spots; none under the ideal profile), where a "beside-reflection" perturbation puts robots
    down."""
    renderer = getattr(camera, "_realistic", None)
    if renderer is None or not len(renderer.hot_spot_centres):
        return np.zeros((0, 2))
    return np.asarray(camera.render_model.pixels_to_arena(renderer.hot_spot_centres), np.float64)


def run_full(
    robot: Any,
    show: Any,
    robots: int,
    options: SimOptions,
    *,
    processes: bool = False,
    endpoint: str | None = None,
    **kw: Any,
) -> RunResult:
    """A show through camera, tracker, planner and radio on the bus (lockstep): the sim stack
    for ``robots`` robots listening on ``endpoint`` (default the bus config's), run by
    :func:`run_sim` (``kw``: its options)."""
    stack = Stack.for_sim(
        robot,
        show,
        robots,
        seed=options.seed,
        endpoint=endpoint,
        step_timeout=(options.step_timeout_factor, options.step_timeout_pad),
        camera=options.camera,
    )
    return run_sim(stack, options, nodes="processes" if processes else "threads", **kw)


def _wait_measured(run: Run, last_tick: int, timeout: float = 10.0) -> None:
    """Until the listener has measured every tick up to ``last_tick`` (its goals may still be
    on their way); what is left after ``timeout`` is measured with what came."""
    t = run.threads["measure"]
    deadline = time.monotonic() + timeout
    while t.core.done_below <= last_tick and not t.done.is_set():
        if time.monotonic() > deadline:
            log.warning("measurement: ticks after %d not complete", t.core.done_below - 1)
            return
        time.sleep(0.005)


def _latencies(sim: Any, run: Run) -> dict[str, Any] | None:
    """Frame publication -> that tick's SSR1 bytes leaving for the radio, ms (in-process runs:
    both clocks are this process's perf_counter)."""
    radio = run.core("radio")
    if radio is None:
        return None
    sent_at = radio.radio.sent_at
    ms = [
        (sent_at[k] - sim.frame_at[k]) * 1e3
        for k in sim.frame_at
        if k in sent_at and sent_at[k] >= sim.frame_at[k]
    ]
    if not ms:
        return None
    return {
        "median": float(np.median(ms)),
        "p99": float(np.percentile(ms, 99)),
        "max": float(np.max(ms)),
        "ticks": len(ms),
    }


def _safety(run: Run) -> dict[str, int] | None:
    """The planner's stale-pose and obstacle counters (in-process runs; docs/architecture.md
    section 13): robot-ticks held on a stale pose, ticks that avoided obstacle disks, obstacle
    messages too old to use, poses that came before their frame's obstacles."""
    planner = run.core("planner")
    if planner is None:
        return None
    return {
        "held_robot_ticks": int(planner.held),
        "coast_path_ticks": int(planner.coast_path_ticks),  # stale robots' coast paths avoided
        "goals_dropped_lost": len(planner.loss.dropped),  # the 1 s loss rule (section 13)
        "goals_rejoined": len(planner.loss.rejoined),
        "coast_hold_ticks": int(planner.coast_holds),
        "obstacle_ticks": int(planner.obstacle_ticks),
        "obstacles_dropped": int(planner.obstacles_dropped),
        # anonymous disks the tracker stopped publishing, kept where seen (section 13)
        "remembered_ticks": int(planner.remembered_ticks),
        "remembered_max": int(planner.remembered_max),
        "obstacles_behind": int(planner.obstacles_behind),
    }


def _timings(run: Run) -> Callable[[], dict[str, float]]:
    """The nodes' own per-stage timings (ms) for the monitor."""

    def read() -> dict[str, float]:
        out = {}
        for name, figure in (
            ("tracker", lambda c: c.frame_ms),
            ("planner", lambda c: c.tick_ms),
            ("radio", lambda c: c.radio.send_ms),
        ):
            core = run.core(name)
            if core is not None:
                out[name] = float(figure(core))
        return out

    return read


def max_time(options: SimOptions, show: Any) -> float:
    """A hard stop for a run that never finishes: generous for every step."""
    return 60.0 + len(show.show.steps) * (options.step_timeout_pad + 90.0)
