"""CPU of the certificate's index (planner.sparse_lap.PowerIndex: build, full query of every
robot with its own goal, an 8-best query) on a recorded warm tick of the crowd (issue 21),
the working tree's against a git revision's (default HEAD) sparse_lap loaded into a temporary
module, interleaved; checks that both certify the same robots. Usage (after
scripts/assign_replay.py): python scripts/index_build.py 10000 [--rev HEAD] [--repeat 15]
"""

from __future__ import annotations

import argparse
import importlib.util
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from planner import assign
from planner import sparse_lap as new


def module_at(rev: str):
    src = subprocess.run(
        ["git", "show", f"{rev}:planner/sparse_lap.py"], capture_output=True, text=True, check=True
    ).stdout
    path = Path(tempfile.mkdtemp()) / "sparse_lap_old.py"
    path.write_text(src)
    spec = importlib.util.spec_from_file_location("sparse_lap_old", path)
    module = importlib.util.module_from_spec(spec)
    sys.modules["sparse_lap_old"] = module
    spec.loader.exec_module(module)
    return module


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("n", type=int)
    ap.add_argument("--ticks", type=int, default=31)
    ap.add_argument("--tick", type=int, default=20)
    ap.add_argument("--rev", default="HEAD")
    ap.add_argument("--repeat", type=int, default=15)
    args = ap.parse_args()
    old = module_at(args.rev)
    data = np.load(f"/tmp/crowd{args.n}_{args.ticks}.npz")
    seq, goals = data["positions"], data["goals"]
    solver = assign.WarmAssignment()
    for p in seq[: args.tick]:
        x = solver.solve(p, goals)
    v = solver.prices
    o = goals.mean(axis=0)
    px, py = np.ascontiguousarray(p[:, 0] - o[0]), np.ascontiguousarray(p[:, 1] - o[1])
    gx, gy = np.ascontiguousarray(goals[:, 0] - o[0]), np.ascontiguousarray(goals[:, 1] - o[1])
    rows = np.arange(args.n)
    cpu: dict[str, dict[str, list[float]]] = {}
    answers = {}
    for _ in range(args.repeat):
        for label, mod in (("old", old), ("new", new)):
            t = cpu.setdefault(label, {"build": [], "query": [], "query k=8": []})
            c0 = time.process_time()
            index = mod.PowerIndex(px, py, gx, gy, v)
            c1 = time.process_time()
            best = index.query(rows, 1, x)[:, 0]
            c2 = time.process_time()
            index.query(rows, 8)
            c3 = time.process_time()
            t["build"].append(c1 - c0)
            t["query"].append(c2 - c1)
            t["query k=8"].append(c3 - c2)
            answers[label] = best
    for label, t in cpu.items():
        print(label, "  ".join(f"{k} {1e3 * np.median(c):6.2f} ms" for k, c in t.items()))

    def gap(b):
        return (
            (px - gx[x]) ** 2
            + (py - gy[x]) ** 2
            - v[x]
            - (px - gx[b]) ** 2
            - (py - gy[b]) ** 2
            + v[b]
        )

    print(
        "largest certificate gap: old", gap(answers["old"]).max(), "new", gap(answers["new"]).max()
    )


if __name__ == "__main__":
    main()
