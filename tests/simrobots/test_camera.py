import dataclasses

import cv2
import numpy as np
import pytest

from simrobots.camera import LED_C, LED_F, LED_R, Occlusion, Reflection, SimCamera, led_positions
from swarmstage.config import load_arena
from tracker.camera_model import CameraModel
from tracker.ledcode import codes_as_arrays, generate_codebook

BIT = 1 / 15


@pytest.fixture(scope="module")
def model():
    return CameraModel(load_arena().camera)


def grid_poses(n_side=6, seed=0):
    rng = np.random.default_rng(seed)
    g = np.linspace(-0.65, 0.65, n_side)
    xy = np.stack(np.meshgrid(g, g), -1).reshape(-1, 2)
    xy += rng.uniform(-0.01, 0.01, xy.shape)
    return np.column_stack([xy, rng.uniform(-np.pi, np.pi, len(xy))])


def spot_centroids(img, level):
    """Intensity-weighted centroids (weights = grey level) of the connected spots above level."""
    n, lab, stats, _ = cv2.connectedComponentsWithStats((img > level).astype(np.uint8), 8)
    out = []
    for i in range(1, n):
        x, y, w, h, _ = stats[i]
        wgt = np.where(lab[y : y + h, x : x + w] == i, img[y : y + h, x : x + w], 0).astype(float)
        vv, uu = np.mgrid[y : y + h, x : x + w]
        out.append([(wgt * uu).sum() / wgt.sum(), (wgt * vv).sum() / wgt.sum()])
    return np.array(out).reshape(-1, 2)


def test_led_layout_in_the_body_frame():
    leds = led_positions(np.array([[0.1, 0.2, 0.0], [0.0, 0.0, np.pi / 2]]))
    assert leds.shape == (2, 3, 2)
    np.testing.assert_allclose(leds[0], [[0.082, 0.2], [0.118, 0.2], [0.082, 0.215]], atol=1e-12)
    # heading +90 deg: forward is +y, left is -x
    np.testing.assert_allclose(leds[1], [[0, -0.018], [0, 0.018], [-0.015, -0.018]], atol=1e-12)
    mid = 0.5 * (leds[:, LED_R] + leds[:, LED_F])
    np.testing.assert_allclose(mid, [[0.1, 0.2], [0.0, 0.0]], atol=1e-12)


@pytest.mark.parametrize("radius", [1.5, 2.5])
def test_spot_centroids_land_on_the_projected_truth(model, radius):
    poses = grid_poses()
    codes = codes_as_arrays(generate_codebook(len(poses)))
    cam = SimCamera(model, codes, BIT, seed=1, noise_sigma=0.0, background=0.0,
                    led_spot_radius_px=radius)  # fmt: skip
    errs = []
    for t in (0.0, 0.21, 0.43):
        img = cam.render(poses, t)
        assert img.dtype == np.uint8 and img.shape == (1024, 1280)
        assert img.max() == 255  # saturated cores
        truth, ids = cam.spot_centres(poses, t)
        found = spot_centroids(img, 10)
        assert len(found) == len(truth)  # every lit LED is one spot
        d = np.linalg.norm(found[:, None] - truth[None], axis=2)
        assert np.all(np.sort(d, axis=1)[:, 1] > 5)  # unambiguous nearest truth
        errs.append(d.min(axis=1))
    errs = np.concatenate(errs)
    assert errs.max() < 0.05  # px
    # half-intensity radius: the area above 127.5 is a disc of about that radius
    lone = cam.render_spots(np.array([[300.3, 400.7]]), radius, cam.led_gain)
    assert np.count_nonzero(lone > 127) == pytest.approx(np.pi * radius**2, rel=0.25)


