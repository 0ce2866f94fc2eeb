"""Issue 17 diagnosis: re-run a campaign episode (full loop, in this process) and print, for
one robot, what the planner node avoided near it at the end of the run: the tracker's
anonymous disks, the remembered ones, the external obstacles, the coast paths and the other
robots within 0.2 m, with the robot's goal and pose. For a robot stuck short of its goal with
nothing visible in its way (campaign seed 0, episode 175, robot row 6).

    .venv/bin/python scripts/stuck_obstacles.py 175 --robot 6 [--spec default] [--seed 0]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
sys.path.insert(0, str(Path(__file__).resolve().parent))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("episode", type=int)
    ap.add_argument("--robot", type=int, required=True, help="row")
    ap.add_argument("--spec", default="default")
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args()
    from campaign_trace import run

    ep, result, node, _ = run(a.spec, a.seed, a.episode)
    tr = result.trace
    i = a.robot
    pose, goal = tr["pose"][-1, i], tr["goal"][-1, i]
    print(f"robot row {i}: true pose {pose.round(3).tolist()}, goal {goal.round(3).tolist()}")
    print(f"planner node pose {node.poses[i].round(3).tolist()} age {node.age[i]:.2f} s "
          f"locked {bool(node.locked[i])} valid {bool(node.valid[i])}")  # fmt: skip
    fresh = node.fresh(node.last_stamp)
    print(f"fresh {bool(fresh[i])}")
    c = pose[:2]

    def near(label: str, pts: np.ndarray, extra=None) -> None:
        if pts is None or len(pts) == 0:
            print(f"{label}: none")
            return
        d = np.linalg.norm(np.asarray(pts)[:, :2] - c, axis=1)
        for k in np.flatnonzero(d < 0.2):
            more = "" if extra is None else f" {extra[k]}"
            print(f"{label}: {np.round(pts[k][:2], 3).tolist()} at {1e3 * d[k]:.0f} mm{more}")

    msg = node.obstacles
    near("anonymous (newest)", None if msg is None else msg.positions,
         None if msg is None else msg.radii)  # fmt: skip
    near("remembered", node.remembered)
    ext = node.external
    near("external", None if ext is None else ext.positions)
    moving = node.moving_obstacles(node.last_stamp, fresh)
    if moving is not None:
        near("moving (all the planner had)", moving[0], moving[2])
    others = np.delete(np.arange(tr["pose"].shape[1]), i)
    near("robots (true)", tr["pose"][-1, others, :2], others)
    planner = node.planner
    if planner.goals is not None:
        gp = planner.goal_positions
        dg = np.linalg.norm(gp - goal, axis=1)
        print("goals within 0.12 m of its goal:", np.round(gp[dg < 0.12], 3).tolist())


if __name__ == "__main__":
    main()
