from dataclasses import dataclass

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from swarmstage.config import load_arena
from tracker.camera_model import CameraModel, CameraModelError, UndistortTable, apply_homography


@dataclass
class Cam:
    width: int
    height: int
    K: np.ndarray
    dist: np.ndarray
    homography: np.ndarray


def _tilted() -> Cam:
    """A camera looking obliquely at the arena (a real perspective homography) with strong
    distortion including tangential terms."""
    K = np.array([[1000.0, 0.0, 655.0], [0.0, 1010.0, 500.0], [0.0, 0.0, 1.0]])
    R, _ = cv2.Rodrigues(np.array([0.15, -0.1, 0.05]))
    t = np.array([0.02, -0.03, 1.7])
    # LED plane z = 0: H = K [r1 r2 t], with the arena y axis flipped so v grows downwards
    H = K @ np.column_stack([R[:, 0], -R[:, 1], t])
    H /= H[2, 2]
    return Cam(1280, 1024, K, np.array([-0.2, 0.08, 0.001, -0.0015, -0.01]), H)


def _grid(half: float = 0.75, n: int = 41) -> np.ndarray:
    g = np.linspace(-half, half, n)
    return np.stack(np.meshgrid(g, g), axis=-1).reshape(-1, 2)


@pytest.mark.parametrize("which", ["default", "tilted"])
def test_round_trip_over_the_arena(which):
    cam = CameraModel(load_arena().camera if which == "default" else _tilted())
    xy = _grid()
    uv = cam.arena_to_pixels(xy)
    assert uv.shape == xy.shape
    assert np.all(cam.in_image(uv))  # the whole arena is in view
    back = cam.pixels_to_arena(uv)
    assert np.max(np.abs(back - xy)) < 1e-6  # m
    # and the other way, from pixels
    uv2 = np.stack(np.meshgrid(np.linspace(100, 1180, 30), np.linspace(50, 970, 30)), -1)
    uv2 = uv2.reshape(-1, 2)
    assert np.max(np.abs(cam.arena_to_pixels(cam.pixels_to_arena(uv2)) - uv2)) < 1e-6  # px


def test_forward_model_matches_opencv_and_the_explicit_formula():
    c = _tilted()
    cam = CameraModel(c)
    xy = _grid(0.7, 9)
    uv = cam.arena_to_pixels(xy)
    # explicit OpenCV model: normalise the undistorted pixel, distort, apply K
    und = apply_homography(c.homography, xy)
    x = (und[:, 0] - c.K[0, 2]) / c.K[0, 0]
    y = (und[:, 1] - c.K[1, 2]) / c.K[1, 1]
    k1, k2, p1, p2, k3 = c.dist
    r2 = x * x + y * y
    radial = 1 + k1 * r2 + k2 * r2**2 + k3 * r2**3
    xd = x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x)
    yd = y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y
    expect = np.column_stack([c.K[0, 0] * xd + c.K[0, 2], c.K[1, 1] * yd + c.K[1, 2]])
    assert np.max(np.abs(uv - expect)) < 1e-9
    # pixels -> arena agrees with cv2.undistortPoints(P=K) + inverse homography
    und_cv = cv2.undistortPoints(
        uv.reshape(-1, 1, 2), c.K, c.dist, P=c.K, criteria=(3, 100, 1e-14)
    ).reshape(-1, 2)
    ref = apply_homography(np.linalg.inv(c.homography), und_cv)
    assert np.max(np.abs(cam.pixels_to_arena(uv) - ref)) < 1e-7


def test_default_camera_geometry():
    cam = CameraModel(load_arena().camera)
    # centre of the arena at the principal point, x right, y up (v down)
    assert cam.arena_to_pixels(np.zeros((1, 2))) == pytest.approx(np.array([[640.0, 512.0]]))
    uv = cam.arena_to_pixels(np.array([[0.1, 0.0], [0.0, 0.1]]))
    assert uv[0, 0] > 640 and uv[1, 1] < 512
    mpp = cam.metres_per_pixel_at(np.array([[0.0, 0.0], [0.7, 0.7]]))
    assert mpp[0] == pytest.approx(1 / 660, rel=1e-6)  # no distortion at the centre
    # barrel distortion (k1 < 0) shrinks the corners: more metres per pixel there
    assert 1.05 / 660 < mpp[1] < 1.2 / 660
    # shapes: single point and empty input
    assert cam.arena_to_pixels(np.array([0.0, 0.0])).shape == (1, 2)
    assert cam.pixels_to_arena(np.zeros((0, 2))).shape == (0, 2)


def test_bad_camera_is_rejected():
    c = _tilted()
    with pytest.raises(CameraModelError, match="homography is singular"):
        CameraModel(Cam(c.width, c.height, c.K, c.dist, np.zeros((3, 3))))
    with pytest.raises(CameraModelError, match="dist needs"):
        CameraModel(Cam(c.width, c.height, c.K, np.zeros(3), c.homography))
    with pytest.raises(ValueError, match=r"shape \(n, 2\)"):
        CameraModel(c).arena_to_pixels(np.zeros((4, 3)))


