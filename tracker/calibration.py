"""Arena calibration from reference LEDs (docs/architecture.md sections 5, 11): find them,
match them, fit the homography.

The intrinsics ``K`` and distortion ``dist`` are taken as known (measured once per camera, e.g.
with a chessboard and ``cv2.calibrateCamera``); what moves when the camera is bumped is the
homography from the LED plane (metres) to undistorted pixels. ``>= 4`` reference LEDs at known
arena positions, lit and steady, fix it:

1. :func:`find_reference_leds` — median over the first frames of a recording (steady lights stay,
   blinking or moving ones and transient reflections go), background level and noise from the
   median image, connected components above a low threshold that reach a bright core, sub-pixel
   intensity-weighted centroids. Spots come back sorted top-to-bottom, then left-to-right.
2. :func:`match_references` — pairs each reference with a spot using a rough camera (the current
   config): predicted pixel positions, optimal assignment (scipy), gated by a maximum distance.
3. :func:`fit_homography` — undistorts the spot pixels (``P = K``), ``cv2.findHomography`` with
   RANSAC (outliers: a reference listed at the wrong place, a spot matched wrongly), least-squares
   refit on the inliers, RMS error of the inliers in the LED plane, in millimetres.
"""

from __future__ import annotations

from collections.abc import Iterable

import cv2
import numpy as np
from scipy.optimize import linear_sum_assignment

from tracker.camera_model import apply_homography
from tracker.frames import Frame, validate_frame


class CalibrationError(ValueError):
    """Calibration impossible or unreliable: too few references or spots, degenerate layout."""


def undistort_pixels(uv: np.ndarray, K: np.ndarray, dist: np.ndarray) -> np.ndarray:
    """(n, 2) distorted pixels -> (n, 2) undistorted pixels (``cv2.undistortPoints``, P = K)."""
    crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-12)
    und = cv2.undistortPoints(
        np.asarray(uv, np.float64).reshape(-1, 1, 2),
        np.asarray(K, np.float64),
        np.asarray(dist, np.float64),
        P=np.asarray(K, np.float64),
        criteria=crit,
    )
    return und.reshape(-1, 2)


def residuals_mm(H: np.ndarray, arena_xy: np.ndarray, undistorted_uv: np.ndarray) -> np.ndarray:
    """(n,) distances in the LED plane, mm, between the arena points and the undistorted pixels
    mapped back through ``H^-1``."""
    back = apply_homography(np.linalg.inv(H), np.asarray(undistorted_uv, np.float64))
    return 1000.0 * np.linalg.norm(back - np.asarray(arena_xy, np.float64), axis=1)


def fit_homography(
    arena_xy: np.ndarray,
    pixels_uv: np.ndarray,
    camera_K: np.ndarray,
    dist: np.ndarray,
    *,
    ransac_threshold_px: float = 2.0,
) -> tuple[np.ndarray, float, np.ndarray]:
    """Fit the LED-plane homography from ``n >= 4`` correspondences.

    ``arena_xy`` (n, 2) m, ``pixels_uv`` (n, 2) distorted image pixels. Returns ``H`` (3, 3)
    (metres -> undistorted pixels, ``H[2, 2] = 1``), the RMS error of the inliers in the LED plane
    in mm, and ``inliers`` (n,) bool (RANSAC with ``ransac_threshold_px`` in undistorted pixels;
    with exactly 4 points there is no redundancy: all are inliers and the RMS is 0).
    """
    xy = np.asarray(arena_xy, np.float64).reshape(-1, 2)
    uv = np.asarray(pixels_uv, np.float64).reshape(-1, 2)
    if xy.shape != uv.shape:
        raise CalibrationError(f"{xy.shape[0]} arena points but {uv.shape[0]} pixel points")
    if xy.shape[0] < 4:
        raise CalibrationError(f"need >= 4 reference points, got {xy.shape[0]}")
    if not (np.all(np.isfinite(xy)) and np.all(np.isfinite(uv))):
        raise CalibrationError("reference points must be finite")
    centred = xy - xy.mean(axis=0)
    sv = np.linalg.svd(centred, compute_uv=False)
    if sv[0] == 0 or sv[1] / sv[0] < 1e-2:
        raise CalibrationError(
            "reference points are (nearly) collinear: spread them over the arena"
        )
    und = undistort_pixels(uv, camera_K, dist)
    H, mask = cv2.findHomography(
        xy, und, cv2.RANSAC, ransac_threshold_px, maxIters=5000, confidence=0.9999
    )
    if H is None or mask is None:
        raise CalibrationError("no homography fits the reference points")
    inliers = mask.ravel().astype(bool)
    if inliers.sum() < 4:
        raise CalibrationError(f"only {int(inliers.sum())} inliers, need >= 4")
    H_ls, _ = cv2.findHomography(xy[inliers], und[inliers], 0)
    if H_ls is not None:
        H = H_ls
    if abs(H[2, 2]) < 1e-12 or abs(np.linalg.det(H)) < 1e-12:
        raise CalibrationError("the fitted homography is degenerate")
    H = H / H[2, 2]
    err = residuals_mm(H, xy[inliers], und[inliers])
    return H, float(np.sqrt(np.mean(err**2))), inliers


