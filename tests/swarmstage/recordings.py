"""Recordings the lab tests play (helpers, not tests)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from simrobots.camera import SimCamera
from simrobots.recording import write_recording
from swarmstage.config import load_arena, load_fleet
from tracker.frames import Frame

FPS = 30.0


def fleet_on_a_ring(path: Path, frames: int) -> Path:
    """The 10 robots of config/fleet.toml standing on a 0.55 m ring (outside the paper show's
    first disk, so the planner drives them), through the nominal camera at 30 fps."""
    fleet = load_fleet()
    n = len(fleet.robots)
    a = np.linspace(0.0, 2 * np.pi, n, endpoint=False)
    poses = np.stack([0.55 * np.cos(a), 0.55 * np.sin(a), a + 1.0], axis=1)
    cam = SimCamera.from_config(
        load_arena().camera, fleet, seed=3, drift=np.zeros(n), noise_sigma=1.0
    )
    shots = [Frame(k, k / FPS, cam.render(poses, k / FPS)) for k in range(frames)]
    return write_recording(path, shots)


def noise_recording(path: Path, n: int = 10, size=(64, 48)) -> Path:
    """n frames of random pixels (width, height ``size``) at 20 fps, stamps from 100 s."""
    rng = np.random.default_rng(0)
    shots = [
        Frame(k, 100.0 + k / 20.0, rng.integers(0, 255, size[::-1], dtype=np.uint8))
        for k in range(n)
    ]
    return write_recording(path, shots)
