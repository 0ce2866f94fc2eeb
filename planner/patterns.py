"""Patterns: a shape in arena metres plus an RGB colour.

A filled pattern is a shapely Polygon or MultiPolygon (holes allowed); a line pattern is a
LineString (a closed polyline repeats its first point) or, for a stroked SVG with several
subpaths, a MultiLineString. Every constructor validates its input and raises
:class:`PatternError` with a plain reason ("ring r_inner must be < r_outer").

Coordinates: arena frame, metres, x right, y up. Image and SVG files have y down; the
constructors flip them so that the picture appears upright in the arena.
"""

from __future__ import annotations

import math
import re
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import shapely
from shapely import affinity
from shapely.geometry import LineString, MultiLineString, MultiPolygon, Point, Polygon
from shapely.geometry.base import BaseGeometry
from shapely.validation import explain_validity

KINDS = ("disk", "ring", "polygon", "polyline", "star", "rectangle", "svg", "image")

# Segments per quarter circle for disks and rings: the chord error of a 0.45 m disk is 0.06 mm.
_QUAD_SEGS = 64


class PatternError(ValueError):
    """A pattern cannot be built or is invalid; the message is a plain reason.

    ``pattern_index`` names the offending pattern of a step when the error is about one
    pattern of several (set by :func:`planner.show.validate_step`), else None.
    """

    def __init__(self, reason: str, pattern_index: int | None = None) -> None:
        super().__init__(reason)
        self.reason = reason
        self.pattern_index = pattern_index


@dataclass(frozen=True)
class Pattern:
    """A shape in arena metres and its colour.

    kind:     one of KINDS (how it was made; the goals only look at ``geometry``)
    geometry: Polygon / MultiPolygon (filled) or LineString / MultiLineString (line), metres
    color:    (r, g, b), each 0..255
    """

    kind: str
    geometry: BaseGeometry
    color: tuple[int, int, int]

    @property
    def is_line(self) -> bool:
        """True for line patterns (polylines, stroked SVG): goals lie on the line."""
        return isinstance(self.geometry, (LineString, MultiLineString))

    @property
    def area(self) -> float:
        """Area in m^2 (0 for lines)."""
        return float(self.geometry.area)

    @property
    def length(self) -> float:
        """Line length in m for lines, boundary length for filled patterns."""
        return float(self.geometry.length)

    def lines(self) -> list[LineString]:
        """The line pieces of a line pattern (empty list for a filled pattern)."""
        g = self.geometry
        if isinstance(g, LineString):
            return [g]
        if isinstance(g, MultiLineString):
            return list(g.geoms)
        return []

    def polygons(self) -> list[Polygon]:
        """The polygons of a filled pattern (empty list for a line)."""
        g = self.geometry
        if isinstance(g, Polygon):
            return [g]
        if isinstance(g, MultiPolygon):
            return list(g.geoms)
        return []

    def outline(self) -> list[np.ndarray]:
        """Boundary rings (filled: exteriors then holes) or lines, each (k, 2) float64 metres."""
        if self.is_line:
            return [np.asarray(line.coords, dtype=np.float64)[:, :2] for line in self.lines()]
        out = []
        for poly in self.polygons():
            out.append(np.asarray(poly.exterior.coords, dtype=np.float64)[:, :2])
            out.extend(np.asarray(r.coords, dtype=np.float64)[:, :2] for r in poly.interiors)
        return out

    def contains(self, points: np.ndarray, tol: float = 1e-9) -> np.ndarray:
        """(n,) bool: points (n, 2) inside the pattern or within ``tol`` m of it (for a line:
        within tol of the line). The boundary counts as inside."""
        pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        if pts.shape[0] == 0:
            return np.zeros(0, dtype=bool)
        shapely.prepare(self.geometry)
        return shapely.dwithin(self.geometry, shapely.points(pts), tol)

    def thickened(self, width: float) -> Pattern:
        """A line pattern drawn as a band: the line buffered to ``width`` m (flat ends, round
        joins), a filled pattern of the same kind and colour. See planner.goals.fit_lines."""
        if not self.is_line:
            raise PatternError(f"only a line pattern can be thickened, not a filled {self.kind}")
        if not width > 0:
            raise PatternError(f"band width must be > 0, got {width}")
        geom = self.geometry.buffer(0.5 * width, cap_style="flat", join_style="round")
        return Pattern(self.kind, shapely.normalize(geom), self.color)

    def scaled(self, factor: float) -> Pattern:
        """The pattern scaled by ``factor`` about the arena origin."""
        geom = affinity.scale(self.geometry, factor, factor, origin=(0.0, 0.0))
        return Pattern(self.kind, geom, self.color)


