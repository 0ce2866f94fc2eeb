"""Transition ratios of a show in the ideal loop, per seed: the worst time / straight-line bound.

    .venv/bin/python scripts/transition_ratios.py [--robots 50] [--show paper]
        [--seeds 1 2 3 4 4242] [--repo PATH] [--out F.json] [--jobs 1]

Each seed is one ``swarmstage sim --loop ideal --robots N --show SHOW --seed S --summary F``
run in a subprocess with ``PYTHONPATH=PATH`` and ``cwd=PATH`` (default: this checkout), so
the same script measures an old commit checked out with ``git worktree add /tmp/bisect-X
COMMIT`` (issue 17: the regression of the 50-robot paper show after 9cc1cc8). Prints, per
seed, every transition's time (simulated s), bound (s), ratio and turn-rate sign changes per
metre, then the worst ratio per seed. The ideal loop is deterministic for a seed: the figures
do not depend on the machine's load.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

HERE = Path(__file__).resolve().parent.parent


def run_seed(repo: Path, robots: int, show: str, seed: int, timeout: float) -> dict:
    """One ideal-loop run; the summary's transitions (time, bound, ratio, w sign changes)."""
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "s.json"
        env = {**os.environ, "PYTHONPATH": str(repo), "CI": "1"}
        cmd = [sys.executable, "-m", "swarmstage", "sim", "--loop", "ideal"]
        cmd += ["--robots", str(robots), "--show", show, "--seed", str(seed)]
        cmd += ["--summary", str(out)]
        proc = subprocess.run(
            cmd, cwd=repo, env=env, capture_output=True, text=True, timeout=timeout
        )
        if not out.exists():
            raise RuntimeError(f"seed {seed}: no summary\n{proc.stdout}\n{proc.stderr}")
        summary = json.loads(out.read_text())
    steps = []
    for t in summary["transitions"]:
        time, bound = t.get("time"), t.get("bound") or 0.0
        ratio = None if time is None or bound <= 0 else time / bound
        steps.append(
            {
                "name": t.get("name", ""),
                "time": time,
                "bound": bound,
                "ratio": ratio,
                "w_sign_changes_per_m": t.get("w_sign_changes_per_m"),
                "stuck": t.get("stuck", False),
            }
        )
    ratios = [s["ratio"] for s in steps]
    worst = None if any(r is None for r in ratios) else max(ratios)
    return {
        "seed": seed,
        "worst_ratio": worst,
        "completed": summary.get("completed"),
        "contacts": summary.get("contacts"),
        "sim_time": summary.get("sim_time"),
        "transitions": steps,
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--robots", type=int, default=50)
    p.add_argument("--show", default="paper")
    p.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3, 4, 4242])
    p.add_argument("--repo", type=Path, default=HERE, help="checkout to measure (default: this)")
    p.add_argument("--out", type=Path, help="write the figures as JSON")
    p.add_argument("--jobs", type=int, default=1, help="seeds run at once")
    p.add_argument("--timeout", type=float, default=1800.0, help="wall s per run")
    args = p.parse_args(argv)
    repo = args.repo.resolve()
    rev = subprocess.run(
        ["git", "rev-parse", "--short", "HEAD"], cwd=repo, capture_output=True, text=True
    ).stdout.strip()
    with ThreadPoolExecutor(max_workers=max(1, args.jobs)) as pool:
        runs = list(
            pool.map(lambda s: run_seed(repo, args.robots, args.show, s, args.timeout), args.seeds)
        )
    print(f"{repo} ({rev}): {args.robots} robots, show {args.show}, ideal loop")
    for r in runs:
        print(f"seed {r['seed']}: completed {r['completed']}, contacts {r['contacts']}")
        for s in r["transitions"]:
            ratio = "-" if s["ratio"] is None else f"{s['ratio']:.2f}"
            time = "-" if s["time"] is None else f"{s['time']:.1f}"
            w = s["w_sign_changes_per_m"]
            w = "-" if w is None else f"{w:.2f}"
            print(
                f"  {s['name']:<14} time {time:>5} s  bound {s['bound']:5.1f} s  "
                f"ratio {ratio:>5}  w sign changes/m {w}"
            )
    worst = " ".join(
        f"{r['seed']}:{'-' if r['worst_ratio'] is None else format(r['worst_ratio'], '.2f')}"
        for r in runs
    )
    print(f"worst ratio per seed: {worst}")
    if args.out:
        args.out.write_text(json.dumps({"repo": str(repo), "rev": rev, "runs": runs}, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
