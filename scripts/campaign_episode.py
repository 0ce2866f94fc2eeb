"""Re-run episodes of the full-loop campaign (tests/swarmstage/backends/test_full_loop_campaign.py)
one by one, as the campaign draws them, and print each one's figures as a JSON line: to debug an
episode the campaign listed.

    .venv/bin/python scripts/campaign_episode.py 169 [27 96 ...] [--default]

``--default`` draws from the default suite's episodes (6-10 robots) instead of the campaign's
(6-30). The full loop is not bit-reproducible across machines and loads (frames a loaded machine
delivers late, thread timing), so an episode re-run alone may differ from its campaign run.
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
    parser.add_argument("--default", action="store_true", help="the default suite's draw")
    args = parser.parse_args()
    sys.path[:0] = [str(ROOT), str(ROOT / "tests" / "swarmstage" / "backends")]
    from test_full_loop_campaign import draw_episode, episode_figures, run_episode

    from swarmstage.config import load_robot_type

    robot = load_robot_type("epuck")
    for index in args.episodes:
        episode = draw_episode(index, campaign=not args.default)
        result, perturbed_at = run_episode(robot, episode)
        line = episode_figures(episode, result, perturbed_at)
        print(json.dumps(line, default=float), flush=True)


if __name__ == "__main__":
    main()
