"""Issue 17, campaign default seed 0 episode 6: an intruder (0.078 m/s, not reacting) walks
into robot 7, which holds its goal in a 15-robot disk. Replays NH-ORCA on the trace's true
poses tick by tick (the others' v_cf from the pose differences, the intruder as a moving disc
with its true velocity) and prints what NH-ORCA gives robot 7: v_cf, (v, w), eps_i, fallback.

    .venv/bin/python scripts/campaign_trace.py --npz /tmp/ep6 6
    .venv/bin/python scripts/intruder_squeeze.py /tmp/ep6/episode-6.npz [--robot 7] \
        [--t0 21.0 --t1 22.6]

On f30af8d the 2-D program is infeasible for robot 7 from a 94 mm gap on (fallback True):
RVO2's 3-D program spreads one violation over the intruder's line and its neighbours' alike,
and P_AHV behind the robot (heading 0.19 rad, the intruder coming from behind-right) allows
17-37 mm/s, so it backs off at 17 mm/s while the intruder closes at 77 mm/s, then turns on
the spot (4.9 rad/s) and drives off across the intruder's path: -3.4 mm.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from planner.control import SETTLE_DISTANCE  # noqa: E402
from planner.nhorca import nh_orca  # noqa: E402
from swarmstage.config import load_robot_type  # noqa: E402


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("npz")
    p.add_argument("--robot", type=int, default=7)
    p.add_argument("--t0", type=float, default=21.0)
    p.add_argument("--t1", type=float, default=22.6)
    a = p.parse_args()
    d = np.load(a.npz, allow_pickle=True)
    t, P, alive, goal = d["t"], d["pose"], d["alive"], d["goal"]
    intr = d["intruder"][:, 0]
    robot = load_robot_type("epuck")
    dt = robot.control_period
    back = np.zeros(P.shape[1], bool)
    for k in range(1, len(t) - 1):
        if not a.t0 <= t[k] <= a.t1:
            continue
        poses = P[k]
        vel = (P[k, :, :2] - P[k - 1, :, :2]) / dt
        dist = np.linalg.norm(goal[k] - poses[:, :2], axis=1)
        pref = np.zeros_like(vel)
        has = np.isfinite(dist)
        pref[has] = 0.0  # all hold in this scene; the robot of interest too
        iv = (intr[k + 1, :2] - intr[k, :2]) / dt
        moving = (intr[k : k + 1, :2], iv[None, :], np.array([robot.radius]))
        res = nh_orca(
            poses,
            vel,
            pref,
            robot,
            dt=dt,
            static=~alive[k],
            moving=moving,
            settle=dist < SETTLE_DISTANCE,
            backward=back,
            smooth_turns=True,
        )
        back = res.backward
        i = a.robot
        rel = poses[i, :2] - intr[k, :2]
        gap = np.linalg.norm(rel) - robot.radius - intr[k, 2]
        speed = float(np.linalg.norm(res.holonomic[i]))
        print(
            f"{t[k]:5.1f} gap {gap * 1000:6.1f} mm  vcf {res.holonomic[i]} |{speed:.3f}|"
            f"  v {res.v[i]:+.3f} w {res.w[i]:+.2f}  eps {res.eps[i] * 1000:.1f} mm"
            f"  fallback {bool(res.fallback[i])}  true v {d['cmd'][k, i]}"
        )


if __name__ == "__main__":
    main()