def test_blink_timing_follows_code_phase_and_drift(model):
    n = 12
    codes = codes_as_arrays(generate_codebook(n))
    L = codes.shape[1]
    cam = SimCamera(model, codes, BIT, seed=5)
    assert cam.phase.shape == (n,) and cam.drift.shape == (n,)
    assert np.all((cam.phase >= 0) & (cam.phase < L * BIT))
    assert np.all(np.abs(cam.drift) <= 0.01) and np.abs(cam.drift).max() > 0.005
    assert len(set(np.round(cam.phase, 9))) == n  # every robot its own phase
    again = SimCamera(model, codes, BIT, seed=5)
    assert np.array_equal(again.phase, cam.phase) and np.array_equal(again.drift, cam.drift)
    assert not np.array_equal(SimCamera(model, codes, BIT, seed=6).phase, cam.phase)
    for t in np.linspace(0.0, 300.0, 97):
        k = np.floor((t * (1 + cam.drift) + cam.phase) / BIT).astype(int) % L
        assert np.array_equal(cam.bit_index(t), k)
        on = cam.led_on(t)
        assert on[:, LED_R].all() and on[:, LED_F].all()
        assert np.array_equal(on[:, LED_C], codes[np.arange(n), k] == 1)
    # drift: after 300 s a robot running 1 % fast is 3 s = 45 bits ahead of a nominal clock
    fast = SimCamera(model, codes[:2], BIT, phase=[0.0, 0.0], drift=[0.01, 0.0])
    t = 300.0 + 0.5 * BIT
    assert (fast.bit_index(t) - fast.bit_index(0.5 * BIT)).tolist() == [
        int(np.floor(t * 1.01 / BIT)) % L, int(np.floor(t / BIT)) % L,
    ]  # fmt: skip
    # the rendered frames show the code: C is bright exactly when its bit is 1
    poses = grid_poses(4)[:n]
    noiseless = SimCamera(model, codes, BIT, seed=5, noise_sigma=0.0)
    for t in np.arange(0, 2 * L * BIT, BIT / 2):
        img = noiseless.render(poses, t)
        c_px = noiseless.model.arena_to_pixels(led_positions(poses)[:, LED_C])
        lit = img[np.rint(c_px[:, 1]).astype(int), np.rint(c_px[:, 0]).astype(int)] > 200
        assert np.array_equal(lit, codes[np.arange(n), noiseless.bit_index(t)] == 1)


def test_absent_occluded_reflections_dropped(model):
    codes = codes_as_arrays(generate_codebook(3))
    poses = np.array([[0.0, 0.0, 0.0], [np.nan, np.nan, np.nan], [0.3, 0.3, 1.0]])
    occ = Occlusion(robot=2, t_start=1.0, t_end=2.0, leds="RF")
    refl = [
        Reflection((-0.5, 0.4)),  # static, always
        Reflection((0.5, -0.5), t_start=1.0, t_end=3.0, velocity=(-0.1, 0.0)),  # moving
    ]
    cam = SimCamera(model, codes, BIT, seed=0, noise_sigma=0.0, occlusions=[occ],
                    reflections=refl, drop_frames=[7])  # fmt: skip
    _, ids = cam.spot_centres(poses, 0.5)
    assert 1 not in ids[:, 0]  # NaN pose: absent
    assert {(2, LED_R), (2, LED_F)} <= set(map(tuple, ids.tolist()))
    _, ids = cam.spot_centres(poses, 1.5)
    assert not {(2, LED_R), (2, LED_F)} & set(map(tuple, ids.tolist()))  # occluded
    assert (0, LED_R) in set(map(tuple, ids.tolist()))
    # reflections: the static one always, the moving one 0.1 m/s to -x inside its window
    uv, _, _ = cam.reflection_centres(0.5)
    assert len(uv) == 1
    uv, _, _ = cam.reflection_centres(2.0)
    np.testing.assert_allclose(uv[1], model.arena_to_pixels(np.array([[0.4, -0.5]]))[0])
    img = cam.render(poses, 2.0)
    found = spot_centroids(img, 10)
    assert np.min(np.linalg.norm(found - uv[1], axis=1)) < 0.05
    assert cam.render(poses, 2.0, index=7) is None and cam.capture(poses, 2.0, 7) is None
    f = cam.capture(poses, 2.0, 8)
    assert f.index == 8 and f.stamp == 2.0 and np.array_equal(f.image, img)
    # random drops at the given rate, reproducibly
    lossy = SimCamera(model, codes, BIT, seed=3, drop_probability=0.3, noise_sigma=0.0)
    dropped = [lossy.render(poses, k / 30, index=k) is None for k in range(300)]
    assert 60 < sum(dropped) < 120 and lossy.dropped == sum(dropped)


