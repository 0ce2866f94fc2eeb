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

import math
from typing import Protocol

import cv2
import numpy as np
from numba import njit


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


# -------------------------------------------------------------------- undistortion by table

_TABLES: dict[tuple, tuple[np.ndarray, float]] = {}  # calibration -> (nodes, step): built once
_TABLES_KEPT = 16


class UndistortTable:
    """The tracker's pixel -> arena mapping by table: :meth:`CameraModel.undistort` (exact) at
    the nodes of a square grid every ``step`` px over the image (one node beyond the near
    edges, two beyond the far ones), interpolated at any point by cubic convolution
    (Catmull-Rom, 4 x 4 nodes), then the inverse homography; compiled, a few microseconds for
    a frame's blobs instead of an iterative undistortion per blob.

    The table checks itself when it is built: the interpolation against the exact inverse at
    the middle of every cell; while the largest difference there exceeds a quarter of
    ``max_error`` px (elsewhere in a cell it stays within a few times that) the step is
    halved. On the default camera (k1 = -0.12) step 16 px gives < 1e-4 px everywhere. Tables
    are shared between trackers of one calibration (built once per process). Points must lie
    inside the image (blob centroids do); outside it the lookup clamps to the border cells."""

    def __init__(self, model: CameraModel, *, step: float = 16.0, max_error: float = 1e-3) -> None:
        self.model = model
        key = (model.width, model.height, model.K.tobytes(), model.dist.tobytes(), step, max_error)
        if key not in _TABLES:
            if len(_TABLES) >= _TABLES_KEPT:
                _TABLES.pop(next(iter(_TABLES)))
            _TABLES[key] = _build_table(model, step, max_error)
        self.nodes, self.step = _TABLES[key]

    def undistort(self, uv: np.ndarray) -> np.ndarray:
        """(n, 2) distorted image pixels -> (n, 2) undistorted pixels."""
        uv = np.ascontiguousarray(_points(uv, "uv"))
        return _table_lookup(self.nodes, self.step, uv, np.eye(3), False)

    def pixels_to_arena(self, uv: np.ndarray) -> np.ndarray:
        """(n, 2) distorted image pixels -> (n, 2) LED-plane metres."""
        uv = np.ascontiguousarray(_points(uv, "uv"))
        return _table_lookup(self.nodes, self.step, uv, self.model.H_inv, True)


def _build_table(model: CameraModel, step: float, max_error: float) -> tuple[np.ndarray, float]:
    """(nodes (gy, gx, 2) undistorted pixels at u = (i - 1) step, v = (j - 1) step, step) with
    the interpolation within ``max_error`` / 4 px of the exact inverse at every cell's middle."""
    while True:
        gx = np.arange(-1, math.ceil((model.width - 1) / step) + 3) * step
        gy = np.arange(-1, math.ceil((model.height - 1) / step) + 3) * step
        grid = np.stack(np.meshgrid(gx, gy), axis=-1).reshape(-1, 2)
        nodes = model.undistort(grid).reshape(gy.size, gx.size, 2)
        mx = np.minimum(gx[1:-2] + 0.5 * step, model.width - 1)
        my = np.minimum(gy[1:-2] + 0.5 * step, model.height - 1)
        mid = np.stack(np.meshgrid(mx, my), axis=-1).reshape(-1, 2)
        err = np.abs(_table_lookup(nodes, step, mid, np.eye(3), False) - model.undistort(mid))
        if err.max() <= 0.25 * max_error or step <= 1.0:
            return nodes, float(step)
        step /= 2


@njit(cache=True, inline="always")
def _catmull_rom(t):
    """Cubic convolution weights (Keys, a = -0.5) of the nodes at offsets -1, 0, 1, 2 for a
    point at ``t`` in [0, 1) past node 0."""
    t2 = t * t
    t3 = t2 * t
    return (
        -0.5 * t3 + t2 - 0.5 * t,
        1.5 * t3 - 2.5 * t2 + 1.0,
        -1.5 * t3 + 2.0 * t2 + 0.5 * t,
        0.5 * t3 - 0.5 * t2,
    )


@njit(cache=True)
def _table_lookup(nodes, step, uv, H, homography):
    """(n, 2) ``nodes`` (gy, gx, 2) interpolated at ``uv`` (n, 2) px (UndistortTable), then
    mapped through the 3x3 ``H`` (with projective division) when ``homography``."""
    n = uv.shape[0]
    gy, gx = nodes.shape[0], nodes.shape[1]
    out = np.empty((n, 2))
    for k in range(n):
        fx = uv[k, 0] / step + 1.0
        fy = uv[k, 1] / step + 1.0
        i = min(max(int(np.floor(fx)), 1), gx - 3)
        j = min(max(int(np.floor(fy)), 1), gy - 3)
        wx = _catmull_rom(fx - i)
        wy = _catmull_rom(fy - j)
        u = 0.0
        v = 0.0
        for b in range(4):
            ru = 0.0
            rv = 0.0
            for a in range(4):
                ru += wx[a] * nodes[j - 1 + b, i - 1 + a, 0]
                rv += wx[a] * nodes[j - 1 + b, i - 1 + a, 1]
            u += wy[b] * ru
            v += wy[b] * rv
        if homography:
            x = H[0, 0] * u + H[0, 1] * v + H[0, 2]
            y = H[1, 0] * u + H[1, 1] * v + H[1, 2]
            w = H[2, 0] * u + H[2, 1] * v + H[2, 2]
            out[k, 0], out[k, 1] = x / w, y / w
        else:
            out[k, 0], out[k, 1] = u, v
    return out
