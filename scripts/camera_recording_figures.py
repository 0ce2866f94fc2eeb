"""Diagnosis: the realistic tracker's figures on the recording the camera tests serve through the
pylon emulator (tests/tracker/camera_recordings.py), tracked with the recording's own stamps,
with exposure 0 and 8 ms told to the tracker. Run: python scripts/camera_recording_figures.py"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from swarmstage.config import load_arena, load_fleet  # noqa: E402
from swarmstage.stack import make_tracker  # noqa: E402
from tests.tracker.camera_recordings import FPS, realistic_fleet  # noqa: E402
from tests.tracker.test_tracker_realistic import figures  # noqa: E402
from tracker.frames import RecordingSource  # noqa: E402

frames = int(sys.argv[1]) if len(sys.argv) > 1 else 150
moving = "--still" not in sys.argv
with tempfile.TemporaryDirectory() as d:
    rec, truth, cam = realistic_fleet(Path(d) / "rec", frames, seed=1, moving=moving)
    t = np.arange(frames) / FPS
    for exposure in (0.0, 0.008):
        trk = make_tracker(load_fleet(), load_arena(), exposure=exposure)
        rows = []
        with RecordingSource(rec) as src:
            for f in src:
                o = trk.process(f)
                view = cam.in_view(truth[f.index], t[f.index])[:, :2].all(1)
                rows.append((f.index, f.stamp, truth[f.index], view, o))
        print(f"exposure {exposure}: {figures(rows, truth.shape[1])}")
