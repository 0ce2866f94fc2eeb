"""Pairing, association, coasting and births on synthetic detections in arena metres."""

from __future__ import annotations

import numpy as np
import pytest

from simrobots.camera import led_positions
from tracker.tracks import TrackConfig, TrackManager, find_pairs, wrap_angle


def blobs(poses, c_on=True, extra=()):
    """(m, 2) arena positions of the lit LEDs of robots at poses (n, 3), plus extra points."""
    leds = led_positions(np.asarray(poses, float))  # (n, 3, 2): R, F, C
    on = np.ones(leds.shape[:2], bool)
    on[:, 2] = c_on
    pts = leds[on]
    if len(extra):
        pts = np.concatenate([pts, np.asarray(extra, float).reshape(-1, 2)])
    return pts


def test_pairs_find_r_from_c_and_heading():
    rng = np.random.default_rng(0)
    poses = np.column_stack([np.arange(5) * 0.12 - 0.3, np.zeros(5), rng.uniform(-np.pi, np.pi, 5)])
    p = find_pairs(blobs(poses), TrackConfig())
    assert len(p) == 5
    heading = wrap_angle(p.axis + np.where(p.c_side == 1, 0.0, np.pi))
    order = np.argsort(p.mid[:, 0])
    np.testing.assert_allclose(p.mid[order], poses[:, :2], atol=1e-12)
    np.testing.assert_allclose(wrap_angle(heading[order] - poses[:, 2]), 0, atol=1e-12)
    assert (p.c_blob >= 0).all()
    p_off = find_pairs(blobs(poses, c_on=False), TrackConfig())
    assert len(p_off) == 5 and (p_off.c_side == 0).all() and (p_off.c_blob == -1).all()


def test_only_rf_spacing_pairs_c_f_is_39_mm():
    cfg = TrackConfig()
    # C-F is 39 mm, C-R 15 mm: one robot gives exactly one pair
    assert len(find_pairs(blobs([[0, 0, 0.3]]), cfg)) == 1
    strays = np.array([[0.3, 0.3], [0.33, 0.3], [-0.3, 0.2], [-0.3, 0.242]])  # 30 and 42 mm
    assert len(find_pairs(strays, cfg)) == 0
    assert len(find_pairs(np.zeros((1, 2)), cfg)) == 0


def test_birth_needs_c_and_strays_never_become_tracks():
    tm = TrackManager()
    pose = np.array([[0.1, 0.2, 1.0]])
    # C off: a valid R/F pair, but no track is born (front/back unknown)
    _, born, _, _ = tm.step(0.0, blobs(pose, c_on=False))
    assert born.size == 0 and not tm.alive.any()
    # stray reflections: single blobs and a pair at the wrong spacing
    strays = [[0.5, 0.5], [-0.4, 0.1], [-0.4, 0.13]]
    samples, born, _, used = tm.step(1 / 30, blobs(pose, extra=strays))
    assert born.size == 1 and tm.alive.sum() == 1
    assert samples[born[0]] == 1 and used.sum() == 3 and (~used).sum() == 3
    np.testing.assert_allclose(tm.theta[born[0]], 1.0, atol=1e-12)


