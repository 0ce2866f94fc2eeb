"""`swarmstage router --config LAB`: a zenoh router session for a lab of several machines (the
camera PC, the planner PC, the operator's laptop connect to it), enforcing the role table's
access control over mutual TLS (docs/bus.md "Security")."""

from __future__ import annotations

import argparse

from swarmstage.commands.common import add_certs_argument

HELP = "the lab's zenoh router: mTLS, the role table's access control (a lab config)"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--config", metavar="FILE", help='the lab config: its bus (security = "mtls", certs)'
    )
    p.add_argument("--endpoint", help="listen here (default: the bus config's listen)")
    add_certs_argument(p)
    p.add_argument(
        "--identity", default="router", help="the certificate it presents (default router)"
    )
    p.add_argument("--log-level", default="INFO", choices=("DEBUG", "INFO", "WARNING", "ERROR"))


def run(args: argparse.Namespace) -> int:
    import logging
    import signal
    import sys
    import threading

    from swarmstage.bus import BusError, open_session, secured, tls_endpoint
    from swarmstage.commands.common import with_certs
    from swarmstage.config import load_bus

    logging.basicConfig(
        level=getattr(logging, args.log_level), format="%(asctime)s %(name)s: %(message)s"
    )
    if args.config:
        from swarmstage.lab_config import lab_bus

        bus, _ = lab_bus(args.config)
    else:
        bus = load_bus()
    bus = with_certs(bus, args.certs)
    if not secured(bus):
        print(
            'swarmstage router: error: the bus is not secured: set [bus] security = "mtls" '
            "and certs in the lab config's bus file (or pass --certs DIR)",
            file=sys.stderr,
        )
        return 2
    endpoint = tls_endpoint(args.endpoint or bus.listen)
    stop = threading.Event()
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, lambda *_: stop.set())
    try:
        with open_session(bus, "listen", endpoint, identity=args.identity, router=True) as s:
            print(f"swarmstage router: listening on {endpoint} (zenoh id {s.zid()})", flush=True)
            while not stop.wait(0.2):
                pass
    except BusError as e:
        print(f"swarmstage router: error: {e}", file=sys.stderr)
        return 1
    return 0
