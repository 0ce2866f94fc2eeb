"""The tracker on frames as a lab camera makes them (simrobots' realistic profile).

LED bloom and saturation, +-30 % brightness spread and fall-off with viewing angle, motion blur over
8 ms, light from a window, vignetting, static hot spots, shot and read noise, MJPEG at quality 80,
+-3 ms stamp jitter, bursts of 3 dropped frames and a calibration 1 px RMS off. Robots drive loops
at up to 0.13 m/s and ~2.5 rad/s, every fifth turns on the spot (+-2.5 rad/s), every fourth is
occluded for 4-8 frames. After 3 s: >= 99 % of the robot-frames with the right ID (a locked row,
detected in that frame, within 1 cm of the robot), no published row with a wrong ID ever, none
20 mm or 20 degrees off its robot,
position RMS <= 3 mm, heading RMS <= 3 degrees; at 12 robots (14-bit codes) and at 60 (16-bit,
in the arena a 60-robot show scales to); 200 robots all locked within 4 s.
"""

from __future__ import annotations

import math
import time

import numpy as np
import pytest

from simrobots.camera import Occlusion, SimCamera, led_positions
from simrobots.camera_effects import realistic
from swarmstage.bench.tracker import fleet_trajectories, scaled_camera, spin_in_place
from swarmstage.config import load_arena
from tracker.camera_model import CameraModel
from tracker.ledcode import codes_as_arrays, generate_codebook
from tracker.tracker import Tracker

FPS = 30.0
BIT = 1.0 / 15.0
BURST = (150, 151, 152)  # a burst of 3 dropped frames for sure (the profile adds random ones)


def run_scenario(
    n: int,
    seconds: float,
    *,
    length: int | None,
    seed: int,
    scale: float = 1.0,
    until_locked: bool = False,
):
    """Render and track; returns per-frame (frame, stamp, truth, in view, TrackedPoses), the
    camera, the tracker, the poses and the frame times. ``until_locked``: stop at the first
    frame in which every robot's ID is published."""
    camera = scaled_camera(load_arena().camera, scale)
    model = CameraModel(camera)
    t = np.arange(int(round(seconds * FPS))) / FPS
    poses = fleet_trajectories(n, t, seed=seed, radius=0.097, v_max=0.1298, extent=0.55 * scale)
    poses = spin_in_place(poses, t, range(0, n, 5))
    codes = generate_codebook(n, length=length)
    occlusions = [
        Occlusion(i, 3.5 + 0.3 * (i % 5), 3.5 + 0.3 * (i % 5) + (4 + i % 5) / FPS)
        for i in range(1, n, 4)
    ]
    cam = SimCamera(
        model,
        codes_as_arrays(codes),
        BIT,
        seed=seed + 2,
        profile=realistic(),
        occlusions=occlusions,
        drop_frames=BURST,
    )
    trk = Tracker(model, codes, list(range(1, n + 1)), BIT, fps=FPS, exposure=0.008)
    rows = []
    for k in range(t.size):
        frame = cam.capture(poses[k], t[k], k)
        if frame is None:
            continue
        out = trk.process(frame)
        in_view = cam.in_view(poses[k], t[k])[:, :2].all(axis=1)  # R and F not occluded
        rows.append((k, frame.stamp, poses[k], in_view, out))
        if until_locked and out.locked.sum() == n:
            break
    return rows, cam, trk, poses, t


