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
  changes slowly); :func:`detect_blobs` on every call. The cell means and the levels are those
  OpenCV's ``resize`` gave (``INTER_AREA``; ``INTER_LINEAR`` in float32, rounded), grey level
  for grey level, computed by compiled passes without OpenCV's full-size float32 map (3695 x
  2956: ~10 ms against ~40 ms; :func:`estimate_background`, :class:`LevelMap`).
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

import math
from dataclasses import dataclass
from functools import cache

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


def _area_table(ssize: int, dsize: int) -> tuple[np.ndarray, np.ndarray]:
    """OpenCV's ``INTER_AREA`` weights shrinking ``ssize`` pixels to ``dsize`` cells (its
    ``computeResizeAreaTab``): cell k covers source pixels [k s, (k + 1) s), s = ssize / dsize.
    Per cell, ``idx`` (dsize, 4) int64: the partly covered pixel on the left, the first and
    one past the last wholly covered pixel, the partly covered pixel on the right; ``frac``
    (dsize, 3) float64: the left and right pixels' covered fractions (0: none; OpenCV drops a
    fraction <= 1e-3) and the cell's width in pixels (the last cell may be cut short)."""
    return _area_table_cached(int(ssize), int(dsize))


@cache
def _area_table_cached(ssize: int, dsize: int) -> tuple[np.ndarray, np.ndarray]:
    scale = ssize / dsize
    idx = np.zeros((dsize, 4), np.int64)
    frac = np.zeros((dsize, 3))
    for k in range(dsize):
        f1 = k * scale
        f2 = f1 + scale
        width = min(scale, ssize - f1)
        s2 = min(math.floor(f2), ssize - 1)
        s1 = min(math.ceil(f1), s2)
        lo = s1 - f1 if s1 - f1 > 1e-3 else 0.0
        hi = min(f2 - s2, 1.0, width) if f2 - s2 > 1e-3 else 0.0
        idx[k] = (max(s1 - 1, 0), s1, s2, s2)
        frac[k] = (lo, hi, width)
    idx.setflags(write=False)
    frac.setflags(write=False)
    return idx, frac


@njit(cache=True, nogil=True)
def _area_means(image, xi, xf, yi, yf, out):
    """``out`` (dh, dw) uint8: the means of ``image`` (h, w) uint8 over the cells of the
    tables ``xi``, ``xf`` (columns) and ``yi``, ``yf`` (rows) of :func:`_area_table`, rounded
    to the nearest grey level (half to even) -- OpenCV's ``INTER_AREA`` shrink. The wholly
    covered rows of a cell row are summed in integers (exact), its two partly covered rows
    added with their fractions, then each cell's columns likewise; float64 throughout, so the
    mean is within ~1e-12 of the exact weighted mean."""
    h, w = image.shape
    dh, dw = out.shape
    colsum = np.empty(w, np.int32)
    col = np.empty(w, np.float64)
    for dy in range(dh):
        for x in range(w):
            colsum[x] = 0
        for y in range(yi[dy, 1], yi[dy, 2]):
            row = image[y]
            for x in range(w):
                colsum[x] += row[x]
        for x in range(w):
            col[x] = colsum[x]
        f_lo, f_hi, ch = yf[dy, 0], yf[dy, 1], yf[dy, 2]
        if f_lo != 0.0:
            row = image[yi[dy, 0]]
            for x in range(w):
                col[x] += f_lo * row[x]
        if f_hi != 0.0:
            row = image[yi[dy, 3]]
            for x in range(w):
                col[x] += f_hi * row[x]
        for dx in range(dw):
            s = 0.0
            for x in range(xi[dx, 1], xi[dx, 2]):
                s += col[x]
            s += xf[dx, 0] * col[xi[dx, 0]] + xf[dx, 1] * col[xi[dx, 3]]
            v = np.rint(s / (xf[dx, 2] * ch))
            out[dy, dx] = np.uint8(min(max(v, 0.0), 255.0))


