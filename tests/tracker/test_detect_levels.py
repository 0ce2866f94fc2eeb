"""The detector's background cells and level map against the OpenCV calls they replace.

``estimate_background`` computes the cell means itself (once ``cv2.resize(INTER_AREA)``) and
``level_map`` / ``LevelMap`` the levels (once ``cv2.resize(INTER_LINEAR)`` to a full-size
float32 map, then ``cv2.convertScaleAbs``). The blobs must not change: the cells and levels are
compared with those OpenCV calls grey level for grey level, on realistic frames (simrobots'
realistic profile: the 1280 x 1024 camera and the 3695 x 2956 one of the 200-robot full loop)
and on random and flat images of awkward sizes; and a :class:`BlobDetector` and a tracker
fed by it give exactly the blobs and poses of the OpenCV path on the same frames.
"""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from simrobots.camera import SimCamera
from simrobots.camera_effects import realistic
from swarmstage.bench.tracker import fleet_trajectories, scaled_camera
from swarmstage.config import load_arena
from tracker.camera_model import CameraModel
from tracker.detect import (
    BlobDetector,
    DetectorConfig,
    LevelMap,
    detect_with_level,
    estimate_background,
    level_map,
)
from tracker.ledcode import codes_as_arrays, generate_codebook
from tracker.tracker import Tracker

BIT = 1.0 / 15.0
FULL_LOOP_SCALE = 2.886751345948129  # the 200-robot show's arena (swarmstage sim --show thousand)


