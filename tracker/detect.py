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
  the runs they touch in the row above (sorted search), labelled by minimum-label propagation
  with pointer jumping: no full-frame labelling pass.
- **Cores**: a component larger than ``split_area`` pixels (an LED is smaller) is looked at
  again at ``split_level`` of the way from its level to its peak, and replaced by the cores
  that leaves: LEDs whose blooms merged come apart, and an LED crossing a glare patch keeps its
  own saturated core instead of a centroid dragged into the glare.
- **Centroids**: weight of a pixel ``I - level`` (continuous: the pixels that just cross the
  level add almost nothing, so truncating a spot's tails biases a symmetric spot's centroid by
  < 0.01 px); all statistics by ``np.bincount`` over labels, no per-blob Python loop.

Pixel convention (OpenCV, as ``tracker.camera_model``): pixel (row i, column j) has its centre at
(u, v) = (j, i).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np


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
    return np.clip(np.rint(full), 0, 255).astype(np.uint8)


def _components(idx: np.ndarray, x: np.ndarray, width: int) -> tuple[int, np.ndarray]:
    """8-connected components of the pixels at sorted linear indices ``idx`` (row-major, image
    ``width``) with columns ``x``: (count, (k,) labels). Pixels are grouped into runs along the
    rows; a run joins the runs of the row above that it touches (diagonals included); the runs'
    graph is labelled by minimum-label propagation with pointer jumping."""
    k = idx.size
    if k == 0:
        return 0, np.zeros(0, np.int64)
    start = np.ones(k, dtype=bool)
    start[1:] = (idx[1:] != idx[:-1] + 1) | (x[1:] == 0)
    run_of = np.cumsum(start) - 1
    first = np.flatnonzero(start)
    last = np.append(first[1:], k) - 1
    row = idx[first] // width
    x0, x1 = x[first], x[last]
    nr = first.size
    key = row * width + x0  # sorted
    # the rightmost run of the row above that starts at or before x1 + 1, then its left
    # neighbours while they still reach x0 - 1
    pos = np.searchsorted(key, (row - 1) * width + np.minimum(x1 + 1, width - 1), side="right") - 1
    src, dst = [], []
    cand = np.arange(nr)
    while cand.size:
        p = pos[cand]
        pc = np.maximum(p, 0)
        ok = (p >= 0) & (row[pc] == row[cand] - 1) & (x1[pc] >= x0[cand] - 1)
        src.append(cand[ok])
        dst.append(pc[ok])
        cand = cand[ok]
        pos[cand] -= 1
    r = np.concatenate(src)
    c = np.concatenate(dst)
    # union by minimum label along the edges, with pointer jumping (a few rounds for blobs)
    lab = np.arange(nr)
    while True:
        new = lab.copy()
        np.minimum.at(new, r, lab[c])
        np.minimum.at(new, c, lab[r])
        new = new[new]
        while True:
            jumped = new[new]
            if np.array_equal(jumped, new):
                break
            new = jumped
        if np.array_equal(new, lab):
            break
        lab = new
    roots, run_label = np.unique(lab, return_inverse=True)
    return int(roots.size), run_label[run_of]


def _stats(
    label: np.ndarray, count: int, x: np.ndarray, y: np.ndarray, w: np.ndarray
) -> tuple[np.ndarray, ...]:
    """Per label: area, flux, and the weighted sums of x, y, x^2, y^2, xy."""
    area = np.bincount(label, minlength=count)
    sums = [np.bincount(label, weights=w * f, minlength=count) for f in (1.0, x, y)]
    wx, wy = w * x, w * y
    sums += [np.bincount(label, weights=g, minlength=count) for g in (wx * x, wy * y, wx * y)]
    return (area, *sums)


def detect_with_background(image: np.ndarray, bg: np.ndarray, cfg: DetectorConfig) -> Blobs:
    """Blobs of ``image`` (h, w) uint8 over the background cells ``bg``
    (:func:`estimate_background`)."""
    return detect_with_level(image, level_map(image.shape, bg, cfg), cfg)


def detect_with_level(image: np.ndarray, level_px: np.ndarray, cfg: DetectorConfig) -> Blobs:
    """Blobs of ``image`` (h, w) uint8 whose pixels exceed ``level_px`` (h, w) uint8
    (:func:`level_map`)."""
    w = image.shape[1]
    binary = cv2.compare(image, level_px, cv2.CMP_GT)
    pts = cv2.findNonZero(binary)
    if pts is None:
        return empty_blobs()
    xy = pts.reshape(-1, 2).astype(np.int64)
    x, y = xy[:, 0], xy[:, 1]
    idx = y * w + x  # findNonZero scans row by row: already sorted
    value = image[y, x].astype(np.float64)
    level = level_px[y, x].astype(np.float64)
    count, label = _components(idx, x, w)
    wgt = value - level
    stats = _stats(label, count, x, y, wgt)
    # components larger than an LED: their cores (bloom between LEDs, an LED by a hot spot)
    big = np.flatnonzero(stats[0] > cfg.split_area)
    if big.size:
        stats = _split(big, label, count, x, y, value, level, idx, w, cfg, stats)
    area, flux, sx, sy, sxx, syy, sxy = stats
    ok = (area >= cfg.min_area) & (area <= cfg.max_area) & (flux >= cfg.min_flux)
    f = flux[ok]
    u, v = sx[ok] / f, sy[ok] / f
    cov = np.stack([sxx[ok] / f - u * u, syy[ok] / f - v * v, sxy[ok] / f - u * v], axis=1)
    return Blobs(np.stack([u, v], axis=1), area[ok].astype(np.int64), f, cov)


def _split(
    big: np.ndarray,
    label: np.ndarray,
    count: int,
    x: np.ndarray,
    y: np.ndarray,
    value: np.ndarray,
    level: np.ndarray,
    idx: np.ndarray,
    width: int,
    cfg: DetectorConfig,
    stats: tuple[np.ndarray, ...],
) -> tuple[np.ndarray, ...]:
    """Re-label the pixels of the components ``big`` at their split level and replace them by
    their cores (statistics over the pixels above the split level, weights
    ``I - split level``)."""
    peak = np.zeros(count)
    np.maximum.at(peak, label, value)
    in_big = np.zeros(count, bool)
    in_big[big] = True
    sel = np.flatnonzero(in_big[label])
    split_at = level[sel] + cfg.split_level * (peak[label[sel]] - level[sel])
    core = sel[value[sel] > split_at]
    if core.size == 0:
        return stats
    n_core, core_label = _components(idx[core], x[core], width)
    parent = label[core]
    # cores per parent component
    first_parent = np.zeros(n_core, np.int64)
    first_parent[core_label] = parent
    cores_of = np.bincount(first_parent, minlength=count)
    splits = cores_of >= 2
    if not splits.any():
        return stats
    use = splits[parent]
    wgt = value[core[use]] - split_at[np.searchsorted(sel, core[use])]
    sub = core_label[use]
    cores = _stats(sub, n_core, x[core[use]], y[core[use]], wgt)
    keep_sub = np.zeros(n_core, bool)
    keep_sub[np.unique(sub)] = True
    whole = ~splits
    return tuple(np.concatenate([a[whole], b[keep_sub]]) for a, b in zip(stats, cores, strict=True))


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
        self._age += 1
        assert self.level is not None
        return detect_with_level(image, self.level, cfg)