def estimate_background(image: np.ndarray, cell: int) -> np.ndarray:
    """(ceil(h / cell), ceil(w / cell)) float32 background grey level per cell (module
    docstring): cell means, 3x3 minimum, 3x3 mean.

    The cell means are OpenCV's ``INTER_AREA`` shrink (the cells are w / ceil(w / cell)
    pixels wide, not quite ``cell`` when ``cell`` does not divide the frame), computed by
    :func:`_area_means` in one pass (3695 x 2956: ~1.6 ms against OpenCV's ~28 ms), the same
    grey levels (tests/tracker/test_detect_levels.py compares them with ``cv2.resize``)."""
    h, w = image.shape
    dw, dh = -(-w // cell), -(-h // cell)
    xi, xf = _area_table(w, dw)
    yi, yf = _area_table(h, dh)
    means = np.empty((dh, dw), np.uint8)
    _area_means(np.ascontiguousarray(image), xi, xf, yi, yf, means)
    small = means.astype(np.float32)
    kernel = np.ones((3, 3), np.uint8)
    small = cv2.erode(small, kernel, borderType=cv2.BORDER_REPLICATE)
    return cv2.blur(small, (3, 3), borderType=cv2.BORDER_REPLICATE)


# grey levels: a level interpolated in float64 that lies closer than LEVEL_TIE + LEVEL_TIE_SLOPE
# x (the spread of the four cells it is interpolated from) to a half grey level may round the
# other way in OpenCV's arithmetic (float32; its weights are good to ~1.2e-5, so its error grows
# with the step between the cells: measured <= 4e-5 on smooth levels and <= 1.2e-5 per grey
# level of spread on random ones, 3695 x 2956): LevelMap takes those levels from OpenCV
LEVEL_TIE = 6e-5
LEVEL_TIE_SLOPE = 1e-4


def _linear_taps(dsize: int, ssize: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """OpenCV's ``INTER_LINEAR`` taps stretching ``ssize`` samples to ``dsize``: output k
    samples the input at (k + 0.5) ssize / dsize - 0.5 (float32), clamped to the ends:
    (dsize,) int64 the left and right samples, (dsize,) float64 the right one's weight."""
    return _linear_taps_cached(int(dsize), int(ssize))


@cache
def _linear_taps_cached(dsize: int, ssize: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    scale = 1.0 / (dsize / ssize)
    f = ((np.arange(dsize) + 0.5) * scale - 0.5).astype(np.float32)
    s = np.floor(f).astype(np.int64)
    f = (f - s.astype(np.float32)).astype(np.float32)
    f[s < 0] = 0.0
    s[s < 0] = 0
    end = s >= ssize - 1
    f[end] = 0.0
    s[end] = ssize - 1
    taps = (s, np.minimum(s + 1, ssize - 1), f.astype(np.float64))
    for a in taps:
        a.setflags(write=False)
    return taps


@njit(cache=True, nogil=True)
def _bilinear_levels(level, sx, sx1, fx, sy, sy1, fy, out, tie, slope, ties, tie_lo, rows, near):
    """``out`` (h, w) uint8: ``level`` (hc, wc) float32 interpolated bilinearly with the taps
    ``sx``, ``sx1``, ``fx`` (w,) and ``sy``, ``sy1``, ``fy`` (h,) (:func:`_linear_taps`), in
    float64, rounded half to even and saturated (``cv2.convertScaleAbs``). The pixels within
    ``tie + slope * spread`` (spread: max - min of the four cells) of a half grey level
    k + 1/2: their flat indices into ``ties`` (cap,) int64 and k into ``tie_lo`` (cap,) uint8
    (255 at most); returns their count (more than cap: only the first cap are written).
    ``rows``, ``near`` (hc, w) float64: work buffers (the cell rows interpolated along the
    pixel columns, and per cell row and pixel column (1/2 - the tie band)^2)."""
    hc, wc = level.shape
    h, w = out.shape
    for r in range(hc):
        r1 = min(r + 1, hc - 1)
        for x in range(w):
            a, b = level[r, sx[x]], level[r, sx1[x]]
            c, d = level[r1, sx[x]], level[r1, sx1[x]]
            rows[r, x] = a * (1.0 - fx[x]) + b * fx[x]
            spread = np.float64(max(max(a, b), max(c, d)) - min(min(a, b), min(c, d)))
            band = max(0.5 - tie - slope * spread, 0.0)
            near[r, x] = band * band
    cap = ties.size
    n = 0
    flag = np.empty(w, np.uint8)
    for y in range(h):
        a = rows[sy[y]]
        b = rows[sy1[y]]
        lim = near[sy[y]]
        f = fy[y]
        g = 1.0 - f
        o = out[y]
        count = 0
        for x in range(w):  # (vectorised: no branch)
            v = abs(a[x] * g + b[x] * f)
            r = np.rint(v)
            d = v - r
            o[x] = np.uint8(min(r, 255.0))
            t = d * d > lim[x]
            flag[x] = t
            count += t
        if count:
            for x in range(w):
                if flag[x]:
                    if n < cap:
                        ties[n] = y * w + x
                        tie_lo[n] = np.uint8(min(np.floor(abs(a[x] * g + b[x] * f)), 255.0))
                    n += 1
    return n


class LevelMap:
    """The blob level per pixel over one background estimate (:func:`level_map`), with the
    ties left open until a frame needs them.

    ``level`` (h, w) uint8 holds the rounded levels of :func:`_bilinear_levels`. At the few
    pixels of a tie (a level within ``LEVEL_TIE``, plus ``LEVEL_TIE_SLOPE`` per grey level of
    spread, of k + 1/2, which OpenCV may round to k or k + 1) the grey level is OpenCV's only
    once :meth:`settle` was called with a frame whose pixel there exceeds k: a pixel at or
    below k is below the level either way, so it changes nothing in that frame. ``settle``
    takes OpenCV's values from its vertical pass over just those pixels' columns (a resize's
    columns are independent). The detection is OpenCV's (``cv2.resize(INTER_LINEAR)`` float32,
    ``cv2.convertScaleAbs``) pixel for pixel, without its full-size float32 map."""

    CAP = 65536  # ties kept; a background with more (flat, tied) takes OpenCV's map whole
    MIN_COLUMNS = 16  # OpenCV resizes a single column another way: settle 16 at least

    def __init__(
        self,
        shape: tuple[int, int],
        bg: np.ndarray,
        cfg: DetectorConfig,
        reuse: LevelMap | None = None,
    ) -> None:
        """``reuse``: the stream's previous map, whose buffers (``level`` and the work arrays)
        this one takes over when the sizes match (fresh multi-megabyte arrays cost their page
        faults: ~7 ms a 3695 x 2956 map)."""
        h, w = shape
        self.grid = (
            bg + np.maximum(float(cfg.threshold), cfg.relative_level * (255.0 - bg))
        ).astype(np.float32)  # (hc, wc) the cells' levels
        hc, wc = self.grid.shape
        sx, sx1, fx = _linear_taps(w, wc)
        sy, sy1, fy = _linear_taps(h, hc)
        old = reuse._work if reuse is not None and reuse.level.shape == (h, w) else None
        if old is not None and old[0].shape == (hc, w):
            self._work = old
            self.level = reuse.level
        else:
            self._work = (
                np.empty((hc, w)),
                np.empty((hc, w)),
                np.empty(self.CAP, np.int64),
                np.empty(self.CAP, np.uint8),
            )
            self.level = np.empty((h, w), np.uint8)
        rows, near, ties, lo = self._work
        n = _bilinear_levels(
            self.grid, sx, sx1, fx, sy, sy1, fy, self.level, LEVEL_TIE, LEVEL_TIE_SLOPE, ties, lo,
            rows, near,
        )  # fmt: skip
        self._rows: np.ndarray | None = None
        if n > self.CAP:
            full = cv2.resize(self.grid, (w, h), interpolation=cv2.INTER_LINEAR)
            self.level = cv2.convertScaleAbs(full)
            n = 0
        # per band of rows that _runs reads at a time, a level at or below all of its levels
        self.floor = _band_floor(self.grid.min(axis=1), sy, sy1, h, max(1, 16384 // w))
        self.ties = ties[:n].copy()  # (t,) flat indices of the open ties
        self.tie_lo = lo[:n].copy()  # (t,) k of each
        self.settled = 0  # ties settled so far

    def settle(self, image: np.ndarray | None = None) -> np.ndarray:
        """Give OpenCV's grey level to the open ties where ``image`` (h, w) uint8 exceeds k
        (None: to every open tie); returns ``level``."""
        if self.ties.size == 0:
            return self.level
        if image is None:
            need = np.ones(self.ties.size, dtype=bool)
        else:
            need = image.reshape(-1)[self.ties] > self.tie_lo
            if not need.any():
                return self.level
        h, w = self.level.shape
        ys, xs = np.divmod(self.ties[need], w)
        cols = np.unique(xs)
        if cols.size < self.MIN_COLUMNS:
            cols = np.unique(np.concatenate([cols, np.arange(self.MIN_COLUMNS) % w]))
        if self._rows is None:  # OpenCV's horizontal pass, (hc, w) float32
            self._rows = cv2.resize(
                self.grid, (w, self.grid.shape[0]), interpolation=cv2.INTER_LINEAR
            )
        columns = np.ascontiguousarray(self._rows[:, cols])
        exact = cv2.resize(columns, (cols.size, h), interpolation=cv2.INTER_LINEAR)
        values = exact[ys, np.searchsorted(cols, xs)]
        self.level[ys, xs] = cv2.convertScaleAbs(values[None, :])[0]
        self.settled += int(need.sum())
        self.ties, self.tie_lo = self.ties[~need], self.tie_lo[~need]
        return self.level


def level_map(shape: tuple[int, int], bg: np.ndarray, cfg: DetectorConfig) -> np.ndarray:
    """(h, w) uint8 blob level per pixel (module docstring, rounded to a grey level) from the
    background cells ``bg``, interpolated bilinearly between the cells' centres. 255: no pixel
    can be part of a blob there. OpenCV's grey levels (``cv2.resize(INTER_LINEAR)`` float32,
    then ``cv2.convertScaleAbs``) at every pixel: :class:`LevelMap` with every tie settled."""
    return LevelMap(shape, bg, cfg).settle()


@njit(cache=True, nogil=True)
def _join_runs(row, x0, x1, run_label):
    """8-connected components of the runs ``row``, ``x0``, ``x1`` (r,) int64 (sorted row-major,
    no two touching in one row): writes each run's component into ``run_label`` (r,) and returns
    the count. Components are numbered in the order of their first run. A run joins the runs
    of the row above that it touches (diagonals included) by union-find, the smaller run index
    the root."""
    nr = row.size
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
    return count


try:  # LLVM's count-trailing-zeros, as numba exposes it (an internal module: a fallback below)
    from numba.cpython.unsafe.numbers import trailing_zeros as _cttz
except ImportError:  # pragma: no cover - depends on the numba version
    _cttz = None

if _cttz is not None:

    @njit(cache=True, nogil=True, inline="always")
    def _low_byte(v):
        """Index (0-7) of the lowest non-zero byte of the non-zero uint64 ``v``."""
        return np.int64(_cttz(v)) >> 3

else:  # pragma: no cover

    @njit(cache=True, nogil=True, inline="always")
    def _low_byte(v):
        """Index (0-7) of the lowest non-zero byte of the non-zero uint64 ``v``: how many
        byte boundaries its lowest set bit lies above."""
        low = v & (~v + np.uint64(1))
        b = 0
        for k in range(1, 8):
            b += np.int64(low >= (np.uint64(1) << np.uint64(8 * k)))
        return b


@njit(cache=True, nogil=True)
def _runs(image, level_px, floor, runs, pixels):
    """The runs of the pixels of ``image`` (h, w) uint8 above ``level_px`` (h, w) uint8, row by
    row, into ``runs`` (cap, 12) int64: row, x0, x1, the offset of its first pixel in
    ``pixels``, then area and the sums over its pixels of w, w x, w y, w x^2, w y^2, w x y
    (w = image - level, grey levels) and the peak grey level; and the runs' pixels' [grey
    level, blob level] one after the other into ``pixels`` (cap, 2) uint8. Returns the
    numbers of runs and pixels, (-1, -1) when the buffers are too small (the caller grows
    them and calls again: a buffer reassigned inside these loops would slow every access).

    The frame is read in bands of rows that stay in the cache: the comparison into a band
    mask (one byte a pixel, a loop the compiler vectorises), the mask's 8-byte words that hold
    a set pixel, the spans of set bytes in those words (bit operations), and the runs' sums
    from the pixels while they are still in the cache. ``floor`` (ceil(h / band),) uint8: a
    grey level at or below every level of each band (``LevelMap.floor``; empty: none), so
    that a band whose pixels are all at or below it is passed over on its maximum alone,
    without reading its levels (most of a frame's bands hold no LED)."""
    h, w = image.shape
    img = image.reshape(-1)
    lvl = level_px.reshape(-1)
    band = max(1, 16384 // w)  # rows per band
    mask = np.zeros(64 * (band * w // 64 + 2), np.uint8)  # whole groups of 8 words, one spare
    words = mask.view(np.uint64)
    group = np.empty(words.size // 8, np.uint64)
    cap_r, cap_p = runs.shape[0], pixels.shape[0]
    nr = 0
    npx = 0
    full = np.uint64(0xFFFFFFFFFFFFFFFF)
    for y0 in range(0, h, band):
        lo = y0 * w
        hi = min(y0 + band, h) * w
        m = hi - lo
        a_img = img[lo:hi]
        if floor.size > 0:
            top = np.uint8(0)
            for j in range(m):  # (vectorised)
                top = max(top, a_img[j])
            if top <= floor[y0 // band]:
                continue
        a_lvl = lvl[lo:hi]
        for j in range(m):
            mask[j] = np.uint8(a_img[j] > a_lvl[j])
        for j in range(m, m + 64):
            mask[j] = 0
        # the band's 64-byte groups holding a set pixel (eight words OR-ed, vectorised)
        nwb = (m + 7) // 8
        ngb = (nwb + 7) // 8
        for g in range(ngb):
            k = 8 * g
            group[g] = (
                words[k] | words[k + 1] | words[k + 2] | words[k + 3]
                | words[k + 4] | words[k + 5] | words[k + 6] | words[k + 7]
            )  # fmt: skip
        first = nr
        y, row_lo = y0, lo  # the row of the span at hand, its first pixel's flat index
        for g in range(ngb):
            if group[g] == 0:
                continue
            for i in range(8 * g, 8 * g + 8):
                v = words[i]
                if v == 0:
                    continue
                if nr + 8 > cap_r:  # room for this word's runs (at most 4, 8 across row ends)
                    return -1, -1
                v *= np.uint64(0xFF)  # set bytes 1 -> 0xFF
                while v != 0:
                    s = _low_byte(v)
                    rest = ~v & (full << np.uint64(8 * s))  # the clear bytes from s on
                    e = 7 if rest == 0 else _low_byte(rest) - 1
                    a, b = lo + 8 * i + s, lo + 8 * i + e
                    v = np.uint64(0) if e == 7 else v & (full << np.uint64(8 * (e + 1)))
                    while a <= b:  # (a span crosses a row end only if w is not a multiple of 8)
                        while a >= row_lo + w:  # the spans come in order: no division
                            y += 1
                            row_lo += w
                        stop = min(b, row_lo + w - 1)
                        xa = a - row_lo
                        if nr > first and runs[nr - 1, 2] == xa - 1 and runs[nr - 1, 0] == y:
                            runs[nr - 1, 2] = xa + (stop - a)  # the run goes on from the last word
                        else:
                            runs[nr, 0], runs[nr, 1], runs[nr, 2] = y, xa, xa + (stop - a)
                            nr += 1
                        a = stop + 1
        # the band's runs: sums and pixels, from the cache
        for r in range(first, nr):
            y, xa, xb = runs[r, 0], runs[r, 1], runs[r, 2]
            if npx + (xb - xa + 1) > cap_p:
                return -1, -1
            runs[r, 3] = npx
            base = y * w
            area = sw = swx = swy = swxx = swyy = swxy = peak = 0
            for x in range(xa, xb + 1):
                vi = img[base + x]
                li = lvl[base + x]
                pixels[npx, 0] = vi
                pixels[npx, 1] = li
                npx += 1
                v_ = np.int64(vi)
                wt = v_ - np.int64(li)
                wx = wt * x
                area += 1
                sw += wt
                swx += wx
                swy += wt * y
                swxx += wx * x
                swyy += wt * y * y
                swxy += wx * y
                peak = max(peak, v_)
            runs[r, 4], runs[r, 5], runs[r, 6], runs[r, 7] = area, sw, swx, swy
            runs[r, 8], runs[r, 9], runs[r, 10], runs[r, 11] = swxx, swyy, swxy, peak
    return nr, npx


@njit(cache=True, nogil=True)
def _blob_sums(image, level_px, floor, runs, pixels, split_area, split_level):
    """Statistics (m, 7) per blob of the pixels of ``image`` above ``level_px`` (buffers
    ``runs``, ``pixels``: :func:`_runs`), and False when the buffers were too small: the
    components, each larger than ``split_area`` pixels replaced by its cores at
    ``split_level`` when it has two or more (module docstring). Rows: area, flux, sums of
    w x, w y, w x^2, w y^2, w x y. A component's sums are added up per run in integers
    (exact, in any order); a core's weights are not integers: its sums add its pixels one by
    one in row-major order."""
    nr, npx = _runs(image, level_px, floor, runs, pixels)
    if nr < 0:
        return np.zeros((0, 7)), False
    row = runs[:nr, 0].copy()
    x0 = runs[:nr, 1].copy()
    x1 = runs[:nr, 2].copy()
    run_label = np.empty(nr, np.int64)
    count = _join_runs(row, x0, x1, run_label)
    total = np.zeros((count, 8), np.int64)
    for r in range(nr):
        j = run_label[r]
        for c in range(7):
            total[j, c] += runs[r, 4 + c]
        total[j, 7] = max(total[j, 7], runs[r, 11])
    stats = np.empty((count, 7))
    for j in range(count):
        for c in range(7):
            stats[j, c] = np.float64(total[j, c])
    # core runs: in the runs of the big components, the spans above the core level
    # ``level + split_level (peak - level)``
    cap = 0
    for r in range(nr):
        if total[run_label[r], 0] > split_area:
            cap += (x1[r] - x0[r]) // 2 + 1
    if cap == 0:
        return stats, True
    c_row = np.empty(cap, np.int64)
    c_x0 = np.empty(cap, np.int64)
    c_x1 = np.empty(cap, np.int64)
    c_at = np.empty(cap, np.int64)  # where its pixels are in ``pixels``
    c_of = np.empty(cap, np.int64)  # the component
    nq = 0
    for r in range(nr):
        j = run_label[r]
        if total[j, 0] <= split_area:
            continue
        peak = total[j, 7]
        inside = False
        for x in range(x0[r], x1[r] + 1):
            k = runs[r, 3] + x - x0[r]
            lv = np.float64(pixels[k, 1])
            if pixels[k, 0] > lv + split_level * (peak - lv):
                if not inside:
                    c_row[nq], c_x0[nq], c_at[nq], c_of[nq] = row[r], x, k, j
                    nq += 1
                    inside = True
                c_x1[nq - 1] = x
            else:
                inside = False
    if nq == 0:
        return stats, True
    core_label = np.empty(nq, np.int64)
    n_core = _join_runs(c_row[:nq], c_x0[:nq], c_x1[:nq], core_label)
    first_parent = np.zeros(n_core, np.int64)
    for q in range(nq):
        first_parent[core_label[q]] = c_of[q]
    cores_of = np.zeros(count, np.int64)
    for c in range(n_core):
        cores_of[first_parent[c]] += 1
    # the cores of the components that split (weights I - core level), renumbered in order
    new_id = np.full(n_core, -1, np.int64)
    n_keep = 0
    for c in range(n_core):
        if cores_of[first_parent[c]] >= 2:
            new_id[c] = n_keep
            n_keep += 1
    n_whole = 0
    for j in range(count):
        if cores_of[j] < 2:
            n_whole += 1
    out = np.zeros((n_whole + n_keep, 7))
    m = 0
    for j in range(count):
        if cores_of[j] < 2:
            out[m] = stats[j]
            m += 1
    for q in range(nq):
        c = new_id[core_label[q]]
        if c < 0:
            continue
        o = n_whole + c
        s0, s1, s2, s3 = out[o, 0], out[o, 1], out[o, 2], out[o, 3]
        s4, s5, s6 = out[o, 4], out[o, 5], out[o, 6]
        y = np.float64(c_row[q])
        peak = total[c_of[q], 7]
        for xi in range(c_x0[q], c_x1[q] + 1):
            k = c_at[q] + xi - c_x0[q]
            lv = np.float64(pixels[k, 1])
            wi = pixels[k, 0] - (lv + split_level * (peak - lv))
            x = np.float64(xi)
            wx = wi * x
            wy = wi * y
            s0 += 1.0
            s1 += wi * 1.0
            s2 += wx
            s3 += wy
            s4 += wx * x
            s5 += wy * y
            s6 += wx * y
        out[o, 0], out[o, 1], out[o, 2], out[o, 3] = s0, s1, s2, s3
        out[o, 4], out[o, 5], out[o, 6] = s4, s5, s6
    return out, True


@njit(cache=True, nogil=True)
def _blobs(
    image, level_px, floor, runs, pixels, split_area, split_level, min_area, max_area, min_flux
):
    """The blobs of the pixels of ``image`` above ``level_px`` (``floor``, buffers ``runs``,
    ``pixels``: :func:`_runs`; the last output False: they were too small): (uv (m, 2),
    area (m,) int64, flux (m,), cov (m, 3)) of the components and cores (:func:`_blob_sums`)
    with ``min_area`` <= area <= ``max_area`` and flux >= ``min_flux`` (:class:`Blobs`)."""
    stats, ok = _blob_sums(image, level_px, floor, runs, pixels, split_area, split_level)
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
    return uv, area, flux, cov, ok


def detect_with_background(image: np.ndarray, bg: np.ndarray, cfg: DetectorConfig) -> Blobs:
    """Blobs of ``image`` (h, w) uint8 over the background cells ``bg``
    (:func:`estimate_background`)."""
    return detect_with_level(image, level_map(image.shape, bg, cfg), cfg)


_NO_FLOOR = np.zeros(0, np.uint8)


@njit(cache=True, nogil=True)
def _band_floor(row_min, sy, sy1, h, band):
    """(ceil(h / band),) uint8: per band of ``band`` pixel rows, a grey level at or below all
    of its levels (the ``floor`` of :func:`_runs`): the lowest cell level of the cell rows
    its pixel rows are interpolated from (``row_min`` (hc,) float32 each cell row's lowest;
    the taps ``sy``, ``sy1`` (h,) of :func:`_linear_taps`), rounded down, less 1 (a tie may
    settle one grey level lower; the interpolation lies between its cells' levels)."""
    out = np.empty((h + band - 1) // band, np.uint8)
    for b in range(out.size):
        y0 = b * band
        y1 = min(y0 + band, h) - 1
        lowest = np.float64(row_min[sy[y0]])
        for r in range(sy[y0], sy1[y1] + 1):
            lowest = min(lowest, np.float64(row_min[r]))
        out[b] = np.uint8(min(max(np.floor(lowest) - 1.0, 0.0), 255.0))
    return out


class DetectScratch:
    """Buffers of the compiled detection (:func:`_runs`), kept between frames and doubled
    whenever a frame needs more: a frame allocates nothing large."""

    def __init__(self, runs: int = 4096, pixels: int = 32768) -> None:
        self.runs = np.empty((runs, 12), np.int64)
        self.pixels = np.empty((pixels, 2), np.uint8)

    def grow(self) -> None:
        self.runs = np.empty((2 * self.runs.shape[0], 12), np.int64)
        self.pixels = np.empty((2 * self.pixels.shape[0], 2), np.uint8)


def detect_with_level(
    image: np.ndarray,
    level_px: np.ndarray,
    cfg: DetectorConfig,
    stages: StageClock | None = None,
    scratch: DetectScratch | None = None,
    floor: np.ndarray | None = None,
) -> Blobs:
    """Blobs of ``image`` (h, w) uint8 whose pixels exceed ``level_px`` (h, w) uint8
    (:func:`level_map`); ``stages`` times it (``detect.blobs``); ``scratch`` the buffers to
    use (a stream of frames keeps one); ``floor`` the levels' band floors (:func:`_runs`,
    ``LevelMap.floor``; None: every band is compared)."""
    scratch = scratch or DetectScratch()
    image = np.ascontiguousarray(image)
    level_px = np.ascontiguousarray(level_px)
    if floor is None:
        floor = _NO_FLOOR
    while True:
        uv, area, flux, cov, ok = _blobs(
            image,
            level_px,
            floor,
            scratch.runs,
            scratch.pixels,
            cfg.split_area,
            cfg.split_level,
            cfg.min_area,
            cfg.max_area,
            cfg.min_flux,
        )
        if ok:
            break
        scratch.grow()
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
        self.level: np.ndarray | None = None  # per pixel (level_map; LevelMap.settle)
        self.levels: LevelMap | None = None
        self._age = 0
        self._shape: tuple[int, int] | None = None
        self.stages: StageClock | None = None  # times the stages when set (Tracker.time_stages)
        self.scratch = DetectScratch()

    def __call__(self, image: np.ndarray) -> Blobs:
        _check_image(image)
        cfg = self.config
        if (
            self.background is None
            or self._shape != image.shape
            or self._age >= cfg.background_every
        ):
            self.background = estimate_background(image, cfg.background_cell)
            self.levels = LevelMap(image.shape, self.background, cfg, reuse=self.levels)
            self._shape = image.shape
            self._age = 0
            if self.stages is not None:
                self.stages.lap("detect.background")
        self._age += 1
        assert self.levels is not None
        self.level = self.levels.settle(image)  # this frame's ties (LevelMap)
        floor = self.levels.floor
        return detect_with_level(image, self.level, cfg, self.stages, self.scratch, floor)
