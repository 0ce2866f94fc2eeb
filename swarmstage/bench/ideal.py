"""The ideal-loop run of issue 10: `swarmstage sim --robots 1000 --show thousand --loop ideal`,
the whole show, in a fresh interpreter (so that its peak resident memory is its own).

Figures: simulated and wall time, the real-time factor (simulated / wall seconds), contacts,
whether every step converged (none stuck) and the show completed, the slowest step's time over
its bound, and the child's peak RSS and CPU seconds (``resource.getrusage(RUSAGE_SELF)``, read
by the child itself after the run). Quick mode runs 30 robots for 5 simulated seconds.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
from typing import Any

ROBOTS = 1000
SHOW = "thousand"
BIG_ROBOTS = 10000  # issue 21: the two-step show below, ten times Display Swarm's largest swarm

# A two-step show of filled shapes for 10,000 robots: drawn for 50 in the 1.5 m arena, so loaded
# for 10,000 it is scaled by sqrt(200) = 14.1 (a 21.2 m arena): a disk of radius 8.5 m, then a
# ring of radii 3.5 and 9.9 m.
TWO_STEP_SHOW = """
name = "ten thousand"
description = "a disk, then a ring"
robots = 50

[[step]]
name = "disk"
hold = 2.0
  [[step.pattern]]
  shape = "disk"
  center = [0.0, 0.0]
  radius = 0.6
  color = [255, 190, 0]

[[step]]
name = "ring"
hold = 2.0
  [[step.pattern]]
  shape = "ring"
  center = [0.0, 0.0]
  r_inner = 0.25
  r_outer = 0.7
  color = [30, 110, 255]
"""

_CHILD = """
import json, resource, sys, time
from swarmstage.cli import main
t0 = time.perf_counter()
code = main(sys.argv[1:])
wall = time.perf_counter() - t0
use = resource.getrusage(resource.RUSAGE_SELF)
print(json.dumps({"exit_code": code, "process_wall_s": wall, "peak_rss_mb": use.ru_maxrss / 1024.0,
                  "process_cpu_s": use.ru_utime + use.ru_stime}))
"""


def ideal_run(robots: int, show: str, duration: float | None = None) -> dict[str, Any]:
    """Run the ideal loop in a child interpreter; the figures named in the module docstring."""
    root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    with tempfile.TemporaryDirectory() as tmp:
        summary_path = os.path.join(tmp, "summary.json")
        args = ["sim", "--robots", str(robots), "--show", show, "--loop", "ideal"]
        args += ["--summary", summary_path]
        if duration is not None:
            args += ["--duration", str(duration)]
        proc = subprocess.run(
            [sys.executable, "-c", _CHILD, *args],
            capture_output=True,
            text=True,
            cwd=root,
            check=False,
        )
        lines = proc.stdout.strip().splitlines()
        if not lines or not os.path.exists(summary_path):
            raise RuntimeError(f"ideal run failed (exit {proc.returncode}): {proc.stderr[-2000:]}")
        child = json.loads(lines[-1])
        with open(summary_path) as f:
            summary = json.load(f)
    transitions = summary["transitions"]
    ratios = [t["ratio"] for t in transitions if t["ratio"] is not None]
    return {
        "command": "swarmstage sim --robots {} --show {} --loop ideal{}".format(
            robots, show, "" if duration is None else f" --duration {duration}"
        ),
        "robots": summary["robots"],
        "sim_time_s": summary["sim_time"],
        "wall_time_s": summary["wall_time"],
        "realtime_factor": summary["speedup"],
        "realtime_target": 2.0,
        "loop_cpu_s": summary.get("cpu_time"),
        "realtime_factor_cpu": summary["sim_time"] / summary["cpu_time"]
        if summary.get("cpu_time")
        else None,
        "contacts": summary["contacts"],
        "wheel_limit_breaches": summary["wheel_limit_breaches"],
        "min_separation_m": summary["min_separation"],
        "steps": len(transitions),
        "steps_converged": sum(1 for t in transitions if t["time"] is not None),
        "every_step_converged": bool(transitions)
        and all(t["time"] is not None for t in transitions),
        "completed": summary["completed"],
        "worst_time_over_bound": max(ratios) if ratios else None,
        "reassignments": summary.get("reassignments"),
        "ticks": summary.get("ticks"),
        "peak_rss_mb": child["peak_rss_mb"],
        "peak_rss_target_mb": 1024.0,
        "process_wall_s": child["process_wall_s"],
        # the machine is shared: CPU seconds of the whole child (imports and show load included)
        # tell how fast the loop is when it has a core to itself
        "process_cpu_s": child["process_cpu_s"],
        "sim_time_over_process_cpu": summary["sim_time"] / child["process_cpu_s"],
    }


def two_step_run(robots: int = BIG_ROBOTS, duration: float | None = None) -> dict[str, Any]:
    """The ideal loop on TWO_STEP_SHOW (written to a temporary show file) for ``robots``."""
    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "two_step.toml")
        with open(path, "w") as f:
            f.write(TWO_STEP_SHOW)
        out = ideal_run(robots, path, duration)
    out["command"] = out["command"].replace(path, "two_step.toml")
    out["realtime_target"] = 1.0
    out["show"] = "swarmstage.bench.ideal.TWO_STEP_SHOW"
    return out


def run(quick: bool) -> dict[str, Any]:
    if quick:
        return {str(30): ideal_run(30, SHOW, duration=5.0)}
    return {str(ROBOTS): ideal_run(ROBOTS, SHOW), f"{BIG_ROBOTS} two-step": two_step_run()}
