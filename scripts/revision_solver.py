"""planner.assign.WarmAssignment as it was at a git revision, with that revision's
planner/sparse_lap.py, loaded from git into temporary modules (numba caches beside them), so
that two versions of the exact assignment run side by side in one process (issue 21).
``solver_at("fba0ebe")`` returns the class. As a script, solves the recorded crowd of
scripts/assign_replay.py with a revision's solver and the working tree's, interleaved tick by
tick, and prints both CPU medians / maxima and the costs' largest relative difference:
python scripts/revision_solver.py 10000 [--rev HEAD] [--repeat 2]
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


def _load(name: str, source: str, folder: Path):
    path = folder / f"{name}.py"
    path.write_text(source)
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module


def solver_at(rev: str):
    """The WarmAssignment class of ``rev`` (its assign.py importing its own sparse_lap.py)."""

    def show(path: str) -> str:
        return subprocess.run(
            ["git", "show", f"{rev}:{path}"], capture_output=True, text=True, check=True
        ).stdout

    tag = "".join(ch for ch in rev if ch.isalnum())
    folder = Path(tempfile.mkdtemp(prefix=f"assign_{tag}_"))
    lap = f"sparse_lap_{tag}"
    try:
        _load(lap, show("planner/sparse_lap.py"), folder)
    except subprocess.CalledProcessError:
        pass  # a revision before planner/sparse_lap.py: its assign.py does not import it
    src = show("planner/assign.py")
    src = src.replace("from planner import sparse_lap\n", f"import {lap} as sparse_lap\n")
    src = src.replace("from planner.sparse_lap import", f"from {lap} import")
    return _load(f"assign_{tag}", src, folder).WarmAssignment


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("n", type=int)
    ap.add_argument("--ticks", type=int, default=31)
    ap.add_argument("--rev", default="HEAD")
    ap.add_argument("--repeat", type=int, default=2)
    args = ap.parse_args()
    from planner.assign import WarmAssignment, assignment_cost

    data = np.load(f"/tmp/crowd{args.n}_{args.ticks}.npz")
    seq, goals = data["positions"], data["goals"]
    solvers = {args.rev: solver_at(args.rev), "worktree": WarmAssignment}
    best: dict[str, np.ndarray] = {}
    worst = 0.0
    for _ in range(args.repeat):
        live = {k: cls() for k, cls in solvers.items()}
        cpu: dict[str, list[float]] = {k: [] for k in solvers}
        for p in seq:
            cost = {}
            for k, s in live.items():
                c0 = time.process_time()
                x = s.solve(p, goals)
                cpu[k].append(time.process_time() - c0)
                cost[k] = assignment_cost(p, goals, x)
            a, b = cost.values()
            worst = max(worst, abs(a - b) / max(a, 1e-300))
        for k, c in cpu.items():
            c = np.asarray(c[6:]) * 1e3
            best[k] = c if k not in best else np.minimum(best[k], c)
    for k, c in best.items():
        print(f"{k:10s} warm (ticks 6+) median {np.median(c):6.2f} ms, max {c.max():6.2f} ms")
    print(f"largest relative cost difference {worst:.1e}")


if __name__ == "__main__":
    main()
