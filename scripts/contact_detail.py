"""Re-run one full-loop campaign episode and print, tick by tick before its first contact (or
around a given time for two given robots), what the planner node knew of the two robots
against where they truly were: its pose of each (valid, locked, age), the true pose, the
commanded (v, w), the true separation, and the tracker's anonymous disks near them with their
gap to each robot's seen pose. To tell which robot moved into the other and whether the stack
knew it was there (campaign contacts, issue 20's long run).

    .venv/bin/python scripts/contact_detail.py K [--pair A B] [--from T0 --to T1]
        [--before 1.0] [--spec default] [--seed 0]

Without --pair: the first touching pair of the run (true poses at the ticks), --before s
before it to 0.3 s after. A and B are robot ids (1-based).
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
    ap.add_argument("--pair", type=int, nargs=2)
    ap.add_argument("--from", dest="t0", type=float)
    ap.add_argument("--to", dest="t1", type=float)
    ap.add_argument("--before", type=float, default=1.0)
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
    snaps: list[dict] = []

    def hook(ctx, tick: int, t: float) -> None:
        core = ctx.run.core("planner")
        cmd = core.last_commands
        obs = core.obstacles
        snaps.append(
            {
                "t": t,
                "truth": ctx.sim.world.poses.copy(),
                "seen": core.poses.copy(),
                "valid": core.valid.copy(),
                "locked": core.locked.copy(),
                "age": core.age.copy(),
                "v": None if cmd is None else cmd.v.copy(),
                "w": None if cmd is None else cmd.w.copy(),
                "hol": None if cmd is None else cmd.holonomic.copy(),
                "eps": None if cmd is None else cmd.eps.copy(),
                "pref": None if cmd is None else cmd.preferred.copy(),
                "dist": None if cmd is None else cmd.distance.copy(),
                "active": None if core.planner.active is None else core.planner.active.copy(),
                "disks": np.zeros((0, 2)) if obs is None else np.array(obs.positions),
                "radii": np.zeros(0) if obs is None else np.array(obs.radii),
            }
        )

    placed: list = []
    result = run_full(robot, show, ep, options, placed, on_tick=hook)
    print(f"episode {args.episode}: contacts {result.contacts}, min separation "
          f"{1000 * result.min_separation:.1f} mm, placements {placed}")  # fmt: skip
    r = robot.radius
    if args.pair:
        ia, ib = args.pair[0] - 1, args.pair[1] - 1
        t0 = args.t0 if args.t0 is not None else 0.0
        t1 = args.t1 if args.t1 is not None else 1e9
    else:
        first = None
        for s in snaps:
            xy = s["truth"][:, :2]
            d = np.linalg.norm(xy[:, None] - xy[None], axis=2) + np.eye(len(xy)) * 1e9
            if d.min() < 2 * r:
                ia, ib = np.unravel_index(np.argmin(d), d.shape)
                first = s["t"]
                break
        if first is None:
            print("no contact at the ticks")
            return
        t0, t1 = first - args.before, first + 0.3
        print(f"first contact at the ticks: t {first:.2f} s, robots {ia + 1} and {ib + 1}")
    for s in snaps:
        if not t0 - 1e-9 <= s["t"] <= t1 + 1e-9:
            continue
        truth, seen = s["truth"], s["seen"]
        sep = np.linalg.norm(truth[ia, :2] - truth[ib, :2]) - 2 * r
        print(f"t {s['t']:6.2f} true sep {1000 * sep:6.1f} mm")
        for i in (ia, ib):
            ok = np.all(np.isfinite(seen[i]))
            err = np.linalg.norm(seen[i, :2] - truth[i, :2]) if ok else np.nan
            other = ib if i == ia else ia
            away = truth[i, :2] - truth[other, :2]
            away /= np.linalg.norm(away)
            # > 0: the planner saw this robot farther from the other than it was
            out = float(np.dot(seen[i, :2] - truth[i, :2], away)) if ok else np.nan
            v = w = np.nan
            if s["v"] is not None:
                v, w = s["v"][i], s["w"][i]
            gap = ""
            if s["disks"].shape[0] and ok:
                g = np.linalg.norm(s["disks"] - seen[i, :2], axis=1) - s["radii"] - r
                q = int(np.argmin(g))
                where = f"({s['disks'][q, 0]:+.3f}, {s['disks'][q, 1]:+.3f})"
                gap = f" nearest disk {where} gap {1000 * g[q]:.1f} mm"
            if s["hol"] is not None:
                h, pf = s["hol"][i], s["pref"][i]
                gap += (
                    f"\n      v_H ({h[0]:+.3f}, {h[1]:+.3f}) v_pref ({pf[0]:+.3f}, {pf[1]:+.3f})"
                    f" eps {1000 * s['eps'][i]:.2f} mm to goal {1000 * s['dist'][i]:.0f} mm"
                    f" active {None if s['active'] is None else s['active'][i]}"
                )
            print(
                f"   robot {i + 1}: true ({truth[i, 0]:+.3f}, {truth[i, 1]:+.3f}, "
                f"{truth[i, 2]:+.2f}) seen err {1000 * err:5.1f} mm ({1000 * out:+.1f} away)"
                f" valid {s['valid'][i]} locked {s['locked'][i]}"
                f" age {s['age'][i]:.2f} s cmd v {v:+.3f} w {w:+.2f}{gap}"
            )


if __name__ == "__main__":
    main()
