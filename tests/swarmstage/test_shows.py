"""Show files: the built-in shows, scaling, and every kind of bad show with its message."""

from __future__ import annotations

import math
import textwrap

import cv2
import numpy as np
import pytest

from planner.goals import generate_goals
from planner.patterns import KINDS
from planner.quality import all_inside, covering_radius_ratio, cvt_energy, min_distance_ratio
from swarmstage.config import ArenaConfig, ConfigError
from swarmstage.shows import builtin_shows, load_show

SPACING = 0.11  # e-puck: diameter 0.09 + 2 eps_max


def test_paper_show_is_the_seed_sequence():
    loaded = load_show("paper")
    show = loaded.show
    assert show.name == "paper" and show.robots == 10 and loaded.scale == 1.0
    assert [s.name for s in show.steps] == [
        "circle",
        "two lines",
        "ring",
        "triangle",
        "three stars",
    ]
    assert [[p.kind for p in s.patterns] for s in show.steps] == [
        ["disk"],
        ["polyline", "polyline"],
        ["ring"],
        ["polygon"],
        ["star", "star", "star"],
    ]
    assert all(s.hold == 2.0 for s in show.steps)
    # patterns keep one robot diameter (0.09 m) from the border of [-0.75, 0.75]^2
    for step in show.steps:
        for p in step.patterns:
            assert np.all(np.abs(np.asarray(p.geometry.bounds)) <= 0.75 - 0.09 + 1e-9)
    # each step has its own colour(s)
    firsts = [s.patterns[0].color for s in show.steps]
    assert len(set(firsts)) == len(firsts)


def test_fifty_robots_scale_show_and_arena_by_sqrt5():
    loaded = load_show("paper", robots=50)
    assert loaded.scale == pytest.approx(math.sqrt(5))
    assert loaded.arena.size == pytest.approx((1.5 * math.sqrt(5),) * 2)  # 3.35 m
    disk = loaded.show.steps[0].patterns[0]
    assert disk.area == pytest.approx(math.pi * (0.45 * math.sqrt(5)) ** 2, rel=1e-3)
    # fewer robots than drawn for: no scaling
    four = load_show("paper", robots=4)
    assert four.scale == 1.0 and four.arena.size == (1.5, 1.5)


@pytest.mark.parametrize("robots", [4, 7, 10, 50])
def test_every_paper_step_gives_valid_goals(robots):
    loaded = load_show("paper", robots=robots)  # generates every step with the 0.11 m minimum
    for step in loaded.show.steps:
        g = generate_goals(step.patterns, robots, seed=0, min_spacing=SPACING)
        assert len(g) == robots
        for k, p in enumerate(step.patterns):
            assert all_inside(g.positions[g.pattern == k], p)


# bounds (G max, d_min/d_hex min, covering ratio max) on the worst pattern of each step, seed 0.
# Measured: 10 robots circle 0.0884/0.85/0.72, ring 0.0865/1.03/0.76, triangle 0.0863/1.04/0.76,
# three stars (3-4 goals per star) 0.1283/1.03/1.24; 50 robots circle 0.0852/0.81/0.81,
# ring 0.0847/0.75/0.76, triangle 0.0845/0.83/0.79, three stars 0.0935/0.86/0.91.
PAPER_BOUNDS = {
    10: {
        "circle": (0.090, 0.75, 0.85),
        "ring": (0.090, 0.95, 0.85),
        "triangle": (0.090, 0.95, 0.85),
        "three stars": (0.130, 0.95, 1.26),
    },
    50: {
        "circle": (0.090, 0.75, 0.85),
        "ring": (0.090, 0.72, 0.90),
        "triangle": (0.090, 0.72, 0.90),
        "three stars": (0.095, 0.80, 1.00),
    },
}


@pytest.mark.parametrize("robots", [10, 50])
def test_paper_quality_figures(robots):
    loaded = load_show("paper", robots=robots)
    for step in loaded.show.steps:
        g = generate_goals(step.patterns, robots, seed=0, min_spacing=SPACING)
        figs = []
        for k, p in enumerate(step.patterns):
            x = g.positions[g.pattern == k]
            figs.append((cvt_energy(x, p), min_distance_ratio(x, p), covering_radius_ratio(x, p)))
        worst = (max(f[0] for f in figs), min(f[1] for f in figs), max(f[2] for f in figs))
        if step.name == "two lines":
            assert worst == pytest.approx((1 / 12, 1.0, 0.5), rel=1e-3)
            continue
        g_max, d_min, c_max = PAPER_BOUNDS[robots][step.name]
        assert worst[0] <= g_max, step.name
        assert worst[1] >= d_min, step.name
        assert worst[2] <= c_max, step.name