def find_reference_leds(
    frames: Iterable[Frame | np.ndarray],
    expected_count: int | None = None,
    *,
    max_frames: int = 60,
    min_area: int = 3,
    max_area: int = 2000,
    core_level: float = 128.0,
) -> np.ndarray:
    """(m, 2) sub-pixel centres (u, v) of the steady bright spots in the first ``max_frames``
    frames, sorted by v then u. Raises CalibrationError when fewer than ``expected_count`` spots
    are found (more are fine: :func:`match_references` picks).

    A spot is a connected component (8-neighbour) of the median image above ``background + 6
    noise`` (at least +6 grey levels) that reaches ``core_level``, with ``min_area`` to
    ``max_area`` pixels; its centre is the centroid weighted by the intensity above that level.
    """
    stack = []
    shape = None
    for item in frames:
        image = item.image if isinstance(item, Frame) else item
        image = validate_frame(image, *(shape or (None, None)))
        shape = shape or (image.shape[1], image.shape[0])
        stack.append(image)
        if len(stack) >= max_frames:
            break
    if not stack:
        raise CalibrationError("no frames to look for reference LEDs in")
    med = np.median(np.stack(stack), axis=0).astype(np.float64)
    background = float(np.median(med))
    noise = 1.4826 * float(np.median(np.abs(med - background)))
    low = background + max(6.0 * noise, 6.0)
    n_lab, labels, stats, _ = cv2.connectedComponentsWithStats(
        (med > low).astype(np.uint8), connectivity=8
    )
    centres = []
    for i in range(1, n_lab):  # a handful of spots: a loop over components is fine
        x, y, w, h, area = stats[i]
        if not min_area <= area <= max_area:
            continue
        win = med[y : y + h, x : x + w]
        mine = labels[y : y + h, x : x + w] == i
        if win[mine].max() < core_level:
            continue
        wgt = np.where(mine, win - low, 0.0)
        vv, uu = np.mgrid[y : y + h, x : x + w]
        total = wgt.sum()
        centres.append([(wgt * uu).sum() / total, (wgt * vv).sum() / total])
    spots = np.array(centres, dtype=np.float64).reshape(-1, 2)
    if expected_count is not None and spots.shape[0] < expected_count:
        raise CalibrationError(
            f"found {spots.shape[0]} steady bright spots, expected >= {expected_count} reference "
            f"LEDs (background {background:.1f}, threshold {low:.1f}, core >= {core_level})"
        )
    order = np.lexsort((spots[:, 0], spots[:, 1]))
    return spots[order]


def match_references(
    spots_uv: np.ndarray,
    arena_xy: np.ndarray,
    rough_H: np.ndarray,
    *,
    K: np.ndarray | None = None,
    dist: np.ndarray | None = None,
    max_distance_px: float = 40.0,
) -> np.ndarray:
    """(n_refs,) int: for each reference (arena_xy (n, 2) m) the index of its spot in
    ``spots_uv`` (m, 2) px, or -1 when none lies within ``max_distance_px`` of where the rough
    camera (``rough_H``, plus ``K``/``dist`` distortion when given) predicts it. One spot per
    reference at most (optimal assignment on the pixel distances)."""
    xy = np.asarray(arena_xy, np.float64).reshape(-1, 2)
    spots = np.asarray(spots_uv, np.float64).reshape(-1, 2)
    match = np.full(xy.shape[0], -1, dtype=np.int64)
    if spots.shape[0] == 0 or xy.shape[0] == 0:
        return match
    pred = apply_homography(np.asarray(rough_H, np.float64), xy)
    if K is not None and dist is not None:
        norm = apply_homography(np.linalg.inv(K), pred)
        obj = np.concatenate([norm, np.ones((norm.shape[0], 1))], axis=1).reshape(-1, 1, 3)
        pred, _ = cv2.projectPoints(obj, np.zeros(3), np.zeros(3), K, dist)
        pred = pred.reshape(-1, 2)
    cost = np.linalg.norm(pred[:, None, :] - spots[None, :, :], axis=2)
    gated = np.where(cost <= max_distance_px, cost, 1e9)
    rows, cols = linear_sum_assignment(gated)
    ok = gated[rows, cols] < 1e9
    match[rows[ok]] = cols[ok]
    return match
