"""Diagnose issue 17 (a robot standing still becomes invisible to the tracker) in the full loop.

Runs ``swarmstage sim`` in-process (full loop, realistic camera) and, for every frame the
tracker gets, records the truth (the poses the camera rendered) and what the tracker made of
each robot: identified (a locked row detected in this frame within ``--tol`` of it), coasting,
anonymous (a detection or memory within ``--tol``), or *invisible* (none of these). For the
robots named with ``--watch`` it prints, frame by frame from the first invisible frame (or over
``--window``), the blobs within 3 cm of the robot: hot (on a learned hot spot), used by a
track, free, and whether they blink; the R/F pairs found there; the tracks near it; the memories
(tracker.unidentified) near it; and the hot spots learned near it.

    .venv/bin/python scripts/still_diag.py --robots 10 --show paper --seed 1207 --watch 0
    .venv/bin/python scripts/still_diag.py --robots 21 --show s83.toml --seed 377241221 \\
        --perturb 3.2:0.25 --watch 14

``--frames OUT.npz`` also saves the images, stamps and true poses of the frames in
``--window T0:T1`` (s), to replay the tracker offline on them.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--robots", type=int, default=10)
    p.add_argument("--show", default="paper")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--perturb", action="append", default=[], help="T:FRACTION")
    p.add_argument("--duration", type=float, default=None)
    p.add_argument("--watch", type=int, action="append", default=[], help="robot index")
    p.add_argument("--tol", type=float, default=0.02, help="m")
    p.add_argument("--window", default=None, help="T0:T1 s, frames printed / saved")
    p.add_argument("--frames", default=None, help="save the window's frames here (.npz)")
    p.add_argument("--max-lines", type=int, default=60)
    p.add_argument("--pickle-at", type=float, default=None, help="s: pickle the tracker")
    p.add_argument("--pickle", default="tracker.pkl", help="the pickle's path")
    p.add_argument("--all", action="store_true", help="print every frame of the window")
    args = p.parse_args()

    from simrobots.camera import led_positions
    from swarmstage.backends.sim import run_sim
    from swarmstage.config import load_robot_type
    from swarmstage.shows import load_show
    from swarmstage.simulation import SimOptions
    from swarmstage.stack import Stack

    robot = load_robot_type("epuck")
    show = load_show(args.show, robots=args.robots)
    perturb = tuple((float(a), float(b)) for a, b in (s.split(":") for s in args.perturb))
    options = SimOptions(seed=args.seed, duration=args.duration, perturb=perturb)
    stack = Stack.for_sim(robot, show, args.robots, seed=args.seed, camera=options.camera)
    w0, w1 = (float(v) for v in args.window.split(":")) if args.window else (np.inf, -np.inf)

    truth: dict[int, np.ndarray] = {}  # frame index -> (n, 3) poses rendered
    saved: list[tuple[int, float, np.ndarray, np.ndarray]] = []
    log: list[dict] = []
    state: dict = {"hooked": False}

    def hook(ctx, tick: int, t: float) -> None:
        if state["hooked"]:
            return
        state["hooked"] = True
        state["ctx"] = ctx
        cam = ctx.sim.camera
        orig = cam.capture

        def capture(poses, t, index, *, out=None):
            frame = orig(poses, t, index, out=out)
            truth[int(index)] = np.array(poses, dtype=np.float64)
            if frame is not None and args.frames and w0 <= t <= w1:
                saved.append((frame.index, frame.stamp, frame.image.copy(), truth[int(index)]))
            return frame

        cam.capture = capture
        trk = ctx.run.core("tracker").tracker
        orig_process = trk.process

        def process(frame):
            if (
                args.pickle_at is not None
                and "pickled" not in state
                and frame.stamp >= args.pickle_at
            ):
                import pickle

                state["pickled"] = True
                patched = trk.__dict__.pop("process"), trk.hot_spots.__dict__.pop("update")
                with open(args.pickle, "wb") as f:
                    pickle.dump(trk, f)
                trk.process, trk.hot_spots.update = patched
                print(f"tracker pickled before the frame at {frame.stamp:.3f} s to {args.pickle}")
            out = orig_process(frame)
            pose = truth.get(int(frame.index))
            if pose is not None:
                log.append(record(trk, out, pose, frame, args, led_positions, state))
            return out

        trk.process = process
        hs = trk.hot_spots
        orig_update = hs.update

        def update(t, xy, stray, robot_end, cov=None):
            state["blobs"] = (xy.copy(), stray.copy(), robot_end.copy())
            return orig_update(t, xy, stray, robot_end, cov)

        hs.update = update
        real = getattr(cam, "_realistic", None)
        if real is not None:
            state["reflections"] = cam.model.pixels_to_arena(real.hot_spot_centres)
            print("reflections (arena m):", np.round(state["reflections"], 3).tolist())

    result = run_sim(stack, options, on_tick=hook)
    summary = result.summary()
    print("summary safety:", summary.get("safety"), "contacts", result.contacts)
    planner = state["ctx"].run.core("planner") if "ctx" in state else None
    if planner is not None:
        loss = planner.loss
        print("goals dropped (stamp, row):", loss.dropped, "rejoined:", loss.rejoined)
    print(
        "completed",
        result.completed,
        "transitions",
        [(tr.name, tr.time, tr.stuck) for tr in result.transitions],
    )
    report(log, args)
    if args.frames and saved:
        np.savez_compressed(
            args.frames,
            index=np.array([s[0] for s in saved]),
            stamp=np.array([s[1] for s in saved]),
            images=np.stack([s[2] for s in saved]),
            poses=np.stack([s[3] for s in saved]),
        )
        print(f"saved {len(saved)} frames to {args.frames}")


def record(trk, out, pose, frame, args, led_positions, state) -> dict:
    """One frame's per-robot status and, for the watched robots, the tracker's state there."""
    n = pose.shape[0]
    present = np.all(np.isfinite(pose), axis=1)
    status = np.full(n, "absent", dtype=object)
    ident = np.zeros(n, bool)
    coast = np.zeros(n, bool)
    for j, rid in enumerate(out.ids):
        if rid < 0 or not out.locked[j]:
            continue
        i = int(np.flatnonzero(trk.ids == rid)[0])
        if not present[i]:
            continue
        d = np.linalg.norm(out.poses[j, :2] - pose[i, :2])
        if d < args.tol and out.age[j] == 0:
            ident[i] = True
        elif d < args.tol and out.valid[j]:
            coast[i] = True
    anon = np.zeros(n, bool)
    if len(out.anonymous):
        d = np.linalg.norm(pose[:, None, :2] - out.anonymous[None, :, :2], axis=2)
        anon = present & (d.min(axis=1) < args.tol)
    status[present] = "invisible"
    status[present & anon] = "anonymous"
    status[present & coast] = "coasting"
    status[present & ident] = "identified"
    rec = {"frame": int(frame.index), "t": float(frame.stamp), "status": status}
    detail = {}
    tr = trk.tracks
    for i in args.watch:
        if not present[i]:
            continue
        c = pose[i, :2]
        leds = led_positions(pose[i : i + 1])[0]
        d = {}
        hs = trk.hot_spots
        if hs.xy.shape[0]:
            near = np.linalg.norm(hs.xy - c, axis=1) < 0.04
            d["hot_learned"] = [
                (round(1e3 * float(np.linalg.norm(hs.xy[k] - leds, axis=1).min()), 1),
                 round(float(out.stamp - hs.first[k]), 2))
                for k in np.flatnonzero(near & hs.learned)
            ]  # fmt: skip
            d["cands"] = int((near & ~hs.learned).sum())
        alive = np.flatnonzero(tr.alive)
        if alive.size:
            dt = np.linalg.norm(tr.pos[alive] - c, axis=1)
            sel = alive[dt < 0.06]
            d["tracks"] = [
                (int(s), int(trk.decoder.lock_code[s]) if s < trk.decoder.lock_code.size else -9,
                 round(1e3 * float(np.linalg.norm(tr.pos[s] - c)), 1),
                 round(float(out.stamp - tr.t_seen[s]), 3),
                 "S" if s < trk.decoder.suspect.size and trk.decoder.suspect[s] else "",
                 "p" if tr.partial[s] else "",
                 round(float(np.degrees(np.angle(np.exp(1j * (tr.theta[s] - pose[i, 2]))))), 1))
                for s in sel
            ]  # fmt: skip
        um = trk.unidentified
        if len(um):
            du = np.linalg.norm(um.poses[:, :2] - c, axis=1)
            d["memories"] = [round(1e3 * float(x), 1) for x in du[du < 0.06]]
        pr = tr.pairs
        if len(pr):
            dp = np.linalg.norm(pr.mid - c, axis=1)
            d["pairs"] = [
                (round(1e3 * float(dp[k]), 1), int(pr.c_side[k]), bool(pr.hot_end[k]),
                 int(tr.pair_slot[k]))
                for k in np.flatnonzero(dp < 0.03)
            ]  # fmt: skip
        if "blobs" in state:
            xy, stray, robot_end = state["blobs"]
            db = np.linalg.norm(xy - c, axis=1)
            hot = trk.hot_spots.match(xy)
            blink = trk.hot_spots.blinking(xy, out.stamp, 2.0)
            bl = []
            for k in np.flatnonzero(db < 0.04):
                e = np.linalg.norm(leds - xy[k], axis=1)
                bl.append(
                    "RFC"[int(np.argmin(e))]
                    + f"{1e3 * e.min():.1f}"
                    + ("h" if hot[k] else "")
                    + ("" if stray[k] else "u")
                    + ("b" if blink[k] else "")
                    + ("e" if robot_end[k] else "")
                )
            d["blobs"] = " ".join(bl)
        detail[i] = d
    rec["detail"] = detail
    return rec


def report(log: list[dict], args) -> None:
    n = log[0]["status"].size if log else 0
    after = [r for r in log if r["t"] >= 3.0]
    inv = np.array([[s == "invisible" for s in r["status"]] for r in after]) if after else None
    print(f"frames logged {len(log)}; robots {n}")
    for what in ("anonymous", "coasting"):
        for i in range(n):
            ts = [r["t"] for r in after if r["status"][i] == what]
            if ts:
                print(
                    f"robot {i}: {what} in {len(ts)} frames after 3 s, {ts[0]:.2f}..{ts[-1]:.2f} s"
                )
    if inv is not None:
        for i in range(n):
            k = np.flatnonzero(inv[:, i])
            if k.size:
                ts = [after[j]["t"] for j in k]
                print(
                    f"robot {i}: invisible in {k.size} frames after 3 s, "
                    f"{ts[0]:.2f}..{ts[-1]:.2f} s"
                )
    for i in args.watch:
        first = next((r for r in log if r["t"] >= 1.0 and r["status"][i] != "identified"), None)
        lines = 0
        t0 = (first["t"] - 0.5) if first else np.inf
        if args.window:
            t0 = float(args.window.split(":")[0])
        t1 = float(args.window.split(":")[1]) if args.window else np.inf
        print(f"--- robot {i} from {t0:.2f} s")
        prev = None
        for r in log:
            if not (t0 <= r["t"] <= t1) or i not in r["detail"]:
                continue
            line = f"{r['t']:7.3f} {r['status'][i]:10s} {r['detail'][i]}"
            key = (
                r["status"][i],
                str(r["detail"][i].get("hot_learned")),
                str(r["detail"][i].get("memories")),
            )
            if key == prev and lines > 5 and not args.all:
                continue
            prev = key
            print(line)
            lines += 1
            if lines >= args.max_lines:
                break


if __name__ == "__main__":
    main()
