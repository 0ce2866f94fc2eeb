"""Colour images: a colour drawing (RGB or RGBA PNG) becomes one pattern per colour region
(docs/architecture.md section 12, ``shape = "image"`` with ``colors = "image"``).

1. **Quantise** (:func:`quantise`) the opaque pixels (alpha >= 128) to at most ``max_colors``
   colours plus a background. An image with at most max_colors + 1 distinct colours keeps them
   exactly; otherwise k-means (OpenCV, k = max_colors + 1, k-means++ starts, seeded: the same
   file gives the same result) in CIE Lab on up to 20000 seeded sample pixels, every pixel then
   taking its nearest centre. Then, in this order:
   - colours closer than ``merge_delta`` (CIE76 Delta E, default 12) are one colour;
   - *edge colours* -- the blends that anti-aliasing leaves along outlines, recognised by having
     (almost) no pixel left after an erosion by 2 px (under 5 % of their pixels survive) -- give
     their pixels to the nearest remaining colour (by each pixel's own colour);
   - the background colour, the most common value on the image border (a transparent border
     means there is none), is outside like transparent pixels;
   - beyond ``max_colors`` colours, the smallest give their pixels to the nearest kept colour or
     the background.
   A colour's RGB is the per-channel median of its pixels (the drawn colour, not a blend).
2. **Regions**: the 8-connected components of each colour. A region too small for one robot --
   area below ``min_region_area`` m^2, default min_spacing^2 at the fit scale (estimated from
   the foreground's pixel bounds) -- merges into its largest neighbouring region (taking that
   region's colour), smallest first; one with no coloured neighbour is dropped.
3. **Patterns**: each region is traced like :func:`planner.patterns.image` (holes kept), all
   regions are fitted into ``fit_box`` with one transform (the drawing's layout is kept), and
   regions that touch are pulled apart by a ``gap`` (m, default 0.01) so that a step's patterns
   do not intersect (:func:`planner.show.validate_step`); each is a
   :class:`planner.patterns.Pattern` of kind "image" in its colour, ordered by colour (most
   pixels first), then by area. Goals split over them by area like over any patterns.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import shapely

from planner.patterns import Pattern, PatternError
from planner.raster import as_area, fit_bounds, fit_into, mask_geometry, opaque, polygons_of
from planner.raster import read_image as _read_image

DEFAULT_MAX_COLORS = 6
DEFAULT_GAP = 0.01  # m between touching regions
DEFAULT_MERGE_DELTA = 12.0  # CIE76 Delta E under which two colours are one
_SAMPLES = 20000  # pixels k-means runs on at most
_EDGE_ERODE = 5  # px, the erosion kernel that finds edge colours (a 2 px erosion)
_EDGE_CORE = 0.05  # fraction of pixels surviving the erosion under which a colour is an edge
_SPECK_PX = 4.0  # px^2: pieces of a region left smaller than this by the gap are dropped


@dataclass(frozen=True)
class Quantised:
    """A quantised image.

    labels:     (h, w) int64, the palette index of each pixel, -1 outside (transparent or
                background)
    palette:    (k, 3) uint8 RGB, ordered by pixel count, most first
    counts:     (k,) int64 pixels per palette colour
    background: RGB of the background colour, None when the border is transparent
    """

    labels: np.ndarray
    palette: np.ndarray
    counts: np.ndarray
    background: tuple[int, int, int] | None


def color_image(
    file: str | Path,
    fit_box: Sequence[float],
    *,
    max_colors: int = DEFAULT_MAX_COLORS,
    min_spacing: float = 0.11,
    min_region_area: float | None = None,
    gap: float = DEFAULT_GAP,
    seed: int = 0,
    merge_delta: float = DEFAULT_MERGE_DELTA,
) -> list[Pattern]:
    """The colour regions of an RGB(A) PNG as patterns fitted into ``fit_box`` = [x_min, y_min,
    x_max, y_max] m (module docstring). ``min_spacing`` (m) is the robot type's minimum goal
    spacing; ``min_region_area`` (m^2) overrides min_spacing^2 as the smallest region kept."""
    img = _read_image(file)
    return color_patterns(
        img,
        fit_box,
        max_colors=max_colors,
        min_spacing=min_spacing,
        min_region_area=min_region_area,
        gap=gap,
        seed=seed,
        merge_delta=merge_delta,
        source=str(file),
    )


def color_patterns(
    img: np.ndarray,
    fit_box: Sequence[float],
    *,
    max_colors: int = DEFAULT_MAX_COLORS,
    min_spacing: float = 0.11,
    min_region_area: float | None = None,
    gap: float = DEFAULT_GAP,
    seed: int = 0,
    merge_delta: float = DEFAULT_MERGE_DELTA,
    source: str = "image",
) -> list[Pattern]:
    """:func:`color_image` for an image already read: uint8 (h, w, 3) BGR or (h, w, 4) BGRA as
    OpenCV reads it."""
    import cv2

    if not gap >= 0:
        raise PatternError(f"colour image gap must be >= 0 m, got {gap}")
    if not min_spacing >= 0:
        raise PatternError(f"min_spacing must be >= 0 m, got {min_spacing}")
    box = np.asarray(fit_box, dtype=np.float64)
    q = quantise(img, max_colors, seed=seed, merge_delta=merge_delta)
    fg = q.labels >= 0
    if not np.any(fg):
        raise PatternError(
            f"colour image has no coloured pixel (all transparent or background): {source}"
        )
    rows, cols = np.nonzero(fg)
    pixel_bounds = (cols.min() - 0.5, -(rows.max() + 0.5), cols.max() + 0.5, -(rows.min() - 0.5))
    scale = fit_bounds(pixel_bounds, box).scale  # m per pixel
    min_area = min_spacing**2 if min_region_area is None else float(min_region_area)
    region, region_label, region_box = _regions(q.labels, len(q.palette), cv2)
    _merge_small(region, region_label, region_box, min_area / scale**2, cv2)

    pixel_geoms: list[tuple[int, object]] = []
    for r in np.unique(region[region >= 0]):
        x, y, w, h = region_box[r]
        crop = region[y : y + h, x : x + w] == r
        geom = mask_geometry(crop, origin=(int(y), int(x)))
        if not geom.is_empty:
            pixel_geoms.append((int(region_label[r]), geom))
    if not pixel_geoms:
        raise PatternError(f"colour image has no region large enough to trace: {source}")
    fit = fit_into([g for _, g in pixel_geoms], box)
    geoms = [fit.apply(g) for _, g in pixel_geoms]
    labels = [lab for lab, _ in pixel_geoms]
    speck = _SPECK_PX * fit.scale**2
    out: list[tuple[int, float, Pattern]] = []
    tree = shapely.STRtree(geoms)
    for i, g in enumerate(geoms):
        near = [int(j) for j in tree.query(g, predicate="dwithin", distance=gap) if j != i]
        if near and gap > 0:
            others = shapely.unary_union([geoms[j] for j in near]).buffer(0.5 * gap)
            g = g.difference(others)
        elif near:
            g = g.difference(shapely.unary_union([geoms[j] for j in near]))
        polys = [p for p in polygons_of(g) if p.area >= speck]
        if not polys:
            continue
        geom = shapely.normalize(as_area(polys))
        color = tuple(int(v) for v in q.palette[labels[i]])
        out.append((labels[i], -geom.area, Pattern("image", geom, color)))  # type: ignore[arg-type]
    out.sort(key=lambda item: (item[0], item[1]))
    return [p for _, _, p in out]


def quantise(
    img: np.ndarray,
    max_colors: int = DEFAULT_MAX_COLORS,
    *,
    seed: int = 0,
    merge_delta: float = DEFAULT_MERGE_DELTA,
) -> Quantised:
    """Quantise a uint8 BGR(A) or grey image to at most ``max_colors`` colours and a background
    (module docstring, step 1)."""
    import cv2

    if isinstance(max_colors, bool) or int(max_colors) != max_colors or max_colors < 1:
        raise PatternError(f"max_colors must be an integer >= 1, got {max_colors!r}")
    max_colors = int(max_colors)
    if img.ndim == 2:
        img = cv2.cvtColor(img, cv2.COLOR_GRAY2BGR)
    h, w = img.shape[:2]
    op = opaque(img)
    bgr = np.ascontiguousarray(img[:, :, :3])
    pix = bgr[op]
    if len(pix) == 0:
        raise PatternError("colour image is fully transparent")
    lab = _to_lab(pix, cv2)
    packed = (pix[:, 0].astype(np.int64) << 16) | (pix[:, 1].astype(np.int64) << 8) | pix[:, 2]
    uniq, inverse = np.unique(packed, return_inverse=True)
    k = max_colors + 1  # the background takes one colour
    if len(uniq) <= k:
        label = inverse.reshape(-1).astype(np.int64)
        centres = _to_lab(np.column_stack([uniq >> 16, (uniq >> 8) & 255, uniq & 255]), cv2)
    else:
        rng = np.random.default_rng(seed)
        take = np.sort(rng.choice(len(lab), size=min(len(lab), _SAMPLES), replace=False))
        cv2.setRNGSeed(int(seed))
        criteria = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 100, 0.05)
        _, _, centres = cv2.kmeans(
            np.ascontiguousarray(lab[take]), k, None, criteria, 3, cv2.KMEANS_PP_CENTERS
        )
        centres = centres.astype(np.float64)
        label = _nearest(lab, centres)
    label, centres = _merge_close(label, lab, centres, merge_delta)

    image = np.full((h, w), -1, dtype=np.int64)
    image[op] = label
    # edge colours: blends along outlines, gone after a 2 px erosion
    kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (_EDGE_ERODE, _EDGE_ERODE))
    present = np.unique(label)
    edge = []
    for c in present:
        mask = (image == c).astype(np.uint8)
        core = int(cv2.erode(mask, kernel, borderType=cv2.BORDER_REPLICATE).sum())
        if core < _EDGE_CORE * int(mask.sum()):
            edge.append(int(c))
    keep = [int(c) for c in present if int(c) not in edge]
    if edge and keep:
        moved = np.isin(label, edge)
        label[moved] = np.asarray(keep)[_nearest(lab[moved], centres[keep])]
        image[op] = label

    border = np.concatenate([image[0, :], image[-1, :], image[1:-1, 0], image[1:-1, -1]])
    values, counts = np.unique(border, return_counts=True)
    bg = int(values[int(np.argmax(counts))])
    counts_all = np.bincount(label, minlength=len(centres))
    fg = [int(c) for c in np.unique(label) if int(c) != bg]
    fg.sort(key=lambda c: -counts_all[c])
    kept, dropped = fg[:max_colors], fg[max_colors:]
    if dropped:
        targets = kept + ([bg] if bg >= 0 else [])
        moved = np.isin(label, dropped)
        label[moved] = np.asarray(targets)[_nearest(lab[moved], centres[targets])]
    background = None
    if bg >= 0:
        background = _median_rgb(pix[label == bg])
    out = np.full(len(label), -1, dtype=np.int64)
    counts_kept = np.bincount(label, minlength=len(centres))
    kept.sort(key=lambda c: -counts_kept[c])
    palette = []
    for index, c in enumerate(kept):
        sel = label == c
        out[sel] = index
        palette.append(_median_rgb(pix[sel]))
    labels = np.full((h, w), -1, dtype=np.int64)
    labels[op] = out
    return Quantised(
        labels,
        np.array(palette, dtype=np.uint8).reshape(-1, 3),
        np.array([counts_kept[c] for c in kept], dtype=np.int64),
        background,
    )


# --------------------------------------------------------------------------------------------
# helpers


def _to_lab(bgr: np.ndarray, cv2) -> np.ndarray:
    """(n, 3) float32 CIE Lab (L 0..100) of (n, 3) BGR 0..255."""
    arr = np.asarray(bgr, dtype=np.float32).reshape(-1, 3) / 255.0
    n = len(arr)
    # laid out as a wide image: OpenCV converts an (n, 1) column several times slower
    width = 512
    rows = -(-n // width)
    padded = np.zeros((rows * width, 3), dtype=np.float32)
    padded[:n] = arr
    lab = cv2.cvtColor(padded.reshape(rows, width, 3), cv2.COLOR_BGR2Lab)
    return lab.reshape(-1, 3)[:n]


def _nearest(points: np.ndarray, centres: np.ndarray) -> np.ndarray:
    """(n,) index of the nearest centre (k, 3) of each point (n, 3)."""
    d = ((points[:, None, :] - np.asarray(centres, dtype=np.float32)[None, :, :]) ** 2).sum(-1)
    return np.argmin(d, axis=1).astype(np.int64)


def _merge_close(
    label: np.ndarray, lab: np.ndarray, centres: np.ndarray, delta: float
) -> tuple[np.ndarray, np.ndarray]:
    """Merge colours whose centres are closer than delta (Lab), the smaller into the larger,
    closest pair first; merged centres are the pixel mean."""
    centres = np.asarray(centres, dtype=np.float64).copy()
    label = label.copy()
    alive = np.bincount(label, minlength=len(centres)) > 0
    while True:
        idx = np.flatnonzero(alive)
        if len(idx) < 2:
            break
        d = np.linalg.norm(centres[idx, None, :] - centres[None, idx, :], axis=-1)
        np.fill_diagonal(d, np.inf)
        i, j = np.unravel_index(int(np.argmin(d)), d.shape)
        if d[i, j] >= delta:
            break
        a, b = int(idx[i]), int(idx[j])
        counts = np.bincount(label, minlength=len(centres))
        big, small = (a, b) if counts[a] >= counts[b] else (b, a)
        label[label == small] = big
        centres[big] = lab[label == big].mean(axis=0)
        alive[small] = False
    return label, centres


def _median_rgb(bgr: np.ndarray) -> tuple[int, int, int]:
    m = np.median(bgr.reshape(-1, 3), axis=0)
    return int(round(m[2])), int(round(m[1])), int(round(m[0]))


def _regions(labels: np.ndarray, k: int, cv2) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(region id (h, w) int64, -1 outside; colour label per region (r,); bounding box per
    region (r, 4) as x, y, w, h px) of the 8-connected components of every colour."""
    region = np.full(labels.shape, -1, dtype=np.int64)
    region_label: list[int] = []
    boxes: list[np.ndarray] = []
    for c in range(k):
        count, comp, stats, _ = cv2.connectedComponentsWithStats(
            (labels == c).astype(np.uint8), connectivity=8
        )
        if count <= 1:
            continue
        base = len(region_label)
        sel = comp > 0
        region[sel] = base + comp[sel] - 1
        region_label.extend([c] * (count - 1))
        boxes.extend(stats[1:, :4])
    return (
        region,
        np.array(region_label, dtype=np.int64),
        np.array(boxes, dtype=np.int64).reshape(-1, 4),
    )