def test_heading_continuity_without_c_and_coasting():
    cfg = TrackConfig(max_coast=0.3)
    tm = TrackManager(cfg)
    dt = 1 / 30
    v, w = 0.12, 2.5
    x, y, th = 0.0, 0.0, 3.0  # near +-pi: the wrap must not confuse front and back
    poses = []
    for _ in range(60):
        poses.append((x, y, wrap_angle(th)))
        x += v * dt * np.cos(th + 0.5 * w * dt)
        y += v * dt * np.sin(th + 0.5 * w * dt)
        th += w * dt
    slot = None
    for k, p in enumerate(poses):
        c_on = k == 0 or k % 7 == 0  # C mostly off
        occluded = 30 <= k < 38
        pts = np.zeros((0, 2)) if occluded else blobs([p], c_on=c_on)
        samples, born, lost, _ = tm.step(k * dt, pts)
        if k == 0:
            slot = born[0]
        assert lost.size == 0
        if occluded:
            assert samples[slot] == -1
            pred, pth = tm.predict(k * dt)
            # constant turn rate prediction: stays within 2 mm over 8 frames
            assert np.hypot(*(pred[slot] - p[:2])) < 0.002
            assert abs(wrap_angle(pth[slot] - p[2])) < 0.02
        else:
            assert samples[slot] == int(c_on)
            assert abs(wrap_angle(tm.theta[slot] - p[2])) < 1e-9
            np.testing.assert_allclose(tm.pos[slot], p[:2], atol=1e-12)
    assert tm.alive.sum() == 1
    # unseen for longer than max_coast: lost
    t_end = 59 * dt
    for j in range(1, 12):
        _, _, lost, _ = tm.step(t_end + j * dt, np.zeros((0, 2)))
        if lost.size:
            assert lost.tolist() == [slot] and j * dt > cfg.max_coast - 1e-9
            break
    assert not tm.alive.any()


def test_neighbours_and_a_reflection_beside_a_robot_do_not_swap():
    tm = TrackManager()
    dt = 1 / 30
    a = np.array([0.0, 0.0, 0.0])
    # 9 cm apart side by side (a robot is 7.5 cm across), driving past each other (they used
    # to drive through each other, 15 mm apart: LEDs of robots that overlap are no robots)
    b = np.array([0.095, 0.09, np.pi])
    slots = None
    for k in range(40):
        pa = a + [0.1 * k * dt, 0.0, 0.0]
        pb = b + [-0.1 * k * dt, 0.03 * k * dt, 0.0]
        # a reflection 36 mm from robot a's R LED, on the side away from the robot
        r = led_positions(pa[None])[0, 0] + [0.0, -0.036]
        _, born, _, _ = tm.step(k * dt, blobs([pa, pb], c_on=(k % 3 == 0), extra=[r]))
        if k == 0:
            slots = born
            order = np.argsort(tm.pos[slots, 0])
            slots = slots[order]
        np.testing.assert_allclose(tm.pos[slots], [pa[:2], pb[:2]], atol=1e-12)
    assert tm.alive.sum() == 2


def test_slots_grow_for_many_births():
    tm = TrackManager(capacity=4)
    poses = np.column_stack([np.linspace(-0.6, 0.6, 12), np.zeros(12), np.zeros(12)])
    samples, born, _, _ = tm.step(0.0, blobs(poses))
    assert born.size == 12 and tm.capacity >= 12 and samples.size == tm.capacity


def test_bad_config():
    with pytest.raises(ValueError):
        TrackConfig(spacing_tolerance=0.05)
    with pytest.raises(ValueError):
        TrackConfig(smoothing=0.0)


def test_a_track_without_its_pair_is_detected_by_one_end_and_c():
    """Issue 17: a robot standing with one LED merged into a reflection shows no R/F pair; its
    track is detected by the other end (and C), keeps its pose and reads C, instead of
    coasting and being lost after max_coast."""
    from simrobots.camera import led_positions

    cfg = TrackConfig()
    tm = TrackManager(cfg, capacity=1)
    poses = np.array([[0.1, 0.2, 0.7], [-0.3, 0.1, -2.0]])
    leds = led_positions(poses)  # (2, 3, 2): R, F, C
    _, born, _, _ = tm.step(0.0, leds.reshape(-1, 2))  # both born: the slots grow
    assert born.size == 2 and tm.capacity >= 2
    order = np.argsort(tm.pos[born, 0])[::-1]
    a, b = born[order]  # a: robot 0, b: robot 1
    dt = 1 / 30
    for k in range(1, 40):
        t = k * dt
        c_on = k % 3 != 0
        # robot 0: R and C only (F merged away); robot 1: F only, C when lit
        xy = [leds[0, 0]] + ([leds[0, 2]] if c_on else []) + [leds[1, 1]]
        xy += [leds[1, 2]] if c_on else []
        samples, _, lost, used = tm.step(t, np.array(xy))
        assert lost.size == 0 and used.all()
        assert tm.t_seen[a] == t and tm.t_seen[b] == t and tm.partial[[a, b]].all()
        assert samples[a] == int(c_on) and samples[b] == int(c_on)
        np.testing.assert_allclose(tm.pos[a], poses[0, :2], atol=1e-9)
        np.testing.assert_allclose(tm.pos[b], poses[1, :2], atol=1e-9)
        assert abs(tm.theta[a] - 0.7) < 1e-9 and abs(tm.theta[b] + 2.0) < 1e-9
    # a blob farther than partial_gate from where the track puts R or F is not its LED
    t = 40 * dt
    off = leds[0, 0] + [0.0, cfg.partial_gate + 0.001]
    samples, _, _, used = tm.step(t, off[None])
    assert tm.t_seen[a] < t and not used.any()


