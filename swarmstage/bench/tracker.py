"""`swarmstage bench` section "tracker": ms per 1280x1024 frame, cold-start lock time, and the
simulated camera's ms per frame.

Frames are rendered by ``simrobots.camera.SimCamera`` from robots moving on smooth curves
(:func:`fleet_trajectories`), with the realistic camera profile (``frame_ms``, the headline) and
the ideal one (``frame_ms_ideal``), 10, 50 and 100 robots; rendering is outside the timed
region; OpenCV runs single-threaded (``cv2.setNumThreads(1)``) while timing. Each row gives the
median wall time per frame (``median_ms``, the figure the aim is about, beside it as
``aim_ms``) and the median CPU time of the calling thread (``cpu_median_ms``: on a shared,
loaded machine the wall time also counts the time other processes held the core).
``render_ms`` times the renderer itself, ideal (fresh noise, and with the noise bank the
simulator uses) against realistic, in the same run: medians and their ratio.
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np

AIM_MS = 5.0  # ms per frame at 100 robots, realistic frames (the tracker's speed bar)


def fleet_trajectories(
    n: int,
    t: np.ndarray,
    *,
    seed: int = 0,
    v_max: float = 0.13,
    radius: float = 0.1,
    extent: float = 0.55,
    substeps: int = 10,
) -> np.ndarray:
    """(T, n, 3) poses [x, y, theta] (m, rad) of n robots at times ``t`` (s), each driving
    forwards around its own closed wobbly loop ("flower": r = radius (1 + 0.14 sin(3 phi + .)))
    centred on a square grid over [-extent, extent]^2, at speed v_max (0.75 + 0.25 sin(.)), in a
    random sense. Heading = direction of travel, so the turn rate is speed x curvature (at most
    ~2.4 rad/s for radius 0.1 m, ~2.47 rad/s for 0.097 m, at v_max 0.13 m/s). Loops do not
    overlap when the grid spacing exceeds 2.5 radius + the robot diameter."""
    rng = np.random.default_rng(seed)
    cols = math.ceil(math.sqrt(n))
    rows = math.ceil(n / cols)
    gx = np.linspace(-extent, extent, cols) if cols > 1 else np.zeros(1)
    gy = np.linspace(-extent, extent, rows) if rows > 1 else np.zeros(1)
    centres = np.stack(np.meshgrid(gx, gy), axis=-1).reshape(-1, 2)[:n]
    sense = rng.choice([-1.0, 1.0], n)
    psi, pv, fv = rng.uniform(0, 2 * np.pi, n), rng.uniform(0, 2 * np.pi, n), rng.uniform(0.5, 1, n)
    eps, k = 0.14, 3.0

    def point(phi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        r = radius * (1 + eps * np.sin(k * phi + psi))
        dr = radius * eps * k * np.cos(k * phi + psi)
        c, s_ = np.cos(phi), np.sin(phi)
        p = centres + r[:, None] * np.stack([c, s_], 1)
        d = np.stack([dr * c - r * s_, dr * s_ + r * c], 1)  # dp/dphi
        return p, d

    phi = rng.uniform(0, 2 * np.pi, n)
    out = np.empty((t.size, n, 3))
    now = float(t[0])
    for i, ti in enumerate(t):
        h = (ti - now) / substeps
        for _ in range(substeps):
            _, d = point(phi)
            v = v_max * (0.75 + 0.25 * np.sin(fv * (now + 0.5 * h) + pv))
            phi = phi + sense * h * v / np.linalg.norm(d, axis=1)
            now += h
        p, d = point(phi)
        d = d * sense[:, None]
        out[i, :, :2] = p
        out[i, :, 2] = np.arctan2(d[:, 1], d[:, 0])
    return out


def spin_in_place(
    poses: np.ndarray, t: np.ndarray, robots: Any, *, rate: float = 2.5, period: float = 1.0
) -> np.ndarray:
    """``poses`` (T, n, 3) with the robots ``robots`` (fleet indices) turning on the spot at
    their first position instead: +-``rate`` rad/s, the sense reversing every ``period`` s."""
    out = np.array(poses, dtype=np.float64, copy=True)
    sense = np.where((t // period) % 2 == 0, 1.0, -1.0)
    turned = np.concatenate([[0.0], np.cumsum(sense[:-1] * np.diff(t) * rate)])
    for i in robots:
        out[:, i, :2] = poses[0, i, :2]
        out[:, i, 2] = np.angle(np.exp(1j * (poses[0, i, 2] + turned)))
    return out


def scaled_camera(camera: Any, scale: float) -> Any:
    """The arena camera for an arena ``scale`` times larger (swarmstage.stack.scaled_camera)."""
    from swarmstage.stack import scaled_camera as scale_camera

    return scale_camera(camera, scale)


def _setup(n: int, seed: int, profile: str = "realistic") -> tuple[Any, Any, Any, np.ndarray]:
    from simrobots.camera import SimCamera
    from simrobots.camera_effects import profile_named
    from swarmstage.config import load_arena
    from tracker.camera_model import CameraModel
    from tracker.ledcode import codes_as_arrays, generate_codebook
    from tracker.tracker import Tracker

    model = CameraModel(load_arena().camera)
    codes = generate_codebook(n)
    bit = 1.0 / 15.0
    camera = profile_named(profile)
    cam = SimCamera(model, codes_as_arrays(codes), bit, seed=seed, profile=camera)
    tracker = Tracker(
        model, codes, list(range(1, n + 1)), bit, fps=30.0, exposure=camera.exposure_s
    )
    # 100 robots fill the arena: small loops, slow enough for the turn-rate limit
    radius = 0.1 if n <= 12 else 0.02
    v_max = 0.13 if n <= 12 else 0.05
    t = np.arange(300) / 30.0
    poses = fleet_trajectories(n, t, seed=seed, radius=radius, v_max=v_max, extent=0.65)
    return cam, tracker, t, poses


def frame_time(
    n: int, warmup: int, frames: int, seed: int = 0, profile: str = "realistic"
) -> dict[str, Any]:
    """Median ms of Tracker.process per 1280x1024 frame with n robots (rendering excluded),
    measured after ``warmup`` frames, single-threaded OpenCV, on ``profile`` camera frames.

    ``stages_ms``: the median CPU ms per frame of each stage (``Tracker.time_stages``; 0 in a
    frame without it: the background refresh runs every 8th frame, so its mean is given too, in
    ``stages_mean_ms``), measured on a second tracker fed the same frames in lockstep (which of
    the two goes first alternates), so that the stage clock's own cost (a few microseconds)
    stays out of the headline figures."""
    import cv2

    from tracker.stages import StageClock

    cam, tracker, t, poses = _setup(n, seed, profile)
    staged = _setup(n, seed, profile)[1]
    clock = StageClock(time.thread_time)
    staged.time_stages(clock)
    times, cpu = [], []
    stages: list[dict[str, float]] = []
    threads = cv2.getNumThreads()
    cv2.setNumThreads(1)
    try:
        for k in range(warmup + frames):
            frame = cam.capture(poses[k], t[k], k)
            if frame is None:  # a dropped frame never reaches the tracker
                continue
            if k % 2:
                staged.process(frame)
            c0, t0 = time.thread_time(), time.perf_counter()
            out = tracker.process(frame)
            dt, dc = time.perf_counter() - t0, time.thread_time() - c0
            if k % 2 == 0:
                staged.process(frame)
            if k >= warmup:
                times.append(dt)
                cpu.append(dc)
                stages.append(dict(clock.seconds))
    finally:
        cv2.setNumThreads(threads)
    names = sorted({name for s in stages for name in s})
    per = {name: np.array([s.get(name, 0.0) for s in stages]) for name in names}
    return {
        "robots": n,
        "camera": profile,
        "median_ms": round(1e3 * float(np.median(times)), 3),
        "aim_ms": AIM_MS,
        "p90_ms": round(1e3 * float(np.percentile(times, 90)), 3),
        "cpu_median_ms": round(1e3 * float(np.median(cpu)), 3),
        "frames": len(times),
        "warmup_frames": warmup,
        "locked_at_end": int(out.locked.sum()),
        "stages_ms": {k: round(1e3 * float(np.median(v)), 3) for k, v in per.items()},
        "stages_mean_ms": {k: round(1e3 * float(np.mean(v)), 3) for k, v in per.items()},
        "stages_cpu_median_ms": round(1e3 * float(np.median(sum(per.values()))), 3),
    }


def lock_time(n: int, max_frames: int, seed: int = 1, profile: str = "realistic") -> dict[str, Any]:
    """Camera time (s) and frames from a cold start until every robot's ID is locked."""
    cam, tracker, t, poses = _setup(n, seed, profile)
    for k in range(min(max_frames, t.size)):
        frame = cam.capture(poses[k], t[k], k)
        if frame is None:
            continue
        out = tracker.process(frame)
        if out.locked.sum() == n:
            return {"robots": n, "camera": profile, "seconds": round(float(t[k]), 4),
                    "frames": k + 1}  # fmt: skip
    return {"robots": n, "camera": profile, "seconds": None, "frames": None,
            "note": f"not all locked in {k + 1}"}  # fmt: skip


