"""Realistic recordings the camera-source tests serve through the pylon emulator (helpers, not
tests): the 10 robots of config/fleet.toml through the arena's calibrated camera, rendered with
simrobots' realistic profile (no dropped frames: the emulator serves the folder's files in
order, so file k is camera frame k), and the truth."""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path

import numpy as np

os.environ.setdefault("PYLON_CAMEMU", "2")  # before the SDK is first used: two emulated cameras

from simrobots.camera import SimCamera  # noqa: E402
from simrobots.camera_effects import realistic  # noqa: E402
from simrobots.recording import write_recording  # noqa: E402
from swarmstage.bench.tracker import fleet_trajectories  # noqa: E402
from swarmstage.config import load_arena, load_fleet  # noqa: E402
from tracker.camera_model import CameraModel  # noqa: E402
from tracker.frames import Frame  # noqa: E402
from tracker.ledcode import codes_as_arrays  # noqa: E402

FPS = 30.0
EMULATOR = "pylon:0815-0000"  # serial of the SDK's first emulated camera


def realistic_fleet(path: Path, frames: int, *, seed: int = 1, moving: bool = True, profile=None):
    """Render ``frames`` frames (30 fps) of the fleet driving loops (or standing still) with
    the realistic profile without dropped frames. Returns (recording folder, (T, n, 3) truth
    poses, SimCamera)."""
    fleet = load_fleet()
    n = len(fleet.robots)
    t = np.arange(frames) / FPS
    if moving:
        poses = fleet_trajectories(n, t, seed=seed, radius=0.097, v_max=0.1298, extent=0.55)
    else:
        a = np.linspace(0.0, 2 * np.pi, n, endpoint=False)
        ring = np.stack([0.55 * np.cos(a), 0.55 * np.sin(a), a + 1.0], axis=1)
        poses = np.repeat(ring[None], frames, axis=0)
    prof = profile or dataclasses.replace(realistic(), drop_burst_per_frame=0.0)
    model = CameraModel(load_arena().camera)
    cam = SimCamera(
        model,
        codes_as_arrays([r.code for r in fleet.robots]),
        fleet.bit_period,
        seed=seed + 2,
        profile=prof,
    )
    shots = []
    for k in range(frames):
        f = cam.capture(poses[k], t[k], k)
        assert f is not None
        shots.append(Frame(k, f.stamp, f.image))
    return write_recording(path, shots), poses, cam


NOMINAL_US = 8000.0  # the realistic profile's exposure


def exposed(exposure_us: float):
    """The realistic profile (no dropped frames) exposed for ``exposure_us``: the LEDs' and the
    ambient light's exposure scale with the time, the motion blur lasts it (the dark level and
    the read noise do not scale)."""
    p = realistic()
    k = exposure_us / NOMINAL_US
    return dataclasses.replace(
        p,
        drop_burst_per_frame=0.0,
        exposure_s=exposure_us * 1e-6,
        led_peak_exposure=p.led_peak_exposure * k,
        ambient_window_grey=p.ambient_window_grey * k,
    )


def exposure_bank(path: Path, exposures_us, frames: int, *, lock_us: float, lock_frames: int):
    """Folders ``exposure_<N>us`` of the fleet standing on a ring, one per exposure (the pylon
    emulator serves the one nearest its set exposure: docs/lab.md), ``lock_frames`` frames at
    ``lock_us`` (enough to identify the robots), ``frames`` at the others. Returns (folder,
    {exposure: (recording, truth poses, SimCamera)})."""
    path.mkdir(parents=True, exist_ok=True)
    out = {}
    for e in exposures_us:
        n = lock_frames if e == lock_us else frames
        out[e] = realistic_fleet(
            path / f"exposure_{int(e)}us", n, seed=1, moving=False, profile=exposed(e)
        )
    return path, out