def test_example_shows_use_every_kind():
    assert {"paper", "shapes", "drawn", "thousand"} <= set(builtin_shows())
    kinds = {
        p.kind
        for name in ("paper", "shapes", "drawn")
        for step in load_show(name, check_goals=False).show.steps
        for p in step.patterns
    }
    assert kinds == set(KINDS)
    holes = [
        p
        for step in load_show("shapes", check_goals=False).show.steps
        for p in step.patterns
        if p.kind == "polygon"
    ]
    assert any(len(p.geometry.interiors) == 1 for p in holes)


@pytest.mark.slow
def test_example_shows_fit_4_to_30_robots(campaign):
    counts = range(4, 31) if campaign else (4, 6, 10, 11, 17, 30)
    for name in ("shapes", "drawn"):
        for n in counts:
            loaded = load_show(name, robots=n)  # raises ConfigError if any step does not fit
            assert loaded.scale == pytest.approx(max(1.0, math.sqrt(n / 10)))


def test_custom_arena_and_relative_assets(tmp_path):
    (tmp_path / "art").mkdir()
    img = np.zeros((100, 100), np.uint8)
    cv2.circle(img, (50, 50), 40, 255, -1)
    cv2.imwrite(str(tmp_path / "art" / "blob.png"), img)
    (tmp_path / "art" / "sq.svg").write_text(
        '<svg xmlns="http://www.w3.org/2000/svg"><rect x="0" y="0" width="10" height="10"/></svg>'
    )
    show = _show(
        tmp_path,
        """
        [[step.pattern]]
        shape = "image"
        file = "art/blob.png"
        box = [-1.5, -0.5, -0.5, 0.5]
        color = [1, 2, 3]
        [[step.pattern]]
        shape = "svg"
        file = "art/sq.svg"
        box = [0.5, -0.5, 1.5, 0.5]
        color = [1, 2, 3]
        """,
    )
    loaded = load_show(show, arena=ArenaConfig("big", (4.0, 2.0)))
    blob, square = loaded.show.steps[0].patterns
    assert blob.area == pytest.approx(math.pi * 0.5**2, rel=0.03)
    assert square.area == pytest.approx(1.0)
    # the default 1.5 m arena is too small for them
    with pytest.raises(ConfigError, match=r"step\[0\]\.pattern\[0\]: pattern leaves the arena"):
        load_show(show)


# ------------------------------------------------------------------------------------------
# Bad shows: the message names the file, the key and the problem


def _show(tmp_path, patterns: str, *, robots: int = 10, extra_step: str = "") -> str:
    text = (
        f'name = "test"\nrobots = {robots}\n[[step]]\nname = "first"\nhold = 1.0\n'
        + textwrap.dedent(patterns)
        + textwrap.dedent(extra_step)
    )
    path = tmp_path / "show.toml"
    path.write_text(text)
    return str(path)


DISK = """
[[step.pattern]]
shape = "disk"
center = [0.0, 0.0]
radius = 0.4
color = [255, 0, 0]
"""

