"""Frame sequences: loading PNG masks and GIFs with one fit, slot-continuous goals between
frames (coherent with the drawing's own motion), interpolation and velocity, looping, the
closest approach, and the errors."""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from planner.morph import (
    FrameGoals,
    MorphError,
    frame_goals,
    frames_from_masks,
    load_frames,
    load_gif,
    make_sequence,
    match,
)
from planner.raster import mask_geometry

RED = (255, 0, 0)
BOX = [-0.8, -0.4, 0.8, 0.4]
STEP_PX = 10  # the disk moves this many pixels per frame
FRAMES = 6


def disk_masks(frames: int = FRAMES, step: int = STEP_PX) -> list[np.ndarray]:
    """160 x 320 px masks of a disk r 50 px moving right by ``step`` px per frame."""
    out = []
    for k in range(frames):
        m = np.zeros((160, 320), np.uint8)
        cv2.circle(m, (60 + step * k, 80), 50, 255, -1)
        out.append(m)
    return out


def px_scale(frames: int = FRAMES, step: int = STEP_PX) -> float:
    """m per px of the fit: the box's 0.8 m height over the traced disk's height in px (101 px
    of pixels, a little more where the half-pixel mitre meets the staircase's corners)."""
    x0, y0, x1, y1 = mask_geometry(disk_masks(1)[0] > 0).bounds
    assert 101 <= y1 - y0 < 102 and 0.8 / (y1 - y0) < 1.6 / (x1 - x0 + step * (frames - 1))
    return 0.8 / (y1 - y0)


@pytest.fixture(scope="module")
def translating():
    patterns = frames_from_masks([m > 0 for m in disk_masks()], BOX, RED)
    seq = make_sequence(patterns, fps=2.0)
    return seq, frame_goals(seq, 12, seed=0)


def test_frames_share_one_fit(tmp_path):
    files = []
    for k, m in enumerate(disk_masks()):
        files.append(tmp_path / f"{k:03d}.png")
        cv2.imwrite(str(files[-1]), m)
    patterns = load_frames(files, 127, BOX, RED)
    assert len(patterns) == FRAMES and all(p.color == RED for p in patterns)
    s = px_scale()
    xs = np.array([p.geometry.centroid.x for p in patterns])
    # the drawing moves in the box as in the frames: STEP_PX px per frame at one scale
    assert np.diff(xs) == pytest.approx(np.full(FRAMES - 1, STEP_PX * s), abs=1e-9)
    areas = np.array([p.area for p in patterns])
    assert areas == pytest.approx(np.full(FRAMES, areas[0]), rel=1e-9)
    x0 = min(p.geometry.bounds[0] for p in patterns)
    x1 = max(p.geometry.bounds[2] for p in patterns)
    assert (x0 + x1) / 2 == pytest.approx(0.0, abs=1e-9)  # the union is centred in the box
    y0 = min(p.geometry.bounds[1] for p in patterns)
    y1 = max(p.geometry.bounds[3] for p in patterns)
    assert (y0, y1) == pytest.approx((-0.4, 0.4), abs=1e-9)


@pytest.mark.skipif(not hasattr(cv2, "imwriteanimation"), reason="OpenCV writes no GIF")
def test_gif_frames_equal_the_png_frames(tmp_path):
    anim = cv2.Animation()
    anim.frames = [cv2.cvtColor(m, cv2.COLOR_GRAY2BGR) for m in disk_masks()]
    anim.durations = [100] * FRAMES
    path = tmp_path / "walk.gif"
    # without dithering the GIF keeps the masks' 0 and 255 exactly
    assert cv2.imwriteanimation(str(path), anim, [cv2.IMWRITE_GIF_DITHER, -1])
    from_gif = load_gif(path, 127, BOX, RED)
    from_masks = frames_from_masks([m > 127 for m in disk_masks()], BOX, RED)
    assert len(from_gif) == FRAMES
    for a, b in zip(from_gif, from_masks, strict=True):
        assert a.geometry.symmetric_difference(b.geometry).area < 1e-9


def test_goals_follow_a_translating_drawing(translating):
    seq, fg = translating
    assert fg.positions.shape == (FRAMES, 12, 2) and len(fg) == 12
    motion = STEP_PX * px_scale()  # the drawing's own motion per frame, m
    steps = fg.mean_step()
    assert steps.shape == (FRAMES - 1,)
    # the cold per-frame Lloyd is nearly translation-equivariant; the matching keeps each slot
    # on its part of the disk: mean displacement per frame within 20 % of the drawing's motion,
    # 10 % on average (the warm-started Lloyd of the second round makes it exact)
    assert np.all(np.abs(steps / motion - 1.0) < 0.2), steps / motion
    assert abs(steps.mean() / motion - 1.0) < 0.1
    # every frame's goals lie in that frame
    for k, p in enumerate(seq.patterns):
        assert np.all(p.contains(fg.positions[k]))