def test_a_robots_c_and_f_are_not_taken_for_its_r_and_f():
    """Issue 17 (paper show, seed 1207): a robot's F merged with a reflection, its blob pulled
    2.5 mm towards C, so C and that blob were 36.5 mm apart, an R/F spacing: the track took
    them for R and F, 9 mm and 19 degrees off the robot, and followed them from then on. The
    robot's R, 15 mm from C at 67 degrees to the C -> F axis, tells that pair apart."""
    from simrobots.camera import led_positions

    cfg = TrackConfig()
    R, F, C = led_positions(np.array([[0.1, 0.2, 0.7]]))[0]
    pulled = F + 0.0025 * (C - F) / np.linalg.norm(C - F)
    assert abs(np.linalg.norm(C - pulled) - cfg.led_spacing) < cfg.spacing_tolerance
    p = find_pairs(np.array([R, pulled, C]), cfg)
    assert p.ends.tolist() == [[0, 1]] and p.c_side.tolist() == [1]  # R and F, C beside R
    # C off: R and the pulled F only, the pair is R/F
    assert find_pairs(np.array([R, pulled]), cfg).ends.tolist() == [[0, 1]]
    # without R in view, C and F are a pair like any other (nothing tells them apart)
    assert len(find_pairs(np.array([C, pulled]), cfg)) == 1


def test_a_turning_track_without_its_pair_takes_its_heading_from_c():
    """Detected by F and C alone while it turns (R merged with a streak), the track takes its
    heading from F -> C instead of holding the predicted one (which drifted by 13 degrees in
    the paper show with seed 1207, until C fell outside its place and the track turned
    suspect)."""
    from simrobots.camera import led_positions

    tm = TrackManager()
    dt = 1 / 30
    tm.step(0.0, led_positions(np.array([[0.0, 0.0, 0.0]]))[0])
    for k in range(1, 31):
        th = 0.3 * k * dt * 3  # turning at 0.9 rad/s, R never seen
        R, F, C = led_positions(np.array([[0.0, 0.0, th]]))[0]
        samples, _, lost, _ = tm.step(k * dt, np.array([F, C]))
        assert tm.partial[0] and samples[0] == 1 and lost.size == 0
        assert abs(tm.theta[0] - th) < 1e-9
        np.testing.assert_allclose(tm.pos[0], [0.0, 0.0], atol=1e-12)


