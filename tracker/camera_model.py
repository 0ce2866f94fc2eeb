"""The overhead camera's geometry (docs/architecture.md section 11): LED-plane metres <->
distorted image pixels.

Forward (arena -> image): the homography ``H`` maps LED-plane metres ``(x, y, 1)`` to undistorted
pixels ``(u', v', 1)``; ``K^-1`` turns those into normalised camera coordinates, OpenCV's lens model
(``dist`` = k1, k2, p1, p2[, k3, ...]) distorts them and ``K`` maps back to pixels
(``cv2.projectPoints`` with rvec = tvec = 0). Inverse: ``cv2.undistortPoints(uv, K, dist, P=K)``
then ``H^-1`` (iterated to convergence and polished by Gauss-Newton on the forward model, so a
round trip is exact to ~1e-12 m over the default arena).

Pixel convention (OpenCV): pixel (row i, column j) has its centre at (u, v) = (j, i); u grows to
the right, v downwards.
"""

from __future__ import annotations

from typing import Protocol

import cv2
import numpy as np


class CameraLike(Protocol):
    """What the tracker needs of a camera config (``swarmstage.config.CameraConfig`` fits)."""

    width: int
    height: int
    K: np.ndarray  # (3, 3) intrinsics, pixels
    dist: np.ndarray  # (k,) OpenCV distortion coefficients, k in 4, 5, 8, 12, 14
    homography: np.ndarray  # (3, 3) LED-plane metres -> undistorted pixels


class CameraModelError(ValueError):
    """A camera description that cannot be used (singular K or homography, bad shapes)."""


def _points(a: np.ndarray, name: str) -> np.ndarray:
    arr = np.asarray(a, dtype=np.float64)
    if arr.ndim == 1 and arr.shape[0] == 2:
        arr = arr[None, :]
    if arr.ndim != 2 or arr.shape[1] != 2:
        raise ValueError(f"{name} must have shape (n, 2), got {arr.shape}")
    return arr


