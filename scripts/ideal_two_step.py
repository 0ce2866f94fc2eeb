"""The 10,000-robot ideal-loop two-step show (swarmstage.bench.ideal.two_step_run) of the code
on PYTHONPATH, its figures as JSON on one line (issue 21). For a before/after in one session
run it with PYTHONPATH at an export of the old revision (git archive REV | tar -x -C DIR)
and then at the worktree. Usage:
python scripts/ideal_two_step.py [--robots 10000] [--label L] [--duration S] [--no-warmup]
"""

from __future__ import annotations

import argparse
import json

from swarmstage.bench.ideal import two_step_run


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--robots", type=int, default=10000)
    ap.add_argument("--label", default="")
    ap.add_argument("--duration", type=float)
    ap.add_argument(
        "--no-warmup",
        action="store_true",
        help="skip the short 2000-robot run that fills the numba caches first (a kernel "
        "compiled in the measured run would count in its loop CPU)",
    )
    args = ap.parse_args()
    if not args.no_warmup:
        two_step_run(2000, duration=1.0)
    out = two_step_run(args.robots, args.duration)
    out["label"] = args.label
    print(json.dumps(out), flush=True)


if __name__ == "__main__":
    main()
