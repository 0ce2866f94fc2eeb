"""Arguments several commands share."""

from __future__ import annotations

import argparse

RERUN_PORT = 9876  # rerun's usual gRPC port; served on 127.0.0.1 only


def add_serve_argument(parser: argparse.ArgumentParser, help: str) -> None:
    """``--serve [PORT]``: serve the live rerun stream on 127.0.0.1 (default port 9876)."""
    parser.add_argument("--serve", type=int, nargs="?", const=RERUN_PORT, metavar="PORT", help=help)


def add_quiet_argument(parser: argparse.ArgumentParser) -> None:
    """``--quiet``: no progress line on stderr (shown only when stderr is a terminal)."""
    parser.add_argument(
        "--quiet", action="store_true", help="no progress line on stderr (shown on a terminal)"
    )
