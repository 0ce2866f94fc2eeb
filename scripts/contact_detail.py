"""Re-run one full-loop campaign episode and print, tick by tick around a time, what the
planner node knew of two robots against where they truly were: its pose of each (and whether
it was valid, locked, its age), the true pose, the commanded (v, w), the true separation, and
the anonymous / remembered obstacle disks near them. To tell which robot moved into the other
and whether the stack knew it was there (campaign contacts, issue 20's long run).

    .venv/bin/python scripts/contact_detail.py K A B --from T0 --to T1 [--spec default] [--seed 0]

A and B are robot ids (1-based, as campaign_contacts.py prints them).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("episode", type=int)
    ap.add_argument("a", type=int)
    ap.add_argument("b", type=int)
    ap.add_argument("--from", dest="t0", type=float, default=0.0)
    ap.add_argument("--to", dest="t1", type=float, default=1e9)
    ap.add_argument("--spec", default="default")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    sys.path.insert(0, str(ROOT))
    from swarmstage.campaign.episodes import build_show, draw, run_full, sim_options
    from swarmstage.campaign.spec import load_spec
    from swarmstage.config import load_robot_type

    ep = draw(load_spec(args.spec), args.seed, args.episode)
    robot = load_robot_type("epuck")
    show = build_show(ep, robot)
    options = sim_options(ep, show)
    rows: list[str] = []
    ia, ib = args.a - 1, args.b - 1

    def hook(ctx, tick: int, t: float) -> None:
        if not args.t0 - 1e-9 <= t <= args.t1 + 1e-9:
            return
        core = ctx.run.core("planner")
        truth = ctx.sim.world.poses
        cmd = core.last_commands
        sep = np.linalg.norm(truth[ia, :2] - truth[ib, :2]) - 2 * robot.radius
        rows.append(f"t {t:6.2f} true sep {1000 * sep:6.1f} mm")
        near = np.flatnonzero(np.linalg.norm(truth[:, :2] - truth[ia, :2], axis=1) < 0.2)
        rows.append(
            "   within 0.2 m of A (true): "
            + ", ".join(
                f"{j + 1} ({truth[j, 0]:+.3f}, {truth[j, 1]:+.3f}) seen ({core.poses[j, 0]:+.3f}, "
                f"{core.poses[j, 1]:+.3f}) valid {core.valid[j]}"
                for j in near
            )
        )
        for i in (ia, ib):
            p = core.poses[i]
            err = np.linalg.norm(p[:2] - truth[i, :2]) if np.all(np.isfinite(p)) else np.nan
            v = w = np.nan
            if cmd is not None:
                v, w = cmd.v[i], cmd.w[i]
            rows.append(
                f"   robot {i + 1}: true ({truth[i, 0]:+.3f}, {truth[i, 1]:+.3f}, "
                f"{truth[i, 2]:+.2f}) seen err {1000 * err:5.1f} mm valid {core.valid[i]} "
                f"locked {core.locked[i]} age {core.age[i]:.2f} s  cmd v {v:+.3f} w {w:+.2f}"
            )
        disks = []
        if core.obstacles is not None and len(core.obstacles):
            pts = np.asarray(core.obstacles.positions).reshape(-1, 2)
            for i in (ia, ib):
                gap = (
                    np.linalg.norm(pts - core.poses[i, :2], axis=1)
                    - core.obstacles.radii
                    - robot.radius
                )
                q = int(np.argmin(gap))
                rows.append(
                    f"   robot {i + 1} seen at ({core.poses[i, 0]:+.3f}, {core.poses[i, 1]:+.3f}, "
                    f"{core.poses[i, 2]:+.2f}): nearest disk gap {1000 * gap[q]:.1f} mm"
                )
            for q, vel, rad in zip(
                core.obstacles.positions,
                core.obstacles.velocities,
                core.obstacles.radii,
                strict=True,
            ):
                rows.append(
                    f"   tracker disk ({q[0]:+.3f}, {q[1]:+.3f}) vel ({vel[0]:+.3f}, {vel[1]:+.3f})"
                    f" r {1000 * rad:.0f} mm stamp {core.obstacles.stamp:.2f}"
                )
        for name, pts in (
            ("anonymous", None if core.obstacles is None else core.obstacles.positions),
            ("remembered", core.remembered),
            ("standing", core.standing),
        ):
            if pts is None:
                continue
            pts = np.asarray(pts, np.float64).reshape(-1, 2)
            for q in pts:
                near = min(np.linalg.norm(q - truth[ia, :2]), np.linalg.norm(q - truth[ib, :2]))
                if near < 0.3:
                    disks.append(f"{name} ({q[0]:+.3f}, {q[1]:+.3f}) {1000 * near:.0f} mm")
        if disks:
            rows.append("   disks: " + "; ".join(disks))

    placed: list = []
    result = run_full(robot, show, ep, options, placed, on_tick=hook)
    print(f"episode {args.episode}: contacts {result.contacts}, placements {placed}")
    print("\n".join(rows))


if __name__ == "__main__":
    main()
