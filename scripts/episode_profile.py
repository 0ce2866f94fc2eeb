"""Run one campaign episode in this process (no child), for a profiler to sample: where the
CPU of a full-loop episode goes (the campaign's throughput is CPU-bound on a 2-core machine).

    CI=1 .venv/bin/py-spy record -r 50 -f raw -o out/ep.txt -- \
        .venv/bin/python scripts/episode_profile.py 4 [--spec default] [--seed 0]
    .venv/bin/python scripts/episode_profile.py --summary out/ep.txt   # top self / inclusive

Prints the episode's log line (JSON) and its process CPU seconds.
"""

from __future__ import annotations

import argparse
import collections
import json
import os
import resource
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def summary(path: str, top: int = 40) -> None:
    """Self and inclusive sample shares per function of a py-spy raw (collapsed) file."""
    own: collections.Counter = collections.Counter()
    incl: collections.Counter = collections.Counter()
    total = 0
    for line in open(path):
        stack, _, count = line.rstrip().rpartition(" ")
        n = int(count)
        frames = stack.split(";")
        total += n
        own[frames[-1]] += n
        for f in set(frames):
            incl[f] += n
    print(f"{total} samples")
    print("-- self")
    for f, n in own.most_common(top):
        print(f"{100 * n / total:5.1f}%  {f}")
    print("-- inclusive")
    for f, n in incl.most_common(top):
        print(f"{100 * n / total:5.1f}%  {f}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("episode", type=int, nargs="?")
    parser.add_argument("--spec", default="default")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--summary", help="summarise a py-spy raw file instead")
    parser.add_argument("--top", type=int, default=40)
    args = parser.parse_args()
    if args.summary:
        summary(args.summary, args.top)
        return
    os.environ.setdefault("CI", "1")
    sys.path.insert(0, str(ROOT))
    from swarmstage.campaign.episodes import draw, run_episode
    from swarmstage.campaign.spec import load_spec

    ep = draw(load_spec(args.spec), args.seed, args.episode)
    t0 = time.perf_counter()
    record = run_episode(ep)
    use = resource.getrusage(resource.RUSAGE_SELF)
    record["cpu_s"] = use.ru_utime + use.ru_stime
    record["wall_s"] = time.perf_counter() - t0
    print(json.dumps(record, default=float))


if __name__ == "__main__":
    main()
