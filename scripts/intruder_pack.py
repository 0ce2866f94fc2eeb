"""Issue 17, campaign episode 6 reduced to NH-ORCA alone (deterministic, exact kinematics): a
hexagonal pack of robots holds its goals (25 mm gaps, random headings) and an intruder that does
not react walks through it. Per crossing the least clearance between the intruder and a robot
and between two robots. A robot held in the pack and facing away backs off at the few cm/s
P_AHV allows behind it, and a pack with no room between its robots cannot part in time.

    .venv/bin/python scripts/intruder_pack.py [--trials 24] [--seed 0]

Another commit: copy this file into its worktree's scripts/ and run it there.

On f30af8d, 16 crossings: 7 touched a robot (worst -101.6 mm), least robot gap -3.4 mm.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from planner.control import SETTLE_DISTANCE, preferred_velocity  # noqa: E402
from planner.nhorca import nh_orca  # noqa: E402
from swarmstage.bench.avoidance import unicycle  # noqa: E402
from swarmstage.config import load_robot_type  # noqa: E402


def pack(rings: int, spacing: float) -> np.ndarray:
    """(n, 2) m: a hexagonal pack of `rings` rings round the origin."""
    pts = []
    for q in range(-rings, rings + 1):
        for r in range(-rings, rings + 1):
            if abs(q + r) <= rings:
                pts.append((spacing * (q + 0.5 * r), spacing * (math.sqrt(3) / 2) * r))
    return np.array(pts)


def crossing(
    robot,
    heading: float,
    offset: float,
    speed: float,
    radius: float,
    seed: int,
    rings: int = 2,
    gap: float = 0.025,
    seconds: float = 24.0,
    substeps: int = 5,
):
    """One crossing; returns (least intruder clearance m, least robot gap m)."""
    rng = np.random.default_rng(seed)
    goals = pack(rings, 2 * robot.radius + gap)
    n = goals.shape[0]
    poses = np.column_stack([goals, rng.uniform(-math.pi, math.pi, n)])
    d = np.array([math.cos(heading), math.sin(heading)])
    disc = offset * np.array([-d[1], d[0]]) - 0.6 * d
    dv = speed * d
    dt = robot.control_period
    vel = np.zeros((n, 2))
    back = np.zeros(n, bool)
    clear = np.inf
    sep = np.inf
    for _ in range(int(round(seconds / dt))):
        pref = preferred_velocity(
            poses[:, :2], goals, vp=robot.preferred_speed, ka=robot.slowdown_distance
        )
        dist = np.linalg.norm(goals - poses[:, :2], axis=1)
        res = nh_orca(
            poses, vel, pref, robot, dt=dt, moving=(disc[None], dv[None], np.array([radius])),
            settle=dist < SETTLE_DISTANCE, backward=back, smooth_turns=True,
        )  # fmt: skip
        vel = res.holonomic
        back = res.backward
        for _ in range(substeps):
            poses = unicycle(poses, res.v, res.w, dt / substeps)
            disc = disc + dv * (dt / substeps)
            gaps = np.linalg.norm(poses[:, :2] - disc, axis=1) - robot.radius - radius
            clear = min(clear, float(gaps.min()))
            dd = np.linalg.norm(poses[:, None, :2] - poses[None, :, :2], axis=2)
            sep = min(sep, float((dd + 9 * np.eye(n)).min() - 2 * robot.radius))
    return clear, sep


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--trials", type=int, default=24)
    p.add_argument("--seed", type=int, default=0)
    a = p.parse_args()
    robot = load_robot_type("epuck")
    rng = np.random.default_rng(a.seed)
    hits = 0
    worst = math.inf
    worst_sep = math.inf
    for trial in range(a.trials):
        heading = rng.uniform(-math.pi, math.pi)
        offset = rng.uniform(-0.15, 0.15)
        speed = rng.uniform(0.05, 0.10)
        radius = rng.uniform(0.03, 0.06)
        clear, sep = crossing(robot, heading, offset, speed, radius, seed=a.seed * 1000 + trial)
        hits += clear < 0
        worst = min(worst, clear)
        worst_sep = min(worst_sep, sep)
        print(
            f"trial {trial:2d} heading {heading:+.2f} offset {offset:+.3f} m speed {speed:.3f} "
            f"m/s r {radius:.3f} m: intruder clearance {clear * 1000:+6.1f} mm, "
            f"robot gap {sep * 1000:+6.1f} mm",
            flush=True,
        )
    print(
        f"{a.trials} crossings: {hits} touched a robot, worst intruder clearance "
        f"{worst * 1000:+.1f} mm, least robot gap {worst_sep * 1000:+.1f} mm"
    )


if __name__ == "__main__":
    main()
