"""Re-run campaign episodes one by one and print each one's log line (JSON): to debug an
episode a campaign listed. Runs them exactly as `swarmstage campaign` does (each in a process of
its own, swarmstage.campaign.pool.run_isolated).

    .venv/bin/python scripts/campaign_episode.py 17 [42 ...] [--spec default] [--seed 0]
    .venv/bin/python scripts/campaign_episode.py 169 [27 96 ...] --legacy [--default]

``--legacy`` draws the episodes of the full-loop campaign as the test suite numbered them
before the command existed (docs/testing.md cites its episodes 27, 34, 96, 105, 149, 158, 169);
``--default`` with it: the old default suite's draw (6-10 robots instead of 6-30). For a
campaign's own episodes, `swarmstage campaign SPEC --seed S --only K,... --log F.jsonl` does
the same and writes the log. The full loop is not bit-reproducible across machines and loads
(frames a loaded machine delivers late, thread timing), so an episode re-run alone may differ
from its campaign run; the ideal loop is.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("episodes", type=int, nargs="+", help="episode indices")
    parser.add_argument("--spec", default="default", help="campaign spec (default: default)")
    parser.add_argument("--seed", type=int, default=0, help="the campaign's seed")
    parser.add_argument("--legacy", action="store_true", help="the old test-suite numbering")
    parser.add_argument("--default", action="store_true", help="with --legacy: 6-10 robots")
    parser.add_argument("--loop", choices=("full", "ideal"), help="override the spec's loop")
    parser.add_argument("--camera", choices=("realistic", "ideal"), help="override its camera")
    args = parser.parse_args()
    sys.path.insert(0, str(ROOT))
    from swarmstage.campaign.episodes import draw, legacy_episode
    from swarmstage.campaign.pool import run_isolated
    from swarmstage.campaign.spec import load_spec

    spec = load_spec(args.spec).with_overrides(loop=args.loop, camera=args.camera)
    for k in args.episodes:
        if args.legacy:
            ep = legacy_episode(k, campaign=not args.default)
            ep.update(loop=args.loop or ep["loop"], camera=args.camera or ep["camera"])
        else:
            ep = draw(spec, args.seed, k)
        print(json.dumps(run_isolated(ep), default=float), flush=True)


if __name__ == "__main__":
    main()