def test_sensor_noise_statistics(model):
    cam = SimCamera(model, np.zeros((0, 12), np.uint8), BIT, seed=0, noise_sigma=3.0,
                    background=20.0)  # fmt: skip
    img = cam.render(np.zeros((0, 3)), 0.0).astype(float)
    assert img.mean() == pytest.approx(20.0, abs=0.05)
    assert img.std() == pytest.approx(3.0, rel=0.03)
    assert not np.array_equal(cam.render(np.zeros((0, 3)), 0.0), img.astype(np.uint8))


@pytest.mark.parametrize("n", [10, 100])
def test_render_gives_a_sensor_frame_with_every_robot_lit(model, n):
    codes = codes_as_arrays(generate_codebook(n))
    rng = np.random.default_rng(0)
    poses = np.column_stack([rng.uniform(-0.7, 0.7, (n, 2)), rng.uniform(-3, 3, n)])
    cam = SimCamera(model, codes, BIT, seed=0)
    cam.render(poses, 0.0)
    # the render time per frame is `swarmstage bench`'s (tracker section, render_ms); here the
    # frame itself: the sensor's size, and n robots' lit LEDs above the background
    frame = cam.render(poses, 1 / 30)
    assert frame.shape == (1024, 1280) and frame.dtype == np.uint8
    assert int((frame > 200).sum()) >= n


def test_bad_arguments(model):
    with pytest.raises(ValueError, match=r"\(n, L\) array of 0/1"):
        SimCamera(model, np.array([[0, 2]]), BIT)
    with pytest.raises(ValueError, match="bit_period"):
        SimCamera(model, np.zeros((1, 4), np.uint8), 0.0)
    with pytest.raises(ValueError, match="bad occlusion"):
        SimCamera(model, np.zeros((1, 4), np.uint8), BIT, occlusions=[Occlusion(3, 0, 1)])


def test_from_config_and_render_frames_to_a_recording(tmp_path):
    from simrobots.recording import render_frames, write_recording
    from swarmstage.config import load_fleet
    from tracker.frames import RecordingSource

    fleet = load_fleet()
    cam = SimCamera.from_config(load_arena().camera, fleet, seed=2, drop_frames=[3])
    assert cam.n == 10 and cam.code_length == len(fleet.robots[0].code)
    T = 8
    poses = np.repeat(grid_poses(4)[None, :10], T, axis=0)
    poses[:, :, 0] += np.linspace(0, 0.05, T)[:, None]  # driving right
    stamps = np.arange(T) / 30
    path = write_recording(tmp_path / "sim", render_frames(cam, poses, stamps), video=True)
    src = RecordingSource(path)
    back = list(src)
    assert [f.index for f in back] == [0, 1, 2, 4, 5, 6, 7]  # frame 3 dropped
    assert [f.stamp for f in back] == [stamps[i] for i in (0, 1, 2, 4, 5, 6, 7)]
    with pytest.raises(ValueError, match=r"\(T, n, 3\)"):
        list(render_frames(cam, poses[0], stamps))


def test_poses_of_the_wrong_shape_are_rejected(model):
    cam = SimCamera(model, codes_as_arrays(generate_codebook(3)), BIT)
    with pytest.raises(ValueError, match=r"poses must be \(3, 3\) \[x, y, theta\], got \(2, 3\)"):
        cam.render(np.zeros((2, 3)), 0.0)


def test_led_brightness_jitter(model):
    codes = codes_as_arrays(generate_codebook(36))
    poses = grid_poses()
    flat = SimCamera(model, codes, BIT, seed=4, noise_sigma=0.0, background=0.0)
    jit = SimCamera(model, codes, BIT, seed=4, noise_sigma=0.0, background=0.0,
                    led_gain_jitter=0.5)  # fmt: skip
    assert np.array_equal(flat.phase, jit.phase)  # the jitter draw does not move the clocks
    assert np.all(np.abs(jit.led_gains / jit.led_gain - 1) <= 0.5)
    assert np.ptp(jit.led_gains) > 0.5 * jit.led_gain
    a, b = flat.render(poses, 0.3), jit.render(poses, 0.3)
    # spots keep their centres, only their size changes with the brightness
    truth, _ = jit.spot_centres(poses, 0.3)
    found = spot_centroids(b, 10)
    assert len(found) == len(truth)
    assert np.max(np.min(np.linalg.norm(found[:, None] - truth[None], axis=2), axis=1)) < 0.05
    assert np.count_nonzero(a > 127) != np.count_nonzero(b > 127)


