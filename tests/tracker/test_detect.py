"""Blob detection on synthetic Gaussian LED spots drawn with numpy/OpenCV."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from tracker.detect import DetectorConfig, detect_blobs


def render_spots(uv: np.ndarray, shape=(1024, 1280), sigma=1.6, peak=220.0, background=8.0):
    """Float image with Gaussian spots of the given peak at sub-pixel centres uv (m, 2)."""
    img = np.full(shape, background, dtype=np.float64)
    r = int(np.ceil(5 * sigma))
    yy, xx = np.mgrid[-r : r + 1, -r : r + 1]
    for u, v in uv:
        iu, iv = int(round(u)), int(round(v))
        g = peak * np.exp(-((xx + iu - u) ** 2 + (yy + iv - v) ** 2) / (2 * sigma**2))
        img[iv - r : iv + r + 1, iu - r : iu + r + 1] += g
    return img


def random_centres(rng, m, shape=(1024, 1280), spacing=14.0):
    pts: list[np.ndarray] = []
    while len(pts) < m:
        p = rng.uniform([20, 20], [shape[1] - 20, shape[0] - 20])
        if all(np.hypot(*(p - q)) > spacing for q in pts):
            pts.append(p)
    return np.array(pts)


def match(found: np.ndarray, truth: np.ndarray) -> np.ndarray:
    d = np.linalg.norm(found[:, None, :] - truth[None, :, :], axis=2)
    return truth[np.argmin(d, axis=1)]


@pytest.mark.parametrize("sigma", [1.2, 1.6, 2.2])
def test_noiseless_centroid_error_below_005_px(sigma):
    rng = np.random.default_rng(1)
    truth = random_centres(rng, 150)
    img = np.clip(render_spots(truth, sigma=sigma), 0, 255).round().astype(np.uint8)
    blobs = detect_blobs(img)
    assert len(blobs) == len(truth)
    err = np.linalg.norm(blobs.uv - match(blobs.uv, truth), axis=1)
    assert err.max() < 0.05, f"max centroid error {err.max():.4f} px"


def test_noisy_centroid_error_below_01_px():
    rng = np.random.default_rng(2)
    truth = random_centres(rng, 150)
    img = render_spots(truth, sigma=1.6) + rng.normal(0.0, 3.0, (1024, 1280))
    img = np.clip(img, 0, 255).round().astype(np.uint8)
    blobs = detect_blobs(img)
    assert len(blobs) == len(truth)  # the noise makes no extra blobs
    err = np.linalg.norm(blobs.uv - match(blobs.uv, truth), axis=1)
    assert np.sqrt(np.mean(err**2)) < 0.05
    assert err.max() < 0.1, f"max centroid error {err.max():.4f} px"


def test_saturated_spots_keep_symmetric_centroid():
    truth = np.array([[100.3, 200.7], [400.55, 300.25], [900.9, 800.1]])
    img = np.clip(render_spots(truth, sigma=2.0, peak=600.0), 0, 255).round().astype(np.uint8)
    blobs = detect_blobs(img)
    assert len(blobs) == 3
    assert np.abs(blobs.uv - match(blobs.uv, truth)).max() < 0.05


def test_cv2_drawn_disks_and_filters():
    img = np.zeros((240, 320), np.uint8)
    cv2.circle(img, (50, 60), 3, 255, -1)  # an LED
    cv2.circle(img, (200, 100), 2, 200, -1)  # a dimmer LED
    img[10, 10] = 255  # a hot pixel: area 1, rejected
    cv2.rectangle(img, (100, 150), (160, 200), 255, -1)  # glare: area > max_area, rejected
    blobs = detect_blobs(img, DetectorConfig(threshold=60, min_area=2, max_area=600))
    assert len(blobs) == 2
    order = np.argsort(blobs.uv[:, 0])
    np.testing.assert_allclose(blobs.uv[order], [[50, 60], [200, 100]], atol=1e-9)
    assert blobs.area[order].tolist() == [29, 13]


def test_empty_and_bad_images():
    assert len(detect_blobs(np.zeros((100, 100), np.uint8))) == 0
    with pytest.raises(ValueError, match="uint8"):
        detect_blobs(np.zeros((100, 100), np.float32))
    with pytest.raises(ValueError, match="2-D"):
        detect_blobs(np.zeros((10, 10, 3), np.uint8))
    with pytest.raises(ValueError, match="threshold"):
        DetectorConfig(threshold=300)


def test_a_window_gradient_and_vignetting_make_no_blobs_and_hide_no_led():
    """A fixed grey level fails on a lab's background: light from a window rises to 120 grey
    levels on one side (more than the LEDs' old fixed threshold of 60), vignetting darkens the
    corners. The local level over the background estimate finds every LED and nothing else."""
    rng = np.random.default_rng(3)
    truth = random_centres(rng, 120)
    h, w = 1024, 1280
    vv, uu = np.mgrid[0:h, 0:w]
    ramp = 8.0 + 112.0 * (uu / (w - 1)) ** 1.5
    vignette = 1.0 - 0.35 * ((uu - 640) ** 2 + (vv - 512) ** 2) / (640**2 + 512**2)
    img = render_spots(truth, sigma=1.6, peak=600.0, background=0.0) + ramp * vignette
    img = np.clip(img + rng.normal(0.0, 2.0, img.shape), 0, 255).round().astype(np.uint8)
    assert np.mean(img[:, -100:]) > 60  # the old fixed threshold: the whole side is a "blob"
    blobs = detect_blobs(img)
    assert len(blobs) == len(truth)
    err = np.linalg.norm(blobs.uv - match(blobs.uv, truth), axis=1)
    assert err.max() < 0.15


def test_leds_15_mm_apart_merged_by_bloom_are_split():
    """R and C, 10 px apart, with bloom halos that join them above the level: one component,
    two saturated cores, two blobs at the right places."""
    h, w = 120, 160
    vv, uu = np.mgrid[0:h, 0:w].astype(float)
    img = np.full((h, w), 20.0)
    centres = np.array([[60.3, 50.6], [70.2, 50.9]])
    for u, v in centres:
        r2 = (uu - u) ** 2 + (vv - v) ** 2
        e = 20.0 * np.exp(-r2 / (2 * 1.0**2)) + 0.6 * np.exp(-r2 / (2 * 4.0**2))
        img += 255.0 * -np.expm1(-e) * (1 - img / 255.0)
    img = np.clip(img, 0, 255).round().astype(np.uint8)
    level = 20 + 52
    assert img[51, 65] > level  # the bloom joins the two LEDs
    blobs = detect_blobs(img)
    assert len(blobs) == 2
    np.testing.assert_allclose(np.sort(blobs.uv, axis=0), centres, atol=0.25)
    whole = detect_blobs(img, DetectorConfig(split_area=10**6))  # without splitting: one blob
    assert len(whole) == 1


def test_blob_extent_moments():
    img = np.zeros((100, 120), np.uint8)
    cv2.ellipse(img, (60, 50), (12, 3), 0, 0, 360, 255, -1)  # a streak along u
    b = detect_blobs(img, DetectorConfig(split_area=10**6))
    assert len(b) == 1
    uu, vv, uv = b.cov[0]
    assert uu > 20 * vv / 4 and abs(uv) < 0.5
    assert uu == pytest.approx(12**2 / 4, rel=0.2) and 1.5 < vv < 4.5  # (a pixelated ellipse)
