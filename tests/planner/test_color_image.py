"""Colour images: quantisation, background, regions and their areas, merging of small regions,
and goals that land in regions of their own colour in proportion to area."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from planner.color_image import color_image, quantise
from planner.goals import generate_goals, split_counts
from planner.patterns import PatternError
from planner.show import Step, validate_step

RED, BLUE, GREEN = (255, 0, 0), (0, 0, 255), (0, 200, 0)
BOX = [-0.6, -0.6, 0.6, 0.6]


def bgr(rgb):
    return (rgb[2], rgb[1], rgb[0])


def drawing(line_type: int, alpha: bool = False) -> np.ndarray:
    """400 x 400 px: a red disk r 60, a blue square 121 px, a green ring r 65..95 on white; or,
    with ``alpha``, on a transparent background, the outlines anti-aliased in the alpha channel
    (as drawing programs export it: the colour runs on under the fading edge)."""
    img = np.full((400, 400, 3), 255, np.uint8)
    if not alpha:
        cv2.circle(img, (100, 100), 60, bgr(RED), -1, line_type)
        cv2.rectangle(img, (220, 40), (340, 160), bgr(BLUE), -1, line_type)
        cv2.circle(img, (200, 290), 80, bgr(GREEN), 30, line_type)
        return img
    a = np.zeros((400, 400), np.uint8)
    cv2.circle(img, (100, 100), 62, bgr(RED), -1)
    cv2.circle(a, (100, 100), 60, 255, -1, line_type)
    cv2.rectangle(img, (218, 38), (342, 162), bgr(BLUE), -1)
    cv2.rectangle(a, (220, 40), (340, 160), 255, -1, line_type)
    cv2.circle(img, (200, 290), 80, bgr(GREEN), 34)
    cv2.circle(a, (200, 290), 80, 255, 30, line_type)
    return np.dstack([img, a])


# drawn areas in pixels: the crisp drawing's pixels of each colour (OpenCV fills to r + 0.5)
_CRISP = drawing(cv2.LINE_8)
DRAWN = {c: float(np.all(_CRISP == bgr(c), axis=2).sum()) for c in (RED, BLUE, GREEN)}


def fit_scale(patterns) -> float:
    """m per px: the drawing's foreground spans rows 40..385 (the ring's bottom at 290 + 95),
    the tallest extent, fitted into the 1.2 m box."""
    return 1.2 / (385 - 40 + 1)


@pytest.mark.parametrize(
    ("line_type", "alpha"),
    [(cv2.LINE_8, False), (cv2.LINE_AA, False), (cv2.LINE_8, True), (cv2.LINE_AA, True)],
    ids=["crisp", "anti-aliased", "rgba crisp", "rgba anti-aliased"],
)
def test_colour_drawing_becomes_one_pattern_per_region(tmp_path, line_type, alpha):
    path = tmp_path / "drawing.png"
    cv2.imwrite(str(path), drawing(line_type, alpha))
    patterns = color_image(path, BOX)
    assert [p.color for p in patterns] == [GREEN, BLUE, RED]  # by pixel count
    assert all(p.kind == "image" and not p.is_line for p in patterns)
    s = fit_scale(patterns)
    # anti-aliased outlines come out up to ~0.5 px wider
    for p in patterns:
        assert p.area == pytest.approx(DRAWN[p.color] * s**2, rel=0.035), p.color
    assert sum(p.area for p in patterns) == pytest.approx(sum(DRAWN.values()) * s**2, rel=0.03)
    ring = patterns[0]
    assert len(ring.polygons()) == 1 and len(ring.polygons()[0].interiors) == 1
    # fitted into the box as a whole: the tallest extent spans the box
    y0 = min(p.geometry.bounds[1] for p in patterns)
    y1 = max(p.geometry.bounds[3] for p in patterns)
    assert (y0, y1) == pytest.approx((-0.6, 0.6), abs=2 * s)
    # the picture is upright: the disk (top left) is above and left of the ring (bottom)
    disk = patterns[2].geometry.centroid
    assert disk.y > ring.geometry.centroid.y and disk.x < ring.geometry.centroid.x
    validate_step(Step("image", 1.0, tuple(patterns)), np.array([0.75, 0.75]))


def test_quantise_background_and_palette():
    q = quantise(drawing(cv2.LINE_AA))
    assert q.background == (255, 255, 255)
    assert [tuple(c) for c in q.palette] == [GREEN, BLUE, RED]
    assert q.labels.shape == (400, 400)
    assert q.labels[100, 100] == 2 and q.labels[100, 280] == 1 and q.labels[290, 120] == 0
    assert q.labels[0, 0] == -1 and q.labels[290, 200] == -1  # background, the ring's hole
    # with a transparent border there is no background colour: white is a colour of its own
    img = drawing(cv2.LINE_8, alpha=True)
    cv2.circle(img, (200, 290), 40, (255, 255, 255, 255), -1)
    q = quantise(img)
    assert q.background is None
    assert (255, 255, 255) in [tuple(c) for c in q.palette]


def test_goals_lie_in_regions_of_their_own_colour_in_proportion_to_area(tmp_path, epuck):
    path = tmp_path / "drawing.png"
    img = drawing(cv2.LINE_AA)
    cv2.imwrite(str(path), img)
    patterns = color_image(path, BOX, min_spacing=epuck.min_goal_spacing)
    n = 30
    goals = generate_goals(patterns, n, seed=0, min_spacing=epuck.min_goal_spacing)
    areas = np.array([p.area for p in patterns])
    counts = np.bincount(goals.pattern, minlength=len(patterns))
    assert counts.tolist() == split_counts(patterns, n).tolist()
    assert np.all(np.abs(counts - n * areas / areas.sum()) <= 1.0)
    # each goal, mapped back into the picture, sits on a pixel of its own colour
    s = fit_scale(patterns)
    # the fit centres the foreground (cols 40..340, rows 40..385) in the box
    col = 190.0 + goals.positions[:, 0] / s
    row = 212.5 - goals.positions[:, 1] / s
    pixel = img[np.round(row).astype(int), np.round(col).astype(int)][:, ::-1]
    assert np.array_equal(pixel, goals.colors)
    for i, p in enumerate(patterns):
        assert np.all(p.contains(goals.positions[goals.pattern == i]))


def test_touching_regions_are_pulled_apart_by_the_gap(tmp_path):
    img = np.full((200, 300, 3), 255, np.uint8)
    img[50:150, 50:150] = bgr(RED)
    img[50:150, 150:250] = bgr(BLUE)
    path = tmp_path / "touch.png"
    cv2.imwrite(str(path), img)
    red, blue = sorted(color_image(path, [-1, -1, 1, 1], gap=0.02), key=lambda p: p.color)[::-1]
    assert red.color == RED and blue.color == BLUE
    assert not red.geometry.intersects(blue.geometry)
    assert red.geometry.distance(blue.geometry) == pytest.approx(0.02, abs=1e-3)
    # each loses half the gap along the shared edge only: 1 m x 1 m less 0.01 m x 1 m
    assert red.area == pytest.approx(0.99, rel=0.01) and blue.area == pytest.approx(0.99, rel=0.01)


def test_small_regions_merge_into_their_largest_neighbour_or_go(tmp_path):
    img = np.full((300, 300, 3), 255, np.uint8)
    img[50:250, 50:150] = bgr(BLUE)
    img[50:250, 150:170] = bgr(GREEN)  # a thin green strip beside the blue
    img[100:106, 100:106] = bgr(RED)  # a red speck inside the blue: joins the blue
    img[10:16, 280:286] = bgr(RED)  # a red speck alone on white: dropped
    path = tmp_path / "small.png"
    cv2.imwrite(str(path), img)
    # the kept regions span 200 rows: 1 px = 1.2 / 200 = 6 mm; the minimum region 0.11^2 m^2
    # is ~400 px^2, more than the 36 px^2 specks, less than the green strip's 4000 px^2
    patterns = color_image(path, BOX, min_spacing=0.11)
    assert sorted(p.color for p in patterns) == sorted([BLUE, GREEN])
    blue = next(p for p in patterns if p.color == BLUE)
    assert len(blue.polygons()[0].interiors) == 0  # the speck left no hole
    s = 1.2 / 200
    # 100 x 200 px less half the 0.01 m gap along the 1.2 m edge shared with the strip
    assert blue.area == pytest.approx(100 * 200 * s**2 - 0.005 * 1.2, abs=1e-3)
    # with a larger minimum the strip (0.144 m^2) joins the blue as well
    patterns = color_image(path, BOX, min_spacing=0.11, min_region_area=0.15)
    assert [p.color for p in patterns] == [BLUE]
    assert patterns[0].area == pytest.approx(120 * 200 * s**2, abs=1e-3)


def test_max_colors_keeps_the_largest(tmp_path):
    img = np.full((200, 800, 3), 255, np.uint8)
    colours = [(255, 0, 0), (0, 0, 255), (0, 200, 0), (255, 200, 0), (160, 0, 200)]
    for i, c in enumerate(colours):
        w = 120 - 15 * i  # decreasing sizes
        img[40 : 40 + w, 20 + 150 * i : 20 + 150 * i + w] = bgr(c)
    path = tmp_path / "many.png"
    cv2.imwrite(str(path), img)
    box = [-0.7, -0.3, 0.7, 0.3]
    every = color_image(path, box)
    assert [p.color for p in every] == colours  # largest first
    # three colours for five patches: every patch stays, in one of the drawn colours
    got = color_image(path, box, max_colors=3)
    assert len(got) == 5 and len({p.color for p in got}) == 3
    assert {p.color for p in got} <= set(colours)
    assert sum(p.area for p in got) == pytest.approx(sum(p.area for p in every), rel=1e-9)


def test_deterministic_for_a_seed(tmp_path):
    rng = np.random.default_rng(0)
    img = drawing(cv2.LINE_AA).astype(np.int16) + rng.integers(-12, 13, (400, 400, 3))
    img = np.clip(img, 0, 255).astype(np.uint8)  # noisy: every pixel a colour of its own
    path = tmp_path / "noisy.png"
    cv2.imwrite(str(path), img)
    a = color_image(path, BOX, seed=3)
    b = color_image(path, BOX, seed=3)
    assert [p.color for p in a] == [p.color for p in b]
    assert all(p.geometry.equals_exact(q.geometry, 0) for p, q in zip(a, b, strict=True))
    assert len(a) == 3
    for p in a:
        want = next(c for c in DRAWN if np.abs(np.subtract(p.color, c)).max() <= 6)
        assert p.area == pytest.approx(DRAWN[want] * fit_scale(a) ** 2, rel=0.035)


def test_errors(tmp_path):
    with pytest.raises(PatternError, match="file not found"):
        color_image(tmp_path / "missing.png", BOX)
    blank = tmp_path / "blank.png"
    cv2.imwrite(str(blank), np.full((50, 50, 3), 255, np.uint8))
    with pytest.raises(PatternError, match="no coloured pixel"):
        color_image(blank, BOX)
    clear = tmp_path / "clear.png"
    cv2.imwrite(str(clear), np.zeros((50, 50, 4), np.uint8))
    with pytest.raises(PatternError, match="fully transparent"):
        color_image(clear, BOX)
    ok = tmp_path / "ok.png"
    cv2.imwrite(str(ok), drawing(cv2.LINE_8))
    with pytest.raises(PatternError, match="max_colors must be an integer >= 1"):
        color_image(ok, BOX, max_colors=0)
    with pytest.raises(PatternError, match="fit box must have x_max > x_min"):
        color_image(ok, [1, 0, 0, 1])


def test_the_shipped_flower(epuck):
    path = Path(__file__).resolve().parents[2] / "config" / "shows" / "assets" / "flower.png"
    patterns = color_image(path, BOX, min_spacing=epuck.min_goal_spacing)
    # petals, pot, centre, stem with leaves: one region each, in the drawn colours
    assert [p.color for p in patterns] == [
        (220, 40, 40),
        (30, 90, 200),
        (255, 200, 0),
        (40, 170, 60),
    ]
    assert all(len(p.polygons()) == 1 for p in patterns)
    assert len(patterns[0].polygons()[0].interiors) == 1  # the petals ring the centre
    validate_step(Step("flower", 1.0, tuple(patterns)), np.array([0.75, 0.75]))
    counts = np.bincount(generate_goals(patterns, 10, seed=0).pattern)
    assert counts.tolist() == [7, 1, 1, 1]