def test_check_flags_broken_calibrations():
    arena = load_arena()
    good = arena.camera
    CameraModel(good).check(arena.arena.size)
    CameraModel(_tilted()).check((1.5, 1.5))
    with pytest.raises(CameraModelError, match="outside the 1280x1024 image"):
        CameraModel(good).check((2.0, 2.0))  # a bigger arena than the camera sees
    shifted = good.homography.copy()
    shifted[0, 2] += 300  # the camera looks past the arena's right edge
    with pytest.raises(CameraModelError, match=r"arena point \(0.600, -0.750\) m maps to pixel"):
        CameraModel(Cam(1280, 1024, good.K, good.dist, shifted)).check((1.5, 1.5))
    mirrored = good.homography @ np.diag([-1.0, 1.0, 1.0])
    with pytest.raises(CameraModelError, match="is mirrored"):
        CameraModel(Cam(1280, 1024, good.K, good.dist, mirrored)).check((1.5, 1.5))
    # a wild k1 folds the image over inside the arena
    folding = np.array([-1.2, 0.0, 0.0, 0.0, 0.0])
    with pytest.raises(CameraModelError, match="folds"):
        CameraModel(Cam(1280, 1024, good.K, folding, good.homography)).check((1.5, 1.5))


@settings(max_examples=40, deadline=None)
@given(
    f=st.floats(900, 1300),
    c=st.tuples(st.floats(600, 680), st.floats(480, 540)),
    k=st.tuples(st.floats(-0.25, 0.05), st.floats(-0.05, 0.1)),
    p=st.tuples(st.floats(-2e-3, 2e-3), st.floats(-2e-3, 2e-3)),
    rot=st.tuples(st.floats(-0.15, 0.15), st.floats(-0.15, 0.15), st.floats(-np.pi, np.pi)),
    height=st.floats(1.9, 2.4),
)
def test_round_trip_property(f, c, k, p, rot, height):
    K = np.array([[f, 0.0, c[0]], [0.0, f, c[1]], [0.0, 0.0, 1.0]])
    R, _ = cv2.Rodrigues(np.array(rot))
    H = K @ np.column_stack([R[:, 0], -R[:, 1], [0.0, 0.0, height]])
    cam = CameraModel(Cam(1280, 1024, K, np.array([k[0], k[1], p[0], p[1], 0.0]), H / H[2, 2]))
    xy = _grid(0.6, 15)
    back = cam.pixels_to_arena(cam.arena_to_pixels(xy))
    assert np.max(np.abs(back - xy)) < 1e-6


@pytest.mark.parametrize("which", ["default", "tilted"])
def test_undistort_table_matches_the_exact_inverse(which):
    """The tracker's table (UndistortTable) against CameraModel.undistort (exact) and
    cv2.undistortPoints (what the tracker used before), over the whole image, to < 0.001 px;
    pixel -> arena through the table agrees to < 1 um."""
    cam = CameraModel(load_arena().camera if which == "default" else _tilted())
    table = UndistortTable(cam)
    rng = np.random.default_rng(3)
    uv = np.column_stack([rng.uniform(0, 1279, 20000), rng.uniform(0, 1023, 20000)])
    uv = np.concatenate([uv, [[0.0, 0.0], [1279.0, 1023.0], [0.0, 1023.0], [1279.0, 0.0]]])
    exact = cam.undistort(uv)
    assert np.max(np.abs(table.undistort(uv) - exact)) < 1e-3
    crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 50, 1e-12)
    opencv = cv2.undistortPoints(uv.reshape(-1, 1, 2), cam.K, cam.dist, P=cam.K, criteria=crit)
    assert np.max(np.abs(table.undistort(uv) - opencv.reshape(-1, 2))) < 1e-3
    inside = cam.in_image(cam.arena_to_pixels(cam.pixels_to_arena(uv)))
    assert inside.all()
    err = np.abs(table.pixels_to_arena(uv) - cam.pixels_to_arena(uv))
    assert np.max(err) < 1e-6  # m
    assert table.step <= 16.0
    assert UndistortTable(cam).nodes is table.nodes  # built once per calibration


def test_undistort_table_refines_its_step_for_a_strong_lens():
    c = _tilted()
    c.dist = np.array([-0.45, 0.25, 0.002, -0.002, -0.05])
    cam = CameraModel(c)
    coarse = UndistortTable(cam, step=64.0, max_error=1e-3)
    assert coarse.step < 64.0  # halved until the cell middles were within 1e-3 / 4 px
    g = np.stack(np.meshgrid(np.linspace(0, 1279, 301), np.linspace(0, 1023, 241)), -1)
    uv = g.reshape(-1, 2)
    assert np.max(np.abs(coarse.undistort(uv) - cam.undistort(uv))) < 1e-3