def test_a_coasting_track_of_a_robot_that_stopped_does_not_take_its_f_for_r():
    """Issue 17 (paper show, seed 16): a robot driving at 0.13 m/s stops beside a reflection,
    its R merged there; for 0.27 s nothing of it is seen, then its F. The planner stops a
    robot whose pose is not fresh, but the track's prediction drove on: it put R within
    partial_gate of the robot's F and the track jumped 36 mm ahead of the robot (invisible for
    1.8 s). F alone fits both (R of the robot driven on, F of the robot stopped): the track
    coasts; F with C (39 mm from F) is the robot stopped."""
    from simrobots.camera import led_positions

    cfg = TrackConfig()
    dt = 1 / 30
    speed = 0.13  # m/s, along +x
    k_stop = 10
    hidden = 8  # frames with nothing of the robot seen
    tm = TrackManager(cfg)
    for k in range(k_stop + 1):
        tm.step(k * dt, blobs([[speed * k * dt, 0.0, 0.0]]))  # R, F, C: a pair each frame
    assert abs(tm.vel[0, 0] - speed) < 0.005
    last, pos = tm.t_seen[0], tm.pos[0].copy()
    stop = np.array([[speed * k_stop * dt + 0.004, 0.0, 0.0]])  # it stopped 4 mm further on
    _, F, C = led_positions(stop)[0]
    for k in range(k_stop + 1, k_stop + 1 + hidden):
        tm.step(k * dt, np.zeros((0, 2)))
    first = k_stop + 1 + hidden
    # the trap: the prediction puts R on the robot's F at the first frame F is seen
    pred = tm.predict(first * dt)[0][0]
    assert np.linalg.norm(pred - [0.5 * cfg.led_spacing, 0.0] - F) < 0.5 * cfg.partial_gate
    for k in range(first, first + 2):  # F alone (R merged, C off): the track coasts
        _, _, lost, used = tm.step(k * dt, np.array([F]))
        assert lost.size == 0 and not used.any() and not tm.partial[0]
        assert tm.t_seen[0] == last and np.array_equal(tm.pos[0], pos)
    for k in range(first + 2, first + 5):  # C lit: F and C are the robot stopped
        samples, _, lost, used = tm.step(k * dt, np.array([F, C]))
        assert tm.partial[0] and tm.t_seen[0] == k * dt and used.all() and samples[0] == 1
        np.testing.assert_allclose(tm.pos[0], stop[0, :2], atol=1e-9)
        assert abs(tm.theta[0]) < 1e-9
    assert abs(tm.vel[0, 0]) < 0.02  # measured at rest, the velocity decays
    # the last measured place alone explains F (the prediction has run off): it is taken
    tm.vel[0] = [0.3, 0.0]
    tm.step((first + 6) * dt, np.array([F]))
    assert tm.partial[0]
    np.testing.assert_allclose(tm.pos[0], stop[0, :2], atol=1e-9)


def test_a_track_turning_on_the_spot_seen_by_r_alone_keeps_its_centre():
    """Campaign seed 0, episode 45: a robot beside a reflection turned 1 rad on the spot at
    4.9 rad/s with only R seen (F merged, C off in those frames). The predicted heading held,
    R's arc dragged the track's centre 21 mm off, the track turned suspect and the robot was
    lost for good. One LED puts the centre on a circle of led_spacing / 2 about it: the point
    of it nearest the believed centre is taken, and the heading points along it."""
    from simrobots.camera import led_positions

    cfg = TrackConfig()
    dt = 1 / 30
    tm = TrackManager(cfg)
    for k in range(4):  # at rest, all three LEDs
        tm.step(k * dt, blobs([[0.1, 0.2, 0.5]]))
    rate = -4.9  # rad/s, on the spot
    for k in range(4, 4 + 12):  # 12 frames: 1.96 rad, R alone
        th = 0.5 + rate * (k - 3) * dt
        R = led_positions(np.array([[0.1, 0.2, th]]))[0, 0]
        _, _, lost, used = tm.step(k * dt, R[None])
        assert lost.size == 0 and used.all() and tm.partial[0]
        assert np.linalg.norm(tm.pos[0] - [0.1, 0.2]) < 1e-9, (k, tm.pos[0])
        assert abs(wrap_angle(tm.theta[0] - th)) < 1e-9
    # driving straight with R alone, the centre follows the prediction as before
    tm2 = TrackManager(cfg)
    for k in range(6):
        tm2.step(k * dt, blobs([[0.1 * k * dt, 0.0, 0.0]]))
    for k in range(6, 12):
        R = led_positions(np.array([[0.1 * k * dt, 0.0, 0.0]]))[0, 0]
        tm2.step(k * dt, R[None])
        np.testing.assert_allclose(tm2.pos[0], [0.1 * k * dt, 0.0], atol=1e-9)
        assert abs(tm2.theta[0]) < 1e-9
