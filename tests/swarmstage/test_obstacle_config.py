"""Static obstacles on load (docs/architecture.md section 13): ``[[obstacle]]`` in arena.toml and
in show files, ``[arena] walls``, the refusals and their messages, patterns clipped so that no
goal lies within robot radius + eps_max of an obstacle."""

from __future__ import annotations

import re
import textwrap

import numpy as np
import pytest
import shapely

from planner.goals import generate_goals
from swarmstage.config import ConfigError, config_dir, load_arena
from swarmstage.shows import load_show

PILLAR = "[[0.1, -0.1], [0.3, -0.1], [0.3, 0.1], [0.1, 0.1]]"


def show_text(obstacles: str = "", pattern: str = "") -> str:
    pattern = pattern or (
        'shape = "rectangle"\ncenter = [0.0, 0.0]\nsize = [1.0, 0.8]\ncolor = [255, 0, 0]'
    )
    return (
        'name = "obst"\nrobots = 6\n'
        + textwrap.dedent(obstacles)
        + '\n[[step]]\nname = "one"\nhold = 1\n[[step.pattern]]\n'
        + pattern
        + "\n"
    )


def write(tmp_path, text, name="show.toml"):
    p = tmp_path / name
    p.write_text(text)
    return p


def arena_with(tmp_path, extra: str, walls: str = ""):
    base = (config_dir() / "arena.toml").read_text()
    if walls:
        base = base.replace("size = [1.5, 1.5]", f"size = [1.5, 1.5]\n{walls}", 1)
    return write(tmp_path, base + "\n" + textwrap.dedent(extra), "arena.toml")


def test_show_obstacles_clip_patterns_and_goals_keep_clear(tmp_path, epuck):
    text = show_text(
        f"""
        [[obstacle]]
        name = "pillar"
        points = {PILLAR}

        [[obstacle]]
        name = "wall"
        points = [[-0.3, -0.3], [-0.3, 0.3]]
        """
    )
    show = load_show(write(tmp_path, text), robots=6)
    names = [o.name for o in show.show.obstacles]
    assert names == ["pillar", "wall"]
    clearance = epuck.radius + epuck.max_tracking_error
    pattern = show.show.steps[0].patterns[0]
    # the pillar (0.04 m^2) grown by the clearance is cut out of the 0.8 m^2 rectangle
    assert pattern.area < 0.8 - 0.04 - 4 * 0.2 * clearance + 1e-3
    solid = shapely.unary_union([o.geometry.buffer(clearance) for o in show.show.obstacles])
    assert pattern.geometry.intersection(solid).area < 1e-9
    for seed in range(5):
        goals = generate_goals(show.show.steps[0].patterns, 6, seed=seed, min_spacing=0.11)
        pts = shapely.points(goals.positions)
        gap = shapely.distance(shapely.unary_union([o.geometry for o in show.show.obstacles]), pts)
        assert gap.min() >= clearance - 1e-6, (seed, gap.min())


def test_show_obstacles_scale_with_the_show(tmp_path):
    text = show_text(f'[[obstacle]]\nname = "pillar"\npoints = {PILLAR}\n')
    show = load_show(write(tmp_path, text), robots=24)  # drawn for 6: scale 2
    assert show.scale == pytest.approx(2.0)
    np.testing.assert_allclose(
        show.show.obstacles[0].points,
        2.0 * np.array(eval(PILLAR)),  # noqa: S307
    )


@pytest.mark.parametrize(
    ("points", "problem"),
    [
        ("[[0.1, 0.1], [0.3, 0.1], [0.3, -0.1], [0.1, -0.1]]", "counter-clockwise"),
        ("[[0.1, -0.1], [0.3, -0.1], [0.3, 0.1], [0.1, 0.1], [0.1, -0.1]]", "repeats the first"),
        ("[[0.1, -0.1], [0.3, 0.1], [0.3, -0.1], [0.1, 0.1]]", "not a simple closed polygon"),
        ("[[0.5, -0.1], [0.9, -0.1], [0.9, 0.1], [0.5, 0.1]]", "outside the arena"),
        ("[[0.1, 0.1]]", "at least 2"),
    ],
)
def test_bad_show_obstacles_are_refused_naming_file_key_and_problem(tmp_path, points, problem):
    path = write(tmp_path, show_text(f'[[obstacle]]\nname = "pillar"\npoints = {points}\n'))
    with pytest.raises(ConfigError) as e:
        load_show(path, robots=6)
    msg = str(e.value)
    assert msg.startswith(f"{path}: obstacle[0].points: "), msg
    assert problem in msg, msg