def test_noise_bank_keeps_the_noise_statistics_and_varies_per_frame():
    from swarmstage.config import load_arena
    from swarmstage.stack import fleet_for

    camera = load_arena().camera
    cam = SimCamera.from_config(camera, fleet_for(3), seed=4, noise_bank=4, noise_sigma=3.0)
    nothing = np.full((3, 3), np.nan)  # no robot in view: background + noise only
    a = cam.render(nothing, 0.0).astype(np.float64)
    b = cam.render(nothing, 1 / 30).astype(np.float64)
    assert a.mean() == pytest.approx(8.0, abs=0.05)
    assert a.std() == pytest.approx(3.0, rel=0.05)
    assert np.mean(a != b) > 0.5  # a different noise field every frame
    with pytest.raises(ValueError, match="noise_bank"):
        SimCamera.from_config(camera, fleet_for(3), noise_bank=-1)


# ---------------------------------------------------------------------- camera profiles


def test_profiles_ideal_and_realistic():
    from simrobots.camera_effects import CameraProfile, ideal, profile_named, realistic

    i, r = ideal(), realistic()
    assert i == CameraProfile() and i.is_ideal and not r.is_ideal
    # the ideal profile is the camera SimCamera always was
    assert (i.led_spot_radius_px, i.led_peak_exposure, i.read_noise_grey) == (2.5, 12.0, 2.0)
    assert (i.dark_level_grey, i.led_brightness_spread, i.noise_bank_frames) == (8.0, 0.0, 0)
    assert i.calibration_error_px == 0 and i.stamp_jitter_s == 0 and i.jpeg_quality == 0
    assert r.exposure_s == 0.008 and r.jpeg_quality == 80 and r.led_brightness_spread == 0.3
    assert r.stamp_jitter_s == 0.003 and r.drop_burst_frames == 3 and r.calibration_error_px == 1
    assert r.bloom_fraction > 0 and r.ambient_window_grey > 0 and r.hot_spots >= 3
    assert profile_named("realistic") == r and profile_named("ideal") == i
    with pytest.raises(ValueError, match="unknown camera profile 'lab': choose ideal or realistic"):
        profile_named("lab")
    with pytest.raises(ValueError, match="jpeg_quality must be in 0..100"):
        CameraProfile(jpeg_quality=101)
    with pytest.raises(ValueError, match="led_brightness_spread"):
        CameraProfile(led_brightness_spread=1.0)


def test_ideal_is_the_default_and_legacy_options_override(model):
    from simrobots.camera_effects import realistic

    codes = codes_as_arrays(generate_codebook(4))
    cam = SimCamera(model, codes, BIT)
    assert cam.profile.is_ideal and cam.render_model is cam.model
    custom = SimCamera(model, codes, BIT, noise_sigma=0.5, led_gain=20.0, background=3.0)
    assert (custom.profile.read_noise_grey, custom.profile.led_peak_exposure) == (0.5, 20.0)
    assert custom.background == 3.0 and custom.noise_sigma == 0.5
    real = SimCamera.from_config(load_arena().camera, _fleet(4), profile=realistic(), seed=1)
    assert real.profile == realistic() and real.render_model is not real.model


def _fleet(n):
    from swarmstage.stack import fleet_for

    return fleet_for(n)