BAD = [
    (
        DISK.replace('"disk"', '"hexagon"'),
        r"step\[0\]\.pattern\[0\]\.shape: unknown shape 'hexagon' \(one of: disk, ring",
    ),
    (DISK.replace("radius", "radiuss"), r"step\[0\]\.pattern\[0\]\.radiuss: unknown key"),
    (DISK.replace("radius = 0.4\n", ""), r"step\[0\]\.pattern\[0\]\.radius: missing"),
    (DISK.replace("color = [255, 0, 0]\n", ""), r"step\[0\]\.pattern\[0\]\.color: missing"),
    (DISK.replace("0.4", "-0.4"), r"step\[0\]\.pattern\[0\]\.radius: must be > 0, got -0.4"),
    (DISK.replace("0.4", '"big"'), r"step\[0\]\.pattern\[0\]\.radius: must be a number"),
    (
        DISK.replace("[0.0, 0.0]", "[0.0]"),
        r"step\[0\]\.pattern\[0\]\.center: must have shape \(2\)",
    ),
    (DISK.replace("255, 0, 0", "300, 0, 0"), r"step\[0\]\.pattern\[0\]\.color: must be integers"),
    (
        """
        [[step.pattern]]
        shape = "polygon"
        points = [[0, 0], [0.5, 0.5], [0.5, 0], [0, 0.5]]
        color = [1, 2, 3]
        """,
        r"step\[0\]\.pattern\[0\]\.points: polygon self-intersects at \(0\.25, 0\.25\)",
    ),
    (
        """
        [[step.pattern]]
        shape = "polygon"
        points = [[0, 0], [0.5, 0], [0.5, 0.5], [0, 0.5]]
        holes = [[[0.6, 0.6], [0.7, 0.6], [0.7, 0.7]]]
        color = [1, 2, 3]
        """,
        r"step\[0\]\.pattern\[0\]\.holes: polygon has a hole outside its outline",
    ),
    (
        """
        [[step.pattern]]
        shape = "ring"
        center = [0, 0]
        r_inner = 0.5
        r_outer = 0.3
        color = [1, 2, 3]
        """,
        r"step\[0\]\.pattern\[0\]\.r_inner: ring r_inner must be < r_outer",
    ),
    (
        DISK
        + """
        [[step.pattern]]
        shape = "rectangle"
        center = [0.3, 0.3]
        size = [0.3, 0.3]
        color = [1, 2, 3]
        """,
        r"step\[0\]\.pattern\[1\]: pattern overlaps pattern\[0\] of the same step",
    ),
    (
        DISK.replace("[0.0, 0.0]", "[0.5, 0.0]"),
        r"step\[0\]\.pattern\[0\]: pattern leaves the arena \[-0\.75, 0\.75\] x \[-0\.75, 0\.75\]",
    ),
    (
        """
        [[step.pattern]]
        shape = "svg"
        file = "missing.svg"
        box = [-0.5, -0.5, 0.5, 0.5]
        color = [1, 2, 3]
        """,
        r"step\[0\]\.pattern\[0\]\.file: cannot read SVG .*missing\.svg: file not found",
    ),
    (
        """
        [[step.pattern]]
        shape = "image"
        file = "missing.png"
        box = [-0.5, -0.5, 0.5, 0.5]
        color = [1, 2, 3]
        """,
        r"step\[0\]\.pattern\[0\]\.file: cannot read PNG .*missing\.png",
    ),
    (
        """
        [[step.pattern]]
        shape = "svg"
        file = "a.svg"
        box = [0.5, -0.5, -0.5, 0.5]
        color = [1, 2, 3]
        """,
        r"step\[0\]\.pattern\[0\]\.box: must be \[x_min, y_min, x_max, y_max\] with max > min",
    ),
    (
        DISK.replace("radius = 0.4", "radius = 0.4\nmode = 'fill'"),
        r"step\[0\]\.pattern\[0\]\.mode: unknown key",
    ),
]


@pytest.mark.parametrize(("patterns", "message"), BAD)
def test_bad_show_messages(tmp_path, patterns, message):
    path = _show(tmp_path, patterns)
    with pytest.raises(ConfigError) as e:
        load_show(path)
    text = str(e.value)
    assert text.startswith(f"{path}: ")
    assert __import__("re").search(message, text), text


def test_bad_second_step_is_named(tmp_path):
    second = '[[step]]\nname = "second"\n' + DISK + DISK.replace("[0.0, 0.0]", "[0.1, 0.0]")
    path = _show(tmp_path, DISK, extra_step=second)
    with pytest.raises(ConfigError, match=r"show\.toml: step\[1\]\.pattern\[1\]: pattern overlaps"):
        load_show(path)


def test_unreadable_svg_file(tmp_path):
    (tmp_path / "bad.svg").write_text("<svg><path d='M0 0")
    path = _show(
        tmp_path,
        """
        [[step.pattern]]
        shape = "svg"
        file = "bad.svg"
        box = [-0.5, -0.5, 0.5, 0.5]
        color = [1, 2, 3]
        """,
    )
    with pytest.raises(ConfigError, match=r"step\[0\]\.pattern\[0\]\.file: cannot read SVG"):
        load_show(path)


