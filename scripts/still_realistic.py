"""The tracker on the realistic replay scenario of tests/tracker/test_tracker_realistic.py at 12,
30 and 60 robots: recall (robot-frames after 3 s with the right ID within 1 cm), wrong rows, and
the worst published row (locked, detected in that frame): its position and heading error, with
the frame and robot, so that a row 25 mm off or a robot reported backwards can be looked at.

    .venv/bin/python scripts/still_realistic.py [--base=DIR] [12 30 60]

``--base=DIR`` imports ``tracker`` from DIR (a copy of another commit's tracker/, e.g.
``mkdir DIR && git archive e05d11e tracker | tar -x -C DIR``) to measure it the same way.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path[:0] = [str(ROOT), str(ROOT / "tests" / "tracker")]
if len(sys.argv) > 1 and sys.argv[1].startswith("--base="):
    # another checkout's tracker package (e.g. ``git archive e05d11e tracker``) before this one
    sys.path.insert(0, sys.argv.pop(1).split("=", 1)[1])


def worst_rows(rows, after: float = 3.0, fps: float = 30.0):
    """(max position error m, max heading error deg, list of (err mm, deg, frame, id)) of the
    published rows detected in their frame, after ``after`` s."""
    bad = []
    pmax = hmax = 0.0
    for k, _stamp, truth, _in_view, out in rows:
        if k / fps < after:
            continue
        sel = out.locked & (out.age == 0)
        for rid, pose in zip(out.ids[sel], out.poses[sel], strict=True):
            e = float(np.linalg.norm(pose[:2] - truth[rid - 1, :2]))
            h = abs(math.degrees(float(np.angle(np.exp(1j * (pose[2] - truth[rid - 1, 2]))))))
            pmax, hmax = max(pmax, e), max(hmax, h)
            if e > 0.01 or h > 10:
                bad.append((round(1e3 * e, 1), round(h, 1), int(k), int(rid)))
    return pmax, hmax, bad


def main() -> None:
    from test_tracker_realistic import figures, run_scenario

    sizes = [int(a) for a in sys.argv[1:]] or [12, 30, 60]
    for n in sizes:
        if n == 12:
            rows, *_ = run_scenario(12, 8.0, length=14, seed=1)
        else:
            rows, *_ = run_scenario(n, 6.0, length=None, seed=2, scale=math.sqrt(n / 10))
        f = figures(rows, n)
        pmax, hmax, bad = worst_rows(rows)
        print(
            f"{n} robots: recall {f['right']:.4f}, wrong rows {f['wrong']}, worst row "
            f"{1e3 * pmax:.1f} mm / {hmax:.1f} deg; rows > 10 mm or 10 deg: {bad[:12]}",
            flush=True,
        )


if __name__ == "__main__":
    main()
