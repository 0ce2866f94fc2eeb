"""`swarmstage bench`: the performance report as JSON."""

from __future__ import annotations

import argparse
import json
import sys

HELP = "performance report (medians, ratios) as JSON"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--json", metavar="F", help="write the report to this file")
    parser.add_argument(
        "--section",
        action="append",
        help="only these sections (planner, avoidance, tracker, radio, bus, ideal, fullloop, "
        "camera)",
    )
    parser.add_argument("--quick", action="store_true", help="few repetitions (for tests)")


def run(args: argparse.Namespace) -> int:
    from swarmstage.bench import SECTIONS, run_all

    sections = tuple(args.section) if args.section else SECTIONS
    unknown = set(sections) - set(SECTIONS)
    if unknown:
        raise SystemExit(f"swarmstage bench: unknown section {sorted(unknown)[0]!r}")
    report = run_all(sections, quick=args.quick)
    text = json.dumps(report, indent=2)
    if args.json:
        with open(args.json, "w") as f:
            f.write(text + "\n")
    print(text, file=sys.stdout)
    return 0