def apply_homography(H: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """(n, 2) points mapped through the 3x3 homography ``H`` (projective division included)."""
    p = pts @ H[:, :2].T + H[:, 2]
    return p[:, :2] / p[:, 2:3]


class CameraModel:
    """Vectorised pixel <-> arena mapping for one camera (see the module docstring).

    Attributes: ``width``, ``height`` (pixels), ``K`` (3, 3), ``dist`` (k,), ``H`` (3, 3) and its
    inverse ``H_inv`` (undistorted pixels -> LED-plane metres).
    """

    def __init__(self, camera: CameraLike) -> None:
        self.width = int(camera.width)
        self.height = int(camera.height)
        self.K = np.asarray(camera.K, dtype=np.float64).reshape(3, 3)
        self.dist = np.asarray(camera.dist, dtype=np.float64).ravel()
        self.H = np.asarray(camera.homography, dtype=np.float64).reshape(3, 3)
        if self.width < 1 or self.height < 1:
            raise CameraModelError(f"image size must be positive, got {self.width}x{self.height}")
        if self.dist.size not in (4, 5, 8, 12, 14):
            raise CameraModelError(
                f"dist needs 4, 5, 8, 12 or 14 coefficients, got {self.dist.size}"
            )
        for name, m in (("K", self.K), ("homography", self.H)):
            if not np.all(np.isfinite(m)) or abs(np.linalg.det(m)) < 1e-12:
                raise CameraModelError(f"{name} is singular or not finite: {m.tolist()}")
        self.H_inv = np.linalg.inv(self.H)
        self.K_inv = np.linalg.inv(self.K)
        self._zero = np.zeros(3, dtype=np.float64)

    # ---------------------------------------------------------------- undistorted <-> distorted

    def distort(self, uv_undistorted: np.ndarray) -> np.ndarray:
        """(n, 2) undistorted (ideal pinhole) pixels -> (n, 2) distorted image pixels."""
        uv = _points(uv_undistorted, "uv_undistorted")
        if uv.shape[0] == 0:
            return uv.copy()
        norm = apply_homography(self.K_inv, uv)
        obj = np.concatenate([norm, np.ones((norm.shape[0], 1))], axis=1)
        img, _ = cv2.projectPoints(obj.reshape(-1, 1, 3), self._zero, self._zero, self.K, self.dist)
        return img.reshape(-1, 2)

    def undistort(self, uv: np.ndarray, *, refine: bool = True) -> np.ndarray:
        """(n, 2) distorted image pixels -> (n, 2) undistorted pixels (exact inverse of
        :meth:`distort`: OpenCV iterated to 1e-12, then Gauss-Newton steps where it left a residual
        above 1e-10 px, e.g. strong distortion near the corners)."""
        uv = _points(uv, "uv")
        if uv.shape[0] == 0:
            return uv.copy()
        crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 50, 1e-12)
        und = cv2.undistortPoints(
            uv.reshape(-1, 1, 2), self.K, self.dist, P=self.K, criteria=crit
        ).reshape(-1, 2)
        if refine:
            und = self._refine(und, uv)
        return und

    def _refine(self, und: np.ndarray, target: np.ndarray, steps: int = 3) -> np.ndarray:
        """Gauss-Newton on distort(und) = target with a per-point finite-difference Jacobian."""
        h = 1e-3  # px; distortion is smooth, central differences are exact to ~1e-9
        for _ in range(steps):
            r = self.distort(und) - target
            if np.max(np.abs(r)) < 1e-10:
                break
            du = self.distort(und + [h, 0.0]) - self.distort(und - [h, 0.0])
            dv = self.distort(und + [0.0, h]) - self.distort(und - [0.0, h])
            J = np.stack([du, dv], axis=2) / (2 * h)  # (n, 2, 2)
            und = und - np.linalg.solve(J, r[:, :, None])[:, :, 0]
        return und

    # ---------------------------------------------------------------- arena <-> image

    def arena_to_pixels(self, xy: np.ndarray) -> np.ndarray:
        """(n, 2) LED-plane metres -> (n, 2) distorted image pixels (u, v)."""
        xy = _points(xy, "xy")
        return self.distort(apply_homography(self.H, xy))

    def pixels_to_arena(self, uv: np.ndarray) -> np.ndarray:
        """(n, 2) distorted image pixels (u, v) -> (n, 2) LED-plane metres."""
        return apply_homography(self.H_inv, self.undistort(uv))

    def metres_per_pixel_at(self, xy: np.ndarray) -> np.ndarray:
        """(n,) local image scale at arena points, metres per pixel (geometric mean of the two
        axes: 1 / sqrt(|det d(uv)/d(xy)|))."""
        xy = _points(xy, "xy")
        h = 1e-4  # m
        dx = self.arena_to_pixels(xy + [h, 0.0]) - self.arena_to_pixels(xy - [h, 0.0])
        dy = self.arena_to_pixels(xy + [0.0, h]) - self.arena_to_pixels(xy - [0.0, h])
        det = (dx[:, 0] * dy[:, 1] - dx[:, 1] * dy[:, 0]) / (2 * h) ** 2
        return 1.0 / np.sqrt(np.abs(det))

    def check(self, arena_size: tuple[float, float] | np.ndarray, *, samples: int = 21) -> None:
        """Raise CameraModelError when this calibration cannot serve an arena of ``arena_size``
        (m, centred on the origin): part of the arena outside the image, a lens model that folds
        the image over the arena (the mapping stops being one-to-one), a mirrored image, or a
        round trip pixel -> arena worse than 1e-6 m."""
        half = 0.5 * np.asarray(arena_size, dtype=np.float64).reshape(2)
        g = np.linspace(-1.0, 1.0, samples)
        xy = np.stack(np.meshgrid(g * half[0], g * half[1]), axis=-1).reshape(-1, 2)
        uv = self.arena_to_pixels(xy)
        out = ~self.in_image(uv)
        if np.any(~np.isfinite(uv)) or np.any(out):
            i = int(np.argmax(out | ~np.all(np.isfinite(uv), axis=1)))
            raise CameraModelError(
                f"arena point ({xy[i, 0]:.3f}, {xy[i, 1]:.3f}) m maps to pixel "
                f"({uv[i, 0]:.1f}, {uv[i, 1]:.1f}), outside the {self.width}x{self.height} image"
            )
        h = 1e-4
        dx = self.arena_to_pixels(xy + [h, 0.0]) - self.arena_to_pixels(xy - [h, 0.0])
        dy = self.arena_to_pixels(xy + [0.0, h]) - self.arena_to_pixels(xy - [0.0, h])
        det = dx[:, 0] * dy[:, 1] - dx[:, 1] * dy[:, 0]
        # arena y up, image v down: a proper camera has det < 0 everywhere over the arena
        if np.any(det >= 0):
            i = int(np.argmax(det >= 0))
            what = "is mirrored" if np.all(det > 0) else "folds (distortion or homography)"
            raise CameraModelError(
                f"the arena -> image mapping {what} near ({xy[i, 0]:.3f}, {xy[i, 1]:.3f}) m: "
                "x right, y up must look like u right, v down and be one-to-one"
            )
        err = np.max(np.abs(self.pixels_to_arena(uv) - xy))
        if not err < 1e-6:
            raise CameraModelError(f"pixel -> arena round trip is off by {err:.2e} m")

    def in_image(self, uv: np.ndarray, margin: float = 0.0) -> np.ndarray:
        """(n,) bool: pixel positions at least ``margin`` px inside the image."""
        uv = _points(uv, "uv")
        return (
            (uv[:, 0] >= -0.5 + margin)
            & (uv[:, 0] <= self.width - 0.5 - margin)
            & (uv[:, 1] >= -0.5 + margin)
            & (uv[:, 1] <= self.height - 0.5 - margin)
        )
