"""Static hot spots: learned from strays that never move, ignored for births and C reads."""

from __future__ import annotations

import numpy as np
import pytest

from simrobots.camera import led_positions
from tracker.hotspots import HotSpotConfig, HotSpots
from tracker.tracks import TrackConfig, TrackManager, find_pairs

DT = 1 / 30


def test_a_static_stray_is_learned_after_learn_time_a_moving_one_never():
    hs = HotSpots(HotSpotConfig(learn_time=2.0))
    spot = np.array([0.3, -0.2])
    learned_at = None
    for k in range(90):
        t = k * DT
        moving = np.array([-0.4 + 0.05 * t, 0.1])  # a reflection on a moving cart
        xy = np.stack([spot + 1e-4 * np.sin(k), moving])
        hs.update(t, xy, np.ones(2, bool), np.zeros(2, bool), np.full((2, 3), [4e-6, 4e-6, 0]))
        if learned_at is None and len(hs.spots):
            learned_at = t
    assert learned_at == pytest.approx(2.0, abs=2 * DT)
    assert len(hs.spots) == 1 and np.linalg.norm(hs.spots[0] - spot) < 2e-4
    assert hs.match(np.array([spot, spot + [0.03, 0.0], [-0.4, 0.1]])).tolist() == [
        True, False, False,
    ]  # fmt: skip
    # the zone: the spot's extent (2 mm sigma) x 3 + 8 mm
    r = 3 * 0.002 + 0.008
    assert hs.in_zone(np.array([spot + [r - 0.001, 0], spot + [r + 0.002, 0]])).tolist() == [
        True, False,
    ]  # fmt: skip
    # gone for longer than forget_time: forgotten
    for k in range(90, 130):
        hs.update(k * DT, np.zeros((0, 2)), np.zeros(0, bool), np.zeros(0, bool))
    assert len(hs.spots) == 0


def test_a_robot_standing_still_is_never_learned():
    """R and F of a robot that does not move are strays when no track holds them, but they are
    the ends of an R/F pair with C beside one of them every few bits: never learned."""
    hs = HotSpots()
    leds = led_positions(np.array([[0.1, 0.1, 0.4]]))[0]
    for k in range(150):
        c_on = k % 8 < 5
        xy = leds if c_on else leds[:2]
        robot_end = np.array([True, True, False] if c_on else [False, False])
        hs.update(k * DT, xy, np.ones(len(xy), bool), robot_end)
    assert len(hs.spots) == 1  # only the C position (lit most of the time, never an R/F end)


def test_a_hot_spot_beside_a_robot_is_no_c_and_starts_no_track():
    cfg = TrackConfig()
    tm = TrackManager(cfg)
    pose = np.array([[0.0, 0.0, 0.0]])
    leds = led_positions(pose)[0]
    # a hot spot exactly where C would be if F were R (the other side): a stray, not C
    fake_c = leds[1] + [0.0, -0.015]
    hs = HotSpots()
    for k in range(70):
        hs.update(k * DT, fake_c[None], np.ones(1, bool), np.zeros(1, bool))
    assert len(hs.spots) == 1
    xy = np.concatenate([leds, fake_c[None]])
    p = find_pairs(xy, cfg, hs.match(xy), hs.in_zone)
    assert len(p) == 1 and p.c_side[0] != 0  # C on one side only: the hot spot is not C
    samples, born, _, used = tm.step(0.0, xy, hs.match(xy), hs.in_zone)
    assert born.size == 1 and np.isclose(tm.theta[born[0]], 0.0)
    # C off: the hot spot beside F is no reason to flip the heading, and the sample is 0
    samples, born, _, used = tm.step(DT, np.stack([leds[0], leds[1], fake_c]),
                                     hs.match(xy[[0, 1, 3]]), hs.in_zone)  # fmt: skip
    assert born.size == 0 and samples[0] == 0 and abs(tm.theta[0]) < 1e-9
    # without the hot-spot map, a stray at the other side's C place reads as no flip either
    # (C is read on the heading's side; it is not seen there): sample 0
    tm2 = TrackManager(cfg)
    tm2.step(0.0, leds)
    s2, _, _, _ = tm2.step(DT, np.stack([leds[0], leds[1], fake_c]))
    assert s2[0] == 0 and abs(tm2.theta[0]) < 1e-9 or abs(abs(tm2.theta[0]) - np.pi) < 1e-9


