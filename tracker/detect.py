"""LED blob detection: a local threshold over a background estimate, connected components of the
sparse bright pixels, sub-pixel weighted centroids; blobs merged by bloom are split.

A lab frame's background is not flat: light from a window is a gradient across the image,
vignetting darkens the corners, reflections make hot spots. A fixed grey level cannot tell an
LED from a bright background, so a pixel belongs to a blob when it stands out from the **local
background** ``B``: its grey level ``I`` exceeds

    level = B + max(threshold, relative_level * (255 - B))

(the LEDs saturate the sensor; the relative term puts the level half way up what the background
leaves of the sensor's range, above the bloom halo between two LEDs 15 mm apart).

- **Background**: the frame shrunk to cells of ``background_cell`` pixels (their means, OpenCV
  ``INTER_AREA``), a 3x3 minimum (an LED, its bloom or a small hot spot fills at most a couple
  of cells, so the minimum over the neighbours is background) and a 3x3 mean; the level is
  interpolated bilinearly between the cells' centres to every pixel (rounded to a grey level).
  A :class:`BlobDetector` re-estimates it every ``background_every`` frames (the scene's light
  changes slowly); :func:`detect_blobs` on every call.
- **Pixels**: one full-frame comparison with the level map (``cv2.compare``) and
  ``cv2.findNonZero``; everything after works on these sparse pixels only.
- **Components**: 8-connected components of the sparse pixels: runs along the rows, joined to
  the runs they touch in the row above by union-find: no full-frame labelling pass. This and
  the per-blob sums below are loops over the sparse pixels compiled with numba (cached on
  disk), a few microseconds per hundred blobs.
- **Cores**: a component larger than ``split_area`` pixels (an LED is smaller) is looked at
  again at ``split_level`` of the way from its level to its peak, and replaced by the cores
  that leaves: LEDs whose blooms merged come apart, and an LED crossing a glare patch keeps its
  own saturated core instead of a centroid dragged into the glare.
- **Centroids**: weight of a pixel ``I - level`` (continuous: the pixels that just cross the
  level add almost nothing, so truncating a spot's tails biases a symmetric spot's centroid by
  < 0.01 px); all statistics in one compiled pass over the pixels, no per-blob Python loop.

Pixel convention (OpenCV, as ``tracker.camera_model``): pixel (row i, column j) has its centre at
(u, v) = (j, i).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from numba import njit

from tracker.stages import StageClock


@dataclass(frozen=True)
class DetectorConfig:
    """Blob detection parameters (grey levels of an 8-bit mono frame, areas in pixels)."""

    threshold: int = 52  # excess over the local background of a blob pixel
    relative_level: float = 0.0  # ... or this fraction of the range above the background
    min_area: int = 2  # smaller components are noise
    max_area: int = 600  # larger components are not an LED (glare, a lamp)
    min_flux: float = 50.0  # sum of (I - level) over the blob; weaker blobs are noise
    background_cell: int = 16  # pixels per side of a background cell
    background_every: int = 8  # frames between background estimates (BlobDetector)
    split_area: int = 30  # components larger than this are checked for merged cores
    split_level: float = 0.7  # ... at this fraction of the way from their level to their peak

    def __post_init__(self) -> None:
        if not 0 <= self.threshold < 255:
            raise ValueError(f"threshold must be in [0, 255), got {self.threshold}")
        if self.min_area < 1 or self.max_area < self.min_area:
            raise ValueError(
                f"need 1 <= min_area <= max_area, got {self.min_area}, {self.max_area}"
            )
        if not 0 <= self.relative_level < 1 or not 0 < self.split_level < 1:
            raise ValueError("relative_level must be in [0, 1) and split_level in (0, 1)")
        if self.background_cell < 2 or self.background_every < 1 or self.split_area < 2:
            raise ValueError("need background_cell >= 2, background_every >= 1, split_area >= 2")


@dataclass(frozen=True)
class Blobs:
    """Blobs of one frame. ``uv`` (m, 2) float64 sub-pixel centroids (u right, v down, px);
    ``area`` (m,) int64 pixels above the level; ``flux`` (m,) float64 summed ``I - level``;
    ``cov`` (m, 3) float64 [uu, vv, uv] weighted second central moments (px^2): the blob's
    extent (a round spot of radius r has uu = vv ~ r^2 / 4)."""

    uv: np.ndarray
    area: np.ndarray
    flux: np.ndarray
    cov: np.ndarray | None = None

    def __post_init__(self) -> None:
        if self.cov is None:
            object.__setattr__(self, "cov", np.zeros((self.uv.shape[0], 3)))

    def __len__(self) -> int:
        return int(self.uv.shape[0])


def empty_blobs() -> Blobs:
    return Blobs(np.zeros((0, 2)), np.zeros(0, dtype=np.int64), np.zeros(0))


def _check_image(image: np.ndarray) -> None:
    if not isinstance(image, np.ndarray) or image.dtype != np.uint8 or image.ndim != 2:
        raise ValueError(
            "image must be a 2-D uint8 array, got "
            f"{getattr(image, 'dtype', type(image).__name__)} {getattr(image, 'shape', '')}"
        )


def estimate_background(image: np.ndarray, cell: int) -> np.ndarray:
    """(ceil(h / cell), ceil(w / cell)) float32 background grey level per cell (module
    docstring): cell means, 3x3 minimum, 3x3 mean."""
    h, w = image.shape
    small = cv2.resize(image, (-(-w // cell), -(-h // cell)), interpolation=cv2.INTER_AREA).astype(
        np.float32
    )
    kernel = np.ones((3, 3), np.uint8)
    small = cv2.erode(small, kernel, borderType=cv2.BORDER_REPLICATE)
    return cv2.blur(small, (3, 3), borderType=cv2.BORDER_REPLICATE)


def level_map(shape: tuple[int, int], bg: np.ndarray, cfg: DetectorConfig) -> np.ndarray:
    """(h, w) uint8 blob level per pixel (module docstring, rounded to a grey level) from the
    background cells ``bg``, interpolated bilinearly between the cells' centres. 255: no pixel
    can be part of a blob there."""
    h, w = shape
    level = bg + np.maximum(float(cfg.threshold), cfg.relative_level * (255.0 - bg))
    full = cv2.resize(level.astype(np.float32), (w, h), interpolation=cv2.INTER_LINEAR)
    # rounded to nearest and saturated in one OpenCV pass (the levels are >= 0)
    return cv2.convertScaleAbs(full)


@njit(cache=True)
def _label_runs(idx, x, width, labels):
    """8-connected components of the pixels at sorted linear indices ``idx`` (row-major, image
    ``width``) with columns ``x``: writes each pixel's label into ``labels`` (k,) and returns
    the count. Components are numbered in the order of their first pixel (row-major), the
    order the rows' runs come in. Runs along the rows; a run joins the runs of the row above
    that it touches (diagonals included) by union-find, the smaller run index the root."""
    k = idx.size
    if k == 0:
        return 0
    run_of = np.empty(k, np.int64)
    start = np.empty(k, np.int64)
    nr = 0
    for i in range(k):
        if i == 0 or idx[i] != idx[i - 1] + 1 or x[i] == 0:
            start[nr] = i
            nr += 1
        run_of[i] = nr - 1
    row = np.empty(nr, np.int64)
    x0 = np.empty(nr, np.int64)
    x1 = np.empty(nr, np.int64)
    for r in range(nr):
        s = start[r]
        e = start[r + 1] - 1 if r + 1 < nr else k - 1
        row[r] = idx[s] // width
        x0[r] = x[s]
        x1[r] = x[e]
    parent = np.arange(nr)
    # runs of the row above the current run's row: [prev_lo, prev_hi)
    prev_lo, prev_hi, cur_lo = 0, 0, 0
    p = 0
    for r in range(nr):
        if r == 0 or row[r] != row[r - 1]:
            if r > 0 and row[r] == row[r - 1] + 1:
                prev_lo, prev_hi = cur_lo, r
            else:
                prev_lo, prev_hi = r, r
            cur_lo = r
            p = prev_lo
        while p < prev_hi and x1[p] < x0[r] - 1:
            p += 1
        q = p
        while q < prev_hi and x0[q] <= x1[r] + 1:
            # union(r, q): roots by path halving, the smaller index becomes the root
            a = r
            while parent[a] != a:
                parent[a] = parent[parent[a]]
                a = parent[a]
            b = q
            while parent[b] != b:
                parent[b] = parent[parent[b]]
                b = parent[b]
            if a < b:
                parent[b] = a
            elif b < a:
                parent[a] = b
            q += 1
    run_label = np.empty(nr, np.int64)
    count = 0
    for r in range(nr):
        a = r
        while parent[a] != a:
            a = parent[a]
        if a == r:
            run_label[r] = count
            count += 1
        else:
            run_label[r] = run_label[a]
    for i in range(k):
        labels[i] = run_label[run_of[i]]
    return count


@njit(cache=True)
def _sums(label, count, x, y, w, out):
    """Per label into ``out`` (count, 7): area, and the weighted sums of 1, x, y, x^2, y^2, xy
    (in pixel order: what ``np.bincount`` adds)."""
    out[:count] = 0.0
    for i in range(label.size):
        j = label[i]
        wi = w[i]
        wx = wi * x[i]
        wy = wi * y[i]
        out[j, 0] += 1.0
        out[j, 1] += wi * 1.0
        out[j, 2] += wx
        out[j, 3] += wy
        out[j, 4] += wx * x[i]
        out[j, 5] += wy * y[i]
        out[j, 6] += wx * y[i]


@njit(cache=True)
def _blob_sums(idx, x, y, value, level, width, split_area, split_level):
    """Statistics (m, 7) per blob of the sparse pixels (sorted linear indices ``idx``, columns
    ``x``, rows ``y``, grey ``value`` and ``level``): the components, each larger than
    ``split_area`` pixels replaced by its cores at ``split_level`` when it has two or more
    (module docstring). Rows: area, flux, sums of w x, w y, w x^2, w y^2, w x y."""
    k = idx.size
    label = np.empty(k, np.int64)
    count = _label_runs(idx, x, width, label)
    stats = np.empty((count, 7))
    wgt = value - level
    _sums(label, count, x, y, wgt, stats)
    peak = np.zeros(count)
    for i in range(k):
        if value[i] > peak[label[i]]:
            peak[label[i]] = value[i]
    # core pixels of the big components, in pixel order
    nbig = 0
    for j in range(count):
        if stats[j, 0] > split_area:
            nbig += 1
    if nbig == 0:
        return stats
    core = np.empty(k, np.int64)
    core_at = np.empty(k)
    nc = 0
    for i in range(k):
        j = label[i]
        if stats[j, 0] > split_area:
            at = level[i] + split_level * (peak[j] - level[i])
            if value[i] > at:
                core[nc] = i
                core_at[nc] = at
                nc += 1
    if nc == 0:
        return stats
    core = core[:nc]
    core_label = np.empty(nc, np.int64)
    n_core = _label_runs(idx[core], x[core], width, core_label)
    first_parent = np.zeros(n_core, np.int64)
    for c in range(nc):
        first_parent[core_label[c]] = label[core[c]]
    cores_of = np.zeros(count, np.int64)
    for c in range(n_core):
        cores_of[first_parent[c]] += 1
    # the cores of the components that split (weights I - split level), renumbered in order
    keep = np.zeros(n_core, np.bool_)
    for c in range(nc):
        if cores_of[label[core[c]]] >= 2:
            keep[core_label[c]] = True
    new_id = np.full(n_core, -1, np.int64)
    n_keep = 0
    for c in range(n_core):
        if keep[c]:
            new_id[c] = n_keep
            n_keep += 1
    n_whole = 0
    for j in range(count):
        if cores_of[j] < 2:
            n_whole += 1
    out = np.empty((n_whole + n_keep, 7))
    m = 0
    for j in range(count):
        if cores_of[j] < 2:
            out[m] = stats[j]
            m += 1
    sub_label = np.empty(nc, np.int64)
    sub_x = np.empty(nc)
    sub_y = np.empty(nc)
    sub_w = np.empty(nc)
    ns = 0
    for c in range(nc):
        i = core[c]
        if keep[core_label[c]]:
            sub_label[ns] = new_id[core_label[c]]
            sub_x[ns] = x[i]
            sub_y[ns] = y[i]
            sub_w[ns] = value[i] - core_at[c]
            ns += 1
    _sums(sub_label[:ns], n_keep, sub_x[:ns], sub_y[:ns], sub_w[:ns], out[n_whole:])
    return out


@njit(cache=True)
def _blobs(image, level_px, pts, split_area, split_level, min_area, max_area, min_flux):
    """The blobs of the pixels ``pts`` (k, 2) [x, y] of ``image`` above ``level_px``, in the
    order ``cv2.findNonZero`` gives them: (uv (m, 2), area (m,) int64, flux (m,), cov (m, 3))
    of the components and cores (:func:`_blob_sums`) with ``min_area`` <= area <= ``max_area``
    and flux >= ``min_flux`` (:class:`Blobs`)."""
    k = pts.shape[0]
    width = image.shape[1]
    x = np.empty(k, np.int64)
    y = np.empty(k, np.int64)
    idx = np.empty(k, np.int64)
    value = np.empty(k)
    level = np.empty(k)
    for i in range(k):
        xi, yi = pts[i, 0], pts[i, 1]
        x[i], y[i] = xi, yi
        idx[i] = yi * width + xi
        value[i] = image[yi, xi]
        level[i] = level_px[yi, xi]
    stats = _blob_sums(idx, x, y, value, level, width, split_area, split_level)
    m = 0
    for j in range(stats.shape[0]):
        a, f = stats[j, 0], stats[j, 1]
        if a >= min_area and a <= max_area and f >= min_flux:
            m += 1
    uv = np.empty((m, 2))
    area = np.empty(m, np.int64)
    flux = np.empty(m)
    cov = np.empty((m, 3))
    n = 0
    for j in range(stats.shape[0]):
        a, f = stats[j, 0], stats[j, 1]
        if a >= min_area and a <= max_area and f >= min_flux:
            u, v = stats[j, 2] / f, stats[j, 3] / f
            uv[n, 0], uv[n, 1] = u, v
            area[n] = np.int64(a)
            flux[n] = f
            cov[n, 0] = stats[j, 4] / f - u * u
            cov[n, 1] = stats[j, 5] / f - v * v
            cov[n, 2] = stats[j, 6] / f - u * v
            n += 1
    return uv, area, flux, cov


def detect_with_background(image: np.ndarray, bg: np.ndarray, cfg: DetectorConfig) -> Blobs:
    """Blobs of ``image`` (h, w) uint8 over the background cells ``bg``
    (:func:`estimate_background`)."""
    return detect_with_level(image, level_map(image.shape, bg, cfg), cfg)


def detect_with_level(
    image: np.ndarray,
    level_px: np.ndarray,
    cfg: DetectorConfig,
    stages: StageClock | None = None,
) -> Blobs:
    """Blobs of ``image`` (h, w) uint8 whose pixels exceed ``level_px`` (h, w) uint8
    (:func:`level_map`); ``stages`` times the threshold and the blob statistics."""
    binary = cv2.compare(image, level_px, cv2.CMP_GT)
    pts = cv2.findNonZero(binary)  # (k, 1, 2) int32 [x, y], row by row
    if stages is not None:
        stages.lap("detect.threshold")
    if pts is None:
        return empty_blobs()
    uv, area, flux, cov = _blobs(
        image,
        level_px,
        pts.reshape(-1, 2),
        cfg.split_area,
        cfg.split_level,
        cfg.min_area,
        cfg.max_area,
        cfg.min_flux,
    )
    if stages is not None:
        stages.lap("detect.blobs")
    return Blobs(uv, area, flux, cov)


def detect_blobs(image: np.ndarray, config: DetectorConfig | None = None) -> Blobs:
    """Detect bright blobs in an 8-bit mono image (h, w) uint8; returns their centroids. The
    background is estimated from this image (a :class:`BlobDetector` reuses it over frames)."""
    cfg = config or DetectorConfig()
    _check_image(image)
    return detect_with_background(image, estimate_background(image, cfg.background_cell), cfg)


class BlobDetector:
    """Blob detection over a stream of frames: the background estimate is refreshed every
    ``config.background_every`` frames (and whenever the image size changes)."""

    def __init__(self, config: DetectorConfig | None = None) -> None:
        self.config = config or DetectorConfig()
        self.background: np.ndarray | None = None  # cells (estimate_background)
        self.level: np.ndarray | None = None  # per pixel (level_map)
        self._age = 0
        self._shape: tuple[int, int] | None = None
        self.stages: StageClock | None = None  # times the stages when set (Tracker.time_stages)

    def __call__(self, image: np.ndarray) -> Blobs:
        _check_image(image)
        cfg = self.config
        if (
            self.background is None
            or self._shape != image.shape
            or self._age >= cfg.background_every
        ):
            self.background = estimate_background(image, cfg.background_cell)
            self.level = level_map(image.shape, self.background, cfg)
            self._shape = image.shape
            self._age = 0
            if self.stages is not None:
                self.stages.lap("detect.background")
        self._age += 1
        assert self.level is not None
        return detect_with_level(image, self.level, cfg, self.stages)
