"""Unidentified robots are remembered where they were seen (tracker.unidentified), and a robot
standing still beside a reflection stays an obstacle (campaign episode 169)."""

from __future__ import annotations

import numpy as np
import pytest

from simrobots.camera import LED_BODY, LED_F, LED_R, SimCamera, led_positions
from simrobots.camera_effects import realistic
from swarmstage.config import load_arena
from tracker.camera_model import CameraModel
from tracker.ledcode import codes_as_arrays, generate_codebook
from tracker.tracker import Tracker
from tracker.unidentified import UnidentifiedConfig, UnidentifiedRobots

FPS = 30.0
BIT = 1.0 / 15.0
NONE = np.zeros((0, 2))


def test_a_detection_is_remembered_while_its_leds_are_there():
    mem = UnidentifiedRobots(UnidentifiedConfig(hold=1.0))
    det = np.array([[0.2, 0.1, 0.5]])
    leds = np.array([[0.19, 0.1], [0.21, 0.1]])  # its LEDs, within reach of its centre
    out = mem.update(0.0, det, leds, NONE)
    np.testing.assert_array_equal(out, det)
    for k in range(1, 60):  # 2 s without a detection, the LEDs still lit: remembered
        out = mem.update(k / FPS, np.zeros((0, 3)), leds, NONE)
        np.testing.assert_array_equal(out, det)
    assert mem.remembered == 59
    # the robot picked up: no blob within reach; kept for `hold`, then forgotten
    far = np.array([[0.5, 0.5]])
    t_gone = 60 / FPS
    kept = [len(mem.update(t_gone + k / FPS, np.zeros((0, 3)), far, NONE)) for k in range(40)]
    # the last lit frame was at 59/30 s: kept up to 1.0 s after it (k = 29 is that boundary)
    assert kept[:29] == [1] * 29 and kept[30:] == [0] * 10


def test_a_memory_ends_when_an_identified_robot_is_seen_on_it_or_a_new_detection_replaces_it():
    mem = UnidentifiedRobots()
    mem.update(0.0, np.array([[0.0, 0.0, 0.0], [0.3, 0.0, 0.0]]), NONE, NONE)
    leds = np.array([[0.0, 0.01], [0.3, 0.01]])
    # an identified robot seen 7 cm off the memory at 0.0: another robot (no two robots 9 cm
    # across are closer); robot at 0.3 identified 5 cm off its memory: that robot, explained
    out = mem.update(0.1, np.zeros((0, 3)), leds, np.array([[0.07, 0.0], [0.35, 0.0]]))
    np.testing.assert_array_equal(out, [[0.0, 0.0, 0.0]])
    # a new detection 3 cm away is the same robot, moved: it replaces the memory
    out = mem.update(0.2, np.array([[0.03, 0.0, 1.0]]), leds, NONE)
    np.testing.assert_array_equal(out, [[0.03, 0.0, 1.0]])
    # one 6 cm from it is another robot: both
    out = mem.update(0.3, np.array([[0.09, 0.0, 2.0]]), leds, NONE)
    np.testing.assert_allclose(out, [[0.09, 0.0, 2.0], [0.03, 0.0, 1.0]])


def test_config_is_validated():
    with pytest.raises(ValueError, match="hold"):
        UnidentifiedConfig(hold=0.0)
    with pytest.raises(ValueError, match="max_memories"):
        UnidentifiedConfig(max_memories=0)
    with pytest.raises(ValueError, match="protect"):
        UnidentifiedConfig(reach=0.03, protect=0.02)


def _robot_beside_hot_spot(model: CameraModel, cam: SimCamera, gap: float) -> np.ndarray:
    """A pose whose F LED lies ``gap`` m beyond the first LED-like hot spot of ``cam`` (along
    the robot's heading), the robot itself on the far side."""
    uv = cam._realistic.hot_spot_centres[:1]
    spot = cam.render_model.pixels_to_arena(uv)[0]
    theta = 0.7
    heading = np.array([np.cos(theta), np.sin(theta)])
    f_leds = spot - gap * heading  # F this far from the spot, towards the robot
    c, s = np.cos(theta), np.sin(theta)
    bx, by = LED_BODY[LED_F]
    centre = f_leds - np.array([c * bx - s * by, s * bx + c * by])
    return np.array([centre[0], centre[1], theta])


