"""Where the simulated camera's static reflections lie for a campaign episode, and how far each
is from given arena points (issue 20 diagnosis: a robot that stood lost for 20 s in episode 243
while its search turns turned it). Usage:
python scripts/reflections_near.py K [--spec default] [--seed 0] [--at X,Y ...]"""

from __future__ import annotations

import argparse

import numpy as np

from swarmstage.backends.sim import reflection_points, sim_camera
from swarmstage.bus import loopback_endpoint
from swarmstage.campaign.episodes import build_show, draw, sim_options
from swarmstage.campaign.spec import load_spec
from swarmstage.config import load_robot_type
from swarmstage.stack import Stack


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("k", type=int)
    ap.add_argument("--spec", default="default")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--at", nargs="*", default=[])
    args = ap.parse_args()
    ep = draw(load_spec(args.spec), args.seed, args.k)
    robot = load_robot_type("epuck")
    show = build_show(ep, robot)
    options = sim_options(ep, show)
    stack = Stack.for_sim(robot, show, ep["n"], seed=ep["seed"], endpoint=loopback_endpoint(),
                          camera=ep["camera"])  # fmt: skip
    camera = sim_camera(stack, options)
    spots = reflection_points(camera)
    kinds = ["LED-like dot", "glare patch", "bright dot", "streak", "faint spot"]
    for i, (x, y) in enumerate(spots):
        print(f"reflection {i}: ({x:+.3f}, {y:+.3f}) m, {kinds[i % len(kinds)]}")
    for a in args.at:
        p = np.array([float(v) for v in a.split(",")])
        d = np.hypot(*(spots - p).T)
        i = int(np.argmin(d))
        print(f"({p[0]:+.3f}, {p[1]:+.3f}): nearest reflection {i} at {1000 * d[i]:.1f} mm")


if __name__ == "__main__":
    main()