def test_a_backwards_track_flips_on_c_beside_its_tail_also_when_its_c_place_is_hot():
    """Campaign episode 105: beside a reflection a track took a wrong pair and came back
    backwards; the C place its heading put beside the nose lay in the reflection's hot zone,
    so C was never read there, and the real C, lit beside the tail, did not flip it: for 2 s
    the robot was driven the wrong way and hit a neighbour. C seen beside the tail flips it."""
    cfg = TrackConfig()
    pose = np.array([[0.0, 0.0, 0.0]])
    leds = led_positions(pose)[0]
    tail_c = leds[1] + [0.0, -0.015]  # where C would be if F were R: the backwards C place
    hs = HotSpots()
    for k in range(70):  # a glare patch there
        hs.update(k * DT, tail_c[None], np.ones(1, bool), np.zeros(1, bool),
                  np.array([[4e-6, 4e-6, 0.0]]))  # fmt: skip
    assert hs.in_zone(tail_c[None]).tolist() == [True]
    tm = TrackManager(cfg)
    tm.step(0.0, leds)
    assert abs(tm.theta[0]) < 1e-9
    tm.theta[0] = np.pi  # the track backwards
    xy = np.concatenate([leds, tail_c[None]])  # C lit beside R, the glare beside F
    samples, _, _, _ = tm.step(DT, xy, hs.match(xy), hs.in_zone)
    assert abs(tm.theta[0]) < 1e-6 and samples[0] == 1  # flipped: heading 0, C read lit


def test_c_read_in_a_hot_zone_is_unknown_and_a_hot_end_coasts():
    cfg = TrackConfig()
    pose = np.array([[0.2, 0.0, 0.0]])
    leds = led_positions(pose)[0]
    tm = TrackManager(cfg)
    tm.step(0.0, leds)
    hs = HotSpots()
    for k in range(70):  # a glare patch around C's place
        hs.update(k * DT, leds[2][None], np.ones(1, bool), np.zeros(1, bool),
                  np.array([[4e-6, 4e-6, 0.0]]))  # fmt: skip
    assert hs.in_zone(leds).tolist() == [False, False, True]  # a 14 mm zone around C
    xy = leds[:2]  # C merged into the glare: not seen as its own blob
    samples, _, _, _ = tm.step(DT, xy, hs.match(xy), hs.in_zone)
    assert samples[0] == -1 and tm.t_seen[0] == DT  # unknown C, but R/F measured
    # an R/F end on a hot spot: the pair is held (no new track) but the track coasts
    hs2 = HotSpots()
    for k in range(70):
        hs2.update(k * DT, leds[0][None], np.ones(1, bool), np.zeros(1, bool))
    samples, born, _, used = tm.step(2 * DT, leds, hs2.match(leds), hs2.in_zone)
    assert born.size == 0 and samples[0] == -1 and used[:2].all()
    assert tm.t_seen[0] == DT  # coasting: age grows
    seen = []
    for k in range(3, 40):
        samples, _, lost, _ = tm.step(k * DT, leds, hs2.match(leds), hs2.in_zone)
        assert lost.size == 0 and samples[0] == -1
        seen.append(tm.t_seen[0] == k * DT)
    # every hot_coast (0.2 s) it takes the measurement: a robot parked there is never lost
    assert 5 <= sum(seen) <= 8 and not any(seen[:4])


def _still_robot_frames(seconds: float, occlusions=(), *, seed: int = 5):
    """Realistic frames of 3 robots standing still, from t = 0."""
    from simrobots.camera import SimCamera
    from simrobots.camera_effects import realistic
    from swarmstage.config import load_arena
    from tracker.camera_model import CameraModel
    from tracker.ledcode import codes_as_arrays, generate_codebook

    model = CameraModel(load_arena().camera)
    codes = generate_codebook(3, length=None)
    poses = np.array([[-0.3, 0.1, 0.3], [0.2, -0.2, 2.0], [0.35, 0.3, -1.0]])
    cam = SimCamera(
        model, codes_as_arrays(codes), 1 / 15, seed=seed, profile=realistic(),
        occlusions=list(occlusions),
    )  # fmt: skip
    frames = [cam.capture(poses, k * DT, k) for k in range(int(seconds / DT))]
    return model, codes, poses, [f for f in frames if f is not None]


