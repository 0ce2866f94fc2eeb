"""Dynamic steps in show files (docs/architecture.md section 12): parsing, refusals, the built-in
``animated`` show, colour images."""

from __future__ import annotations

import math
import shutil
from pathlib import Path

import numpy as np
import pytest

from planner.animation import Animation
from planner.goals import generate_goals
from planner.morph import FrameSequence
from swarmstage.config import ConfigError, config_dir
from swarmstage.shows import load_show

ASSETS = config_dir() / "shows" / "assets"

STAR = """
name = "t"
robots = 10
[[step]]
name = "spin"
hold = 1.0
{step}
  [[step.pattern]]
  shape = "star"
  center = [0.0, 0.0]
  r_outer = 0.5
  r_inner = 0.22
  points = 5
  color = [255, 200, 0]
  {pattern}
{keys}
"""


def _write(tmp_path: Path, step: str = "", pattern: str = "", keys: str = "") -> Path:
    f = tmp_path / "show.toml"
    f.write_text(STAR.format(step=step, pattern=pattern, keys=keys))
    return f


def _keys(*rows: str) -> str:
    return "\n".join(f"  [[step.pattern.key]]\n  {r}" for r in rows)


def test_keys_duration_loop_pivot_parse(tmp_path):
    f = _write(
        tmp_path,
        step="duration = 48.0\nloop = true",
        pattern="pivot = [0.1, 0.0]",
        keys=_keys("t = 0.0", "t = 24.0\n  rotate = 1.0\n  scale = 1.1", "t = 48.0"),
    )
    step = load_show(f).show.steps[0]
    assert step.dynamic and step.duration == 48.0 and step.loop
    anim = step.motions[0]
    assert isinstance(anim, Animation)
    assert anim.pivot == (0.1, 0.0) and anim.loop and anim.duration == 48.0
    assert [k.t for k in anim.keys] == [0.0, 24.0, 48.0]
    assert anim.keys[1].rotate == 1.0 and anim.keys[1].scale == 1.1
    # pivot defaults to the pattern's centroid; duration to the last key
    f = _write(tmp_path, keys=_keys("t = 0.0", "t = 30.0\n  translate = [0.1, 0.0]"))
    step = load_show(f).show.steps[0]
    assert step.duration == 30.0 and not step.loop
    assert np.allclose(step.motions[0].pivot, (0.0, 0.0), atol=1e-9)


def test_design_example_star_is_refused_as_too_fast(tmp_path):
    # r_outer 0.5 turned by pi in 24 s: tips at 0.5 pi / 24 = 0.0654 m/s > 0.5 vmax = 0.065
    f = _write(
        tmp_path, step="duration = 24.0", keys=_keys("t = 0.0", "t = 24.0\n  rotate = 3.14159")
    )
    with pytest.raises(ConfigError) as e:
        load_show(f)
    msg = str(e.value)
    assert msg.startswith(f"{f}: step[0].pattern[0].key: step 'spin' pattern[0]: goals move at")
    assert "0.0654 m/s" in msg and "faster than max_goal_speed 0.065 m/s" in msg
    # half the rate loads
    f = _write(tmp_path, keys=_keys("t = 0.0", "t = 48.0\n  rotate = 3.14159"))
    assert load_show(f).show.steps[0].dynamic


def test_speed_grows_with_the_robot_count_and_is_refused(tmp_path):
    # 0.5 * 1.5 / 24 = 0.031 m/s at 10 robots; scaled x sqrt(5) for 50 robots: 0.070 m/s
    f = _write(tmp_path, keys=_keys("t = 0.0", "t = 24.0\n  rotate = 1.5"))
    load_show(f, robots=10)
    with pytest.raises(ConfigError, match=r"step\[0\]\.pattern\[0\]\.key: .*0\.0699 m/s"):
        load_show(f, robots=50)


def test_scaling_below_the_minimum_spacing_is_refused(tmp_path):
    f = _write(tmp_path, keys=_keys("t = 0.0", "t = 20.0\n  scale = 0.5"))
    with pytest.raises(ConfigError) as e:
        load_show(f, robots=10)
    msg = str(e.value)
    assert f"{f}: step[0].pattern[0].key: step 'spin' pattern[0]: scale 0.5" in msg
    assert "below the minimum goal spacing 0.110 m" in msg


def test_moving_out_of_the_arena_is_refused(tmp_path):
    f = _write(tmp_path, keys=_keys("t = 0.0", "t = 40.0\n  translate = [0.5, 0.0]"))
    with pytest.raises(
        ConfigError, match=r"step\[0\]\.pattern\[0\]: at animation time .* leaves the arena"
    ):
        load_show(f)