def test_pattern_inside_an_obstacle_is_refused_naming_it(tmp_path):
    text = show_text(
        '[[obstacle]]\nname = "block"\npoints = [[-0.5, -0.5], [0.5, -0.5], [0.5, 0.5], '
        "[-0.5, 0.5]]\n",
        'shape = "disk"\ncenter = [0.1, 0.1]\nradius = 0.2\ncolor = [0, 255, 0]',
    )
    path = write(tmp_path, text)
    with pytest.raises(ConfigError, match=re.escape(f"{path}: step[0].pattern[0]: ")) as e:
        load_show(path, robots=6)
    assert "wholly inside obstacle 'block'" in str(e.value)


def test_pattern_left_too_small_for_its_robots_is_refused(tmp_path):
    # a 0.4 x 0.4 square with a 0.3 x 0.3 pillar in it: a thin frame too narrow for 6 robots
    text = show_text(
        '[[obstacle]]\nname = "pillar"\npoints = [[-0.15, -0.15], [0.15, -0.15], [0.15, 0.15], '
        "[-0.15, 0.15]]\n",
        'shape = "rectangle"\ncenter = [0.0, 0.0]\nsize = [0.4, 0.4]\ncolor = [0, 255, 0]',
    )
    path = write(tmp_path, text)
    with pytest.raises(ConfigError, match=re.escape(f"{path}: step[0].pattern[0]: ")):
        load_show(path, robots=6)


def test_arena_obstacles_and_walls(tmp_path, epuck):
    path = arena_with(
        tmp_path, f'[[obstacle]]\nname = "pillar"\npoints = {PILLAR}\n', walls="walls = true"
    )
    arena = load_arena(path).arena
    assert arena.walls and [o.name for o in arena.obstacles] == ["pillar"]
    everything = arena.all_obstacles
    assert len(everything) == 5 and all(o.points.shape == (2, 2) for o in everything[1:])
    # a show in that arena: the border walls and the pillar are the run's obstacles, and the
    # border clips a pattern that reaches the edge
    text = show_text(
        "", 'shape = "rectangle"\ncenter = [0.0, 0.0]\nsize = [1.5, 1.5]\ncolor = [0, 0, 255]'
    )
    show = load_show(write(tmp_path, text), robots=6, arena=arena)
    assert len(show.show.obstacles) == 5
    clearance = epuck.radius + epuck.max_tracking_error
    x0, y0, x1, y1 = show.show.steps[0].patterns[0].geometry.bounds
    assert x1 <= 0.75 - clearance + 1e-9 and y0 >= -0.75 + clearance - 1e-9


@pytest.mark.parametrize(
    ("extra", "key", "problem"),
    [
        (
            f'[[obstacle]]\nname = "p"\npoints = {PILLAR}\nheight = 1\n',
            "obstacle[0].height",
            "unknown key",
        ),
        ("[[obstacle]]\npoints = [[0, 0], [0.1, 0]]\n", "obstacle[0].name", "missing"),
        (
            '[[obstacle]]\nname = "p"\npoints = [[0.0, 0.0], [0.9, 0.0]]\n',
            "obstacle[0].points",
            "outside the arena",
        ),
        (
            f'[[obstacle]]\nname = "p"\npoints = {PILLAR}\n[[obstacle]]\nname = "p"\n'
            "points = [[-0.3, 0.0], [-0.3, 0.2]]\n",
            "obstacle[1].name",
            "duplicate obstacle name",
        ),
    ],
)
def test_bad_arena_obstacles_are_refused(tmp_path, extra, key, problem):
    path = arena_with(tmp_path, extra)
    with pytest.raises(ConfigError) as e:
        load_arena(path)
    assert str(e.value).startswith(f"{path}: {key}: "), str(e.value)
    assert problem in str(e.value)


def test_walls_must_be_a_bool(tmp_path):
    path = arena_with(tmp_path, "", walls='walls = "yes"')
    with pytest.raises(ConfigError, match=re.escape(f"{path}: arena.walls: must be true or false")):
        load_arena(path)
