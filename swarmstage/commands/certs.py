"""`swarmstage certs init|issue|check`: the lab CA and the role certificates of the secured bus
(docs/bus.md "Security")."""

from __future__ import annotations

import argparse

HELP = "lab CA and role certificates for the mTLS bus: init DIR | issue DIR ROLE | check DIR"


def add_arguments(p: argparse.ArgumentParser) -> None:
    sub = p.add_subparsers(dest="action", required=True, metavar="ACTION")
    init = sub.add_parser("init", help="a new lab CA and one certificate per role in DIR")
    init.add_argument("dir")
    init.add_argument("--days", type=float, default=365.0, help="validity, days (default 365)")
    init.add_argument(
        "--hosts",
        default="",
        help="host names / addresses the certificates name besides localhost and 127.0.0.1 "
        "(comma separated: the lab PC, the router host)",
    )
    issue = sub.add_parser("issue", help="one more certificate of ROLE, CN ROLE.NAME")
    issue.add_argument("dir")
    issue.add_argument("role")
    issue.add_argument("--name", help="CN ROLE.NAME (default: CN ROLE, replacing it)")
    issue.add_argument("--days", type=float, default=365.0, help="validity, days (default 365)")
    check = sub.add_parser("check", help="subject, issuer, expiry of every certificate in DIR")
    check.add_argument("dir")


def run(args: argparse.Namespace) -> int:
    import sys

    from swarmstage.security import certs

    try:
        if args.action == "init":
            hosts = [h for h in args.hosts.split(",") if h.strip()]
            written = certs.init_ca(args.dir, days=args.days, hosts=hosts)
            for path in written:
                print(f"wrote {path} (key {certs.key_path(args.dir, path.stem)}, mode 600)")
            return 0
        if args.action == "issue":
            path = certs.issue(args.dir, args.role, args.name, days=args.days)
            print(f"wrote {path} (key {certs.key_path(args.dir, path.stem)}, mode 600)")
            return 0
        infos = certs.check(args.dir)
    except (certs.CertError, ValueError, OSError) as e:
        print(f"swarmstage certs: error: {e}", file=sys.stderr)
        return 2
    for info in infos:
        print(info.line())
    bad = [i for i in infos if i.problem is not None]
    if bad:
        print(f"swarmstage certs: {len(bad)} of {len(infos)} certificates fail", file=sys.stderr)
        return 1
    return 0
