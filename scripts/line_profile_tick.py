"""Line-by-line time of the planner's warm tick on the bench's moving crowd (issue 21): the
crowd of scripts/profile_warm_tick.py, line_profiler (a diagnosis tool, not a dependency:
pip install line_profiler) on Planner.step, nh_orca and settle_controls after the first five
ticks. Usage: python scripts/line_profile_tick.py 10000 [--ticks 20] [--min-ms 0.2]"""

from __future__ import annotations

import argparse
import io

from line_profiler import LineProfiler

from planner import control, nhorca
from planner.planner import Planner
from swarmstage.bench.avoidance import WARMUP_TICKS, unicycle
from swarmstage.bench.planner import crowd_planner
from swarmstage.config import load_robot_type


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("n", type=int)
    ap.add_argument("--ticks", type=int, default=20)
    ap.add_argument("--min-ms", type=float, default=0.2, help="print lines above this per tick")
    args = ap.parse_args()
    robot = load_robot_type("epuck")
    poses, planner = crowd_planner(args.n, robot)
    prof = LineProfiler(Planner.step, nhorca.nh_orca, control.settle_controls)
    for tick in range(1 + WARMUP_TICKS + args.ticks):
        if tick > WARMUP_TICKS:
            prof.enable()
        cmds = planner.step(poses, tick * robot.control_period)
        prof.disable()
        poses = unicycle(poses, cmds.v, cmds.w, robot.control_period)
    out = io.StringIO()
    prof.print_stats(stream=out, output_unit=1e-3)
    for line in out.getvalue().splitlines():
        parts = line.split()
        # rows: line, hits, time (ms), per hit, %, code
        if len(parts) > 5 and parts[0].isdigit():
            try:
                per_tick = float(parts[2]) / args.ticks
            except ValueError:
                continue
            if per_tick >= args.min_ms:
                print(f"{per_tick:7.2f} ms/tick  {line}")
        elif line.startswith(("Total time", "Function", "File")):
            print(line)


if __name__ == "__main__":
    main()