def test_interpolation_and_velocity_between_frames(translating):
    seq, fg = translating
    # frame k at a = k / fps, linear in between
    for k in range(FRAMES):
        assert np.array_equal(fg.positions_at(k / 2.0), fg.positions[k])
    mid = fg.positions_at(1.25)  # halfway from frame 2 to 3
    assert mid == pytest.approx(0.5 * (fg.positions[2] + fg.positions[3]))
    v = fg.velocity_at(1.25)
    assert v == pytest.approx((fg.positions[3] - fg.positions[2]) * 2.0)
    h = 1e-6
    fd = (fg.positions_at(1.3 + h) - fg.positions_at(1.3 - h)) / (2 * h)
    assert fd == pytest.approx(fg.velocity_at(1.3), abs=1e-6)
    # goals never jump: consecutive ticks at 10 Hz move at most max speed * 0.1 s
    ticks = np.arange(0.0, seq.duration + 0.5, 0.1)
    pos = np.array([fg.positions_at(t) for t in ticks])
    jumps = np.hypot(*np.diff(pos, axis=0).transpose(2, 0, 1))
    speed, frame, slot = fg.max_speed()
    assert jumps.max() <= speed * 0.1 + 1e-12
    assert speed == pytest.approx(fg.steps()[frame, slot] * 2.0)
    # held before the start and after the last frame
    assert np.array_equal(fg.positions_at(-1.0), fg.positions[0])
    assert np.array_equal(fg.positions_at(99.0), fg.positions[-1])
    assert not np.any(fg.velocity_at(seq.duration)) and not np.any(fg.velocity_at(99.0))


def test_match_recovers_a_shuffled_successor():
    rng = np.random.default_rng(1)
    prev = rng.uniform(-1, 1, (40, 2))
    succ = prev + np.array([0.01, -0.02])
    perm = rng.permutation(40)
    order = match(prev, succ[perm])
    assert np.array_equal(succ[perm][order], succ)


def lattice_hook(pattern, count, initial, seed, min_spacing):
    """A goal hook without Lloyd: count points inside the pattern on a grid, in a shuffled
    order (the order a cold start may give), so that only the matching keeps slots."""
    x0, y0, x1, y1 = pattern.geometry.bounds
    side = int(math.ceil(math.sqrt(count * 4)))
    xs, ys = np.meshgrid(np.linspace(x0, x1, side), np.linspace(y0, y1, side))
    pts = np.column_stack([xs.ravel(), ys.ravel()])
    pts = pts[pattern.contains(pts)]
    c = np.asarray(pattern.geometry.centroid.coords[0])
    pts = pts[np.argsort(np.hypot(*(pts - c).T), kind="stable")[:count]]
    return pts[np.random.default_rng(len(pts) + seed).permutation(count)]


def circling_masks(frames: int) -> list[np.ndarray]:
    out = []
    for k in range(frames):
        m = np.zeros((200, 200), np.uint8)
        phi = 2 * math.pi * k / frames
        cv2.circle(m, (int(100 + 40 * math.cos(phi)), int(100 + 40 * math.sin(phi))), 45, 255, -1)
        out.append(m > 0)
    return out


def test_loop_keeps_slots_continuous_across_the_wrap():
    patterns = frames_from_masks(circling_masks(6), [-0.6, -0.6, 0.6, 0.6], RED)
    seq = make_sequence(patterns, fps=3.0, duration=7.0, loop=True)
    assert seq.period == 2.0
    fg = frame_goals(seq, 16, lloyd=lattice_hook)
    for wrap_time in (2.0, 4.0, 6.0):
        before, after = fg.positions_at(wrap_time - 1e-9), fg.positions_at(wrap_time + 1e-9)
        assert np.max(np.abs(after - before)) < 1e-6, wrap_time
        # and at each frame time inside later cycles as well
        for k in range(1, 6):
            t = wrap_time + k / 3.0
            if t < 7.0:
                d = fg.positions_at(t + 1e-9) - fg.positions_at(t - 1e-9)
                assert np.max(np.abs(d)) < 1e-6
    # cycle c shows the same sets of goals as cycle 0 (slots permuted by the wrap)
    for t in (0.2, 0.9, 1.7):
        a, b = fg.positions_at(t), fg.positions_at(t + 4.0)
        assert sorted(map(tuple, np.round(a, 12))) == sorted(map(tuple, np.round(b, 12)))
    # the wrap from the last frame to frame 0 is a step like any other
    steps = fg.mean_step()
    assert steps.shape == (6,)
    h = 1e-6
    for t in (1.9, 3.95, 5.5):
        fd = (fg.positions_at(t + h) - fg.positions_at(t - h)) / (2 * h)
        assert fd == pytest.approx(fg.velocity_at(t), abs=1e-5)
    assert np.array_equal(fg.positions_at(50.0), fg.positions_at(7.0))
    assert not np.any(fg.velocity_at(7.0))


