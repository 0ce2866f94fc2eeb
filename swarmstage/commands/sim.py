"""`swarmstage sim`: run a show on simulated robots: the full loop (the stack's nodes on the sim
backend, swarmstage.backends.sim) or the ideal loop (swarmstage.ideal_loop)."""

from __future__ import annotations

import argparse
import json
import sys

from swarmstage.commands.common import add_certs_argument, add_quiet_argument, add_serve_argument

HELP = "run a show on simulated robots (full loop over the bus, or the ideal loop)"


def _perturb(text: str) -> tuple[float, float]:
    try:
        t, frac = text.split(":")
        value = (float(t), float(frac))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected T:FRACTION, got {text!r}") from None
    if value[0] < 0 or not 0 < value[1] <= 1:
        raise argparse.ArgumentTypeError(f"need T >= 0 and 0 < FRACTION <= 1, got {text!r}")
    return value


def _fail(text: str) -> tuple[float, tuple[int, ...]]:
    try:
        t, ids = text.split(":")
        value = (float(t), tuple(int(i) for i in ids.split(",")))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected T:ID[,ID...], got {text!r}") from None
    if value[0] < 0:
        raise argparse.ArgumentTypeError(f"need T >= 0, got {text!r}")
    return value


def _intruder(text: str):
    from simrobots.intruders import Intruder

    try:
        return Intruder.parse(text)
    except ValueError as e:
        raise argparse.ArgumentTypeError(
            f"expected T0:T1:X0,Y0:X1,Y1:R (s, s, m, m, m), got {text!r}: {e}"
        ) from None


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--robots", type=int, default=10, help="number of robots (default 10)")
    p.add_argument("--show", default="paper", help="built-in show name or show .toml file")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--robot-type", default="epuck", help="config/robots/<type>.toml")
    p.add_argument("--record", metavar="F.rrd", help="write a rerun recording")
    p.add_argument("--trace", metavar="F.npz", help="ground truth at every control tick")
    p.add_argument("--plot", metavar="F.png", help="trajectories per step over the patterns")
    p.add_argument("--summary", metavar="F.json", help="per-transition figures and totals")
    p.add_argument(
        "--video", metavar="F.mp4", help="the run from above (.mp4, .avi or .gif), one frame a tick"
    )
    p.add_argument("--realtime", action="store_true", help="pace to the wall clock")
    p.add_argument(
        "--perturb",
        type=_perturb,
        action="append",
        default=[],
        metavar="T:FRACTION",
        help="move that fraction of robots at time T",
    )
    p.add_argument(
        "--place",
        choices=("anywhere", "beside-robot", "beside-reflection"),
        default="anywhere",
        help="where --perturb puts the robots down: anywhere (default), right beside another "
        "robot, or beside one of the camera's reflections (full loop, realistic camera)",
    )
    p.add_argument(
        "--fail",
        type=_fail,
        action="append",
        default=[],
        metavar="T:ID[,ID]",
        help="these robots stop dead at time T (the planner notices: commanded, not moving)",
    )
    p.add_argument(
        "--intruder",
        type=_intruder,
        action="append",
        default=[],
        metavar="T0:T1:X0,Y0:X1,Y1:R",
        help="a disk of radius R m walking from (X0, Y0) at T0 s to (X1, Y1) at T1 s "
        "(arena metres after scaling), published on the obstacles key; repeatable",
    )
    p.add_argument(
        "--loop",
        choices=("full", "ideal"),
        default="full",
        help="full (default): camera frames, tracker, planner and SSR1 radio over the bus; "
        "ideal: planner on true poses, commands straight to the world",
    )
    p.add_argument(
        "--camera",
        choices=("realistic", "ideal"),
        default="realistic",
        help="the simulated camera (full loop): realistic (default: bloom, noise, ambient "
        "light, hot spots, JPEG, stamp jitter, dropped frames, a 1 px calibration error) or "
        "ideal (perfect blobs, exact calibration)",
    )
    p.add_argument("--processes", action="store_true", help="one process per node (full loop)")
    p.add_argument(
        "--endpoint",
        metavar="E",
        help="zenoh endpoint the run listens on (full loop; default: bus.listen of "
        "config/bus.toml, tcp/127.0.0.1:7447)",
    )
    add_certs_argument(p)
    add_quiet_argument(p)
    add_serve_argument(p, "serve the live rerun stream on 127.0.0.1:PORT (full loop)")
    p.add_argument("--duration", type=float, help="stop after this many simulated seconds")
    p.add_argument(
        "--noise",
        type=float,
        default=0.01,
        help="relative 1-sigma wheel speed noise (default 0.01)",
    )


