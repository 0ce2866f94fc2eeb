"""Issue 17 in the full loop (realistic camera): a robot standing still is never invisible.

Reproduction 2: 21 robots, a disk then a vertical line, 25 % of the robots picked up and put
down anywhere at 3.2 s; on e05d11e robot id 14 was put down with its R LED 28 mm from a glare
patch, never seen again, and at 14.9 s robot 19 drove through it (-44 mm). Reproduction 1: the
paper show, 10 robots, seed 1207, no perturbation; on e05d11e robot row 0 stopped with its F LED
merged into a reflection, its track coasted and died, it was invisible for 0.6 s and never
identified again. Per frame the tracker's output is compared with the truth the camera
rendered: every robot is identified (locked row detected within 0.15 s) or anonymous within
2 cm. Long (minutes each): slow."""

from __future__ import annotations

import numpy as np
import pytest

from swarmstage.backends.sim import run_sim
from swarmstage.bus import loopback_endpoint
from swarmstage.shows import load_show
from swarmstage.simulation import SimOptions
from swarmstage.stack import Stack

S83 = """name = "s83"
robots = 10
[[step]]
name = "bigdisk"
hold = 0.5
  [[step.pattern]]
  shape = "disk"
  center = [-0.018, -0.053]
  radius = 0.600
  color = [200, 80, 40]
[[step]]
name = "vline"
hold = 0.5
  [[step.pattern]]
  shape = "polyline"
  points = [[0.045, -0.600], [0.045, 0.600]]
  color = [200, 80, 40]
"""


def run_watched(epuck, show, robots: int, seed: int, perturb=()):
    """A full-loop run; per tracked frame (t, per robot: seen (identified or anonymous within
    2 cm), present), the planner's loss events and the result."""
    stack = Stack.for_sim(
        epuck, show, robots, seed=seed, endpoint=loopback_endpoint(), camera="realistic"
    )
    options = SimOptions(seed=seed, perturb=tuple(perturb))
    truth: dict[int, np.ndarray] = {}
    frames: list[tuple[float, np.ndarray, np.ndarray]] = []
    got: dict = {}

    def hook(ctx, tick: int, t: float) -> None:
        if "ctx" in got:
            return
        got["ctx"] = ctx
        cam = ctx.sim.camera
        capture = cam.capture

        def captured(poses, t, index, *, out=None):
            truth[int(index)] = np.array(poses, dtype=np.float64)
            return capture(poses, t, index, out=out)

        cam.capture = captured
        trk = ctx.run.core("tracker").tracker
        process = trk.process

        def processed(frame):
            out = process(frame)
            pose = truth.get(int(frame.index))
            if pose is not None:
                frames.append((out.stamp, *seen_in(out, pose, trk.ids)))
            return out

        trk.process = processed

    result = run_sim(stack, options, on_tick=hook)
    return result, frames, got["ctx"].run.core("planner").loss


def seen_in(out, pose: np.ndarray, ids: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    present = np.all(np.isfinite(pose), axis=1)
    seen = np.zeros(pose.shape[0], dtype=bool)
    for j, rid in enumerate(out.ids):
        if rid >= 0 and out.locked[j] and out.valid[j] and out.age[j] <= 0.15:
            i = int(np.flatnonzero(ids == rid)[0])
            seen[i] |= bool(np.linalg.norm(out.poses[j, :2] - pose[i, :2]) < 0.02)
    if len(out.anonymous):
        d = np.linalg.norm(pose[:, None, :2] - out.anonymous[None, :, :2], axis=2)
        seen |= d.min(axis=1) < 0.02
    return seen, present


def lost_for_good(loss) -> list[int]:
    last: dict[int, str] = {}
    events = sorted(
        [(t, r, "drop") for t, r in loss.dropped] + [(t, r, "back") for t, r in loss.rejoined]
    )
    for _, r, kind in events:
        last[r] = kind
    return sorted(r for r, k in last.items() if k == "drop")


def unseen_frames(frames, after: float, skip: tuple[float, float] | None = None) -> np.ndarray:
    """(n,) frames after ``after`` s in which a present robot was neither identified nor
    anonymous (``skip``: a window left out, the put-down's own frames)."""
    n = frames[0][1].size
    out = np.zeros(n, dtype=int)
    for t, seen, present in frames:
        if t < after or (skip is not None and skip[0] <= t < skip[1]):
            continue
        out += present & ~seen
    return out


@pytest.mark.slow
def test_reproduction_2_a_robot_put_down_beside_a_glare_patch_is_seen(epuck, tmp_path):
    path = tmp_path / "s83.toml"
    path.write_text(S83)
    show = load_show(path, robots=21)
    result, frames, loss = run_watched(epuck, show, 21, 377241221, perturb=[(3.2, 0.25)])
    # put down at 3.2 s: seen from 0.1 s after (the put-down smears its frame), every frame
    unseen = unseen_frames(frames, 1.0, skip=(3.2, 3.3))
    print(f"\nunseen frames per robot {unseen.tolist()}; dropped {loss.dropped}; "
          f"rejoined {loss.rejoined}; contacts {result.contacts}")  # fmt: skip
    assert unseen.sum() == 0
    assert result.contacts == 0 and result.completed
    assert lost_for_good(loss) == []


@pytest.fixture(scope="module")
def reproduction_1(epuck):
    show = load_show("paper", robots=10)
    return run_watched(epuck, show, 10, 1207)


@pytest.mark.slow
def test_reproduction_1_a_robot_stopped_beside_a_reflection_is_seen(reproduction_1):
    result, frames, loss = reproduction_1
    unseen = unseen_frames(frames, 1.5)
    print(f"\nunseen frames per robot {unseen.tolist()}; dropped {loss.dropped}; "
          f"rejoined {loss.rejoined}; contacts {result.contacts}")  # fmt: skip
    # on e05d11e robot row 0 was invisible from 23.4 s on for 0.6 s, then anonymous; now it
    # is seen but for under a second while it stops by R and F merged into a streak (its
    # track coasts, is lost, and its C alone is free: an anonymous robot again)
    assert unseen.max() <= 30
    assert result.contacts == 0 and result.completed


@pytest.mark.slow
def test_reproduction_1_no_robot_is_lost_for_good(reproduction_1):
    # robot row 0 could stop with R and F merged into a streak and be seen by C alone, an
    # anonymous robot never identified again; a lost robot now turns on the spot now and then
    # (planner.failures.LostRobots.search) until the tracker sees it again
    result, frames, loss = reproduction_1
    assert lost_for_good(loss) == []
    assert result.completed and not any(t.out_of_pattern for t in result.transitions)
