"""Issue 17's figures: full-loop runs (realistic camera) of the paper show with 10 robots on
20 seeds and of a show that holds a ring for 120 s with 20 robots; per run the goals dropped
by the loss rule, the robots lost for good (dropped and not rejoined by the end), contacts and
whether the show completed. Prints one line per run as it ends, then a table.

    .venv/bin/python scripts/still_figures.py [--paper-seeds 1-20] [--ring-seeds 1]
        [--only paper|ring]

``--base=DIR`` (first argument) runs them with DIR's tracker package.
Each run takes minutes on a shared machine: run it in the background with ``timeout``, in
pieces (``--paper-seeds 1-5``, ``6-10``, ...) if needed.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
if len(sys.argv) > 1 and sys.argv[1].startswith("--base="):
    # another commit's tracker package first (``mkdir DIR && git archive e05d11e tracker |
    # tar -x -C DIR``): the same runs with that tracker, the rest of the stack this checkout's
    sys.path.insert(0, sys.argv.pop(1).split("=", 1)[1])

RING = """name = "ring hold"
robots = 20
[[step]]
name = "ring"
hold = 120.0
  [[step.pattern]]
  shape = "ring"
  center = [0.0, 0.0]
  r_inner = 0.3
  r_outer = 0.5
  color = [40, 200, 70]
"""


def seeds(text: str) -> list[int]:
    out: list[int] = []
    for part in text.split(","):
        if "-" in part:
            a, b = part.split("-")
            out += list(range(int(a), int(b) + 1))
        elif part:
            out.append(int(part))
    return out


def one(show: str, robots: int, seed: int) -> dict:
    """One full-loop run; its issue-17 figures."""
    from swarmstage.backends.sim import run_sim
    from swarmstage.bus import loopback_endpoint
    from swarmstage.config import load_robot_type
    from swarmstage.shows import load_show
    from swarmstage.simulation import SimOptions
    from swarmstage.stack import Stack

    robot = load_robot_type("epuck")
    loaded = load_show(show, robots=robots)
    options = SimOptions(seed=seed)
    stack = Stack.for_sim(
        robot, loaded, robots, seed=seed, camera=options.camera, endpoint=loopback_endpoint()
    )
    got: dict = {}

    def hook(ctx, tick: int, t: float) -> None:
        got["ctx"] = ctx

    result = run_sim(stack, options, on_tick=hook)
    planner = got["ctx"].run.core("planner")
    dropped = [row for _, row in planner.loss.dropped]
    back = [row for _, row in planner.loss.rejoined]
    # lost for good: the last event of the row is a drop
    last: dict[int, str] = {}
    events = sorted(
        [(t, row, "drop") for t, row in planner.loss.dropped]
        + [(t, row, "back") for t, row in planner.loss.rejoined]
    )
    for _, row, kind in events:
        last[row] = kind
    return {
        "show": Path(show).stem if show.endswith(".toml") else show,
        "robots": robots,
        "seed": seed,
        "goals_dropped": len(dropped),
        "rejoined": len(back),
        "lost_for_good": sorted(r for r, k in last.items() if k == "drop"),
        "contacts": int(result.contacts),
        "completed": bool(result.completed),
        "stuck": [tr.name for tr in result.transitions if tr.stuck or tr.time is None],
    }


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--paper-seeds", default="1-20")
    p.add_argument("--ring-seeds", default="1")
    p.add_argument("--only", choices=("paper", "ring"), default=None)
    args = p.parse_args()
    runs = []
    if args.only in (None, "paper"):
        runs += [("paper", 10, s) for s in seeds(args.paper_seeds)]
    if args.only in (None, "ring"):
        ring = Path(tempfile.mkdtemp()) / "ring_hold.toml"
        ring.write_text(RING)
        runs += [(str(ring), 20, s) for s in seeds(args.ring_seeds)]
    lines = []
    for show, robots, seed in runs:
        line = one(show, robots, seed)
        lines.append(line)
        print(json.dumps(line), flush=True)
    print(f"\n{'show':10s} {'N':>3s} {'seed':>5s} {'dropped':>8s} {'rejoined':>8s} "
          f"{'lost for good':>14s} {'contacts':>8s} completed")  # fmt: skip
    for r in lines:
        print(f"{r['show']:10s} {r['robots']:3d} {r['seed']:5d} {r['goals_dropped']:8d} "
              f"{r['rejoined']:8d} {len(r['lost_for_good']):14d} {r['contacts']:8d} "
              f"{r['completed']}")  # fmt: skip


if __name__ == "__main__":
    main()