# --------------------------------------------------------------------------------------------
# Constructors


def disk(center: Sequence[float], radius: float, color: Sequence[int]) -> Pattern:
    """A filled circle of ``radius`` m around ``center`` (2,) m."""
    c = _point(center, "disk center")
    if not radius > 0:
        raise PatternError(f"disk radius must be > 0, got {radius}")
    return Pattern("disk", Point(c).buffer(radius, quad_segs=_QUAD_SEGS), _color(color))


def ring(center: Sequence[float], r_inner: float, r_outer: float, color: Sequence[int]) -> Pattern:
    """An annulus r_inner < |q - center| < r_outer, m."""
    c = _point(center, "ring center")
    if not r_inner > 0:
        raise PatternError(f"ring r_inner must be > 0, got {r_inner}")
    if not r_inner < r_outer:
        raise PatternError(f"ring r_inner must be < r_outer, got {r_inner} >= {r_outer}")
    p = Point(c)
    geom = p.buffer(r_outer, quad_segs=_QUAD_SEGS).difference(
        p.buffer(r_inner, quad_segs=_QUAD_SEGS)
    )
    return Pattern("ring", geom, _color(color))


def polygon(
    points: Any, color: Sequence[int], holes: Sequence[Any] = (), *, kind: str = "polygon"
) -> Pattern:
    """A filled simple polygon (k, 2) m with optional holes (each (k, 2) m) strictly inside."""
    shell = _points(points, "polygon points", 3)
    hole_rings = [_points(h, f"polygon hole {i}", 3) for i, h in enumerate(holes)]
    geom = Polygon(shell, hole_rings)
    _check_valid(geom, "polygon")
    if geom.area <= 0:
        raise PatternError("polygon has zero area")
    return Pattern(kind, shapely.normalize(geom), _color(color))


def polyline(points: Any, color: Sequence[int], closed: bool = False) -> Pattern:
    """A line through points (k, 2) m; ``closed`` joins the last point back to the first.

    The line must not cross itself (goals are spread along it by arc length)."""
    pts = _points(points, "polyline points", 2)
    if np.any(np.linalg.norm(np.diff(pts, axis=0), axis=1) == 0):
        raise PatternError("polyline has two equal consecutive points")
    if closed:
        if len(pts) < 3:
            raise PatternError("closed polyline needs at least 3 points")
        if not np.array_equal(pts[0], pts[-1]):
            pts = np.vstack([pts, pts[:1]])
    geom = LineString(pts)
    if not geom.is_simple:
        x, y = _line_crossing(pts)
        raise PatternError(f"polyline self-intersects at ({x:.4g}, {y:.4g})")
    return Pattern("polyline", geom, _color(color))


