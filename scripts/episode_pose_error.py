"""Issue 17 diagnosis: rerun one `swarmstage campaign` episode in this process (full loop, as
the campaign runs it) and print, tick by tick over a window, a robot's true pose, the pose the
planner node holds for it (from the tracker), whether it is valid / locked, its command and
its goal: a robot that spins short of its goal (default seed 0 episode 50) shows whether the
tracker's heading or the planner is at fault.

    .venv/bin/python scripts/episode_pose_error.py 50 --robot 2 --window 28:34
"""

from __future__ import annotations

import argparse

import numpy as np

from swarmstage.campaign.episodes import build_show, draw, run_full, sim_options
from swarmstage.campaign.spec import load_spec
from swarmstage.config import load_robot_type


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("episode", type=int)
    ap.add_argument("--spec", default="default")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--robot", type=int, required=True, help="row in fleet order")
    ap.add_argument("--window", default="0:1e9", help="T0:T1 s")
    a = ap.parse_args()
    t0, t1 = (float(x) for x in a.window.split(":"))
    spec = load_spec(a.spec)
    ep = draw(spec, a.seed, a.episode)
    robot = load_robot_type("epuck")
    show = build_show(ep, robot)
    options = sim_options(ep, show)
    rows: list[str] = []
    i = a.robot

    def hook(ctx, tick: int, t: float) -> None:
        if not t0 <= t <= t1:
            return
        core = ctx.run.core("planner")
        truth = ctx.sim.world.poses[i]
        held = core.poses[i]
        dth = np.degrees(np.angle(np.exp(1j * (held[2] - truth[2]))))
        err = 1e3 * np.hypot(*(held[:2] - truth[:2]))
        cmds = getattr(core, "last_commands", None)
        extra = ""
        if cmds is not None:
            extra = (
                f" cmd v {cmds.v[i]:+.3f} w {cmds.w[i]:+.2f} pref {np.round(cmds.preferred[i], 3)}"
                f" holo {np.round(cmds.holonomic[i], 3)} goal {np.round(cmds.goal[i], 3)}"
            )
        near = []
        for name, xy in (
            ("remembered", core.remembered),
            ("anonymous", getattr(getattr(core, "obstacles", None), "positions", None)),
        ):
            if xy is not None and len(xy):
                xy = np.asarray(xy)[:, :2]
                d = np.hypot(*(xy - truth[:2]).T)
                near += [f"{name} {np.round(p, 3).tolist()} at {1e3 * e:.0f} mm" for p, e in
                         zip(xy[d < 0.2], d[d < 0.2], strict=True)]  # fmt: skip
        if near:
            extra += " NEAR " + "; ".join(near)
        rows.append(
            f"{t:6.1f} true {np.round(truth, 3)} held {np.round(held, 3)} err {err:5.1f} mm "
            f"{dth:+6.1f} deg valid {bool(core.valid[i])} locked {bool(core.locked[i])} "
            f"age {core.age[i]:.2f}{extra}"
        )

    run_full(robot, show, ep, options, [], on_tick=hook)
    print("\n".join(rows))


if __name__ == "__main__":
    main()