@pytest.mark.parametrize(
    "gap, case",
    [(0.007, "F merged: no R/F pair"), (0.0085, "pair now and then"), (0.010, "identified")],
)
def test_a_robot_standing_still_beside_a_reflection_stays_an_obstacle(gap, case):
    """Campaign episode 169: a robot stood from the start with its F LED 8 mm from a static
    reflection. F and the reflection merge into one blob in most frames, so its R/F pair is
    found only now and then and its ID was never read; after 2 s its R and C were learned as
    hot spots and it was invisible (its neighbour drove into it). Here its F LED is ``gap``
    from an LED-like reflection: at 7 mm F never separates (seen by R and C alone), at 8.5 mm
    its pair is found in about a third of the frames, at 10 mm it is identified. In every frame
    after 1 s it must be an obstacle (anonymous within 1 cm) or identified (a locked, valid row
    within 1 cm), never both, never an anonymous row 1-9 cm off it (a
    phantom beside it, or the robot at a wrong pose), and its
    R and C never learned as hot spots."""
    arena = load_arena()
    model = CameraModel(arena.camera)
    codes = generate_codebook(2)
    cam = SimCamera(model, codes_as_arrays(codes), BIT, seed=3, profile=realistic())
    pose = _robot_beside_hot_spot(model, cam, gap)
    poses = np.array([pose, [np.nan] * 3])
    trk = Tracker(model, codes, [1, 2], BIT, fps=FPS, exposure=0.008)
    leds = led_positions(pose[None])[0]  # R, F, C
    frames = anonymous = identified = phantom = 0
    for k in range(int(6 * FPS)):  # 6 s: three times the hot spots' learn_time
        frame = cam.capture(poses, k / FPS, k)
        if frame is None:
            continue
        out = trk.process(frame)
        an = out.anonymous
        d = np.linalg.norm(an[:, :2] - pose[:2], axis=1) if len(an) else np.ones(1)
        rows = out.locked & out.valid  # detected now or coasting (an obstacle for the planner)
        known = (
            bool(rows.any()) and np.linalg.norm(out.poses[rows, :2] - pose[:2], axis=1).min() < 0.01
        )
        if k >= FPS:
            frames += 1
            anonymous += int(d.min() < 0.01)
            identified += int(known)
            # a row beside it that is not it: a phantom, or the robot at a wrong pose
            phantom += int(((d >= 0.01) & (d < 0.09)).any() or (known and d.min() < 0.09))
    spots = trk.hot_spots.spots
    rc = leds[[LED_R, 2]]
    near_rc = np.linalg.norm(spots[:, None] - rc[None], axis=2).min() if len(spots) else 1.0
    print(f"\n{case}: of {frames} frames after 1 s, anonymous {anonymous}, identified "
          f"{identified}, phantom {phantom}; nearest learned hot spot to R or C "
          f"{near_rc * 1000:.1f} mm")  # fmt: skip
    assert frames > 140 and phantom == 0
    assert anonymous + identified >= frames  # every frame, one or the other
    assert near_rc > 0.005
    if case == "identified":
        assert identified >= 0.9 * frames


def test_a_robot_picked_up_beside_a_reflection_is_forgotten():
    """Campaign episode 149: a robot standing beside a reflection was picked up; the reflection,
    within reach of the robot's memory and kept from being learned by it, held the memory for
    25 s, an obstacle on another robot's goal. A memory is held only by a blinking blob (C's
    code): after the robot leaves it ends within the blink window (2 s) and the hold (1 s), and
    the reflection is learned."""
    arena = load_arena()
    model = CameraModel(arena.camera)
    codes = generate_codebook(2)
    cam = SimCamera(model, codes_as_arrays(codes), BIT, seed=3, profile=realistic())
    pose = _robot_beside_hot_spot(model, cam, 0.0085)
    trk = Tracker(model, codes, [1, 2], BIT, fps=FPS, exposure=0.008)
    picked_up = 3.0
    there, after = 0, []
    for k in range(int(9 * FPS)):
        t = k / FPS
        poses = np.array([pose if t < picked_up else [np.nan] * 3, [np.nan] * 3])
        frame = cam.capture(poses, t, k)
        if frame is None:
            continue
        out = trk.process(frame)
        an = out.anonymous
        near = len(an) > 0 and np.linalg.norm(an[:, :2] - pose[:2], axis=1).min() < 0.05
        # identified (R and C start a track whose ID is read: issue 17) or anonymous
        seen = out.locked & out.valid & (out.age == 0)
        ident = (
            bool(seen.any()) and np.linalg.norm(out.poses[seen, :2] - pose[:2], axis=1).min() < 0.02
        )
        if 1.0 <= t < picked_up:
            there += int(near or ident)
        elif t >= picked_up:
            after.append((t, near or ident))
    gone = [t for t, near in after if not near]
    last_near = max([t for t, near in after if near], default=picked_up)
    spot = cam.render_model.pixels_to_arena(cam._realistic.hot_spot_centres[:1])[0]
    learned = trk.hot_spots.spots
    is_learned = bool(len(learned)) and np.linalg.norm(learned - spot, axis=1).min() < 0.005
    print(f"\nidentified or anonymous in {there} frames while there; last seen "
          f"{last_near - picked_up:.2f}"
          f" s after the pick-up; reflection learned: {is_learned}")  # fmt: skip
    assert there >= 55  # seen while it stood there (2 s after the first second)
    assert last_near - picked_up <= 3.2 and gone
    assert len(learned) and np.linalg.norm(learned - spot, axis=1).min() < 0.005