def run(args: argparse.Namespace) -> int:
    import numpy as np

    from swarmstage.config import load_robot_type
    from swarmstage.progress import Progress
    from swarmstage.shows import load_show
    from swarmstage.simulation import SimOptions
    from swarmstage.warm import say_if_compiling

    if args.robots < 1:
        raise SystemExit("swarmstage sim: --robots must be >= 1")
    if args.loop == "ideal" and (args.processes or args.serve or args.endpoint):
        raise SystemExit("swarmstage sim: --processes, --serve and --endpoint need the full loop")
    robot = load_robot_type(args.robot_type)
    show = load_show(args.show, robots=args.robots)
    options = SimOptions(
        seed=args.seed,
        duration=args.duration,
        perturb=tuple(args.perturb),
        place=args.place,
        fail=tuple(args.fail),
        intruders=tuple(args.intruder),
        wheel_noise_rel=args.noise,
        realtime=args.realtime,
        camera=args.camera,
    )
    progress = Progress("sim", enabled=False if args.quiet else None)
    say_if_compiling()
    try:
        if args.loop == "full":
            from swarmstage.backends.sim import run_sim
            from swarmstage.stack import Stack

            stack = Stack.for_sim(
                robot,
                show,
                args.robots,
                seed=args.seed,
                endpoint=args.endpoint,
                camera=args.camera,
            )
            stack = stack.secured(args.certs)  # --certs: mTLS (docs/bus.md "Security")
            result = run_sim(
                stack,
                options,
                nodes="processes" if args.processes else "threads",
                record=args.record,
                serve_port=args.serve,
                progress=progress,
            )
        else:
            from swarmstage.ideal_loop import run_ideal

            result = run_ideal(robot, show, args.robots, options, progress=progress)
            progress.close()
    except ValueError as e:  # BusError too: the endpoint in use, named
        raise SystemExit(f"swarmstage sim: error: {e}") from None
    summary = result.summary()
    summary["show"] = show.show.name
    summary["scale"] = show.scale
    summary["seed"] = args.seed
    if args.trace:
        np.savez_compressed(args.trace, **result.trace)
    if args.summary:
        write_summary(args.summary, summary)
    if args.plot:
        from swarmstage.plots import plot_trajectories

        plot_trajectories(result.trace, show.show, show.arena.half_extent, args.plot)
    if args.video:
        from swarmstage.video import write_video

        try:
            write_video(args.video, result.trace, show.show, show.arena.half_extent)
        except ValueError as e:
            raise SystemExit(f"swarmstage sim: error: {e}") from None
    if args.record and args.loop == "ideal":
        from swarmstage.record import record_trace

        record_trace(args.record, result.trace, show)
    print_summary(summary, sys.stdout)
    touched = summary.get("obstacles", {})
    obstacle_contacts = touched.get("obstacle_contacts", 0) + touched.get("intruder_contacts", 0)
    return 0 if result.completed and result.contacts == 0 and obstacle_contacts == 0 else 1


def write_summary(path: str, summary: dict) -> None:
    """The --summary JSON file."""
    with open(path, "w") as f:
        json.dump(summary, f, indent=2, default=float)
        f.write("\n")


def print_summary(s: dict, out, *, clock: str = "simulated") -> None:
    """The run's figures as a table (sim and run print the same)."""
    print(
        f"show {s['show']}: {s['robots']} robots, scale {s['scale']:.3f}, "
        f"{s['sim_time']:.1f} s {clock} in {s['wall_time']:.1f} s",
        file=out,
    )
    print(
        f"{'step':<20}{'time s':>8}{'bound s':>9}{'ratio':>7}{'min sep mm':>12}"
        f"{'path':>7}{'reassign':>9}{'out':>5}",
        file=out,
    )
    for t in s["transitions"]:
        time_s = f"{t['time']:.1f}" if t["time"] is not None else ("stuck" if t["stuck"] else "-")
        ratio = "-" if t["ratio"] is None else f"{t['ratio']:.2f}"
        print(
            f"{t['step']}:{t['name']:<18}{time_s:>8}{t['bound']:>9.1f}{ratio:>7}"
            f"{1000 * t['min_separation']:>12.1f}{t['path_ratio_mean']:>7.3f}"
            f"{t['reassignments']:>9}{len(t.get('out_of_pattern', ())):>5}",
            file=out,
        )
    for t in s["transitions"]:
        if t.get("out_of_pattern"):
            print(
                f"OUT OF PATTERN at the end of step {t['step']}:{t['name']}: "
                f"robots {t['out_of_pattern']} (alive, no goal)",
                file=out,
            )
    for r in s["recoveries"]:
        after = "never" if r["recovered_after"] is None else f"{r['recovered_after']:.1f} s"
        print(
            f"{r['kind']} at {r['time']:.1f} s, robots {r['robots']}: re-formed after {after}",
            file=out,
        )
    ob = s.get("obstacles")
    if ob:

        def mm(x):
            return "-" if x is None else f"{1000 * x:.1f} mm"

        print(
            f"obstacle contacts {ob['obstacle_contacts']} (closest "
            f"{mm(ob['min_obstacle_clearance'])}), intruder contacts {ob['intruder_contacts']} "
            f"(closest {mm(ob['min_intruder_clearance'])})",
            file=out,
        )
    print(
        f"contacts {s['contacts']}, wheel-limit breaches {s['wheel_limit_breaches']}, "
        f"min separation {1000 * s['min_separation']:.1f} mm, "
        f"{'completed' if s['completed'] else 'NOT completed'}",
        file=out,
    )