def star(
    center: Sequence[float],
    r_outer: float,
    r_inner: float,
    points: int,
    color: Sequence[int],
    angle: float = 0.0,
) -> Pattern:
    """A filled star with ``points`` tips at r_outer and notches at r_inner (m); the first tip
    points up (+y), turned by ``angle`` rad CCW."""
    c = _point(center, "star center")
    if isinstance(points, bool) or int(points) != points or points < 3:
        raise PatternError(f"star points must be an integer >= 3, got {points}")
    points = int(points)
    if not r_inner > 0:
        raise PatternError(f"star r_inner must be > 0, got {r_inner}")
    if not r_inner < r_outer:
        raise PatternError(f"star r_inner must be < r_outer, got {r_inner} >= {r_outer}")
    k = np.arange(2 * points)
    phi = math.pi / 2 + angle + k * math.pi / points
    r = np.where(k % 2 == 0, r_outer, r_inner)
    verts = c + np.column_stack([r * np.cos(phi), r * np.sin(phi)])
    return polygon(verts, color, kind="star")


def rectangle(
    center: Sequence[float], size: Sequence[float], color: Sequence[int], angle: float = 0.0
) -> Pattern:
    """A filled rectangle of ``size`` (width, height) m around ``center``, turned ``angle`` rad."""
    c = _point(center, "rectangle center")
    w, h = _point(size, "rectangle size")
    if not (w > 0 and h > 0):
        raise PatternError(f"rectangle size must be > 0, got {[w, h]}")
    corners = np.array([[-w, -h], [w, -h], [w, h], [-w, h]]) / 2
    ca, sa = math.cos(angle), math.sin(angle)
    verts = c + corners @ np.array([[ca, sa], [-sa, ca]])
    return polygon(verts, color, kind="rectangle")


def svg(
    file: str | Path, fit_box: Sequence[float], color: Sequence[int], mode: str = "fill"
) -> Pattern:
    """The path data of an SVG file, curves flattened, fitted into ``fit_box`` = [x_min, y_min,
    x_max, y_max] m keeping the aspect ratio (centred in the box).

    mode "fill": closed subpaths become filled polygons, combined by the even-odd rule (a
    subpath inside another is a hole). mode "stroke": every subpath becomes a line.
    Transforms and basic shapes (rect, circle, ellipse, polygon, ...) are honoured.
    """
    import svgelements as se

    if mode not in ("fill", "stroke"):
        raise PatternError(f"svg mode must be 'fill' or 'stroke', got {mode!r}")
    box = _box(fit_box)
    path = Path(file)
    try:
        doc = se.SVG.parse(str(path), reify=True)
    except FileNotFoundError:
        raise PatternError(f"cannot read SVG {path}: file not found") from None
    except Exception as e:  # svgelements raises assorted XML/parse errors
        raise PatternError(f"cannot read SVG {path}: {e}") from None
    subpaths: list[tuple[np.ndarray, bool]] = []
    for element in doc.elements():
        if not isinstance(element, se.Shape) or isinstance(element, se.SVG):
            continue
        try:
            shape_path = se.Path(element)
        except Exception:  # noqa: S112 - an element svgelements cannot turn into a path
            continue
        for sub in shape_path.as_subpaths():
            pts, closed = _flatten_subpath(se, se.Path(sub))
            if len(pts) >= 2:
                subpaths.append((pts, closed))
    if not subpaths:
        raise PatternError(f"SVG has no path data: {path}")
    # SVG user units have y down: flip to the arena's y up.
    subpaths = [(p * np.array([1.0, -1.0]), c) for p, c in subpaths]
    if mode == "fill":
        geom: BaseGeometry = Polygon()
        for pts, _closed in subpaths:
            if len(pts) < 3:
                continue
            piece = shapely.make_valid(Polygon(pts))
            piece = shapely.unary_union([g for g in _polys_of(piece)])
            geom = geom.symmetric_difference(piece)
        geom = shapely.unary_union(list(_polys_of(geom)))
        if geom.is_empty or geom.area <= 0:
            raise PatternError(f"SVG has no closed path with an area to fill: {path}")
    else:
        lines = []
        for pts, closed in subpaths:
            if closed and not np.allclose(pts[0], pts[-1]):
                pts = np.vstack([pts, pts[:1]])
            keep = np.concatenate([[True], np.linalg.norm(np.diff(pts, axis=0), axis=1) > 0])
            pts = pts[keep]
            if len(pts) >= 2:
                lines.append(LineString(pts))
        geom = lines[0] if len(lines) == 1 else MultiLineString(lines)
        if geom.length <= 0:
            raise PatternError(f"SVG path data has zero length: {path}")
    geom = _fit(geom, box)
    if isinstance(geom, (LineString, MultiLineString)) and not geom.is_simple:
        raise PatternError(f"SVG stroke crosses itself: {path}")
    return Pattern("svg", geom, _color(color))


