"""Whether Python's garbage collector costs the planner's warm tick anything at 10,000 robots
(issue 21): the bench's moving crowd (as scripts/profile_warm_tick.py, no profiler) run with
the collector as it is, and again after gc.freeze() (the objects alive then are never scanned
again) and with gc.disable(), one after the other in one process; CPU per warm tick and the
collections counted by gc.callbacks. Usage: python scripts/tick_gc.py 10000 [--ticks 20]
"""

from __future__ import annotations

import argparse
import gc
import time

import numpy as np

from swarmstage.bench.avoidance import WARMUP_TICKS, unicycle
from swarmstage.bench.planner import crowd_planner
from swarmstage.config import load_robot_type

COLLECTIONS = {0: 0, 1: 0, 2: 0}
GC_CPU = [0.0]
_start = [0.0]


def _count(phase: str, info: dict) -> None:
    if phase == "start":
        _start[0] = time.process_time()
    else:
        COLLECTIONS[info["generation"]] += 1
        GC_CPU[0] += time.process_time() - _start[0]


def run(n: int, ticks: int, mode: str) -> None:
    robot = load_robot_type("epuck")
    dt = robot.control_period
    poses, planner = crowd_planner(n, robot)
    gc.enable()
    gc.unfreeze()
    cpu = []
    for tick in range(1 + WARMUP_TICKS + ticks):
        if tick == 1 + WARMUP_TICKS:
            if mode == "freeze":
                gc.collect()
                gc.freeze()
            elif mode == "disable":
                gc.disable()
            for k in COLLECTIONS:
                COLLECTIONS[k] = 0
            GC_CPU[0] = 0.0
        c0 = time.process_time()
        cmds = planner.step(poses, tick * dt)
        if tick > WARMUP_TICKS:
            cpu.append((time.process_time() - c0) * 1e3)
        poses = unicycle(poses, cmds.v, cmds.w, dt)
    gc.enable()
    gc.unfreeze()
    c = np.asarray(cpu)
    print(
        f"{mode:8s}: warm tick CPU median {np.median(c):6.1f} ms, max {c.max():6.1f} ms; "
        f"collections {COLLECTIONS}, their CPU {GC_CPU[0] * 1e3 / len(c):.2f} ms per tick",
        flush=True,
    )


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("n", type=int)
    ap.add_argument("--ticks", type=int, default=20)
    args = ap.parse_args()
    gc.callbacks.append(_count)
    for mode in ("as is", "freeze", "disable", "as is"):
        run(args.n, args.ticks, mode)


if __name__ == "__main__":
    main()
