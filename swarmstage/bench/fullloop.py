"""`swarmstage bench` section "fullloop" (issue 10): the full loop -- realistic camera, tracker,
planner, radio over SSR1 to the firmware emulators, lockstep on the bus -- with 200 robots, and
the realistic renderer's ms per frame.

The run is ``swarmstage sim --robots 200 --show thousand --duration 6`` (the default loop and
camera, node threads) in a fresh interpreter. ``thousand`` is the built-in show valid for 200
robots (24..1000; ``drawn`` and ``shapes`` are drawn for 4..30): it scales the arena to 4.33 m
and the camera with it (the same pixels per metre), so the frames are 3695 x 2956. Figures:

- ``realtime_factor``: simulated seconds over wall seconds of the lockstep loop, from its first
  tick to its end (start-up -- show, camera, nodes, warm-up -- excluded; it is in
  ``run_wall_s``); the target is 1. ``cpu_s_per_sim_s``: the run process's CPU seconds (every
  thread) per simulated second over the loop: on the shared 2-core machine the wall clock also
  counts other jobs, this does not (2 would fill both cores).
- ``stages_ms``: median wall ms per stage (swarmstage.nodes.sim_node.SimNode.stages): the
  simulator's ``render`` (the robots' spots into a frame whose background is laid already),
  ``publish`` (into an SHM buffer), ``world`` (motion, firmware) per frame, ``prepare`` (the next
  frames' backgrounds, laid while the planner computes), ``commands`` (clock out -> commands
  in, ``prepare`` included), ``radio`` (-> SSR1 bytes at the firmware) per tick; and the nodes'
  own per tick: ``tracker node`` (the tick's last frame), ``planner node``, ``radio node``;
  ``stages_p90_ms`` and ``stages_mean_ms`` the same stages' p90 and mean.
- the lockstep counters, contacts, minimum separation.
- ``render_ms``: the realistic renderer alone (``SimCamera``, one reused frame buffer, OpenCV on
  one thread), 50 and 200 robots on a grid of small loops, on the 1280 x 1024 camera and on the
  run's 3695 x 2956 one: ``background_ms`` (laying the noise bands, ``SimCamera.prepare``),
  ``spots_ms`` (rendering the robots into the prepared frame), ``frame_ms`` (a frame from
  scratch, both), medians of the wall time and (``*_cpu_ms``) of the thread's CPU time.

``run_processes``: the same run with ``--processes`` (the simulator, tracker, planner and radio
each a process of its own: no shared GIL; the simulator's stages only).

Quick mode: 10 robots, ``paper``, 1 simulated second, the renderer at 10 robots.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from typing import Any

import numpy as np

ROBOTS = 200
SHOW = "thousand"
DURATION = 6.0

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


def loop_run(robots: int, show: str, duration: float, *, processes: bool = False) -> dict:
    """One full-loop run in a child interpreter: the figures of the module docstring."""
    root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    args = ["sim", "--robots", str(robots), "--show", show, "--duration", f"{duration:g}"]
    if processes:
        args.append("--processes")
    with tempfile.TemporaryDirectory() as tmp:
        summary_path = os.path.join(tmp, "summary.json")
        env = dict(os.environ, CI="1")
        proc = subprocess.run(
            [sys.executable, "-c", _CHILD, *args, "--quiet", "--summary", summary_path],
            capture_output=True,
            text=True,
            cwd=root,
            env=env,
            check=False,
        )
        lines = proc.stdout.strip().splitlines()
        if not lines or not os.path.exists(summary_path):
            raise RuntimeError(f"full loop failed (exit {proc.returncode}): {proc.stderr[-2000:]}")
        child = json.loads(lines[-1])
        with open(summary_path) as f:
            summary = json.load(f)
    timing = summary["loop_timing"]
    stages = summary["stages"]
    camera = summary["camera"]
    lock = summary["lockstep"]
    return {
        "command": "swarmstage sim " + " ".join(args[1:]),
        "robots": summary["robots"],
        "show": show,
        "camera": f"{camera['width']}x{camera['height']}",
        "camera_profile": camera["profile"],
        "scale": summary["scale"],
        "processes": processes,
        "realtime_factor": timing["realtime_factor"],
        "realtime_target": 1.0,
        "sim_time_s": timing["sim_s"],
        "loop_wall_s": timing["wall_s"],
        "loop_cpu_s": timing["process_cpu_s"],
        "cpu_s_per_sim_s": timing["process_cpu_s"] / timing["sim_s"] if timing["sim_s"] else None,
        "run_wall_s": summary["wall_time"],
        "process_wall_s": child["process_wall_s"],
        "peak_rss_mb": child["peak_rss_mb"],
        "stages_ms": {k: round(v["median_ms"], 3) for k, v in stages.items()},
        "stages_p90_ms": {k: round(v["p90_ms"], 3) for k, v in stages.items()},
        "stages_mean_ms": {k: round(v["mean_ms"], 3) for k, v in stages.items()},
        "ticks": lock["ticks"],
        "ticks_answered": lock["answered"],
        "ticks_missed": lock["missed"],
        "radio_missed": lock["radio_missed"],
        "frames_shared_memory": summary["frames_shared_memory"],
        "contacts": summary["contacts"],
        "wheel_limit_breaches": summary["wheel_limit_breaches"],
        "min_separation_m": summary["min_separation"],
        "exit_code": child["exit_code"],
    }


def render_ms(robots: int, scale: float, frames: int, seed: int = 0) -> dict[str, Any]:
    """The realistic renderer's medians (module docstring) for ``robots`` robots on the
    1280 x 1024 camera scaled by ``scale`` (swarmstage.stack.scaled_camera), the simulator's
    noise bank for that sensor."""
    import cv2

    from simrobots.camera import SimCamera
    from simrobots.camera_effects import realistic
    from swarmstage.bench.tracker import fleet_trajectories
    from swarmstage.config import load_arena
    from swarmstage.stack import scaled_camera
    from tracker.camera_model import CameraModel
    from tracker.ledcode import codes_as_arrays, generate_codebook

    model = CameraModel(scaled_camera(load_arena().camera, scale))
    profile = realistic()
    bank = min(max(2, int(16 / scale**2)), profile.noise_bank_frames)  # as the simulator's
    cam = SimCamera(
        model,
        codes_as_arrays(generate_codebook(robots)),
        1 / 15,
        seed=seed,
        profile=profile,
        noise_bank=bank,
    )
    t = np.arange(frames + 2) / 30.0
    poses = fleet_trajectories(robots, t, seed=seed, radius=0.02, v_max=0.05, extent=0.6 * scale)
    out = np.empty((model.height, model.width), np.uint8)
    times: dict[str, list[tuple[float, float]]] = {"background": [], "spots": [], "frame": []}

    def timed(name: str, fn: Any, *args: Any, **kw: Any) -> None:
        c0, t0 = time.thread_time(), time.perf_counter()
        fn(*args, **kw)
        if k >= 2:  # the first frames compile and warm up
            times[name].append((time.perf_counter() - t0, time.thread_time() - c0))

    threads = cv2.getNumThreads()
    cv2.setNumThreads(1)
    try:
        for k in range(t.size):
            if k % 2:  # every other frame from scratch, the others on a prepared background
                timed("frame", cam.render, poses[k], t[k], out=out)
            else:
                timed("background", cam.prepare, out, kept=True)
                timed("spots", cam.render, poses[k], t[k], out=out)
    finally:
        cv2.setNumThreads(threads)
    row: dict[str, Any] = {
        "robots": robots,
        "camera": f"{model.width}x{model.height}",
        "frames": len(times["spots"]) + len(times["frame"]),
    }
    for name, samples in times.items():
        a = np.array(samples)
        row[f"{name}_ms"] = round(1e3 * float(np.median(a[:, 0])), 3)
        row[f"{name}_cpu_ms"] = round(1e3 * float(np.median(a[:, 1])), 3)
    return row


def run(quick: bool) -> dict[str, Any]:
    """The full-loop figures for ``swarmstage bench``."""
    if quick:
        return {"run": loop_run(10, "paper", 1.0), "render_ms": [render_ms(10, 1.0, 4)]}
    row = loop_run(ROBOTS, SHOW, DURATION)
    scales = (1.0, row["scale"])  # the 1280 x 1024 camera and the run's
    return {
        "run": row,
        "run_processes": loop_run(ROBOTS, SHOW, DURATION, processes=True),
        "render_ms": [render_ms(n, s, 40) for s in scales for n in (50, ROBOTS)],
    }