def test_calibration_error_is_one_pixel_rms_and_seeded(model):
    from simrobots.camera_effects import camera_like, perturbed_camera, reprojection_rms_px

    nominal = load_arena().camera
    true = perturbed_camera(nominal, seed=3, rms_px=1.0)
    assert reprojection_rms_px(nominal, true) == pytest.approx(1.0, rel=0.01)
    again = perturbed_camera(nominal, seed=3, rms_px=1.0)
    assert np.array_equal(again.K, true.K) and np.array_equal(again.homography, true.homography)
    other = perturbed_camera(nominal, seed=4, rms_px=1.0)
    assert not np.allclose(other.homography, true.homography)
    # every part is perturbed, and the perturbed camera is still a proper camera
    assert not np.allclose(true.K, nominal.K) and not np.allclose(true.dist, nominal.dist)
    CameraModel(true).check((1.5, 1.5))
    assert reprojection_rms_px(nominal, perturbed_camera(nominal, seed=3, rms_px=0.0)) < 1e-9
    # inside SimCamera: frames are drawn by the perturbed camera, the tracker's model is nominal
    from simrobots.camera_effects import realistic

    cam = SimCamera(model, codes_as_arrays(generate_codebook(3)), BIT, seed=3,
                    profile=realistic())  # fmt: skip
    assert cam.model is model
    assert reprojection_rms_px(camera_like(model), camera_like(cam.render_model)) == pytest.approx(
        1.0, rel=0.01
    )
    poses = grid_poses(2)[:3]
    uv, _ = cam.spot_centres(poses, 0.0)
    nominal_uv = model.arena_to_pixels(led_positions(poses).reshape(-1, 2))
    err = np.min(np.linalg.norm(uv[:, None] - nominal_uv[None], axis=2), axis=1)
    assert 0.05 < np.sqrt(np.mean(err**2)) < 3.0  # LEDs drawn about a pixel off the nominal


@pytest.fixture(scope="module")
def realistic_frame(model):
    from simrobots.camera_effects import realistic

    poses = grid_poses(5, seed=2)
    codes = codes_as_arrays(generate_codebook(len(poses)))
    cam = SimCamera(model, codes, BIT, seed=5, profile=realistic())
    cam.render(poses, 0.0)
    return cam, poses, cam.render(poses, 1 / 30)


def test_realistic_frame_looks_like_a_lab_camera(realistic_frame):
    cam, poses, img = realistic_frame
    rr = cam._realistic
    assert img.dtype == np.uint8 and img.shape == (1024, 1280)
    uv, ids = cam.spot_centres(poses, 1 / 30)
    core = img[np.rint(uv[:, 1]).astype(int), np.rint(uv[:, 0]).astype(int)]
    assert np.median(core) >= 250  # saturated LED cores
    # bloom: 5 px from an LED (away from the others) is well above the background around it
    lone = uv[ids[:, 1] == LED_F]  # F is 24 px from R and C
    halo = np.array([img[int(round(v)), int(round(u + 5))] for u, v in lone])
    far = np.array([img[int(round(v)), int(round(u + 25))] for u, v in lone])
    assert np.median(halo.astype(int) - far) > 15
    # window light: a gentle gradient, tens of grey levels across the image, dark elsewhere
    dark = img.astype(float)
    bg = cv2.blur(cv2.erode(dark, np.ones((25, 25))), (31, 31))
    assert 20 < np.percentile(bg, 99) - np.percentile(bg, 1) < 80
    assert np.percentile(bg, 1) < 15
    # sensor noise and JPEG blocks in the dark areas: jumps across 8x8 block edges are larger
    # than between neighbours inside a block
    flat = dark[100:900, 100:1200]
    d = np.abs(np.diff(flat, axis=1))
    cols = np.arange(d.shape[1]) + 100
    across = d[:, (cols % 8) == 7].mean()
    inside = d[:, (cols % 8) == 3].mean()
    assert across > 1.1 * inside and inside > 0.3
    # static hot spots are bright
    hs = rr.hot_spot_centres
    assert np.all(img[np.rint(hs[:, 1]).astype(int), np.rint(hs[:, 0]).astype(int)] > 60)


