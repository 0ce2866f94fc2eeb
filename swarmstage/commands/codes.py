"""`swarmstage codes`: generate an LED codebook for N robots as a config/fleet.toml block."""

from __future__ import annotations

import argparse
import sys

HELP = "LED codebook for N robots, printed as a config/fleet.toml block"

DEFAULT_BIT_PERIOD = 0.0666667  # s per code bit: 1/15 s, the 30 fps camera sees each bit twice


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--robots", type=int, required=True, metavar="N", help="fleet size")
    parser.add_argument(
        "--bit-period",
        type=float,
        default=DEFAULT_BIT_PERIOD,
        metavar="S",
        help=f"seconds per code bit of the C LED (default {DEFAULT_BIT_PERIOD})",
    )
    parser.add_argument("--type", default="epuck", help="robot type of every robot (default epuck)")
    parser.add_argument(
        "--length", type=int, default=None, metavar="L", help="code length (default: shortest)"
    )
    parser.add_argument("--out", metavar="F", help="write the block to this file too")


def fleet_toml(codes: list[str], bit_period: float, robot_type: str) -> str:
    """The fleet.toml text: ids 1..N, address = id, one code each
    (docs/architecture.md section 11)."""
    L = len(codes[0])
    lines = [
        f"# LED codebook: {len(codes)} robots, {L}-bit cyclic codes (`swarmstage codes`): every",
        "# rotation of one code is >= 3 bits from every rotation of another, no code equals a",
        "# rotation of itself, at most 3 zeros in a row.",
        "[fleet]",
        f"bit_period = {bit_period!r}        # seconds per code bit of the C LED",
    ]
    for i, code in enumerate(codes, start=1):
        lines += ["", "[[robot]]", f"id = {i}", f'type = "{robot_type}"', f"address = {i}"]
        lines.append(f'code = "{code}"')
    return "\n".join(lines) + "\n"


def run(args: argparse.Namespace) -> int:
    from tracker.ledcode import CodeError, generate_codebook

    if args.robots < 1 or args.robots > 0xFFFF:
        print("swarmstage codes: error: --robots must be in 1..65535", file=sys.stderr)
        return 2
    if not args.bit_period > 0:
        print("swarmstage codes: error: --bit-period must be > 0", file=sys.stderr)
        return 2
    try:
        codes = generate_codebook(args.robots, length=args.length)
    except CodeError as e:
        print(f"swarmstage codes: error: {e}", file=sys.stderr)
        return 2
    text = fleet_toml(codes, args.bit_period, args.type)
    if args.out:
        with open(args.out, "w", encoding="utf-8") as f:
            f.write(text)
    sys.stdout.write(text)
    return 0
