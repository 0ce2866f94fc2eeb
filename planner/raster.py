"""Raster helpers shared by colour images and frame sequences: reading PNG / GIF files, turning
a pixel mask into shapely polygons, and fitting many geometries into a box with one transform.

Pixel geometry is in pixel units with y up (x = column, y = -row): the picture appears upright in
the arena once fitted. Masks are traced as :func:`planner.patterns.image` traces them: outlines
through pixel centres grown by half a pixel to the pixels' true outline, specks under 4 pixels
dropped, simplified to half a pixel.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import shapely
from shapely import affinity
from shapely.geometry import MultiPolygon, Polygon
from shapely.geometry.base import BaseGeometry

from planner.patterns import PatternError

_SPECK = 4.0  # px^2: smaller pieces of a mask are dropped


@dataclass(frozen=True)
class Fit:
    """x_m = scale * x_px + x_offset, y_m = scale * y_px + y_offset (pixel geometry y up)."""

    scale: float  # m per pixel
    x_offset: float
    y_offset: float

    def apply(self, geometry: BaseGeometry) -> BaseGeometry:
        s = self.scale
        return affinity.affine_transform(geometry, [s, 0.0, 0.0, s, self.x_offset, self.y_offset])


def read_image(file: str | Path, what: str = "PNG") -> np.ndarray:
    """The image as uint8 (h, w) grey, (h, w, 3) BGR or (h, w, 4) BGRA; PatternError naming the
    file when it cannot be read. 16-bit images are scaled to 8 bits."""
    import cv2

    path = Path(file)
    img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if img is None:
        reason = "file not found" if not path.exists() else "not a readable image"
        raise PatternError(f"cannot read {what} {path}: {reason}")
    return _to_uint8(img)


def read_gif(file: str | Path) -> list[np.ndarray]:
    """The frames of an animated GIF (or any animation OpenCV reads: APNG, WebP) as uint8 BGR(A)
    images, each the full composited frame."""
    import cv2

    path = Path(file)
    if not path.exists():
        raise PatternError(f"cannot read GIF {path}: file not found")
    frames: list[np.ndarray] = []
    if hasattr(cv2, "imreadanimation"):  # OpenCV >= 4.11
        ok, anim = cv2.imreadanimation(str(path))
        if ok:
            frames = [_to_uint8(f) for f in anim.frames]
    if not frames:
        ok, imgs = cv2.imreadmulti(str(path), flags=cv2.IMREAD_UNCHANGED)
        if ok:
            frames = [_to_uint8(f) for f in imgs]
    if not frames:
        raise PatternError(f"cannot read GIF {path}: not a readable animation")
    return frames


def opaque(img: np.ndarray) -> np.ndarray:
    """(h, w) bool: pixels at least half opaque (all of them when there is no alpha channel)."""
    if img.ndim == 3 and img.shape[2] == 4:
        return img[:, :, 3] >= 128
    return np.ones(img.shape[:2], dtype=bool)


def threshold_mask(img: np.ndarray, threshold: float) -> np.ndarray:
    """(h, w) bool: pixels whose grey value is above ``threshold`` (0..255) and that are not
    transparent -- the rule of :func:`planner.patterns.image`."""
    import cv2

    if not 0 <= threshold < 255:
        raise PatternError(f"image threshold must be in [0, 255), got {threshold}")
    if img.ndim == 3 and img.shape[2] == 4:
        gray = cv2.cvtColor(img[:, :, :3], cv2.COLOR_BGR2GRAY)
        return (gray > threshold) & (img[:, :, 3] > 0)
    if img.ndim == 3:
        return cv2.cvtColor(img, cv2.COLOR_BGR2GRAY) > threshold
    return img > threshold


def mask_geometry(mask: np.ndarray, origin: tuple[int, int] = (0, 0)) -> BaseGeometry:
    """The polygons (with holes) of a boolean pixel mask (h, w), in pixel units with y up;
    ``origin`` (row, col) is where the mask sits in a larger image (for cropped masks). Empty
    geometry for an empty mask."""
    import cv2

    m = np.ascontiguousarray(mask, dtype=np.uint8)
    if int(m.sum()) == 0:
        return Polygon()
    contours, hierarchy = cv2.findContours(m, cv2.RETR_CCOMP, cv2.CHAIN_APPROX_SIMPLE)
    if hierarchy is None:
        return Polygon()
    hierarchy = hierarchy.reshape(-1, 4)
    polys: list[Polygon] = []
    for i, contour in enumerate(contours):
        if hierarchy[i, 3] != -1 or len(contour) < 3:
            continue  # holes are collected from their parent below
        shell = contour.reshape(-1, 2).astype(np.float64)
        holes = []
        child = hierarchy[i, 2]
        while child != -1:
            if len(contours[child]) >= 3:
                holes.append(contours[child].reshape(-1, 2).astype(np.float64))
            child = hierarchy[child, 0]
        polys.extend(polygons_of(shapely.make_valid(Polygon(shell, holes))))
    if not polys:
        return Polygon()
    geom = shapely.unary_union(polys).buffer(0.5, join_style="mitre")
    geom = shapely.unary_union([p for p in polygons_of(geom) if p.area >= _SPECK])
    if geom.is_empty:
        return Polygon()
    geom = geom.simplify(0.5)
    r0, c0 = origin
    # x = column, y = -row: image rows go down, the arena's y goes up
    return affinity.affine_transform(geom, [1.0, 0.0, 0.0, -1.0, float(c0), -float(r0)])


def fit_into(geometries: Sequence[BaseGeometry], fit_box: Sequence[float]) -> Fit:
    """The one uniform scale and shift that fits the union of the geometries' bounds centred
    into ``fit_box`` = [x_min, y_min, x_max, y_max] m keeping the aspect ratio (the rule of
    :func:`planner.patterns.image`, applied to all geometries together)."""
    box = np.asarray(fit_box, dtype=np.float64)
    if box.shape != (4,) or not np.all(np.isfinite(box)):
        raise PatternError(f"fit box must be [x_min, y_min, x_max, y_max], got {fit_box!r}")
    if not (box[2] > box[0] and box[3] > box[1]):
        raise PatternError(f"fit box must have x_max > x_min and y_max > y_min, got {box.tolist()}")
    bounds = np.array([g.bounds for g in geometries if not g.is_empty], dtype=np.float64)
    if len(bounds) == 0:
        raise PatternError("shape has no extent to fit into the box")
    x0, y0 = bounds[:, 0].min(), bounds[:, 1].min()
    x1, y1 = bounds[:, 2].max(), bounds[:, 3].max()
    return fit_bounds((x0, y0, x1, y1), box)


def fit_bounds(bounds: Sequence[float], box: Sequence[float]) -> Fit:
    """The Fit that maps bounds (x0, y0, x1, y1) centred into box, keeping the aspect ratio."""
    x0, y0, x1, y1 = (float(v) for v in bounds)
    w, h = x1 - x0, y1 - y0
    if w <= 0 and h <= 0:
        raise PatternError("shape has no extent to fit into the box")
    bw, bh = box[2] - box[0], box[3] - box[1]
    s = min(bw / w if w > 0 else math.inf, bh / h if h > 0 else math.inf)
    cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
    bx, by = (box[0] + box[2]) / 2, (box[1] + box[3]) / 2
    return Fit(float(s), float(bx - s * cx), float(by - s * cy))


def polygons_of(geom: BaseGeometry) -> list[Polygon]:
    """The non-empty polygons of any geometry (collections flattened, lines dropped)."""
    if isinstance(geom, Polygon):
        return [geom] if not geom.is_empty else []
    if hasattr(geom, "geoms"):
        return [p for g in geom.geoms for p in polygons_of(g)]
    return []


def as_area(polys: Sequence[Polygon]) -> BaseGeometry:
    """One Polygon, or a MultiPolygon of several, from disjoint polygons."""
    polys = [p for p in polys if not p.is_empty]
    if len(polys) == 1:
        return polys[0]
    return MultiPolygon(polys)


def _to_uint8(img: np.ndarray) -> np.ndarray:
    if img.dtype == np.uint8:
        return img
    return (img.astype(np.float64) * (255.0 / np.iinfo(img.dtype).max)).astype(np.uint8)
