"""`swarmstage` command line: one sub-command per module in ``swarmstage/commands``.

Each command module defines ``HELP`` (one line), ``add_arguments(parser)`` and ``run(args) -> int``;
heavy imports stay inside ``run`` so that ``swarmstage --help`` is instant.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from swarmstage.config import ConfigError

COMMANDS = ("sim", "run", "show", "replay", "goals", "calibrate", "codes", "node", "bench")
COMMANDS += ("campaign",)
COMMANDS += ("certs", "router")  # the secured bus (docs/bus.md "Security")
COMMANDS += ("camera",)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="swarmstage",
        description="Multi-robot pattern formation: planner, tracker, radio, simulation.",
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name in COMMANDS:
        module = importlib.import_module(f"swarmstage.commands.{name}")
        p = sub.add_parser(name, help=module.HELP, description=module.HELP)
        module.add_arguments(p)
        p.set_defaults(_run=module.run)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return int(args._run(args) or 0)
    except ConfigError as e:
        print(f"swarmstage {args.command}: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130


# Commands whose zenoh sessions run Rust threads that call into Python: they leave without the
# interpreter's finalization. On Python < 3.14 a Rust thread entering or leaving Python while it
# finalizes is ended with pthread_exit, whose forced unwind Rust cannot pass ("FATAL: exception
# not rethrown", exit -6 after a clean stop: once in about 20 `swarmstage run --processes` runs
# under load; PyO3 issue 6084). Everything of theirs is closed, flushed and written by then.
_NATIVE_EXIT = frozenset({"run", "node", "router", "sim"})


def entry() -> None:
    """The console script and ``python -m swarmstage``: :func:`main`, then exit."""
    code = main()
    if len(sys.argv) > 1 and sys.argv[1] in _NATIVE_EXIT:
        import logging
        import os

        logging.shutdown()
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)
    sys.exit(code)


if __name__ == "__main__":
    entry()