def _merge_small(
    region: np.ndarray, region_label: np.ndarray, region_box: np.ndarray, min_px: float, cv2
) -> None:
    """In place: regions under min_px pixels join their largest neighbouring region (smallest
    first) or, with no coloured neighbour, go outside."""
    area = np.bincount(region[region >= 0], minlength=len(region_label)).astype(np.float64)
    h, w = region.shape
    kernel = np.ones((3, 3), np.uint8)
    for r in np.argsort(area, kind="stable"):
        if area[r] >= min_px or area[r] == 0:
            continue
        x, y, bw, bh = region_box[r]
        x0, y0 = max(x - 1, 0), max(y - 1, 0)
        x1, y1 = min(x + bw + 1, w), min(y + bh + 1, h)
        crop = region[y0:y1, x0:x1]
        mine = crop == r
        ring = cv2.dilate(mine.astype(np.uint8), kernel).astype(bool) & ~mine
        near = np.unique(crop[ring])
        near = near[near >= 0]
        if len(near) == 0:
            crop[mine] = -1
        else:
            target = int(near[int(np.argmax(area[near]))])
            crop[mine] = target
            area[target] += area[r]
            tx, ty, tw, th = region_box[target]
            nx0, ny0 = min(tx, x), min(ty, y)
            nx1, ny1 = max(tx + tw, x + bw), max(ty + th, y + bh)
            region_box[target] = (nx0, ny0, nx1 - nx0, ny1 - ny0)
        area[r] = 0
