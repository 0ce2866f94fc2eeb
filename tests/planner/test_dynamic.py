"""Goals of dynamic steps (docs/architecture.md section 12): warm Lloyd frame sequences, the
step motion, the runner's animation clock and feed-forward."""

from __future__ import annotations

import numpy as np
import pytest
import shapely
from scipy.optimize import linear_sum_assignment

from planner import patterns as P
from planner.animation import Key, make_animation
from planner.control import feed_forward, preferred_velocity
from planner.goals import generate_goals
from planner.morph import frame_goals, frames_from_masks, load_frames, make_sequence, warm_lloyd
from planner.motion import StepMotion
from planner.show import Show, Step
from planner.showrun import ShowRunner
from swarmstage.config import config_dir

WALK = [config_dir() / "shows" / "assets" / "walk" / f"{k:03d}.png" for k in range(10)]


def _disk_masks(shift_px: int, frames: int) -> list[np.ndarray]:
    yy, xx = np.mgrid[0:200, 0:400]
    return [(xx - (100 + k * shift_px)) ** 2 + (yy - 100) ** 2 < 70**2 for k in range(frames)]


def test_warm_lloyd_follows_a_translating_disk_rigidly():
    # 400 px = 1.2 m: 10 px = 0.03 m per frame
    frames = frames_from_masks(_disk_masks(10, 6), [-0.6, -0.3, 0.6, 0.3], (255, 0, 0))
    seq = make_sequence(frames, 1.0)
    fg = frame_goals(seq, 12, min_spacing=0.05)
    centre = np.array([f.geometry.centroid.coords[0] for f in frames])
    own = np.linalg.norm(np.diff(centre, axis=0), axis=1)  # 10 px a frame, 0.043 m here
    assert np.allclose(own, own[0]) and 0.04 < own[0] < 0.045
    step = fg.mean_step()
    assert np.allclose(step, own, rtol=0.05), (step, own)
    assert fg.steps().max() < 1.5 * own[0]
    # the same slot keeps its place in the drawing: offsets from the disk's centre persist
    rel = fg.positions - centre[:, None, :]
    assert np.abs(rel - rel[0]).max() < 0.02


def _own_motion(a, b, samples: int = 400) -> float:
    """Mean displacement of the optimal matching of area-uniform samples of two frames (m):
    the drawing's own motion from a to b (1-Wasserstein)."""
    rng = np.random.default_rng(0)

    def sample(p):
        x0, y0, x1, y1 = p.geometry.bounds
        pts = rng.uniform([x0, y0], [x1, y1], (samples * 20, 2))
        pts = pts[shapely.contains_xy(p.geometry, pts[:, 0], pts[:, 1])]
        return pts[:samples]

    sa, sb = sample(a), sample(b)
    cost = np.linalg.norm(sa[:, None] - sb[None], axis=2)
    r, c = linear_sum_assignment(cost)
    return float(cost[r, c].mean())


def test_walk_frames_stay_coherent():
    frames = load_frames(WALK, 127, [-0.6, -0.65, 0.6, 0.65], (80, 200, 255))
    seq = make_sequence(frames, 0.2)
    fg = frame_goals(seq, 10, min_spacing=0.11)
    own = np.array([_own_motion(frames[k], frames[k + 1]) for k in range(len(frames) - 1)])
    mean = fg.mean_step()
    # goals move with the drawing: per frame no more than the drawing's own motion plus a
    # fraction of a goal spacing (Lloyd's re-settling), and never a jump across the figure
    assert np.all(mean <= own + 0.04), (mean, own)
    assert abs(mean.mean() - own.mean()) < 0.02, (mean.mean(), own.mean())
    assert fg.steps().max() < 0.2
    # warm starts keep slots: the order found by matching is (almost) the Lloyd order
    start = fg.positions[0]
    warm = warm_lloyd(frames[1], 10, start)
    same = np.linalg.norm(warm - fg.positions[1], axis=1) < 1e-9
    assert np.count_nonzero(same) >= 8


def test_step_motion_moves_goals_rigidly_with_velocity():
    star = P.star((0.0, 0.0), 0.45, 0.22, 5, (255, 200, 0))
    anim = make_animation([Key(0.0), Key(20.0, rotate=1.0)], pivot=(0.0, 0.0))
    step = Step("s", 1.0, (star,), motions=(anim,), duration=20.0)
    goals = generate_goals(step.patterns, 12, min_spacing=0.11)
    pos, vel = StepMotion(step).at(goals, 10.0)
    c, s = np.cos(0.5), np.sin(0.5)
    assert np.allclose(pos, goals.positions @ np.array([[c, s], [-s, c]]), atol=1e-12)
    expected = 0.05 * np.column_stack([-pos[:, 1], pos[:, 0]])
    assert np.allclose(vel, expected, atol=1e-12)
    # distances between goals are kept (rigid)
    d0 = np.linalg.norm(goals.positions[:, None] - goals.positions[None], axis=2)
    d1 = np.linalg.norm(pos[:, None] - pos[None], axis=2)
    assert np.allclose(d0, d1, atol=1e-12)


def test_runner_forms_then_animates_then_holds():
    star = P.star((0.0, 0.0), 0.45, 0.22, 5, (255, 200, 0))
    anim = make_animation([Key(0.0), Key(2.0, rotate=0.1)], pivot=(0.0, 0.0))
    step = Step("s", 0.5, (star,), motions=(anim,), duration=2.0)
    runner = ShowRunner(Show("x", 4, (step,)), max_speed=0.13)
    goals = generate_goals(step.patterns, 4)
    runner.start(0.0)
    far, near, has = np.full(4, 0.5), np.zeros(4), np.ones(4, bool)
    t = 0.0
    assert np.isnan(runner.anim_time(t))
    runner.update(t, far, has)
    assert runner.anim_start is None
    pos, vel = runner.goal_motion(goals, t)
    assert np.allclose(pos, goals.positions) and not vel.any()  # forming: goals stand
    t = 1.0
    runner.update(t, near, has)  # formed: the clock starts
    assert runner.anim_start == 1.0 and runner.state == "moving"
    for t in (1.1, 2.0, 2.9):
        assert runner.anim_time(t) == pytest.approx(t - 1.0)
        assert runner.update(t, far, has) is None  # far from goals while animating: no matter
    assert runner.goal_motion(goals, 2.0)[1].any()
    assert runner.update(3.0, far, has) is None and runner.anim_end == 3.0
    assert np.isnan(runner.anim_time(3.1))
    final, vel = runner.goal_motion(goals, 3.1)
    assert np.allclose(final, anim.apply(goals.positions, 2.0)) and not vel.any()
    assert runner.update(3.1, near, has) is None and runner.state == "holding"
    change = runner.update(3.6, near, has)
    assert change is not None and change.reason == "finished" and runner.state == "finished"


def test_feed_forward_adds_the_goal_velocity_and_clips_to_vmax():
    p = np.array([[0.0, 0.0], [0.0, 0.0], [0.0, 0.0]])
    g = np.array([[0.01, 0.0], [0.0, 0.0], [1.0, 0.0]])
    vg = np.array([[0.0, 0.05], [0.03, 0.0], [0.1, 0.0]])
    pref = preferred_velocity(p, g, vp=0.1, ka=0.05)
    out = feed_forward(pref, vg, vmax=0.13)
    assert np.allclose(out[0], [0.02, 0.05])
    assert np.allclose(out[1], [0.03, 0.0])  # on the goal: exactly the goal's velocity
    assert np.allclose(out[2], [0.13, 0.0])  # 0.1 + 0.1 clipped to vmax
