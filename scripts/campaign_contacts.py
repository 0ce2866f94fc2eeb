"""Re-run campaign episodes and say when and between whom each contact happened: the time of
the first tick (10 Hz trace, true poses) of each touching pair, its separation, the time since
the last put-down and whether each robot of the pair was put down. To tell a contact the stack
caused from one the perturbation made unavoidable.

    .venv/bin/python scripts/campaign_contacts.py 29 [17 ...] [--spec default] [--seed 0]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("episodes", type=int, nargs="+")
    parser.add_argument("--spec", default="default")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--loop", choices=("full", "ideal"))
    args = parser.parse_args()
    sys.path.insert(0, str(ROOT))
    from swarmstage.campaign.episodes import build_show, draw, sim_options
    from swarmstage.campaign.spec import load_spec
    from swarmstage.config import load_robot_type

    spec = load_spec(args.spec).with_overrides(loop=args.loop)
    robot = load_robot_type("epuck")
    for k in args.episodes:
        ep = draw(spec, args.seed, k)
        show = build_show(ep, robot)
        options = sim_options(ep, show)
        if ep["loop"] == "ideal":
            from swarmstage.ideal_loop import run_ideal

            result = run_ideal(robot, show, ep["n"], options)
        else:
            from swarmstage.backends.sim import run_sim
            from swarmstage.bus import loopback_endpoint
            from swarmstage.stack import Stack

            stack = Stack.for_sim(
                robot, show, ep["n"], seed=ep["seed"], endpoint=loopback_endpoint(),
                step_timeout=tuple(ep["step_timeout"]), camera=ep["camera"],
            )  # fmt: skip
            result = run_sim(stack, options)
        tr = result.trace
        t, pose, ids = tr["t"], tr["pose"], tr["id"]
        moved = {rid: r.time for r in result.recoveries if r.kind == "perturb" for rid in r.robots}
        downs = sorted({r.time for r in result.recoveries if r.kind == "perturb"})
        print(f"episode {k}: {ep['family']} n={ep['n']} contacts {result.contacts} "
              f"min sep {1000 * result.min_separation:.1f} mm, put-downs at {downs}")  # fmt: skip
        d = np.linalg.norm(pose[:, :, None, :2] - pose[:, None, :, :2], axis=3)
        sep = d - 2 * robot.radius
        iu = np.triu_indices(ids.shape[0], 1)
        touching = sep[:, iu[0], iu[1]] < 0  # (T, pairs)
        first = touching & ~np.vstack([np.zeros((1, touching.shape[1]), bool), touching[:-1]])
        for ti, pi in zip(*np.nonzero(first), strict=True):
            a, b = int(ids[iu[0][pi]]), int(ids[iu[1][pi]])
            since = [t[ti] - x for x in downs if x <= t[ti]]
            when = f"{min(since):.1f} s after the last put-down" if since else "before any put-down"
            print(
                f"  t {t[ti]:.1f} s: robots {a} and {b}, separation "
                f"{1000 * sep[ti, iu[0][pi], iu[1][pi]]:.1f} mm at the tick, "
                f"{when}, put down: {a in moved}, {b in moved}"
            )


if __name__ == "__main__":
    main()
