"""planner.orca_kernel.neighbour_table against the same kernel at a git revision (default
HEAD), loaded from git into a temporary module: identical output and CPU time (median of
--repeat, interleaved) on the bench's crowd scene and on recorded crowd ticks
(scripts/assign_replay.py's /tmp/crowd{n}_31.npz). Usage:
python scripts/neighbour_old_new.py [--n 10000] [--rev HEAD] [--repeat 9]
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from planner import orca_kernel as new
from planner.nhorca import bench_scene
from swarmstage.config import load_robot_type


def kernel_at(rev: str):
    src = subprocess.run(
        ["git", "show", f"{rev}:planner/orca_kernel.py"], capture_output=True, text=True, check=True
    ).stdout
    path = Path(tempfile.mkdtemp()) / "orca_kernel_old.py"
    path.write_text(src)
    spec = importlib.util.spec_from_file_location("orca_kernel_old", path)
    module = importlib.util.module_from_spec(spec)
    sys.modules["orca_kernel_old"] = module
    spec.loader.exec_module(module)
    return module


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, default=10000)
    ap.add_argument("--rev", default="HEAD")
    ap.add_argument("--repeat", type=int, default=9)
    args = ap.parse_args()
    old = kernel_at(args.rev)
    robot = load_robot_type("epuck")
    nd, m = float(robot.neighbor_dist), int(robot.max_neighbors)
    scenes = {"bench_scene": np.ascontiguousarray(bench_scene(args.n)[0][:, :2])}
    rec = f"/tmp/crowd{args.n}_31.npz"
    if os.path.exists(rec):
        seq = np.load(rec)["positions"]
        for k in (0, 15, len(seq) - 1):
            scenes[f"crowd tick {k}"] = np.ascontiguousarray(seq[k])
    for name, pos in scenes.items():
        n = pos.shape[0]
        outs = {}
        cpu: dict[str, list[float]] = {"old": [], "new": []}
        for _ in range(args.repeat):
            for label, fn in (("old", old.neighbour_table), ("new", new.neighbour_table)):
                out = (np.empty((n, m), np.int64), np.empty((n, m)), np.empty(n, np.int64))
                c0 = time.process_time()
                fn(pos, nd, m, *out)
                cpu[label].append(time.process_time() - c0)
                outs[label] = out
        same = all(np.array_equal(a, b) for a, b in zip(outs["old"], outs["new"], strict=True))
        o, w = 1e3 * np.median(cpu["old"]), 1e3 * np.median(cpu["new"])
        print(f"{name:14s} old {o:6.2f} ms  new {w:6.2f} ms  ({w / o:.2f})  identical {same}")


if __name__ == "__main__":
    main()