@pytest.mark.parametrize(
    ("step", "pattern", "keys", "where", "problem"),
    [
        ("", "", _keys("t = 5.0", "t = 2.0"), "pattern[0].key[1]", "comes before key[0]"),
        ("", "", _keys("t = -1.0"), "pattern[0].key[0].t", "must be >= 0"),
        ("", "", _keys("t = 1.0\n  scale = 0.0"), "pattern[0].key[0].scale", "must be > 0"),
        ("", "", _keys("t = 1.0\n  spin = 2"), "pattern[0].key[0]", "spin"),
        ("loop = true", "", _keys("t = 0.0", "t = 9.0"), "pattern[0].key", "loop needs a duration"),
        ("duration = 5.0", "", "", "step[0].duration", "needs a pattern with [[step.pattern.key]]"),
        ("", "pivot = [0.0, 0.0]", "", "pattern[0].pivot", "pivot needs [[step.pattern.key]]"),
        ("loop = 1", "", _keys("t = 1.0"), "step[0].loop", "must be true or false"),
    ],
)
def test_bad_animation_keys_name_file_key_problem(tmp_path, step, pattern, keys, where, problem):
    f = _write(tmp_path, step=step, pattern=pattern, keys=keys)
    with pytest.raises(ConfigError) as e:
        load_show(f, check_goals=False)
    msg = str(e.value)
    assert msg.startswith(str(f)) and where in msg and problem in msg


FRAMES = """
name = "w"
robots = 10
[[step]]
name = "walk"
  [[step.pattern]]
  shape = "frames"
  {source}
  fps = {fps}
  box = [-0.6, -0.65, 0.6, 0.65]
  color = [80, 200, 255]
"""


def _frames(tmp_path: Path, source: str, fps: float) -> Path:
    for name in ("walk", "walk.gif"):
        src = ASSETS / name
        dst = tmp_path / "assets" / name
        if not dst.exists():
            dst.parent.mkdir(exist_ok=True)
            (shutil.copytree if src.is_dir() else shutil.copy)(src, dst)
    f = tmp_path / "w.toml"
    f.write_text(FRAMES.format(source=source, fps=fps))
    return f


PNGS = "files = [" + ", ".join(f'"assets/walk/{k:03d}.png"' for k in range(10)) + "]"


def test_frames_from_pngs_and_gif_load_and_too_fast_is_refused(tmp_path):
    f = _frames(tmp_path, PNGS, 0.2)
    step = load_show(f).show.steps[0]
    seq = step.motions[0]
    assert isinstance(seq, FrameSequence) and len(seq) == 10 and seq.fps == 0.2
    assert step.duration == pytest.approx(45.0)
    assert step.patterns[0] == seq.patterns[0]
    g = load_show(_frames(tmp_path, 'file = "assets/walk.gif"', 0.2)).show.steps[0]
    assert len(g.motions[0]) == 10
    with pytest.raises(ConfigError) as e:
        load_show(_frames(tmp_path, PNGS, 1.0))
    msg = str(e.value)
    assert "step[0].pattern[0].fps: step 'walk' pattern[0]: goals move at up to 0.132 m/s" in msg
    assert "faster than max_goal_speed 0.065 m/s" in msg
    with pytest.raises(ConfigError, match=r"pattern\[0\]: a frame sequence needs either files"):
        load_show(_frames(tmp_path, "", 0.2))


def test_color_image_is_one_pattern_per_region_split_by_area(tmp_path):
    f = tmp_path / "c.toml"
    f.write_text(
        f"""
name = "c"
robots = 20
[[step]]
name = "flower"
  [[step.pattern]]
  shape = "image"
  colors = "image"
  file = "{ASSETS / "flower.png"}"
  box = [-0.62, -0.62, 0.62, 0.62]
"""
    )
    step = load_show(f).show.steps[0]
    colors = {p.color for p in step.patterns}
    assert len(step.patterns) >= 4 and len(colors) >= 4  # red, yellow, green, blue
    assert set(step.origin) == {0}
    # goals lie in regions of their own colour, split in proportion to area
    goals = generate_goals(step.patterns, 20, min_spacing=0.11)
    for j, p in enumerate(step.patterns):
        sel = goals.pattern == j
        assert np.all(p.contains(goals.positions[sel], tol=1e-6))
        assert np.all(goals.colors[sel] == p.color)
    areas = np.array([p.area for p in step.patterns])
    counts = np.bincount(goals.pattern, minlength=len(step.patterns))
    expected = 20 * areas / areas.sum()
    assert np.all(np.abs(counts - expected) <= 1.0 + 1e-9), (counts, expected)


def test_builtin_animated_show_loads_for_10_to_100_robots():
    for n in (10, 100):
        show = load_show("animated", robots=n).show
        names = [s.name for s in show.steps]
        assert names == ["turning star", "beating heart", "walking figure", "colour flower"]
        star, heart, walk, flower = show.steps
        assert isinstance(star.motions[0], Animation) and isinstance(heart.motions[0], Animation)
        assert heart.motions[0].max_scale()[0] > 1.0 and heart.loop
        assert isinstance(walk.motions[0], FrameSequence)
        assert not flower.dynamic and len({p.color for p in flower.patterns}) >= 3
        assert math.isclose(star.duration, 30.0)
