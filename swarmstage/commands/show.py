"""`swarmstage show COMMAND`: the operator's remote for a running show (lab or simulation).

Sends a ShowRequest to the planner's show queryable (``swarmstage/<arena>/show``) from its own
zenoh session and prints the planner's reply. ``stop`` halts every robot at once.
"""

from __future__ import annotations

import argparse

from swarmstage.commands.common import add_certs_argument

HELP = "operator: stop | next | goto N | load NAME | status of the running show"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("command", choices=("stop", "next", "goto", "load", "status"))
    p.add_argument("arg", nargs="?", help="goto: step index; load: show name, .toml file")
    p.add_argument(
        "--endpoint",
        help="zenoh endpoint of the run (default: the --config's bus, else config/bus.toml)",
    )
    p.add_argument("--config", metavar="FILE", help="the lab config of the run (endpoint, arena)")
    p.add_argument("--arena", help="arena name (default: the --config's, else config/arena.toml)")
    add_certs_argument(p, role=True)
    p.add_argument(
        "--timeout", type=float, default=3.0, help="s to wait for the planner (default 3)"
    )


def request_from_args(command: str, arg: str | None):
    """The ShowRequest of a command line; ValueError with the reason when malformed."""
    from pathlib import Path

    from swarmstage.messages import ShowRequest

    if command == "goto":
        if arg is None:
            raise ValueError("goto needs a step index (goto 2)")
        try:
            step = int(arg)
        except ValueError:
            raise ValueError(f"goto: step must be an integer index, got {arg!r}") from None
        if step < 0:
            raise ValueError(f"goto: step must be >= 0, got {step}")
        return ShowRequest("goto", step=step)
    if command == "load":
        if not arg:
            raise ValueError("load needs a show name or a .toml file")
        p = Path(arg)
        # a local show file travels as its text: the planner may run on another machine
        text = p.read_text(encoding="utf-8") if p.suffix == ".toml" and p.is_file() else arg
        return ShowRequest("load", text=text)
    if arg is not None:
        raise ValueError(f"{command} takes no argument, got {arg!r}")
    return ShowRequest(command)


def run(args: argparse.Namespace) -> int:
    import sys

    from swarmstage.bus import BusError, keys
    from swarmstage.config import load_arena, load_bus
    from swarmstage.messages import NO_STEP

    try:
        req = request_from_args(args.command, args.arg)
    except (ValueError, OSError) as e:
        print(f"swarmstage show: error: {e}", file=sys.stderr)
        return 2
    if args.config:
        from swarmstage.lab_config import lab_bus

        bus, arena = lab_bus(args.config)
    else:
        bus, arena = load_bus(), load_arena().arena.name
    from swarmstage.bus import secured
    from swarmstage.commands.common import with_certs

    bus = with_certs(bus, args.certs)
    arena = args.arena or arena
    endpoint = args.endpoint or bus.listen
    k = keys(arena)
    identity = args.role if secured(bus) else None
    try:
        reply = _ask(bus, endpoint, identity, k, req, args, arena)
    except BusError as e:  # the session could not open (refused, nobody there)
        print(f"swarmstage show: {e}", file=sys.stderr)
        return 3
    if isinstance(reply, int):
        return reply
    step = "-" if reply.step == NO_STEP else f"{reply.step}/{reply.steps}"
    name = f" ({reply.step_name})" if reply.step_name else ""
    print(
        f"{'ok' if reply.ok else 'refused'}: {reply.state}, show {reply.show or '-'}, "
        f"step {step}{name}{': ' + reply.message if reply.message else ''}"
    )
    return 0 if reply.ok else 1


def _ask(bus, endpoint, identity, k, req, args, arena):
    """The planner's reply to ``req``, or an exit status (after printing why)."""
    import sys

    from swarmstage.bus import AliveWatcher, BusError, open_session
    from swarmstage.messages import PayloadError, ShowReply
    from swarmstage.node import request

    with open_session(bus, "connect", endpoint, identity=identity) as session:
        # routes form asynchronously: wait until the planner's token is visible, then ask
        with AliveWatcher(session, k) as alive:
            if not alive.wait_for("planner.ready", timeout=args.timeout):
                print(
                    f"swarmstage show: no planner on arena {arena!r} at {endpoint} "
                    f"within {args.timeout} s (is the run up?)",
                    file=sys.stderr,
                )
                return 3
            # the radio's stop tap is declared before its ready token on the same session:
            # once the token is seen the tap's queryable is known too, and a "stop" reaches
            # both (a run without a radio node answers after this short wait all the same)
            alive.wait_for("radio.ready", timeout=min(args.timeout, 2.0))
        try:
            reply = request(session, k.show, req, ShowReply, timeout=args.timeout)
        except (TimeoutError, BusError, PayloadError) as e:
            print(f"swarmstage show: {e}", file=sys.stderr)
            return 3
    return reply
