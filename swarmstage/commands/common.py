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


def add_certs_argument(p: argparse.ArgumentParser, role: bool = False) -> None:
    """``--certs DIR`` (and ``--role ROLE``): the mTLS bus with the certificates of DIR
    (docs/bus.md "Security")."""
    p.add_argument(
        "--certs",
        metavar="DIR",
        help="mutual TLS with the role certificates of DIR (swarmstage certs init DIR); a tcp/ "
        "endpoint becomes tls/",
    )
    if role:
        p.add_argument(
            "--role",
            default="operator",
            help="the certificate (role, or ROLE.NAME) this client presents (default operator)",
        )


def with_certs(bus, certs: str | None):
    """``bus`` secured with the certificate folder ``certs`` (unchanged when None); a folder
    without a lab CA is a ConfigError."""
    if not certs:
        return bus
    import dataclasses
    from pathlib import Path

    from swarmstage.config import ConfigError

    folder = Path(certs).resolve()
    if not (folder / "ca.pem").is_file():
        raise ConfigError(f"--certs {certs}: no ca.pem there (swarmstage certs init {certs})")
    return dataclasses.replace(bus, security="mtls", certs=str(folder))
