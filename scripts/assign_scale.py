"""Diagnosis: WarmAssignment cold and warm on the planner bench's crowd (a jittered 0.15 m grid
that is to form a disk, as swarmstage.bench.planner.planner_step_crowd) at several n; compares
the cost with scipy where n is small enough. Usage: python scripts/assign_scale.py 1000 3000"""

from __future__ import annotations

import math
import sys
import time

import numpy as np

from planner.assign import WarmAssignment, assign_goals, assignment_cost


def crowd(n: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    side = int(math.ceil(math.sqrt(n)))
    grid = np.stack(np.meshgrid(np.arange(side), np.arange(side)), -1).reshape(-1, 2)[:n] * 0.15
    start = grid - grid.mean(axis=0) + rng.uniform(-0.02, 0.02, (n, 2))
    radius = 1.3 * math.sqrt(n * 0.11**2 * math.sqrt(3) / 2 / math.pi)
    r = radius * np.sqrt(rng.uniform(0, 1, n))
    t = rng.uniform(0, 2 * math.pi, n)
    return start, np.column_stack([r * np.cos(t), r * np.sin(t)])


def main(sizes: list[int]) -> None:
    for n in sizes:
        p, g = crowd(n)
        s = WarmAssignment()
        s.solve(p[:50], g[:50])  # compile
        t0 = time.perf_counter()
        x = s.solve(p, g)
        cold = time.perf_counter() - t0
        print(n, "cold", f"{cold:.3f} s", s.stats)
        rng = np.random.default_rng(1)
        ts = []
        for _ in range(10):
            d = g[x] - p
            dist = np.linalg.norm(d, axis=1, keepdims=True)
            p = p + d / np.maximum(dist, 1e-12) * np.minimum(dist, 0.012)
            p = p + rng.normal(0, 0.002, p.shape)
            t0 = time.perf_counter()
            x = s.solve(p, g)
            ts.append(time.perf_counter() - t0)
        print(n, "warm ms", np.round(np.array(ts) * 1e3, 2), s.stats)
        if n <= 3000:
            ref = assign_goals(p, g)
            a, b = assignment_cost(p, g, x), assignment_cost(p, g, ref)
            print(n, "cost", a, "scipy", b, "rel", abs(a - b) / b)


if __name__ == "__main__":
    main([int(a) for a in sys.argv[1:]] or [1000])
