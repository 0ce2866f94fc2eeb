"""Replay frames saved by scripts/still_diag.py (``--frames F.npz``) through a fresh tracker and
print, per frame, each watched robot's status (identified / coasting / anonymous / invisible,
within ``--tol`` of the truth) and the per-robot totals after ``--warm`` s from the first frame.

    .venv/bin/python scripts/still_replay.py /tmp/r1.npz --robots 10 --show paper --seed 1207 \\
        --watch 0

The tracker is built as the full loop builds it (swarmstage.stack.Stack.for_sim, the
realistic camera's exposure).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "scripts"))


def status_of(trk, out, pose: np.ndarray, tol: float) -> np.ndarray:
    """(n,) object: identified / coasting / anonymous / invisible / absent per robot."""
    n = pose.shape[0]
    present = np.all(np.isfinite(pose), axis=1)
    st = np.full(n, "absent", dtype=object)
    st[present] = "invisible"
    if len(out.anonymous):
        d = np.linalg.norm(pose[:, None, :2] - out.anonymous[None, :, :2], axis=2)
        st[present & (d.min(axis=1) < tol)] = "anonymous"
    for j, rid in enumerate(out.ids):
        if rid < 0 or not out.locked[j] or not out.valid[j]:
            continue
        i = int(np.flatnonzero(trk.ids == rid)[0])
        if present[i] and np.linalg.norm(out.poses[j, :2] - pose[i, :2]) < tol:
            st[i] = "identified" if out.age[j] == 0 else "coasting"
    return st


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("frames")
    p.add_argument("--robots", type=int, default=10)
    p.add_argument("--show", default="paper")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--watch", type=int, action="append", default=[])
    p.add_argument("--tol", type=float, default=0.02)
    p.add_argument("--warm", type=float, default=2.0)
    p.add_argument("--detail", type=float, default=None, help="s: print the state from then")
    p.add_argument("--pickle", default=None, help="start from this tracker (still_diag --pickle)")
    args = p.parse_args()

    from still_diag import record

    from simrobots.camera import led_positions
    from swarmstage.config import load_robot_type
    from swarmstage.shows import load_show
    from swarmstage.stack import Stack, make_tracker
    from tracker.frames import Frame

    robot = load_robot_type("epuck")
    show = load_show(args.show, robots=args.robots)
    stack = Stack.for_sim(robot, show, args.robots, seed=args.seed, camera="realistic")
    trk = make_tracker(stack.fleet, stack.arena, exposure=stack.exposure)
    if args.pickle:
        import pickle

        with open(args.pickle, "rb") as f:
            trk = pickle.load(f)
    z = np.load(args.frames)
    t0 = float(z["stamp"][0])
    counts: dict[str, np.ndarray] = {}
    for k in range(z["index"].size):
        out = trk.process(Frame(int(z["index"][k]), float(z["stamp"][k]), z["images"][k]))
        st = status_of(trk, out, z["poses"][k], args.tol)
        if out.stamp - t0 >= args.warm:
            for s in ("identified", "coasting", "anonymous", "invisible"):
                counts.setdefault(s, np.zeros(st.size, int))
                counts[s] += st == s
        if args.watch:
            print(f"{out.stamp:7.3f} " + " ".join(f"{i}:{st[i]}" for i in args.watch))
            if args.detail and out.stamp >= args.detail:
                fr = SimpleNamespace(index=out.frame, stamp=out.stamp)
                rec = record(trk, out, z["poses"][k], fr, args, led_positions, {})
                for i in args.watch:
                    print("        ", i, rec["detail"].get(i))
    for s, c in counts.items():
        print(f"{s:10s} " + " ".join(f"{x:4d}" for x in c))


if __name__ == "__main__":
    main()