def figures(rows, n: int, after: float = 3.0) -> dict[str, float]:
    right = total = wrong = 0
    pos_err, head_err = [], []
    worst_mm = worst_deg = 0.0  # the worst published row detected in its frame, after `after`
    lock = None
    for k, _stamp, truth, in_view, out in rows:
        ids, pp = out.published()
        if lock is None and len(set(ids.tolist())) == n:
            lock = k / FPS
        for rid, pose in zip(ids, pp, strict=True):
            d = np.linalg.norm(truth[:, :2] - pose[:2], axis=1)
            # a row is wrong when its pose is nearer another robot, or off its own robot
            if np.argmin(d) != rid - 1 or d[rid - 1] > 0.045:
                wrong += 1
        if k / FPS < after:
            continue
        det = out.locked & (out.age == 0)
        for rid, pose in zip(out.ids[det], out.poses[det], strict=True):
            worst_mm = max(worst_mm, 1e3 * float(np.linalg.norm(pose[:2] - truth[rid - 1, :2])))
            dh = np.angle(np.exp(1j * (pose[2] - truth[rid - 1, 2])))
            worst_deg = max(worst_deg, abs(float(np.degrees(dh))))
        row_of = {int(i): j for j, i in enumerate(out.ids) if out.locked[j] and out.age[j] == 0}
        for i in np.flatnonzero(in_view):
            total += 1
            j = row_of.get(i + 1)
            if j is None:
                continue
            e = np.linalg.norm(out.poses[j, :2] - truth[i, :2])
            if e < 0.01:
                right += 1
                pos_err.append(e)
                head_err.append(np.angle(np.exp(1j * (out.poses[j, 2] - truth[i, 2]))))
    return {
        "right": right / max(total, 1),
        "wrong": wrong,
        "pos_rms_mm": 1e3 * float(np.sqrt(np.mean(np.square(pos_err)))) if pos_err else 0.0,
        "head_rms_deg": float(np.degrees(np.sqrt(np.mean(np.square(head_err)))))
        if pos_err
        else 0.0,
        "lock_s": lock,
        "worst_mm": worst_mm,
        "worst_deg": worst_deg,
    }


@pytest.fixture(scope="module")
def twelve():
    return run_scenario(12, 8.0, length=14, seed=1)


def test_scenario_is_as_specified(twelve):
    rows, cam, trk, poses, t = twelve
    dt = np.diff(t)
    speed = np.linalg.norm(np.diff(poses[:, :, :2], axis=0), axis=2) / dt[:, None]
    turn = np.abs(np.angle(np.exp(1j * np.diff(poses[:, :, 2], axis=0)))) / dt[:, None]
    assert 0.125 < speed.max() <= 0.13 and 2.4 < turn.max() <= 2.51
    spinners = np.flatnonzero(speed.max(axis=0) < 1e-9)
    assert spinners.tolist() == [0, 5, 10] and np.all(turn[:, spinners] > 2.4)
    assert len(generate_codebook(12, length=14)[0]) == 14
    frames = [r[0] for r in rows]
    assert not set(BURST) & set(frames)  # the burst never arrived
    assert cam.dropped >= 3 and len(rows) == t.size - cam.dropped
    stamps = np.array([r[1] for r in rows])
    jitter = stamps - np.array(frames) / FPS
    assert np.abs(jitter).max() <= 0.003 and np.abs(jitter).max() > 0.002
    assert cam.profile.jpeg_quality == 80 and cam.profile.hot_spots >= 3
    d = np.linalg.norm(poses[:, :, None, :2] - poses[:, None, :, :2], axis=3)
    d[:, np.arange(12), np.arange(12)] = np.inf
    assert d.min() > 0.1  # robots never overlap: 9 cm across


def test_twelve_robots_14_bit_codes(twelve):
    rows, cam, trk, poses, t = twelve
    f = figures(rows, 12)
    print(
        f"\n12 robots: right-ID {f['right']:.4f}, wrong rows {f['wrong']}, position RMS "
        f"{f['pos_rms_mm']:.2f} mm, heading RMS {f['head_rms_deg']:.2f} deg, all locked at "
        f"{f['lock_s']:.2f} s, {trk.stray_blobs / trk.frames:.1f} stray blobs per frame"
    )
    assert f["right"] >= 0.99
    assert f["wrong"] == 0
    assert f["pos_rms_mm"] <= 3.0
    assert f["head_rms_deg"] <= 3.0
    assert f["lock_s"] < 3.0
    # issue 17: no published row 20 mm or 20 degrees off (two rows 25-30 mm off beside a
    # reflection, a robot reported backwards for 4 frames had been seen)
    assert f["worst_mm"] <= 20.0 and f["worst_deg"] <= 20.0, f


def test_hot_spots_are_learned_and_never_robots(twelve):
    rows, cam, trk, poses, t = twelve
    # the renderer's hot spots, where the tracker's calibration puts them
    truth = cam.model.pixels_to_arena(cam._realistic.hot_spot_centres)
    learned = trk.hot_spots.spots
    near = np.min(np.linalg.norm(learned[:, None] - truth[None], axis=2), axis=0)
    # every hot spot bright enough to make a blob is learned (the faint one may not be)
    assert np.sum(near < 0.005) >= truth.shape[0] - 1
    assert trk.counters.hot_blobs > 0
    last = rows[-1][4]
    assert (last.ids == -1).sum() == 0  # no track without an ID: no phantom robot
    assert sorted(last.ids[last.locked].tolist()) == list(range(1, 13))


