"""A digest of the tracker's output on two realistic camera scenarios of
tests/tracker/test_tracker_realistic.py (12 robots for 8 s, 30 robots for 6 s in the arena a
30-robot show scales to): every frame's stamp, ids, poses, ages, flags and anonymous rows,
hashed (sha256) bit for bit, and how many track updates came from a pair and from one end
(TrackManager._update, ._partial). Run it before and after a change to the tracker that must
not change its results: the digests must match.

Run from the repository root: ``python scripts/tracker_digest.py`` (a minute or two).
"""

from __future__ import annotations

import hashlib
import math

import numpy as np

from tests.tracker.test_tracker_realistic import run_scenario
from tracker.tracks import TrackManager

updated = {"pair": 0, "one end": 0}
_update, _partial = TrackManager._update, TrackManager._partial


def counted_update(self, *args, **kwargs):
    _update(self, *args, **kwargs)
    updated["pair"] += 1


def counted_partial(self, *args, **kwargs):
    before = int(self.partial.sum())
    _partial(self, *args, **kwargs)
    updated["one end"] += int(self.partial.sum()) - before


TrackManager._update, TrackManager._partial = counted_update, counted_partial

for n, seconds, length, seed, scale in ((12, 8.0, 14, 1, 1.0), (30, 6.0, None, 2, math.sqrt(3))):
    updated.update({"pair": 0, "one end": 0})
    rows, _, _, _, _ = run_scenario(n, seconds, length=length, seed=seed, scale=scale)
    h = hashlib.sha256()
    for _, stamp, _, _, out in rows:
        h.update(np.float64(stamp).tobytes())
        for a in (out.ids, out.poses, out.age, out.valid, out.locked, out.anonymous):
            h.update(np.ascontiguousarray(a).tobytes())
    print(
        f"{n} robots, {len(rows)} frames: {h.hexdigest()} (pair updates {updated['pair']}, "
        f"one-end track updates {updated['one end']})"
    )
