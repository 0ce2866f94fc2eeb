"""Re-run episodes of a `swarmstage campaign` in this process (full loop as the campaign runs
it) and print, per step, which robots ended it out of the pattern or far from their goal, with
the planner's loss events (goal dropped / rejoined) and failures, and where each such robot
stood (issue 17 diagnosis of stuck episodes).

    .venv/bin/python scripts/campaign_trace.py [--spec default] [--seed 0] [--npz DIR] K [K ...]

``--npz DIR`` keeps each run's trace as DIR/episode-K.npz (the keys of `swarmstage sim --trace`).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from planner.showrun import CONVERGED_DISTANCE
from swarmstage.campaign.episodes import build_show, draw, run_full, sim_options
from swarmstage.campaign.spec import load_spec
from swarmstage.config import load_robot_type


def run(spec_name: str, seed: int, k: int):
    spec = load_spec(spec_name)
    ep = draw(spec, seed, k)
    robot = load_robot_type("epuck")
    show = build_show(ep, robot)
    options = sim_options(ep, show)
    got: dict = {}
    placed: list = []

    def hook(ctx, tick: int, t: float) -> None:
        got["ctx"] = ctx

    result = run_full(robot, show, ep, options, placed, on_tick=hook)
    ctx = got["ctx"]
    return ep, result, ctx.run.core("planner"), placed


def report(k: int, ep, result, planner, placements) -> None:
    tr = result.trace
    t, step, goal, pose = tr["t"], tr["step"], tr["goal"], tr["pose"]
    print(f"=== episode {k}: {ep['family']} n={ep['n']} seed={ep['seed']} events={ep['events']}")
    print(f"contacts {result.contacts}, completed {result.completed}, placements {placements}")
    print(f"dropped {planner.loss.dropped}\nrejoined {planner.loss.rejoined}")
    fails = planner.planner.failures
    if fails is not None:
        print(f"failed {fails.detected} readmitted {fails.readmitted}")
    for tra in result.transitions:
        rows = np.flatnonzero(step == tra.step)
        if rows.size == 0:
            continue
        last = rows[-1]
        has = np.all(np.isfinite(goal[last]), axis=1)
        d = np.where(has, np.linalg.norm(goal[last] - pose[last, :, :2], axis=1), np.nan)
        far = np.flatnonzero(~has | (d > CONVERGED_DISTANCE))
        print(
            f"step {tra.step} {tra.name}: t {t[rows[0]]:.1f}-{t[last]:.1f} s, time {tra.time}, "
            f"stuck {tra.stuck}, out of the pattern {tra.out_of_pattern}"
        )
        for i in far:
            print(
                f"   robot row {i}: at {pose[last, i].round(3).tolist()}, goal "
                f"{goal[last, i].round(3).tolist() if has[i] else None}, "
                f"{'no goal' if not has[i] else f'{1e3 * d[i]:.0f} mm from it'}"
            )


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("episodes", type=int, nargs="+")
    ap.add_argument("--spec", default="default")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--npz", type=Path)
    a = ap.parse_args()
    for k in a.episodes:
        ep, result, planner, placements = run(a.spec, a.seed, k)
        report(k, ep, result, planner, placements)
        if a.npz is not None:
            a.npz.mkdir(parents=True, exist_ok=True)
            np.savez_compressed(a.npz / f"episode-{k}.npz", **result.trace)


if __name__ == "__main__":
    main()