def test_closest_approach_is_exact_between_frames():
    # two slots swapping sides 0.1 m apart pass each other at u = 0.5
    pos = np.array([[[-1.0, 0.0], [1.0, 0.1]], [[1.0, 0.0], [-1.0, 0.1]]])
    fg = FrameGoals(pos, 4.0, 0.25, False, np.arange(2))
    d, t = fg.closest_approach()
    assert d == pytest.approx(0.1) and t == pytest.approx(0.125)
    assert fg.max_speed() == (pytest.approx(8.0), 0, 0)


def test_errors(tmp_path, epuck):
    masks = [m > 0 for m in disk_masks(2)]
    with pytest.raises(MorphError, match=r"frame 1 is 100 x 50 px but frame 0 is 320 x 160 px"):
        frames_from_masks([masks[0], np.ones((50, 100), bool)], BOX, RED)
    with pytest.raises(MorphError, match="frame 1 is empty"):
        frames_from_masks([masks[0], np.zeros_like(masks[0])], BOX, RED)
    patterns = frames_from_masks(masks, BOX, RED)
    with pytest.raises(MorphError, match="fps must be a finite number > 0"):
        make_sequence(patterns, 0.0)
    with pytest.raises(MorphError, match="loop needs a duration"):
        make_sequence(patterns, 2.0, loop=True)
    small = frames_from_masks(masks, [-0.2, -0.1, 0.2, 0.1], RED)  # disks of 0.03 m^2
    with pytest.raises(MorphError, match=r"frame 0: too many robots for pattern\[0\]") as e:
        frame_goals(make_sequence(small, 2.0), 6, min_spacing=epuck.min_goal_spacing)
    assert e.value.frame == 0
    with pytest.raises(MorphError, match="files must list at least one frame"):
        load_frames([], 127, BOX, RED)
    with pytest.raises(Exception, match="file not found"):
        load_frames([tmp_path / "nope.png"], 127, BOX, RED)
    with pytest.raises(Exception, match="file not found"):
        load_gif(tmp_path / "nope.gif", 127, BOX, RED)
    seq = make_sequence(patterns, 2.0)
    with pytest.raises(MorphError, match=r"frame 0: the goal hook gave \(3, 2\), not \(4, 2\)"):
        frame_goals(seq, 4, lloyd=lambda p, n, init, seed, ms: np.zeros((3, 2)))


ASSETS = Path(__file__).resolve().parents[2] / "config" / "shows" / "assets"


def test_the_shipped_walk_loops_and_matches_its_script(tmp_path):
    files = sorted((ASSETS / "walk").glob("*.png"))
    assert [f.name for f in files] == [f"{k:03d}.png" for k in range(10)]
    box = [-0.5, -0.65, 0.5, 0.65]
    frames = load_frames(files, 127, box, (255, 255, 255))
    gif = load_gif(ASSETS / "walk.gif", 127, box, (255, 255, 255))
    for a, b in zip(frames, gif, strict=True):
        assert a.geometry.symmetric_difference(b.geometry).area < 1e-9
    # one outline per frame (the head joins the torso), of similar size
    assert all(len(p.polygons()) == 1 for p in frames)
    areas = np.array([p.area for p in frames])
    assert areas.max() / areas.min() < 1.4
    # the step repeats: the change from the last frame back to the first is like any other
    change = [
        frames[k].geometry.symmetric_difference(frames[(k + 1) % 10].geometry).area
        for k in range(10)
    ]
    assert change[-1] <= 1.2 * max(change[:-1])
    # the script regenerates the same pictures
    subprocess.run(
        [
            sys.executable,
            str(ASSETS.parents[2] / "scripts" / "make_anim_assets.py"),
            "--out",
            str(tmp_path),
        ],
        check=True,
        capture_output=True,
    )
    for name in [f"walk/{k:03d}.png" for k in range(10)] + ["flower.png"]:
        assert np.array_equal(cv2.imread(str(tmp_path / name)), cv2.imread(str(ASSETS / name)))