def image(
    file: str | Path, threshold: float, fit_box: Sequence[float], color: Sequence[int]
) -> Pattern:
    """A PNG mask: pixels whose grey value is above ``threshold`` (0..255) are inside
    (transparent pixels are outside). The mask's outlines (with holes) are fitted into
    ``fit_box`` = [x_min, y_min, x_max, y_max] m keeping the aspect ratio."""
    from planner.raster import mask_geometry, read_image, threshold_mask

    box = _box(fit_box)
    path = Path(file)
    if not 0 <= threshold < 255:
        raise PatternError(f"image threshold must be in [0, 255), got {threshold}")
    mask = threshold_mask(read_image(path), threshold)
    if mask.sum() < 4:
        raise PatternError(f"PNG mask is empty: no pixel above threshold {threshold} in {path}")
    # outlines through pixel centres grown by half a pixel, specks under 4 px dropped, y up
    geom = mask_geometry(mask)
    if geom.is_empty:
        raise PatternError(f"PNG mask is empty after removing specks: {path}")
    return Pattern("image", _fit(geom, box), _color(color))


# --------------------------------------------------------------------------------------------
# Helpers


def _color(color: Sequence[int]) -> tuple[int, int, int]:
    try:
        c = [float(v) for v in color]
    except (TypeError, ValueError):
        raise PatternError(f"color must be [r, g, b], got {color!r}") from None
    if len(c) != 3 or any(v != int(v) or not 0 <= v <= 255 for v in c):
        raise PatternError(f"color must be three integers 0..255, got {list(color)}")
    return (int(c[0]), int(c[1]), int(c[2]))


def _point(p: Any, what: str) -> np.ndarray:
    arr = np.asarray(p, dtype=np.float64)
    if arr.shape != (2,) or not np.all(np.isfinite(arr)):
        raise PatternError(f"{what} must be two finite numbers, got {p!r}")
    return arr


def _points(p: Any, what: str, minimum: int) -> np.ndarray:
    try:
        arr = np.asarray(p, dtype=np.float64)
    except (TypeError, ValueError):
        raise PatternError(f"{what} must be a list of [x, y] pairs") from None
    if arr.ndim != 2 or arr.shape[1] != 2 or not np.all(np.isfinite(arr)):
        raise PatternError(f"{what} must be a list of [x, y] pairs of finite numbers")
    if len(arr) < minimum:
        raise PatternError(f"{what} needs at least {minimum} points, got {len(arr)}")
    return arr


def _box(fit_box: Sequence[float]) -> np.ndarray:
    b = np.asarray(fit_box, dtype=np.float64)
    if b.shape != (4,) or not np.all(np.isfinite(b)):
        raise PatternError(f"fit box must be [x_min, y_min, x_max, y_max], got {fit_box!r}")
    if not (b[2] > b[0] and b[3] > b[1]):
        raise PatternError(f"fit box must have x_max > x_min and y_max > y_min, got {b.tolist()}")
    return b