def test_age_and_valid_are_honest_about_coasting(twelve):
    """An occluded robot's row coasts: age > 0 (the time since its last detection), valid,
    pose predicted; a detection brings age back to exactly 0. After the dropped burst the next
    frame's ages are measured from the last frame that arrived."""
    rows, cam, trk, poses, t = twelve
    occluded = {o.robot: o for o in cam.occlusions}
    coasting = 0
    for k, _stamp, truth, _in_view, out in rows:
        for i, o in occluded.items():
            sel = out.ids == i + 1
            if not sel.any():
                continue
            age, valid = float(out.age[sel][0]), bool(out.valid[sel][0])
            if o.t_start + 1e-9 < k / FPS < o.t_end - 1e-9:
                assert age > 0 and valid  # coasting, not lost
                coasting += 1
                assert np.linalg.norm(out.poses[sel][0, :2] - truth[i, :2]) < 0.01
    assert coasting >= 12
    after = next(r for r in rows if r[0] > BURST[-1])
    before = max(r for r in rows if r[0] < BURST[0])
    seen = after[4].age == 0
    assert seen.sum() >= 10  # the robots are detected again in the first frame after
    assert np.all(after[4].age[~seen] > after[1] - before[1] - 1e-9)


def test_sixty_robots_16_bit_codes():
    scale = math.sqrt(60 / 10)  # the arena (and sensor) a 60-robot show is scaled to
    rows, cam, trk, poses, t = run_scenario(60, 6.0, length=None, seed=2, scale=scale)
    assert len(generate_codebook(60)[0]) == 16
    f = figures(rows, 60)
    print(
        f"\n60 robots: right-ID {f['right']:.4f}, wrong rows {f['wrong']}, position RMS "
        f"{f['pos_rms_mm']:.2f} mm, heading RMS {f['head_rms_deg']:.2f} deg, all locked at "
        f"{f['lock_s']:.2f} s"
    )
    assert f["right"] >= 0.99
    assert f["wrong"] == 0
    assert f["pos_rms_mm"] <= 3.0
    assert f["head_rms_deg"] <= 3.0
    assert f["worst_mm"] <= 20.0 and f["worst_deg"] <= 20.0, f


def test_thirty_robots():
    """30 robots (16-bit codes) in the arena a 30-robot show scales to: the same bars."""
    scale = math.sqrt(30 / 10)
    rows, cam, trk, poses, t = run_scenario(30, 6.0, length=None, seed=2, scale=scale)
    f = figures(rows, 30)
    print(f"\n30 robots: {f}")
    assert f["right"] >= 0.99 and f["wrong"] == 0
    assert f["worst_mm"] <= 20.0 and f["worst_deg"] <= 20.0, f


@pytest.mark.slow
def test_two_hundred_robots_all_locked_within_4_s(campaign):
    """200 robots on a 6.7 m arena seen by a 5724 x 4579 sensor (same pixels per metre). About
    a minute (26 Mpx frames): only with --campaign."""
    if not campaign:
        pytest.skip("campaign only (--campaign): ~1 min of 26 Mpx frames")
    t0 = time.perf_counter()
    scale = math.sqrt(200 / 10)
    rows, cam, trk, poses, t = run_scenario(
        200, 4.0, length=None, seed=3, scale=scale, until_locked=True
    )
    f = figures(rows, 200, after=4.0)
    print(
        f"\n200 robots ({cam.width}x{cam.height} px): all locked at {f['lock_s']:.2f} s, "
        f"wrong rows {f['wrong']} ({time.perf_counter() - t0:.0f} s wall)"
    )
    assert f["lock_s"] is not None and f["lock_s"] <= 4.0
    assert f["wrong"] == 0


