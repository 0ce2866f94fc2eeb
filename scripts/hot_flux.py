"""Replay frames saved by scripts/still_diag.py through a pickled tracker and print, per frame,
the learned hot spots near one robot: their own blob's offset from the spot (mm), its flux and
area, whether a blob sits at the robot's C place, the C sample the tracks gave the robot's slot
(1 lit, 0 off, -1 unknown), and whether that slot is suspect. Shows whether an LED merging into
a reflection is told by the blob's flux when its centroid barely moves (issue 17, paper seed 16).

    .venv/bin/python scripts/still_diag.py --robots 10 --show paper --seed 16 --watch 2 \\
        --window 23.3:24.3 --frames /tmp/s16/frames.npz --pickle-at 23.3 \\
        --pickle /tmp/s16/tracker.pkl
    .venv/bin/python scripts/hot_flux.py /tmp/s16/frames.npz /tmp/s16/tracker.pkl --robot 2
"""

from __future__ import annotations

import argparse
import pickle
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("frames")
    p.add_argument("pickle")
    p.add_argument("--robot", type=int, default=0)
    p.add_argument("--near", type=float, default=0.08, help="m: spots this near the robot")
    args = p.parse_args()

    from simrobots.camera import led_positions
    from tracker.frames import Frame

    with open(args.pickle, "rb") as f:
        trk = pickle.load(f)
    trk.hot_spots._zone_key = None  # a tracker pickled by older code: its zones anew
    trk.hot_spots._zones()
    z = np.load(args.frames)
    seen: dict = {}
    real_step = trk.tracks.step

    def step(stamp, xy, hot, masked):
        out = real_step(stamp, xy, hot, masked)
        seen["samples"] = out[0].copy()
        return out

    trk.tracks.step = step
    real_detect = trk.detect

    def detect(image):
        b = real_detect(image)
        seen["blobs"] = b
        return b

    trk.detect = detect
    for k in range(z["index"].size):
        out = trk.process(Frame(int(z["index"][k]), float(z["stamp"][k]), z["images"][k]))
        pose = z["poses"][k][args.robot]
        leds = led_positions(pose[None])[0]
        b = seen.get("blobs")
        xy = trk._to_arena(b.uv) if b is not None and len(b) else np.zeros((0, 2))
        hs = trk.hot_spots
        spots = hs.spots
        near = np.flatnonzero(np.linalg.norm(spots - pose[:2], axis=1) < args.near)
        parts = []
        for s in near:
            if xy.shape[0]:
                dd = np.linalg.norm(xy - spots[s], axis=1)
                j = int(np.argmin(dd))
                parts.append(
                    f"spot{s} own d {1e3 * dd[j]:4.1f} flux {b.flux[j]:8.0f} area {b.area[j]:4d}"
                    f" C-spot {1e3 * np.linalg.norm(leds[2] - spots[s]):4.1f}"
                )
        dc = np.linalg.norm(xy - leds[2], axis=1).min() * 1e3 if xy.shape[0] else np.inf
        sm = seen.get("samples")
        tr = trk.tracks
        alive = np.flatnonzero(tr.alive)
        tj = -1
        if alive.size:
            tj = alive[np.argmin(np.linalg.norm(tr.pos[alive] - pose[:2], axis=1))]
        samp = int(sm[tj]) if sm is not None and tj >= 0 and tj < sm.size else -9
        sus = bool(trk.decoder.suspect[tj]) if tj >= 0 else False
        uv = trk.model.arena_to_pixels(leds)
        img = z["images"][k]
        lit = []
        for u, v in np.round(uv).astype(int):
            lit.append(int(img[max(v - 2, 0) : v + 3, max(u - 2, 0) : u + 3].max()))
        flag = "S" if sus else " "
        print(
            f"{out.stamp:7.3f} RFC px {lit[0]:3d} {lit[1]:3d} {lit[2]:3d} blob@C {dc:5.1f} mm "
            f"sample {samp:2d} {flag} " + " | ".join(parts)
        )


if __name__ == "__main__":
    main()
