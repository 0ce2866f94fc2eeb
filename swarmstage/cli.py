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


if __name__ == "__main__":
    sys.exit(main())
