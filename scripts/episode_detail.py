"""Re-run full-loop campaign episodes and print each transition's figures, with the robots out
of the pattern at its end and the planner's safety counters (issue 17 diagnosis).

    .venv/bin/python scripts/episode_detail.py 96 27
"""

from __future__ import annotations

import sys

import numpy as np

from planner.showrun import CONVERGED_DISTANCE
from swarmstage.config import load_robot_type
from tests.swarmstage.backends.test_full_loop_campaign import draw_episode, run_episode


def goal_only(trace: dict, step: int) -> float | None:
    """s from the step's first tick to the first at which every robot with a goal was within
    CONVERGED_DISTANCE of it (robots without a goal ignored), or None."""
    rows = np.flatnonzero(trace["step"] == step)
    if rows.size == 0:
        return None
    goal, pos = trace["goal"][rows], trace["pose"][rows, :, :2]
    has = np.all(np.isfinite(goal), axis=2)
    d = np.where(has, np.linalg.norm(goal - pos, axis=2), 0.0)
    ok = has.any(axis=1) & np.all(d < CONVERGED_DISTANCE, axis=1)
    if not ok.any():
        return None
    return round(float(trace["t"][rows[np.argmax(ok)]] - trace["t"][rows[0]]), 2)


def main(argv: list[str]) -> int:
    robot = load_robot_type("epuck")
    for index in map(int, argv):
        episode = draw_episode(index, campaign=True)
        result, perturbed_at = run_episode(robot, episode)
        print(
            f"episode {index}: {episode.transition}, {episode.robots} robots, "
            f"perturbed at {perturbed_at}, contacts {result.contacts}, "
            f"completed {result.completed}"
        )
        for t in result.transitions:
            print(
                f"  {t.name}: time {t.time} bound {t.bound:.1f} stuck {t.stuck} "
                f"out_of_pattern {t.out_of_pattern}; converged ignoring robots without a "
                f"goal (the measure before issue 17): {goal_only(result.trace, t.step)}"
            )
        print("  safety", result.extra.get("safety"), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
