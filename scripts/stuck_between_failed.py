"""Issue 17 diagnosis: campaign default seed 0 episode 11 ends stuck with robot 3 between the
failed robots 2 and 6 (NH-ORCA local minimum). Replays the planner's NH-ORCA call on the poses
of the trace at a given time (from `scripts/campaign_trace.py --npz DIR 11`), the robot's
preferred velocity straight at its goal, the others holding, and prints what comes out, then
steps that ideal loop for a while to see whether the robot gets out.

    python scripts/stuck_between_failed.py /tmp/tr/episode-11.npz --t 25 --robot 3 --failed 2,6
"""

from __future__ import annotations

import argparse

import numpy as np

from planner.control import preferred_velocity
from planner.nhorca import nh_orca
from swarmstage.bench.avoidance import unicycle
from swarmstage.config import load_robot_type


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("npz")
    ap.add_argument("--t", type=float, default=25.0)
    ap.add_argument("--robot", type=int, default=3)
    ap.add_argument("--failed", default="2,6")
    ap.add_argument("--ticks", type=int, default=100)
    args = ap.parse_args()
    d = np.load(args.npz, allow_pickle=True)
    i = int(np.argmin(np.abs(d["t"] - args.t)))
    poses = d["pose"][i].copy()
    goals = d["goal"][i].copy()
    failed = np.zeros(len(poses), bool)
    failed[[int(s) for s in args.failed.split(",")]] = True
    robot = load_robot_type("epuck")
    vel = np.zeros((len(poses), 2))
    k = args.robot
    for tick in range(args.ticks):
        pref = np.zeros_like(vel)
        pref[k] = preferred_velocity(
            poses[k : k + 1, :2],
            goals[k : k + 1],
            vp=robot.preferred_speed,
            ka=robot.slowdown_distance,
        )[0]
        res = nh_orca(
            poses, vel, pref, robot, dt=robot.control_period, static=failed, smooth_turns=True
        )
        vel = res.holonomic.copy()
        if tick % 10 == 0:
            gap = np.linalg.norm(poses[:, :2] - poses[k, :2], axis=1)
            gap[k] = np.inf
            print(
                f"tick {tick}: pose {np.round(poses[k], 3)} pref {np.round(pref[k], 3)} "
                f"holo {np.round(res.holonomic[k], 3)} v {res.v[k]:.3f} w {res.w[k]:.3f} "
                f"nearest {np.round(np.sort(gap)[:3], 3)} to goal "
                f"{np.linalg.norm(goals[k] - poses[k, :2]):.3f}"
            )
        poses = unicycle(poses, res.v, res.w, robot.control_period)


if __name__ == "__main__":
    main()
