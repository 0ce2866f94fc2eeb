"""The NH-ORCA neighbour search's cost against its grid's cell size (issue 21): variants of
planner.orca_kernel.neighbour_table compiled from its source with the cell width
h = FRACTION * neighbor_dist, checked identical to the kernel and timed (CPU, median of
--repeat) on a crowd at the bench's density and on a recorded crowd tick. Usage:
python scripts/neighbour_cells.py [--n 10000] [--repeat 7]
"""

from __future__ import annotations

import argparse
import inspect
import math
import os
import time

import numpy as np
from numba import njit

from planner import orca_kernel as K
from planner.nhorca import bench_scene
from swarmstage.config import load_robot_type


def variant(fraction: float):
    src = inspect.getsource(K.neighbour_table.py_func)
    assert "h = 0.25 * neighbor_dist" in src
    src = src.replace("h = 0.25 * neighbor_dist", f"h = {fraction!r} * neighbor_dist")
    src = src.replace("@njit(cache=True)\n", "")
    ns = {"np": np, "math": math}
    exec(src, ns)
    return njit(ns["neighbour_table"])


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, default=10000)
    ap.add_argument("--repeat", type=int, default=7)
    args = ap.parse_args()
    robot = load_robot_type("epuck")
    nd, m = float(robot.neighbor_dist), int(robot.max_neighbors)
    scenes = {"bench_scene": np.ascontiguousarray(bench_scene(args.n)[0][:, :2])}
    rec = f"/tmp/crowd{args.n}_31.npz"
    if os.path.exists(rec):
        seq = np.load(rec)["positions"]
        scenes["crowd tick 0"] = np.ascontiguousarray(seq[0])
        scenes["crowd tick 30"] = np.ascontiguousarray(seq[-1])
    for name, pos in scenes.items():
        n = pos.shape[0]
        ref = (np.empty((n, m), np.int64), np.empty((n, m)), np.empty(n, np.int64))
        K.neighbour_table(pos, nd, m, *ref)
        for frac in (0.25, 0.35, 0.5, 0.7):
            fn = variant(frac)
            out = (np.empty((n, m), np.int64), np.empty((n, m)), np.empty(n, np.int64))
            fn(pos, nd, m, *out)
            same = all(np.array_equal(a, b) for a, b in zip(ref, out, strict=True))
            cpu = []
            for _ in range(args.repeat):
                c0 = time.process_time()
                fn(pos, nd, m, *out)
                cpu.append(time.process_time() - c0)
            ms = 1e3 * np.median(cpu)
            print(f"{name:14s} h = {frac:.2f} x {nd} m: {ms:6.2f} ms, identical {same}")


if __name__ == "__main__":
    main()