def render_time(n: int, frames: int, seed: int = 0) -> dict[str, Any]:
    """Median ms of SimCamera.render per 1280x1024 frame with n robots: ideal with fresh noise,
    ideal with the simulator's noise bank (16 frames), realistic; interleaved in one run."""
    import cv2

    from simrobots.camera import SimCamera
    from simrobots.camera_effects import realistic
    from swarmstage.config import load_arena
    from tracker.camera_model import CameraModel
    from tracker.ledcode import codes_as_arrays, generate_codebook

    model = CameraModel(load_arena().camera)
    codes = codes_as_arrays(generate_codebook(n))
    radius, v_max = (0.1, 0.13) if n <= 12 else (0.02, 0.05)
    t = np.arange(frames + 2) / 30.0
    poses = fleet_trajectories(n, t, seed=seed, radius=radius, v_max=v_max, extent=0.65)
    cams = {
        "ideal_ms": SimCamera(model, codes, 1 / 15, seed=seed),
        "ideal_bank_ms": SimCamera(model, codes, 1 / 15, seed=seed, noise_bank=16),
        "realistic_ms": SimCamera(model, codes, 1 / 15, seed=seed, profile=realistic()),
    }
    times: dict[str, list[float]] = {k: [] for k in cams}
    threads = cv2.getNumThreads()
    cv2.setNumThreads(1)
    try:
        for k in range(t.size):
            for name, cam in cams.items():
                t0 = time.perf_counter()
                cam.render(poses[k], t[k])
                if k >= 2:  # the first frames fill the banks
                    times[name].append(time.perf_counter() - t0)
    finally:
        cv2.setNumThreads(threads)
    out: dict[str, Any] = {"robots": n, "frames": frames}
    for name, ts in times.items():
        out[name] = round(1e3 * float(np.median(ts)), 3)
    out["realistic_over_ideal_bank"] = round(out["realistic_ms"] / out["ideal_bank_ms"], 2)
    out["realistic_over_ideal"] = round(out["realistic_ms"] / out["ideal_ms"], 2)
    return out


def run(quick: bool) -> dict[str, Any]:
    """The tracker's figures for ``swarmstage bench``."""
    warmup, frames = (3, 5) if quick else (60, 200)
    realistic = [frame_time(n, warmup, frames) for n in (10, 50, 100)]
    report: dict[str, Any] = {
        "frame_ms": realistic,
        "frame_ms_ideal": [frame_time(n, warmup, frames, profile="ideal") for n in (10, 50, 100)],
        "aim": f"<= {AIM_MS:g} ms per 1280x1024 frame at 100 robots, realistic frames, one "
        "thread, frame decode excluded",
        "aim_met": bool(realistic[-1]["median_ms"] <= AIM_MS),
        "cold_start_lock": [lock_time(10, 90)] + ([] if quick else [lock_time(100, 150)]),
        "render_ms": [render_time(n, 3 if quick else 30) for n in (10, 50)],
        "render_aim": "realistic within ~2x of the ideal camera with the noise bank",
    }
    return report
