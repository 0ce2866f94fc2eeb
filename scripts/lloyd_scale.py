"""Diagnosis: goal generation (Lloyd) time for n goals in a disk and in the paper show's shapes,
with a profile of the slowest parts. Usage: python scripts/lloyd_scale.py 10000 [--profile]"""

from __future__ import annotations

import cProfile
import math
import pstats
import sys
import time

from planner.goals import clear_cache, generate_goals
from planner.patterns import disk


def main(n: int, profile: bool) -> None:
    radius = 1.3 * math.sqrt(n * 0.11**2 * math.sqrt(3) / 2 / math.pi)
    pattern = disk((0.0, 0.0), radius, (255, 0, 0))
    generate_goals([disk((0.0, 0.0), 1.0, (255, 0, 0))], 300, seed=0)  # compile
    clear_cache()
    c0, t0 = time.process_time(), time.perf_counter()
    if profile:
        cProfile.runctx("generate_goals([pattern], n, seed=0)", globals(), locals(), "/tmp/lloyd")
    else:
        generate_goals([pattern], n, seed=0)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    print(f"disk n={n}: {wall:.3f} s wall, {cpu:.3f} s cpu")
    if profile:
        pstats.Stats("/tmp/lloyd").sort_stats("cumtime").print_stats(18)


if __name__ == "__main__":
    main(int(sys.argv[1]), "--profile" in sys.argv)
