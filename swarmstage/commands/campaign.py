"""`swarmstage campaign`: many randomized episodes of a spec, each in a process of its own, on a
local pool or a Dask cluster; one JSON line per episode, a summary, distributions
(docs/testing.md "Campaigns")."""

from __future__ import annotations

import argparse
import os
import sys
import time

HELP = "run many randomized episodes (local pool or a Dask cluster): verdicts, figures, a log"


def _only(text: str) -> list[int]:
    try:
        ks = sorted({int(x) for x in text.split(",") if x.strip()})
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected K[,K...] (integers), got {text!r}") from None
    if not ks or ks[0] < 0:
        raise argparse.ArgumentTypeError(f"need episode indices >= 0, got {text!r}")
    return ks


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "spec",
        nargs="?",
        default="default",
        help="campaign spec: built-in name (config/campaigns/) or .toml file (default: default)",
    )
    p.add_argument("--episodes", type=int, default=50, help="episodes 0..N-1 (default 50)")
    p.add_argument("--seed", type=int, default=0, help="the campaign's seed (default 0)")
    where = p.add_mutually_exclusive_group()
    where.add_argument(
        "--jobs", type=int, help="episodes at a time on this machine (default: its cores)"
    )
    where.add_argument(
        "--scheduler", metavar="ADDRESS", help="a Dask scheduler, tcp://HOST:PORT: run there"
    )
    p.add_argument("--log", metavar="F.jsonl", help="append one JSON line per episode")
    p.add_argument(
        "--only", type=_only, metavar="K[,K...]", help="run just these episodes (any index)"
    )
    p.add_argument(
        "--resume", action="store_true", help="skip the episodes already in --log (same campaign)"
    )
    p.add_argument("--plot", metavar="F.png", help="distributions: min separation, ratio, wall")
    p.add_argument("--loop", choices=("full", "ideal"), help="override the spec's loop")
    p.add_argument("--camera", choices=("realistic", "ideal"), help="override the spec's camera")
    p.add_argument(
        "--report",
        action="store_true",
        help="run nothing: the summary (and --plot) of the episodes in --log",
    )
    p.add_argument("--quiet", action="store_true", help="no progress line")


def run(args: argparse.Namespace) -> int:
    from swarmstage.campaign.episodes import draw
    from swarmstage.campaign.log import LogWriter, check_same_campaign, read_log
    from swarmstage.campaign.spec import load_spec
    from swarmstage.campaign.summary import CampaignProgress, print_summary
    from swarmstage.config import ConfigError

    spec = load_spec(args.spec).with_overrides(loop=args.loop, camera=args.camera)
    if args.episodes < 0:
        raise SystemExit("swarmstage campaign: --episodes must be >= 0")
    if args.jobs is not None and args.jobs < 1:
        raise SystemExit("swarmstage campaign: --jobs must be >= 1")
    if (args.resume or args.report) and not args.log:
        raise SystemExit("swarmstage campaign: --resume and --report need --log")
    if args.report:
        return _report(args, spec)
    ks = args.only if args.only is not None else list(range(args.episodes))
    done: dict[int, dict] = {}
    if args.log:
        old, broken = read_log(args.log)
        if old and not args.resume:
            raise ConfigError(
                f"{args.log}: already holds {len(old)} episodes: --resume to go on with them, "
                "or give another --log"
            )
        check_same_campaign(old, args.log, spec.digest, args.seed)
        if broken:
            print(f"{args.log}: {broken} cut-short lines left out", file=sys.stderr)
        done = {r["k"]: r for r in old if r["k"] in set(ks)}
    todo = [draw(spec, args.seed, k) for k in ks if k not in done]
    print(
        f"campaign {spec.name} (digest {spec.digest}), seed {args.seed}: {len(ks)} episodes, "
        f"{len(done)} in the log, {len(todo)} to run, {spec.loop} loop, {spec.camera} camera, "
        + (f"on {args.scheduler}" if args.scheduler else f"{_jobs(args)} at a time"),
        file=sys.stderr,
        flush=True,
    )
    writer = LogWriter(args.log) if args.log else None
    progress = CampaignProgress(len(todo), enabled=False if args.quiet else None)
    records = list(done.values())
    wall0 = time.monotonic()

    def on_record(record: dict) -> None:
        records.append(record)
        if writer is not None:
            writer.write(record)
        progress.episode(record["verdict"])

    try:
        if args.scheduler:
            from swarmstage.campaign.dask import run_on_cluster

            try:
                run_on_cluster(args.scheduler, todo, on_record)
            except ValueError as e:
                raise SystemExit(f"swarmstage campaign: error: {e}") from None
        else:
            from swarmstage.campaign.pool import run_local

            run_local(todo, _jobs(args), on_record)
    finally:
        progress.close()
        if writer is not None:
            writer.close()
    wall = time.monotonic() - wall0
    records.sort(key=lambda r: r["k"])
    print_summary(
        records, sys.stdout, spec_arg=args.spec, seed=args.seed, loop=args.loop, camera=args.camera
    )
    if todo:
        rate = 3600.0 * len(todo) / wall if wall > 0 else 0.0
        print(f"ran {len(todo)} episodes in {wall:.0f} s wall: {rate:.1f} episodes/h")
    if args.plot:
        from swarmstage.campaign.plot import plot_campaign

        plot_campaign(records, args.plot, title=f"campaign {spec.name} seed {args.seed}")
    bad = sum(1 for r in records if r["verdict"] in ("fail", "error"))
    return 1 if bad else 0


def _report(args: argparse.Namespace, spec) -> int:
    """--report: the summary of the log's episodes of this campaign, nothing run."""
    from swarmstage.campaign.log import check_same_campaign, read_log
    from swarmstage.campaign.summary import print_summary
    from swarmstage.config import ConfigError

    records, broken = read_log(args.log)
    if not records:
        raise ConfigError(f"{args.log}: no episodes to report")
    check_same_campaign(records, args.log, spec.digest, args.seed)
    if args.only is not None:
        records = [r for r in records if r["k"] in set(args.only)]
    records.sort(key=lambda r: r["k"])
    print_summary(
        records, sys.stdout, spec_arg=args.spec, seed=args.seed, loop=args.loop, camera=args.camera
    )
    walls = [r["wall_s"] for r in records if r.get("wall_s") is not None]
    if walls:
        rate = 3600.0 * len(walls) / sum(walls)
        print(f"{len(walls)} episodes took {sum(walls):.0f} s of episode wall time: {rate:.1f} "
              "episodes per hour, one at a time")  # fmt: skip
    if broken:
        print(f"{args.log}: {broken} cut-short lines left out", file=sys.stderr)
    if args.plot:
        from swarmstage.campaign.plot import plot_campaign

        plot_campaign(records, args.plot, title=f"campaign {spec.name} seed {args.seed}")
    return 1 if any(r["verdict"] in ("fail", "error") for r in records) else 0


def _jobs(args: argparse.Namespace) -> int:
    return args.jobs or max(1, len(os.sched_getaffinity(0)))