def test_mosaic_jpeg_equals_the_whole_frame_jpeg():
    """Baseline JPEG codes every 8x8 block of a grey image on its own: compressing the touched
    blocks as a mosaic gives exactly the pixels the whole-frame JPEG gives them."""
    from simrobots.camera_effects import _jpeg

    rng = np.random.default_rng(0)
    img = np.clip(rng.normal(30, 20, (64, 96)), 0, 255).astype(np.uint8)
    cv2.circle(img, (40, 30), 4, 255, -1)
    whole = _jpeg(img, 80)
    blocks = img.reshape(8, 8, 12, 8).transpose(0, 2, 1, 3).reshape(-1, 8, 8)
    pick = np.array([3, 17, 18, 40, 95])

    class Stub:
        profile = type("P", (), {"jpeg_quality": 80})()

    from simrobots.camera_effects import RealisticRenderer

    out = RealisticRenderer._compress_blocks(Stub(), blocks[pick])
    ref = whole.reshape(8, 8, 12, 8).transpose(0, 2, 1, 3).reshape(-1, 8, 8)[pick]
    assert np.array_equal(out, ref)


def test_brightness_spread_and_fall_off(model):
    from simrobots.camera_effects import realistic

    codes = codes_as_arrays(generate_codebook(36))
    cam = SimCamera(model, codes, BIT, seed=4, profile=realistic())
    spread = cam.led_gains / cam.led_gain - 1
    assert np.all(np.abs(spread) <= 0.3) and np.ptp(spread) > 0.45
    again = SimCamera(model, codes, BIT, seed=4, profile=realistic())
    assert np.array_equal(again.led_gains, cam.led_gains)  # fixed per LED (seeded)
    # the same LED at the centre and in a corner: seen at an angle and vignetted, it is dimmer
    prof = dataclasses.replace(realistic(), hot_spots=0)
    one = SimCamera(model, codes[:1], BIT, seed=4, profile=prof, drift=[0.0])
    core = []
    for xy in ([0.0, 0.0], [0.68, -0.68]):
        pose = np.array([[*xy, 0.3]])
        img = one.render(pose, 0.0)
        uv, _ = one.spot_centres(pose, 0.0)
        n = 0
        for u, v in np.rint(uv).astype(int):
            n += int(np.count_nonzero(img[v - 4 : v + 5, u - 4 : u + 5] >= 250))
        core.append(n)  # a dimmer LED: a smaller saturated disc
    assert core[1] < 0.8 * core[0]


def test_motion_blur_stretches_the_spots_along_the_motion(model):
    from simrobots.camera_effects import realistic
    from tracker.detect import detect_blobs

    prof = dataclasses.replace(realistic(), hot_spots=0, calibration_error_px=0.0)
    cam = SimCamera(model, codes_as_arrays(generate_codebook(1)), BIT, seed=1, profile=prof)
    pose = np.array([[0.1, 0.1, 0.0]])
    still = detect_blobs(cam.render(pose, 0.0, pose_rate=np.zeros((1, 3))))
    fast = detect_blobs(cam.render(pose, 0.0, pose_rate=np.array([[0.5, 0.0, 0.0]])))
    # a robot at 0.5 m/s moves 4 mm = 2.6 px during 8 ms: along x (u) the spots grow
    assert fast.cov[:, 0].mean() > still.cov[:, 0].mean() + 0.3
    assert abs(fast.cov[:, 1].mean() - still.cov[:, 1].mean()) < 0.3
    np.testing.assert_allclose(np.sort(fast.uv[:, 0]), np.sort(still.uv[:, 0]), atol=0.3)
    # without a pose rate the motion comes from the previous call's poses
    cam.render(pose, 1.0)
    moved = pose + [[0.5 / 30, 0.0, 0.0]]
    implicit = detect_blobs(cam.render(moved, 1.0 + 1 / 30))
    assert implicit.cov[:, 0].mean() > still.cov[:, 0].mean() + 0.3


def test_stamp_jitter_and_bursts_of_dropped_frames(model):
    from simrobots.camera_effects import realistic

    prof = dataclasses.replace(realistic(), drop_burst_per_frame=0.02)
    cam = SimCamera(model, codes_as_arrays(generate_codebook(2)), BIT, seed=2, profile=prof)
    poses = np.array([[0.0, 0.0, 0.0], [0.2, 0.2, 1.0]])
    got = [cam.capture(poses, k / 30, k) for k in range(600)]
    kept = [f for f in got if f is not None]
    jitter = np.array([f.stamp - f.index / 30 for f in kept])
    assert np.abs(jitter).max() <= 0.003 and jitter.std() > 0.0015
    assert np.all(np.diff([f.stamp for f in kept]) > 0)
    lost = np.flatnonzero([f is None for f in got])
    runs = np.split(lost, np.flatnonzero(np.diff(lost) > 1) + 1)
    assert len(runs) >= 3 and all(len(r) % 3 == 0 for r in runs)  # whole bursts of 3
    assert cam.dropped == lost.size
    ideal_cam = SimCamera(model, codes_as_arrays(generate_codebook(2)), BIT, seed=2)
    assert ideal_cam.capture(poses, 0.2, 6).stamp == 0.2  # the ideal camera's stamps are exact


