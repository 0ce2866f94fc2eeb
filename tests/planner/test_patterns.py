"""Patterns: constructors, geometry, validation messages, SVG and PNG files."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest
from shapely.geometry import LineString, MultiPolygon, Polygon

from planner import patterns as P
from planner.patterns import PatternError

RED = (255, 0, 0)


def test_disk_area_contains_and_outline():
    p = P.disk((0.1, -0.2), 0.45, RED)
    assert p.kind == "disk" and not p.is_line
    assert p.area == pytest.approx(math.pi * 0.45**2, rel=1e-3)
    inside = p.contains(np.array([[0.1, -0.2], [0.1 + 0.44, -0.2], [0.1 + 0.46, -0.2]]))
    assert inside.tolist() == [True, True, False]
    (ring,) = p.outline()
    assert ring.dtype == np.float64 and ring.shape[1] == 2
    assert np.allclose(np.hypot(ring[:, 0] - 0.1, ring[:, 1] + 0.2), 0.45)
    assert p.color == (255, 0, 0)


def test_ring_has_a_hole_and_checks_radii():
    p = P.ring((0, 0), 0.3, 0.5, RED)
    assert p.area == pytest.approx(math.pi * (0.25 - 0.09), rel=1e-3)
    assert p.contains(np.array([[0.0, 0.0], [0.4, 0.0]])).tolist() == [False, True]
    assert len(p.outline()) == 2
    with pytest.raises(PatternError, match=r"ring r_inner must be < r_outer"):
        P.ring((0, 0), 0.5, 0.5, RED)


def test_polygon_self_intersection_names_the_point():
    with pytest.raises(PatternError) as e:
        P.polygon([(0, 0), (1, 1), (1, 0), (0, 1)], RED)
    assert str(e.value) == "polygon self-intersects at (0.5, 0.5)"


def test_polygon_with_hole():
    outer = [(-0.5, -0.5), (0.5, -0.5), (0.5, 0.5), (-0.5, 0.5)]
    hole = [(-0.2, -0.2), (0.2, -0.2), (0.2, 0.2), (-0.2, 0.2)]
    p = P.polygon(outer, RED, holes=[hole])
    assert p.area == pytest.approx(1.0 - 0.16)
    assert p.contains(np.array([[0, 0], [0.3, 0.3]])).tolist() == [False, True]
    assert len(p.outline()) == 2
    with pytest.raises(PatternError, match=r"hole outside its outline at \(3, 3\)"):
        P.polygon(outer, RED, holes=[[(3, 3), (4, 3), (4, 4)]])
    with pytest.raises(PatternError, match="at least 3 points"):
        P.polygon([(0, 0), (1, 0)], RED)


def test_polyline_open_closed_and_crossing():
    line = P.polyline([(0, 0), (1, 0), (1, 1)], RED)
    assert line.is_line and isinstance(line.geometry, LineString)
    assert line.length == pytest.approx(2.0)
    assert line.area == 0.0
    hits = line.contains(np.array([[0.5, 1e-10], [0.5, 1e-3], [1.0, 0.5]]))
    assert hits.tolist() == [True, False, True]
    assert line.contains(np.array([[0.5, 1e-3]]), tol=2e-3).tolist() == [True]
    closed = P.polyline([(0, 0), (1, 0), (1, 1)], RED, closed=True)
    coords = np.asarray(closed.geometry.coords)
    assert np.array_equal(coords[0], coords[-1]) and len(coords) == 4
    assert closed.length == pytest.approx(2 + math.sqrt(2))
    with pytest.raises(PatternError, match=r"polyline self-intersects at \(0.5, 0.5\)"):
        P.polyline([(0, 0), (1, 1), (1, 0), (0, 1)], RED)


def test_star_geometry():
    p = P.star((0.2, 0.1), 0.5, 0.2, 5, RED)
    (ring,) = p.outline()
    assert len(ring) == 11  # 10 vertices, closed
    r = np.hypot(ring[:-1, 0] - 0.2, ring[:-1, 1] - 0.1)
    assert sorted(np.round(r, 9).tolist()) == [0.2] * 5 + [0.5] * 5
    assert p.area == pytest.approx(5 * 0.5 * 0.2 * math.sin(math.pi / 5))
    # the first tip points up
    assert p.geometry.bounds[3] == pytest.approx(0.1 + 0.5)
    with pytest.raises(PatternError, match="r_inner must be < r_outer"):
        P.star((0, 0), 0.2, 0.3, 5, RED)
    with pytest.raises(PatternError, match="integer >= 3"):
        P.star((0, 0), 0.5, 0.2, 2, RED)


def test_rectangle_angle_and_scaling():
    p = P.rectangle((0.1, 0.2), (0.6, 0.2), RED, angle=math.pi / 2)
    x0, y0, x1, y1 = p.geometry.bounds
    assert (x1 - x0, y1 - y0) == (pytest.approx(0.2), pytest.approx(0.6))
    assert p.kind == "rectangle"
    q = p.scaled(2.0)
    assert q.area == pytest.approx(4 * p.area)
    c = q.geometry.centroid
    assert (c.x, c.y) == (pytest.approx(0.2), pytest.approx(0.4))  # about the arena origin
    assert q.color == p.color and q.kind == p.kind


@pytest.mark.parametrize("color", [(256, 0, 0), (1, 2), (0.5, 0, 0)])
def test_bad_color(color):
    with pytest.raises(PatternError, match="color"):
        P.disk((0, 0), 0.1, color)


# ------------------------------------------------------------------------------------------
# SVG

_SVG = '<svg xmlns="http://www.w3.org/2000/svg" viewBox="0 0 100 100">{}</svg>'


def _write(tmp_path, name, body):
    path = tmp_path / name
    path.write_text(_SVG.format(body))
    return path


def test_svg_fill_even_odd_hole_and_fit(tmp_path):
    # outer square 0..80, inner square 20..60: even-odd makes the inner one a hole
    path = _write(tmp_path, "frame.svg", '<path d="M0 0 H80 V80 H0 Z M20 20 H60 V60 H20 Z"/>')
    p = P.svg(path, [-0.5, -0.5, 0.5, 0.5], RED)
    assert p.kind == "svg" and not p.is_line
    assert p.geometry.bounds == pytest.approx((-0.5, -0.5, 0.5, 0.5))
    # fitted scale 1/80 m per unit: area (80^2 - 40^2) / 80^2
    assert p.area == pytest.approx(1.0 - 0.25)
    # the hole spans units 20..60, i.e. x in [-0.25, 0.25], y flipped: [-0.25, 0.25]
    assert p.contains(np.array([[0.0, 0.0], [-0.4, 0.0]])).tolist() == [False, True]


def test_svg_keeps_aspect_flips_y_and_flattens_curves(tmp_path):
    # a triangle with its apex at the bottom of the picture (SVG y grows downwards)
    tri = _write(tmp_path, "tri.svg", '<path d="M0 0 L100 0 L50 50 Z"/>')
    p = P.svg(tri, [-1.0, -1.0, 1.0, 1.0], RED)
    x0, y0, x1, y1 = p.geometry.bounds
    assert (x1 - x0, y1 - y0) == (pytest.approx(2.0), pytest.approx(1.0))  # aspect 2:1 kept
    assert (y0, y1) == (pytest.approx(-0.5), pytest.approx(0.5))  # centred in the box
    apex = p.outline()[0][np.argmin(p.outline()[0][:, 1])]
    assert apex == pytest.approx([0.0, -0.5])  # apex still at the bottom
    circle = _write(
        tmp_path, "c.svg", '<g transform="scale(2)"><circle cx="20" cy="20" r="10"/></g>'
    )
    c = P.svg(circle, [-0.5, -0.5, 0.5, 0.5], RED)
    assert c.area == pytest.approx(math.pi * 0.25, rel=2e-3)


def test_svg_stroke_is_a_line(tmp_path):
    path = _write(tmp_path, "wave.svg", '<path d="M0 50 C 25 0, 75 100, 100 50" fill="none"/>')
    p = P.svg(path, [-0.5, -0.5, 0.5, 0.5], RED, mode="stroke")
    assert p.is_line and isinstance(p.geometry, LineString)
    assert p.geometry.bounds[0] == pytest.approx(-0.5) and p.geometry.bounds[2] == pytest.approx(
        0.5
    )
    assert p.length > 1.0  # longer than its chord


def test_svg_errors(tmp_path):
    empty = _write(tmp_path, "empty.svg", "<g/>")
    with pytest.raises(PatternError, match="SVG has no path data"):
        P.svg(empty, [-1, -1, 1, 1], RED)
    junk = tmp_path / "junk.svg"
    junk.write_text("<svg><path d='M 0 0 L")
    with pytest.raises(PatternError, match="cannot read SVG"):
        P.svg(junk, [-1, -1, 1, 1], RED)
    with pytest.raises(PatternError, match="cannot read SVG .*not found"):
        P.svg(tmp_path / "missing.svg", [-1, -1, 1, 1], RED)
    with pytest.raises(PatternError, match="fit box"):
        P.svg(empty, [1, -1, -1, 1], RED)


# ------------------------------------------------------------------------------------------
# PNG


def test_image_mask_with_hole(tmp_path):
    img = np.zeros((200, 200), np.uint8)
    img[20:180, 20:180] = 255
    img[70:130, 70:130] = 0  # a hole
    img[0:5, 190:200] = 100  # below the threshold: outside
    path = tmp_path / "frame.png"
    assert cv2.imwrite(str(path), img)
    p = P.image(path, 127, [-0.8, -0.8, 0.8, 0.8], RED)
    assert p.kind == "image" and isinstance(p.geometry, Polygon)
    assert p.geometry.bounds == pytest.approx((-0.8, -0.8, 0.8, 0.8))
    # 160 px -> 1.6 m: 1 cm per pixel; area (160^2 - 60^2) px
    assert p.area == pytest.approx((160**2 - 60**2) * 1e-4, rel=0.01)
    assert len(p.geometry.interiors) == 1
    assert p.contains(np.array([[0, 0], [0.5, 0.5]])).tolist() == [False, True]


def test_image_two_blobs_and_y_up(tmp_path):
    img = np.zeros((100, 300, 3), np.uint8)
    cv2.circle(img, (50, 20), 15, (255, 255, 255), -1)  # near the top row
    cv2.rectangle(img, (200, 60), (280, 95), (255, 255, 255), -1)
    path = tmp_path / "blobs.png"
    cv2.imwrite(str(path), img)
    p = P.image(path, 127, [-1, -1, 1, 1], RED)
    assert isinstance(p.geometry, MultiPolygon) and len(p.geometry.geoms) == 2
    disk_part = min(p.geometry.geoms, key=lambda g: g.centroid.x)
    rect_part = max(p.geometry.geoms, key=lambda g: g.centroid.x)
    assert disk_part.centroid.y > rect_part.centroid.y  # top of the image is +y


def test_image_alpha_transparent_is_outside(tmp_path):
    img = np.full((50, 50, 4), 255, np.uint8)
    img[:, :25, 3] = 0
    path = tmp_path / "half.png"
    cv2.imwrite(str(path), img)
    p = P.image(path, 127, [0, 0, 1, 1], RED)
    x0, y0, x1, y1 = p.geometry.bounds
    assert (x1 - x0) / (y1 - y0) == pytest.approx(0.5, rel=0.05)


def test_image_errors(tmp_path):
    with pytest.raises(PatternError, match="cannot read PNG .*not found"):
        P.image(tmp_path / "missing.png", 127, [-1, -1, 1, 1], RED)
    junk = tmp_path / "junk.png"
    junk.write_bytes(b"\x89PNG\r\n\x1a\n not really")
    with pytest.raises(PatternError, match="cannot read PNG"):
        P.image(junk, 127, [-1, -1, 1, 1], RED)
    black = tmp_path / "black.png"
    cv2.imwrite(str(black), np.zeros((20, 20), np.uint8))
    with pytest.raises(PatternError, match="mask is empty"):
        P.image(black, 127, [-1, -1, 1, 1], RED)


# ------------------------------------------------------------------------------------------
# Steps and shows


def test_validate_step_overlap_and_arena():
    from planner.show import Show, Step, validate_step

    half = np.array([0.75, 0.75])
    a = P.disk((-0.3, 0), 0.2, RED)
    b = P.disk((0.3, 0), 0.2, RED)
    validate_step(Step("two", 1.0, (a, b)), half)
    c = P.rectangle((0.0, 0.0), (0.3, 0.1), RED)  # touches both disks
    with pytest.raises(PatternError, match=r"overlaps pattern\[0\]") as e:
        validate_step(Step("three", 1.0, (a, b, c)), half)
    assert e.value.pattern_index == 2
    line = P.polyline([(-0.7, 0.5), (0.8, 0.5)], RED)
    with pytest.raises(PatternError, match="leaves the arena") as e:
        validate_step(Step("out", 1.0, (a, line)), half)
    assert e.value.pattern_index == 1
    validate_step(Step("wide", 1.0, (a, line)), np.array([0.8, 0.8]))
    show = Show("s", 10, (Step("two", 1.0, (a, b)),)).scaled(2.0)
    assert show.steps[0].patterns[1].geometry.centroid.x == pytest.approx(0.6)
    assert show.steps[0].hold == 1.0 and show.robots == 10


def test_thickened_line_is_a_band():
    line = P.polyline([(-0.5, 0.0), (0.5, 0.0)], RED)
    band = line.thickened(0.2)
    assert not band.is_line and band.kind == "polyline" and band.color == RED
    assert band.area == pytest.approx(1.0 * 0.2, rel=1e-9)  # flat ends: length x width
    assert band.contains(np.array([[0.0, 0.099], [0.0, 0.101], [0.51, 0.0]])).tolist() == [
        True,
        False,
        False,
    ]
    closed = P.polyline([(0, 0), (1, 0), (1, 1), (0, 1)], RED, closed=True).thickened(0.1)
    assert len(closed.geometry.interiors) == 1  # a closed stroke becomes a frame
    with pytest.raises(PatternError, match="only a line pattern"):
        band.thickened(0.1)
    with pytest.raises(PatternError, match="band width must be > 0"):
        line.thickened(0.0)
