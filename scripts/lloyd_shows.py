"""Diagnosis: goal generation (Lloyd) per step of the built-in shows for n robots, from a cold
goal cache, CPU and wall seconds. Usage: python scripts/lloyd_shows.py 10000 paper shapes"""

from __future__ import annotations

import sys
import time

from planner.goals import clear_cache, fit_lines, generate_goals
from swarmstage.config import load_robot_type
from swarmstage.shows import load_show


def main(n: int, names: list[str]) -> None:
    robot = load_robot_type("epuck")
    for name in names:
        show = load_show(name, robots=n, check_goals=False)
        for k, step in enumerate(show.show.steps):
            patterns = fit_lines(step.patterns, n, robot.min_goal_spacing, check=False)
            clear_cache()
            c0, t0 = time.process_time(), time.perf_counter()
            generate_goals(patterns, n, seed=0)
            wall, cpu = time.perf_counter() - t0, time.process_time() - c0
            print(f"{name} step {k}: {wall:.2f} s wall, {cpu:.2f} s cpu", flush=True)


if __name__ == "__main__":
    main(int(sys.argv[1]), sys.argv[2:] or ["paper"])