def test_realistic_recording_of_jpeg_frames_round_trip(model, tmp_path):
    from simrobots.camera_effects import realistic
    from simrobots.recording import render_frames, write_recording
    from tracker.frames import RecordingSource, jpg_name

    cam = SimCamera(model, codes_as_arrays(generate_codebook(4)), BIT, seed=6,
                    profile=realistic(), drop_frames=[2])  # fmt: skip
    poses = np.repeat(grid_poses(2)[None, :4], 6, axis=0)
    stamps = np.arange(6) / 30
    frames = list(render_frames(cam, poses, stamps))
    path = write_recording(tmp_path / "jpg", frames, jpeg_quality=95)
    assert (path / jpg_name(0)).is_file() and not (path / jpg_name(2)).exists()
    back = list(RecordingSource(path))
    assert [f.index for f in back] == [f.index for f in frames] == [0, 1, 3, 4, 5]
    assert [f.stamp for f in back] == [f.stamp for f in frames]  # jittered stamps kept exactly
    for a, b in zip(frames, back, strict=True):
        assert np.abs(a.image.astype(int) - b.image).mean() < 1.0  # JPEG q95 of JPEG frames
    with pytest.raises(ValueError, match="jpeg_quality"):
        write_recording(tmp_path / "v.mkv", frames, video=True, jpeg_quality=80)


def test_prepared_and_reused_buffers_give_the_frames_rendered_from_scratch(model):
    """The simulator's path (docs/architecture.md section 14): backgrounds laid ahead into three
    reused buffers (SimCamera.prepare, kept: only the changed bands and the last spots redrawn),
    the robots rendered into them in the order prepared, a dropped frame keeping its buffer --
    frame for frame the pixels of a camera that renders every frame into a new array."""
    from collections import deque

    from simrobots.camera_effects import realistic

    codes = codes_as_arrays(generate_codebook(12))
    wall = [np.array([[-0.2, -0.7], [0.3, -0.7], [0.3, -0.6], [-0.2, -0.6]])]
    cams = []
    for _ in range(2):
        cam = SimCamera(model, codes, BIT, seed=3, profile=realistic(), noise_bank=2,
                        drop_frames=[4])  # fmt: skip
        cam.set_scene(wall)
        cams.append(cam)
    scratch, reused = cams
    start = grid_poses(4, seed=1)[:12]
    free = deque(np.empty((model.height, model.width), np.uint8) for _ in range(3))
    ready: deque[np.ndarray] = deque()
    rr = reused._realistic
    updates = []  # the partial redraws (kept buffers), bands they kept
    update = rr._update_background

    def counted(rows, out, old_rows, old_blocks):
        updates.append(int(np.sum(rows == old_rows)))
        update(rows, out, old_rows, old_blocks)

    rr._update_background = counted
    for k in range(12):
        if k % 3 == 0:  # the lockstep wait: lay the next frames' backgrounds
            while free and reused.prepare(free[0], kept=True):
                ready.append(free.popleft())
        poses = start + [0.02 * k, -0.01 * k, 0.15 * k]  # moving and turning
        want = scratch.render(poses, k / 30, index=k)
        buf = (ready or free)[0]
        got = reused.render(poses, k / 30, index=k, out=buf)
        if want is None:
            assert got is None and k == 4
            continue
        assert got is buf and np.array_equal(got, want), k
        free.append((ready if ready and ready[0] is buf else free).popleft())
    # after the first tick every buffer was redrawn in part, about half its bands kept
    assert len(updates) >= 8 and 0.3 < np.mean(updates) / rr.H8 < 0.7