@pytest.mark.slow
def test_campaign_twelve_robots(campaign):
    """The 12-robot figures over more seeds (trajectories, phases, drifts, noise, hot spots,
    calibration error). Long: only with --campaign."""
    if not campaign:
        pytest.skip("campaign only (--campaign)")
    worst = 1.0
    for seed in range(10, 20):
        rows, cam, trk, poses, t = run_scenario(12, 8.0, length=14, seed=seed)
        f = figures(rows, 12)
        print(f"\nseed {seed}: {f}")
        worst = min(worst, f["right"])
        assert f["wrong"] == 0 and f["pos_rms_mm"] <= 3.0 and f["head_rms_deg"] <= 3.0
    assert worst >= 0.98


def test_robot_put_down_is_anonymous_at_once_then_identified():
    """A robot placed in the arena mid-run is a robot-shaped detection in the first frame its
    R/F pair is seen -- TrackedPoses.anonymous, at its pose -- while its ID is decoded; once its
    ID is locked it leaves the anonymous set. Locked robots are never anonymous."""
    model = CameraModel(load_arena().camera)
    n = 6
    t = np.arange(90) / FPS
    poses = fleet_trajectories(n, t, seed=4, extent=0.4, v_max=0.08)
    put_down = 30
    poses[:put_down, 2] = np.nan  # robot 2 is not in the arena yet
    codes = generate_codebook(n)
    cam = SimCamera(model, codes_as_arrays(codes), BIT, seed=5, profile=realistic())
    trk = Tracker(model, codes, list(range(1, n + 1)), BIT, fps=FPS, exposure=0.008)
    first_seen = locked_at = None
    pending = anonymous = 0
    for k in range(t.size):
        frame = cam.capture(poses[k], t[k], k)
        if frame is None:
            continue
        out = trk.process(frame)
        anon = out.anonymous
        assert anon.shape[1] == 3
        others = np.delete(poses[k], 2, axis=0)
        if k > 60:  # the others are locked: none of them is anonymous
            assert np.all(np.min(np.linalg.norm(anon[:, None, :2] - others[None, :, :2], axis=2),
                                 axis=1) > 0.05)  # fmt: skip
        locked = 3 in out.ids[out.locked].tolist()
        if k >= put_down and first_seen is None:
            d = np.linalg.norm(anon[:, :2] - poses[k, 2, :2], axis=1) if len(anon) else [1.0]
            if np.min(d) < 0.005:
                first_seen = k
        if locked and locked_at is None:
            locked_at = k
        if locked:
            d = np.linalg.norm(anon[:, :2] - poses[k, 2, :2], axis=1)
            assert d.size == 0 or d.min() > 0.05
        elif first_seen is not None and k > first_seen:
            d = np.linalg.norm(anon[:, :2] - poses[k, 2, :2], axis=1)
            pending += 1
            anonymous += int(d.size > 0 and d.min() < 0.005)  # anonymous until identified
    print(
        f"\nput down at frame {put_down}: anonymous from {first_seen}, locked at {locked_at}, "
        f"anonymous in {anonymous} of {pending} frames before"
    )
    assert first_seen is not None and first_seen <= put_down + 1
    assert locked_at is not None and locked_at > first_seen
    assert anonymous >= 0.9 * pending and pending >= 10


def test_pair_without_c_is_anonymous_with_its_axis():
    """A robot whose C LED is never seen (R/F only, no track can be born: front and back are
    unknown) is still anonymous, with theta along the R/F axis (mod pi)."""
    model = CameraModel(load_arena().camera)
    codes = generate_codebook(3)
    pose = np.array([[0.2, -0.1, 0.6], [np.nan] * 3, [np.nan] * 3])
    cam = SimCamera(model, codes_as_arrays(codes), BIT, seed=1, profile=realistic(),
                    occlusions=[Occlusion(0, 0.0, 10.0, leds="C")])  # fmt: skip
    trk = Tracker(model, codes, [1, 2, 3], BIT, fps=FPS, exposure=0.008)
    seen = 0
    for k in range(20):
        frame = cam.capture(pose, k / FPS, k)
        if frame is None:
            continue
        out = trk.process(frame)
        assert out.ids.size == 0  # no track
        assert len(out.anonymous) == 1
        a = out.anonymous[0]
        assert np.linalg.norm(a[:2] - pose[0, :2]) < 0.004
        assert abs(np.sin(a[2] - pose[0, 2])) < 0.03
        seen += 1
    assert seen >= 15
    leds = led_positions(pose[:1])[0]
    assert np.linalg.norm(leds[0] - leds[1]) == pytest.approx(0.036)