def test_too_many_robots_says_how_many_fit(tmp_path):
    path = _show(tmp_path, DISK.replace("0.4", "0.2"), robots=30)
    with pytest.raises(ConfigError) as e:
        load_show(path)
    text = str(e.value)
    assert text.startswith(f"{path}: step[0].pattern[0]: 30 robots: too many robots")
    fit = int(__import__("re").search(r"at most (\d+) robots fit", text).group(1))
    assert 5 <= fit < 30
    load_show(path, robots=fit)  # that many do fit (fewer than drawn for: no scaling)


def test_too_few_robots(tmp_path):
    path = _show(
        tmp_path,
        DISK.replace("disk", "ring").replace("radius = 0.4", "r_inner = 0.2\nr_outer = 0.4"),
    )
    with pytest.raises(ConfigError, match=r"step\[0\]: 2 robots: too few robots: .*at least 3"):
        load_show(path, robots=2)


def test_too_few_robots_for_a_step_with_lines_is_a_config_error():
    """The paper show's two lines need 4 robots: a clear error naming the step, not the
    CapacityError of the band fitting (which ran before the goal check and escaped it)."""
    with pytest.raises(ConfigError, match=r"paper\.toml: step\[1\]: 3 robots: .*at least 4"):
        load_show("paper", robots=3)


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ('name = "x"\n[[step]]\nname = "a"\n', r"robots: missing"),
        ('name = "x"\nrobots = 10\nstep = []\n', r"step: must be a non-empty array"),
        ('name = "x"\nrobots = 0\n[[step]]\nname = "a"\n', r"robots: must be >= 1"),
        ('name = "x"\nrobots = 10\nlights = 1\n', r"lights: unknown key"),
        ('name = "x"\nrobots = 10\n[[step]]\nname = "a"\n', r"step\[0\]\.pattern: missing"),
        ("name = = 1", r"not valid TOML"),
    ],
)
def test_bad_top_level(tmp_path, text, message):
    path = tmp_path / "top.toml"
    path.write_text(text)
    with pytest.raises(ConfigError, match=message):
        load_show(path)


def test_unknown_show_name():
    with pytest.raises(ConfigError, match=r"no-such-show: no such show \(built-in: .*paper"):
        load_show("no-such-show")


# ------------------------------------------------------------------------------------------
# A thousand robots: bands, the built-in show drawn for a thousand


def test_thousand_show_loads_for_its_count_and_for_1000():
    small = load_show("thousand")
    assert small.robots == 24 and small.scale == 1.0
    assert any(p.is_line for s in small.show.steps for p in s.patterns)  # strokes: one row
    big = load_show("thousand", robots=1000)  # every step's goals checked at 0.11 m
    assert big.scale == pytest.approx(math.sqrt(1000 / 24))
    assert not any(p.is_line for s in big.show.steps for p in s.patterns)  # thick strokes
    assert [s.name for s in big.show.steps] == [
        "sun over the sea",
        "1000",
        "flower",
        "spiral",
        "star in a ring",
    ]


def test_paper_lines_become_bands_for_many_robots(campaign):
    counts = (300, 1000) if campaign else (300,)
    for n in counts:
        loaded = load_show("paper", robots=n)
        lines = loaded.show.steps[1].patterns
        assert [p.kind for p in lines] == ["polyline", "polyline"]
        assert not any(p.is_line for p in lines)
        g = generate_goals(lines, n, seed=0, min_spacing=SPACING)
        for k, p in enumerate(lines):
            assert all_inside(g.positions[g.pattern == k], p)
    if campaign:
        load_show("shapes", robots=1000)


def test_bands_false_keeps_refusing(tmp_path):
    line = """
        [[step.pattern]]
        shape = "polyline"
        points = [[-0.6, 0.0], [0.6, 0.0]]
        color = [1, 2, 3]
        """
    path = _show(tmp_path, line, robots=10)
    loaded = load_show(path, robots=40)  # 40 goals on a 2.4 m line: a band
    assert not loaded.show.steps[0].patterns[0].is_line
    text = open(path).read().replace('name = "test"\n', 'name = "test"\nbands = false\n')
    open(path, "w").write(text)
    with pytest.raises(ConfigError, match=r"step\[0\]\.pattern\[0\]: 40 robots: too many"):
        load_show(path, robots=40)
    open(path, "w").write(text.replace("bands = false", "bands = 1"))
    with pytest.raises(ConfigError, match=r"bands: must be true or false"):
        load_show(path)