def test_a_lost_robot_standing_where_it_was_is_not_learned_and_is_found_again():
    """A robot whose track was lost stands still where it was (the planner stops it). Robot 1
    is hidden from 1.5 s to 2.5 s (its track lost after the 0.5 s coast), then R and F show
    again but its C LED stays covered until 5.5 s, 3 s: longer than learn_time (2 s). Its R and
    F, strays all that time, must not be learned as reflections (they would hide it for good);
    once C shows again its ID locks again."""
    from simrobots.camera import Occlusion
    from tracker.tracker import Tracker

    hide = (Occlusion(0, 1.5, 2.5), Occlusion(0, 2.5, 5.5, leds="C"))
    model, codes, poses, frames = _still_robot_frames(8.0, hide)
    trk = Tracker(model, codes, [1, 2, 3], 1 / 15, fps=30.0, exposure=0.008)
    lost = back = None
    for f in frames:
        out = trk.process(f)
        row = out.locked & (out.ids == 1) & (out.age == 0.0)
        if f.stamp > 1.5 and lost is None and not (out.valid & (out.ids == 1)).any():
            lost = f.stamp
        if f.stamp > 5.5 and back is None and row.any():
            back = f.stamp
    assert lost is not None and 1.9 < lost < 2.2, lost  # the 0.5 s coast, then lost
    leds = led_positions(poses[:1]).reshape(-1, 2)
    spots = trk.hot_spots.spots
    assert len(spots) == 0 or np.linalg.norm(spots[:, None] - leds[None], axis=2).min() > 0.03
    assert back is not None and back < 7.5, back  # found again within 2 s of C showing


def test_a_robot_standing_still_unidentified_longer_than_learn_time_is_still_found():
    """Full-loop campaign episode 34: a robot standing still (the planner stops robots it is not
    sure of) that the tracker did not identify within learn_time had its C LED learned as a
    reflection, then C was unreadable in the zone and R and F followed: invisible for good.
    With learn_time (0.3 s) shorter than the time an ID takes to lock (~1 s), the tracker on
    realistic frames must still lock every robot, and learn no spot on them."""
    from tracker.tracker import Tracker

    model, codes, poses, frames = _still_robot_frames(4.0)
    trk = Tracker(
        model, codes, [1, 2, 3], 1 / 15, fps=30.0, exposure=0.008,
        hot_spots=HotSpotConfig(learn_time=0.3),
    )  # fmt: skip
    locked_at = None
    for f in frames:
        out = trk.process(f)
        if locked_at is None and out.locked.sum() == 3:
            locked_at = f.stamp
    assert locked_at is not None and locked_at > 0.3, locked_at
    np.testing.assert_array_equal(np.sort(out.ids[out.locked]), [1, 2, 3])
    leds = led_positions(poses).reshape(-1, 2)
    spots = trk.hot_spots.spots
    if len(spots):
        assert np.linalg.norm(spots[:, None] - leds[None], axis=2).min() > 0.03


def test_blinking_tells_a_coded_led_from_a_steady_light():
    """A blob back after a frame without it blinks (C's code); a steady one does not, also
    when a track takes it in some frames (it was there: R and F of a robot tracked now and
    then are steady)."""
    hs = HotSpots()
    c_led, r_led, spot = np.array([0.1, 0.1]), np.array([0.2, 0.1]), np.array([0.3, 0.1])
    for k in range(60):
        t = k * DT
        xy = np.array([r_led, spot] + ([c_led] if k % 5 else []))
        stray = np.array([k % 10 != 0, True] + ([True] if k % 5 else []))  # a track took R
        hs.update(t, xy, stray, np.zeros(len(xy), bool))
    assert hs.blinking(np.array([c_led, r_led, spot]), 59 * DT, 2.0).tolist() == [
        True, False, False,
    ]  # fmt: skip
    assert hs.blinking(np.array([c_led]), 59 * DT + 3.0, 2.0).tolist() == [False]  # too long ago