def opencv_background(image: np.ndarray, cell: int) -> np.ndarray:
    """The background cells as the detector computed them with OpenCV."""
    h, w = image.shape
    small = cv2.resize(image, (-(-w // cell), -(-h // cell)), interpolation=cv2.INTER_AREA)
    kernel = np.ones((3, 3), np.uint8)
    small = cv2.erode(small.astype(np.float32), kernel, borderType=cv2.BORDER_REPLICATE)
    return cv2.blur(small, (3, 3), borderType=cv2.BORDER_REPLICATE)


def opencv_level(shape: tuple[int, int], bg: np.ndarray, cfg: DetectorConfig) -> np.ndarray:
    """The level map as the detector computed it with OpenCV (a full-size float32 map)."""
    h, w = shape
    level = bg + np.maximum(float(cfg.threshold), cfg.relative_level * (255.0 - bg))
    full = cv2.resize(level.astype(np.float32), (w, h), interpolation=cv2.INTER_LINEAR)
    return cv2.convertScaleAbs(full)


class OpenCVDetector:
    """BlobDetector's stream logic over the OpenCV background and level map."""

    def __init__(self, cfg: DetectorConfig) -> None:
        self.config = cfg
        self.age = cfg.background_every
        self.level: np.ndarray | None = None

    def __call__(self, image: np.ndarray):
        cfg = self.config
        if self.age >= cfg.background_every:
            self.level = opencv_level(
                image.shape, opencv_background(image, cfg.background_cell), cfg
            )
            self.age = 0
        self.age += 1
        return detect_with_level(image, self.level, cfg)


def realistic_frames(robots: int, scale: float, frames: int, seed: int = 0):
    """``frames`` frames of ``robots`` robots driving small loops (simrobots' realistic
    camera, the 1280 x 1024 camera scaled by ``scale``); the camera model, codes, frames."""
    model = CameraModel(scaled_camera(load_arena().camera, scale))
    codes = generate_codebook(robots)
    cam = SimCamera(model, codes_as_arrays(codes), BIT, seed=seed, profile=realistic())
    t = np.arange(frames) / 30.0
    poses = fleet_trajectories(robots, t, seed=seed, radius=0.02, v_max=0.05, extent=0.6 * scale)
    out = []
    for k in range(frames):
        frame = cam.render(poses[k], t[k])
        out.append(frame)
    return model, codes, out


@pytest.fixture(scope="module")
def big():
    """The full loop's frames: 200 robots, 3695 x 2956, 3 frames."""
    model, _, frames = realistic_frames(200, FULL_LOOP_SCALE, 3)
    assert frames[0].shape == (2956, 3695)
    return frames


@pytest.fixture(scope="module")
def lab():
    """60 robots on the 1280 x 1024 camera, 40 frames (5 background estimates)."""
    return realistic_frames(60, 1.0, 40, seed=3)


def test_background_cells_are_opencvs_area_means(big, lab):
    _, _, frames = lab
    for image in list(big) + frames[:3]:
        for cell in (16, 13):
            np.testing.assert_array_equal(
                estimate_background(image, cell), opencv_background(image, cell)
            )
    rng = np.random.default_rng(1)
    for shape in [(1024, 1280), (1000, 1290), (37, 50), (16, 16), (17, 33), (5, 40)]:
        for image in (
            rng.integers(0, 256, shape, dtype=np.uint8),
            np.full(shape, 128, np.uint8),
            (rng.integers(0, 2, shape) + 200).astype(np.uint8),  # cell sums at exact halves
        ):
            np.testing.assert_array_equal(
                estimate_background(image, 16), opencv_background(image, 16)
            )


def test_level_map_is_opencvs_and_has_ties_to_settle(big, lab):
    _, _, frames = lab
    cfg = DetectorConfig()
    ties = []
    for image in list(big) + frames[:3]:
        for c in (cfg, DetectorConfig(relative_level=0.5)):
            bg = estimate_background(image, c.background_cell)
            expected = opencv_level(image.shape, bg, c)
            np.testing.assert_array_equal(level_map(image.shape, bg, c), expected)
            lm = LevelMap(image.shape, bg, c)
            if c is cfg:
                ties.append(lm.ties.size)
            # away from the ties the unsettled map is OpenCV's already
            differ = np.flatnonzero(lm.level.ravel() != expected.ravel())
            assert np.isin(differ, lm.ties).all()
            # each band's floor is at or below its levels, settled or not, and close to them
            h, w = image.shape
            band = max(1, 16384 // w)
            for levels in (lm.level, expected):
                low = [levels[y : y + band].min() for y in range(0, h, band)]
                assert (lm.floor <= np.array(low)).all()
                assert (np.array(low) - lm.floor.astype(int) <= 3).mean() > 0.9
    # a full-loop frame has hundreds of ties (levels within LEVEL_TIE of k + 1/2), and some
    # of them round the other way than float64 would
    assert min(ties[: len(big)]) > 100
    rng = np.random.default_rng(2)
    for shape in [(2956, 3695), (1000, 1290), (37, 50), (16, 16), (17, 33)]:
        cells = (-(-shape[0] // 16), -(-shape[1] // 16))
        steep = np.round(rng.uniform(0, 255, cells) * 9) / 9  # on ninths, as 3x3 means are
        ramp = 60 + 150 * np.linspace(0, 1, cells[1])[None]
        ramp = ramp + np.round(rng.uniform(0, 27, cells)) / 9
        for bg in (steep.astype(np.float32), ramp.astype(np.float32)):
            for c in (cfg, DetectorConfig(relative_level=0.5, threshold=0)):
                np.testing.assert_array_equal(level_map(shape, bg, c), opencv_level(shape, bg, c))


def test_settle_gives_a_bright_tie_opencvs_level(big):
    image = big[0].copy()
    cfg = DetectorConfig()
    bg = estimate_background(image, cfg.background_cell)
    expected = opencv_level(image.shape, bg, cfg)
    lm = LevelMap(image.shape, bg, cfg)
    n = lm.ties.size
    # a tie where float64 rounds the other way: a pixel one above k there is a blob pixel or not
    wrong = np.flatnonzero(lm.level.ravel()[lm.ties] != expected.ravel()[lm.ties])
    assert wrong.size >= 1
    p = lm.ties[wrong[0]]
    image.reshape(-1)[p] = lm.tie_lo[wrong[0]] + 1
    dark = lm.ties[image.reshape(-1)[lm.ties] <= lm.tie_lo]
    level = lm.settle(image)
    assert level.reshape(-1)[p] == expected.reshape(-1)[p]
    assert lm.settled >= 1 and lm.ties.size == n - lm.settled
    assert np.isin(dark, lm.ties).all()  # the dark ties stay open
    np.testing.assert_array_equal(lm.settle(), expected)
    assert lm.ties.size == 0


def test_blob_detector_finds_opencvs_blobs(big, lab):
    _, _, frames = lab
    cfg = DetectorConfig()
    for stream in (big, frames):
        new, old = BlobDetector(cfg), OpenCVDetector(cfg)
        total = 0
        for image in stream:
            a, b = new(image), old(image)
            np.testing.assert_array_equal(a.uv, b.uv)
            np.testing.assert_array_equal(a.area, b.area)
            np.testing.assert_array_equal(a.flux, b.flux)
            np.testing.assert_array_equal(a.cov, b.cov)
            # the levels differ only at open ties, where this frame is dark (LevelMap)
            differ = np.flatnonzero(new.level.ravel() != old.level.ravel())
            open_ = np.isin(new.levels.ties, differ)
            assert open_.sum() == differ.size
            assert (image.ravel()[new.levels.ties[open_]] <= new.levels.tie_lo[open_]).all()
            total += len(a)
        assert total > 3 * 60 * len(stream) * 0.9  # the LEDs are there to find


def test_tracker_poses_are_those_of_the_opencv_path(lab):
    model, codes, frames = lab
    ids = list(range(1, len(codes) + 1))
    new = Tracker(model, codes, ids, BIT, exposure=0.008)
    old = Tracker(model, codes, ids, BIT, exposure=0.008)
    old.detect = OpenCVDetector(old.detector)
    rows = 0
    for k, image in enumerate(frames):
        a = new.process((image, k, k / 30.0))
        b = old.process((image, k, k / 30.0))
        for field in ("ids", "poses", "age", "valid", "locked", "anonymous"):
            np.testing.assert_array_equal(getattr(a, field), getattr(b, field))
        rows += a.ids.size
    assert new.blobs == old.blobs and new.blobs > 0
    assert rows > 0
