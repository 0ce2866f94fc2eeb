"""`swarmstage node NAME`: one node of the stack as its own process on the bus (the one way a
node runs as a process: `swarmstage sim --processes` and `swarmstage run --processes` start
their nodes with it, and so can an operator, by hand)."""

from __future__ import annotations

import argparse
import signal
import threading

from swarmstage.commands.common import add_certs_argument, add_serve_argument

HELP = "run one node (tracker, planner, radio, sim, monitor) as its own process"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("name", choices=("tracker", "planner", "radio", "sim", "monitor"))
    p.add_argument(
        "--endpoint",
        help="zenoh endpoint to connect to / listen on (default: the bus config's listen)",
    )
    p.add_argument(
        "--config",
        metavar="FILE",
        help="a lab config: the node of that lab run (default: a simulated stack from the "
        "options below)",
    )
    p.add_argument("--robots", type=int, default=10)
    p.add_argument("--show", default="paper")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--robot-type", default="epuck")
    p.add_argument(
        "--camera",
        choices=("realistic", "ideal"),
        default="realistic",
        help="simulation: the simulated camera's profile (the tracker is told its exposure)",
    )
    p.add_argument(
        "--lockstep",
        action="store_true",
        help="simulation: answer the sim's clock ticks instead of the wall clock",
    )
    add_certs_argument(p)
    p.add_argument("--port", help="radio: serial port URL (default: the radio config's)")
    p.add_argument("--record", metavar="F.rrd", help="monitor: write a rerun recording")
    add_serve_argument(p, "monitor: serve rerun gRPC on 127.0.0.1:PORT")


def build_stack(args: argparse.Namespace):
    """The stack this node belongs to: the lab config's, or a simulated one."""
    import dataclasses

    from swarmstage.config import load_robot_type
    from swarmstage.shows import load_show
    from swarmstage.stack import Stack

    if args.config:
        from swarmstage.lab_config import load_lab

        return Stack.for_lab(load_lab(args.config), endpoint=args.endpoint).secured(args.certs)
    robot = load_robot_type(args.robot_type)
    # with the goal check, as the run's own process loads it: lines too crowded for the
    # robots become the same bands (planner.goals.fit_lines) in every process of the run
    show = load_show(args.show, robots=args.robots)
    stack = Stack.for_sim(
        robot, show, args.robots, seed=args.seed, endpoint=args.endpoint, camera=args.camera
    ).secured(args.certs)
    if not args.lockstep:
        # a simulated fleet's nodes on the wall clock (no simulator's ticks to follow)
        stack = dataclasses.replace(stack, backend="lab")
    return stack


def run(args: argparse.Namespace) -> int:
    import sys

    from swarmstage.runner import run_node_process

    stack = build_stack(args)
    stop = threading.Event()
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, lambda *_: stop.set())
    if args.name == "sim":
        import json

        from swarmstage.backends.sim import run_sim
        from swarmstage.simulation import SimOptions

        if stack.lab is not None:
            raise SystemExit("swarmstage node sim: a simulator has no lab config")
        options = SimOptions(seed=args.seed, camera=stack.sim_camera)
        result = run_sim(stack, options, nodes="elsewhere")
        print(json.dumps(result.summary(), default=float), flush=True)
        return 0 if result.completed and result.contacts == 0 else 1
    import contextlib

    from swarmstage.backends.sim import one_blas_thread

    # a simulated run's node (lockstep) shares the cores with the others: BLAS on one thread
    blas = one_blas_thread() if stack.backend == "sim" else contextlib.nullcontext()
    try:
        with blas:
            run_node_process(
                stack,
                args.name,
                stop,
                radio_port=args.port,
                record=args.record,
                serve=args.serve,
            )
    except RuntimeError as e:
        print(f"swarmstage node {args.name}: error: {e}", file=sys.stderr)
        return 1
    return 0
