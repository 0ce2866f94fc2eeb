"""Where the CPU of the 10,000-robot ideal-loop two-step show goes (issue 21: the loop costs
more per tick than the moving crowd's planner step). Runs swarmstage.ideal_loop.run_ideal on
swarmstage.bench.ideal.TWO_STEP_SHOW in this process under cProfile, for --duration simulated
seconds, after a short 2000-robot run that fills the numba caches; prints the loop's CPU per
tick and the top functions by cumulative and by own time.

    python scripts/profile_ideal_show.py [--robots 10000] [--duration 20] [--top 40]
"""

from __future__ import annotations

import argparse
import cProfile
import io
import os
import pstats
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def run(robots: int, duration: float, profiler: cProfile.Profile | None) -> dict:
    from swarmstage.bench.ideal import TWO_STEP_SHOW
    from swarmstage.config import load_robot_type
    from swarmstage.ideal_loop import run_ideal
    from swarmstage.shows import load_show
    from swarmstage.simulation import SimOptions

    robot = load_robot_type("epuck")
    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "two_step.toml")
        Path(path).write_text(TWO_STEP_SHOW)
        show = load_show(path, robots=robots)
    options = SimOptions(seed=0, duration=duration)
    c0 = time.process_time()
    if profiler is not None:
        profiler.enable()
    result = run_ideal(robot, show, robots, options)
    if profiler is not None:
        profiler.disable()
    return {"cpu_s": time.process_time() - c0, "ticks": result.extra.get("ticks")}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robots", type=int, default=10000)
    ap.add_argument("--duration", type=float, default=20.0)
    ap.add_argument("--top", type=int, default=40)
    ap.add_argument("--no-profile", action="store_true", help="time only")
    ap.add_argument("--dump", help="also write the pstats file here (for print_callers)")
    args = ap.parse_args()
    sys.path.insert(0, str(ROOT))
    os.environ.setdefault("CI", "1")
    run(2000, 1.0, None)
    prof = None if args.no_profile else cProfile.Profile()
    out = run(args.robots, args.duration, prof)
    print(
        f"{args.robots} robots, {args.duration} s: {out['ticks']} ticks, {out['cpu_s']:.1f} s CPU"
        f" ({1000 * out['cpu_s'] / max(out['ticks'] or 1, 1):.0f} ms per tick, first included)"
    )
    if prof is None:
        return
    if args.dump:
        prof.dump_stats(args.dump)
    for key in ("cumulative", "tottime"):
        s = io.StringIO()
        pstats.Stats(prof, stream=s).sort_stats(key).print_stats(args.top)
        print(s.getvalue())


if __name__ == "__main__":
    main()