def _fit(geom: BaseGeometry, box: np.ndarray) -> BaseGeometry:
    """Scale uniformly and translate ``geom`` so that its bounds fit centred in ``box``."""
    x0, y0, x1, y1 = geom.bounds
    w, h = x1 - x0, y1 - y0
    if w <= 0 and h <= 0:
        raise PatternError("shape has no extent to fit into the box")
    bw, bh = box[2] - box[0], box[3] - box[1]
    s = min(bw / w if w > 0 else math.inf, bh / h if h > 0 else math.inf)
    cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
    bx, by = (box[0] + box[2]) / 2, (box[1] + box[3]) / 2
    # matrix [a, b, d, e, xoff, yoff]: x' = a x + xoff, y' = e y + yoff
    return affinity.affine_transform(geom, [s, 0.0, 0.0, s, bx - s * cx, by - s * cy])


def _polys_of(geom: BaseGeometry) -> list[Polygon]:
    if isinstance(geom, Polygon):
        return [geom] if not geom.is_empty else []
    if hasattr(geom, "geoms"):
        return [p for g in geom.geoms for p in _polys_of(g)]
    return []


_REASON = re.compile(r"^(.*)\[\s*([-+0-9.eE]+)\s+([-+0-9.eE]+)\s*\]$")


def _check_valid(geom: Polygon, what: str) -> None:
    if geom.is_valid:
        return
    reason = explain_validity(geom)
    m = _REASON.match(reason)
    if m is None:
        raise PatternError(f"{what} is invalid: {reason}")
    text, x, y = m.group(1).strip().lower(), float(m.group(2)), float(m.group(3))
    plain = {
        "self-intersection": "self-intersects",
        "ring self-intersection": "self-intersects",
        "hole lies outside shell": "has a hole outside its outline",
        "nested holes": "has nested holes",
        "interior is disconnected": "has holes that cut it apart",
        "too few points": "has too few distinct points",
    }.get(text, text)
    raise PatternError(f"{what} {plain} at ({x:.4g}, {y:.4g})")


def _line_crossing(pts: np.ndarray) -> tuple[float, float]:
    """A point where the polyline pts (k, 2) crosses or touches itself (non-adjacent segments)."""
    segs = [LineString(pts[i : i + 2]) for i in range(len(pts) - 1)]
    closed = np.array_equal(pts[0], pts[-1])
    m = len(segs)
    for i in range(m):
        for j in range(i + 2, m):
            if closed and i == 0 and j == m - 1:
                continue  # the closing segment meets the first one at the start point
            inter = segs[i].intersection(segs[j])
            if not inter.is_empty:
                c = inter.representative_point()
                return float(c.x), float(c.y)
    # overlapping adjacent segments (a reversal)
    for i in range(m - 1):
        inter = segs[i].intersection(segs[i + 1])
        if inter.length > 0:
            c = inter.representative_point()
            return float(c.x), float(c.y)
    c = pts[0]
    return float(c[0]), float(c[1])


def _flatten_subpath(se: Any, sub: Any) -> tuple[np.ndarray, bool]:
    """Points (k, 2) of one SVG subpath with curves sampled finely, and whether it is closed."""
    pieces: list[np.ndarray] = []
    closed = False
    for seg in sub:
        if isinstance(seg, se.Move):
            if seg.end is not None:
                pieces.append(np.array([[seg.end.x, seg.end.y]], dtype=np.float64))
            continue
        if isinstance(seg, se.Close):
            closed = True
            continue
        if seg.start is None or seg.end is None:
            continue
        # straight segments need only their end point; curves get 32 chords (a 0.1 % chord
        # error for a quarter circle), plenty against a 9 cm robot
        k = 1 if isinstance(seg, se.Line) else 32
        t = np.linspace(0.0, 1.0, k + 1)[1:]
        pieces.append(np.asarray(seg.npoint(t), dtype=np.float64).reshape(-1, 2))
    if not pieces:
        return np.zeros((0, 2)), False
    pts = np.vstack(pieces)
    keep = np.concatenate([[True], np.linalg.norm(np.diff(pts, axis=0), axis=1) > 1e-12])
    pts = pts[keep]
    if len(pts) >= 2 and np.allclose(pts[0], pts[-1]):
        closed = True
        pts = pts[:-1]
    return pts, closed
