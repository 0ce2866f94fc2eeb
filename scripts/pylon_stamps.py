"""Diagnosis: stamps of the pylon emulator's frames (PYLON_CAMEMU=1) with the frame-counter
clock fit against the host arrival times, optionally under a busy consumer thread.
Run: PYLON_CAMEMU=1 python scripts/pylon_stamps.py [FRAMES] [--busy]"""

from __future__ import annotations

import os
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

os.environ.setdefault("PYLON_CAMEMU", "1")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from tests.swarmstage.recordings import noise_recording  # noqa: E402
from tracker.camera_settings import CameraSettings  # noqa: E402
from tracker.pylon_source import PylonSource  # noqa: E402

n = int(sys.argv[1]) if len(sys.argv) > 1 else 150
busy = "--busy" in sys.argv
stop = threading.Event()


def spin() -> None:  # a consumer holding the GIL in Python code
    while not stop.is_set():
        sum(range(10000))


with tempfile.TemporaryDirectory() as d:
    rec = noise_recording(Path(d) / "noise", n=10, size=(640, 480))
    if busy:
        threading.Thread(target=spin, daemon=True).start()
    s = CameraSettings(emulator_images=str(rec), frame_rate=30.0)
    with PylonSource("pylon:0", settings=s, queue=n + 10) as src:
        t0 = time.monotonic()
        frames = []
        while len(frames) < n:
            f = src.read(2.0)
            if f is not None:
                frames.append(f)
        print(src.stats())
    stop.set()
st = np.array([f.stamp for f in frames])
idx = np.array([f.index for f in frames])
d = np.diff(st)
print(
    f"{n} frames, index gaps {np.sum(np.diff(idx) - 1)}, interval median {1e3 * np.median(d):.3f}"
    f" ms, sd {1e3 * np.std(d):.3f} ms, sd after 16 frames {1e3 * np.std(d[16:]):.3f} ms, "
    f"min {1e3 * d.min():.2f} max {1e3 * d.max():.2f}"
)
