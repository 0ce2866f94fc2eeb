"""`swarmstage run --config FILE`: the lab PC (the stack's nodes on the lab backend,
swarmstage.backends.lab: live camera or recording, serial radio, wall clock)."""

from __future__ import annotations

import argparse

from swarmstage.commands.common import add_quiet_argument, add_serve_argument

HELP = "the lab PC: live camera, tracker, planner at 10 Hz, serial radio (a lab config)"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--config", required=True, metavar="FILE", help="lab config (config/lab.toml)")
    p.add_argument("--record", metavar="F.rrd", help="write a rerun recording (overrides config)")
    add_serve_argument(p, "serve rerun gRPC on 127.0.0.1:PORT (default 9876; overrides config)")
    p.add_argument(
        "--duration", type=float, metavar="S", help="stop after S seconds (default: until Ctrl-C)"
    )
    p.add_argument(
        "--processes",
        action="store_true",
        help="run the planner and the tracker as `swarmstage node` processes (config: "
        "lab.processes)",
    )
    p.add_argument(
        "--summary", metavar="F.json", help="the run's figures from the tracked poses (as sim's)"
    )
    p.add_argument("--trace", metavar="F.npz", help="tracked poses, goals, commands per tick")
    add_quiet_argument(p)
    p.add_argument("--log-level", default="INFO", choices=("DEBUG", "INFO", "WARNING", "ERROR"))


def run(args: argparse.Namespace) -> int:
    import logging
    import signal
    import sys
    import threading

    from swarmstage.backends.lab import LabRun
    from swarmstage.lab_config import load_lab
    from swarmstage.progress import Progress
    from swarmstage.warm import say_if_compiling

    logging.basicConfig(
        level=getattr(logging, args.log_level), format="%(asctime)s %(name)s: %(message)s"
    )
    config = load_lab(args.config)
    say_if_compiling()
    stop = threading.Event()
    previous = {}
    for sig in (signal.SIGINT, signal.SIGTERM):
        previous[sig] = signal.signal(sig, lambda *_: stop.set())
    try:
        processes = ("planner", "tracker") if args.processes else None
        lab = LabRun(config, record=args.record, serve=args.serve, processes=processes)
        try:
            lab.start()
        except (RuntimeError, ValueError) as e:  # a node that did not start, the bus in use
            print(f"swarmstage run: error: {e}", file=sys.stderr)
            return 1
        print(
            f"swarmstage run: {len(config.fleet.robots)} robots, show {config.show.show.name}, "
            f"camera {config.camera_source}, radio {config.radio.port}, bus {lab.endpoint}; "
            "operator: swarmstage show stop|next|goto N|load NAME|status "
            f"--endpoint {lab.endpoint}; Ctrl-C stops every robot and exits",
            flush=True,
        )
        if args.duration is not None:
            timer = threading.Timer(args.duration, stop.set)
            timer.daemon = True
            timer.start()
        progress = Progress("lab", enabled=False if args.quiet else None)
        reason = "error"
        try:
            reason = lab.wait(stop, progress=progress)
        finally:
            progress.close()
            lab.shutdown(reason)
        s = lab.stats
        print(
            f"swarmstage run: stopped ({reason}); all-stop sent: {s.all_stop_sent}; "
            f"planner: {s.stop_reply or 'n/a'}; stale-pose ticks: {s.stale_ticks}",
            flush=True,
        )
        if args.summary or args.trace:
            _write_outputs(args, lab, config)
        return 0 if s.all_stop_sent else 1
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


def _write_outputs(args: argparse.Namespace, lab, config) -> None:
    import numpy as np

    from swarmstage.commands.sim import write_summary

    result = lab.result()
    if args.trace:
        np.savez_compressed(args.trace, **result.trace)
    if args.summary:
        summary = result.summary()
        summary["show"] = config.show.show.name
        summary["scale"] = config.show.scale
        summary["seed"] = config.seed
        write_summary(args.summary, summary)
