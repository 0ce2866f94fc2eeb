"""Show files (``config/shows/*.toml``): load, validate, scale to the robot count.

A show is drawn for ``robots`` robots in the configured arena. Loaded for N robots it is
scaled, together with the arena, by

    scale = sqrt(N / robots)  when N > robots, else 1,

so that the goal spacing (and with it the look of the formation and the room between robots)
stays what the show was drawn for: the area per robot is constant. Fewer robots than drawn keep
the geometry and simply spread out. ``--robots 50`` on ``paper`` (drawn for 10 in the 1.5 m
arena) is the paper's 50-robot run in a 1.5 * sqrt(5) = 3.35 m arena.

Every error is a :class:`swarmstage.config.ConfigError` naming the file, the key
(``step[2].pattern[0].radius``) and the problem. ``svg`` and ``image`` files are found relative
to the show file.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from planner import patterns as P
from planner.goals import CapacityError, fit_lines, generate_goals
from planner.patterns import Pattern, PatternError
from planner.robot import RobotType
from planner.show import Show, Step, validate_step
from swarmstage.config import (
    ArenaConfig,
    ConfigError,
    Where,
    array,
    check_keys,
    config_dir,
    integer,
    load_arena,
    load_robot_type,
    number,
    read_toml,
    string,
    table,
)

_COMMON = {"shape", "color"}
_SHAPES: dict[str, tuple[set[str], set[str]]] = {  # shape: (required keys, optional keys)
    "disk": ({"center", "radius"}, set()),
    "ring": ({"center", "r_inner", "r_outer"}, set()),
    "polygon": ({"points"}, {"holes"}),
    "polyline": ({"points"}, {"closed"}),
    "star": ({"center", "r_outer", "r_inner", "points"}, {"angle"}),
    "rectangle": ({"center", "size"}, {"angle"}),
    "svg": ({"file", "box"}, {"mode"}),
    "image": ({"file", "box"}, {"threshold"}),
}
# the key a constructor's PatternError is reported under
_ERROR_KEY = {
    "disk": "radius",
    "ring": "r_inner",
    "polygon": "points",
    "polyline": "points",
    "star": "r_inner",
    "rectangle": "size",
    "svg": "file",
    "image": "file",
}


@dataclass(frozen=True)
class LoadedShow:
    """A show ready to run: patterns and arena scaled by ``scale`` for ``robots`` robots."""

    show: Show
    scale: float
    arena: ArenaConfig
    robots: int = 0  # the robot count it was loaded for
    source: str = ""  # the show file


def builtin_shows() -> list[str]:
    """Names of the shows in config/shows/."""
    return sorted(p.stem for p in (config_dir() / "shows").glob("*.toml"))


def show_path(name_or_path: str | Path) -> Path:
    """A show file path: an existing file or a .toml path as given, else a built-in name."""
    p = Path(name_or_path)
    if p.suffix == ".toml" or p.exists():
        return p
    path = config_dir() / "shows" / f"{name_or_path}.toml"
    if not path.exists():
        raise ConfigError(
            f"{name_or_path}: no such show (built-in: {', '.join(builtin_shows())}; "
            "or give a path to a .toml file)"
        )
    return path


def scale_for(robots: int, drawn_for: int) -> float:
    """sqrt(robots / drawn_for) when more robots than drawn for, else 1."""
    return math.sqrt(robots / drawn_for) if robots > drawn_for else 1.0


def load_show(
    name_or_path: str | Path,
    *,
    robots: int | None = None,
    arena: ArenaConfig | None = None,
    robot: RobotType | None = None,
    check_goals: bool = True,
) -> LoadedShow:
    """Load, validate and scale a show for ``robots`` robots (default: the count it was drawn
    for) in ``arena`` (default: config/arena.toml).

    With ``check_goals`` every step's goals are generated (seed 0) with the robot type's
    minimum goal spacing (``robot``, default epuck: diameter + 2 eps_max): too many robots for
    a step is reported here, naming the pattern and how many fit.
    """
    path = show_path(name_or_path)
    where = Where(path)
    show = parse_show(read_toml(path), where, path.parent)
    return prepare_show(
        show, where, robots=robots, arena=arena, robot=robot, check_goals=check_goals
    )


def load_pattern_file(
    file: str | Path,
    *,
    robots: int | None = None,
    arena: ArenaConfig | None = None,
    robot: RobotType | None = None,
    color: tuple[int, int, int] = (255, 160, 0),
    mode: str = "fill",
    threshold: float = 127,
    hold: float = 2.0,
) -> LoadedShow:
    """An .svg or .png file as a one-step show: the shape fitted into the arena inset by one
    robot diameter, drawn for 10 robots (and scaled like a built-in show above that)."""
    path = Path(file)
    where = Where(path)
    robot = robot or load_robot_type("epuck")
    base_arena = arena if arena is not None else load_arena().arena
    hx, hy = base_arena.half_extent - robot.diameter
    if hx <= 0 or hy <= 0:
        raise where.error(f"arena {base_arena.size} is too small for a {robot.diameter} m robot")
    box = [-hx, -hy, hx, hy]
    try:
        if path.suffix.lower() == ".svg":
            pattern = P.svg(path, box, color, mode=mode)
        elif path.suffix.lower() == ".png":
            pattern = P.image(path, threshold, box, color)
        else:
            raise where.error("a pattern file must be .svg or .png")
    except PatternError as e:
        raise where.error(e.reason) from None
    show = Show(path.stem, 10, (Step(path.stem, hold, (pattern,)),))
    return prepare_show(show, where, robots=robots, arena=base_arena, robot=robot)


def prepare_show(
    show: Show,
    where: Where,
    *,
    robots: int | None = None,
    arena: ArenaConfig | None = None,
    robot: RobotType | None = None,
    check_goals: bool = True,
) -> LoadedShow:
    """Scale an unscaled show (and the arena) for ``robots`` robots, check that every step fits
    the arena without overlaps and, with ``check_goals``, that the robots fit every step."""
    if arena is None:
        arena = load_arena().arena
    n = show.robots if robots is None else robots
    if isinstance(n, bool) or not isinstance(n, numbers.Integral) or n < 1:
        raise where.error(f"robot count must be an integer >= 1, got {n!r}")
    n = int(n)
    scale = scale_for(n, show.robots)
    show = show.scaled(scale)
    arena = arena.scaled(scale)
    spacing = (robot or load_robot_type("epuck")).min_goal_spacing
    if show.bands:
        # lines too crowded for n robots become bands (planner.goals.fit_lines)
        steps = tuple(
            Step(s.name, s.hold, fit_lines(s.patterns, n, spacing, check=check_goals))
            for s in show.steps
        )
        show = Show(show.name, show.robots, steps, show.bands)
    for i, step in enumerate(show.steps):
        try:
            validate_step(step, arena.half_extent)
        except PatternError as e:
            w = where / "step" / i
            if e.pattern_index is not None:
                w = w / "pattern" / e.pattern_index
            raise w.error(
                f"{e.reason} (scaled by {scale:.3f} for {n} robots)" if scale != 1 else e.reason
            ) from None
    if check_goals:
        for i, step in enumerate(show.steps):
            try:
                generate_goals(step.patterns, n, seed=0, min_spacing=spacing)
            except CapacityError as e:
                w = where / "step" / i
                if e.pattern_index is not None:
                    w = w / "pattern" / e.pattern_index
                raise w.error(f"{n} robots: {e}") from None
    return LoadedShow(show, scale, arena, n, where.source)


def parse_show(data: dict[str, Any], where: Where, base_dir: Path) -> Show:
    """Build an unscaled Show from a parsed show file (``base_dir`` resolves asset files)."""
    check_keys(
        data, where, {"name", "robots", "step", "description", "bands"}, {"name", "robots", "step"}
    )
    name = string(data["name"], where / "name")
    robots = integer(data["robots"], where / "robots", minimum=1)
    bands = data.get("bands", True)
    if not isinstance(bands, bool):
        raise (where / "bands").error(f"must be true or false, got {bands!r}")
    if "description" in data:
        string(data["description"], where / "description")
    items = data["step"]
    if not isinstance(items, list) or not items:
        raise (where / "step").error("must be a non-empty array of [[step]] tables")
    steps = tuple(parse_step(item, where / "step" / i, base_dir) for i, item in enumerate(items))
    return Show(name, robots, steps, bands)


def parse_step(data: Any, where: Where, base_dir: Path) -> Step:
    data = table(data, where)
    check_keys(data, where, {"name", "hold", "pattern"}, {"name", "pattern"})
    name = string(data["name"], where / "name")
    hold = number(data.get("hold", 0.0), where / "hold", nonneg=True)
    items = data["pattern"]
    if not isinstance(items, list) or not items:
        raise (where / "pattern").error("must be a non-empty array of [[step.pattern]] tables")
    patterns = tuple(
        parse_pattern(item, where / "pattern" / j, base_dir) for j, item in enumerate(items)
    )
    return Step(name, hold, patterns)


def parse_pattern(data: Any, where: Where, base_dir: Path) -> Pattern:
    """One ``[[step.pattern]]`` table into a Pattern (see docs/patterns.md for the keys)."""
    data = table(data, where)
    if "shape" not in data:
        raise (where / "shape").error(f"missing (one of: {', '.join(_SHAPES)})")
    shape = string(data["shape"], where / "shape")
    if shape not in _SHAPES:
        raise (where / "shape").error(f"unknown shape {shape!r} (one of: {', '.join(_SHAPES)})")
    required, optional = _SHAPES[shape]
    check_keys(data, where, _COMMON | required | optional, {"color"} | required)
    color = _color(data["color"], where / "color")
    try:
        return _build(shape, data, where, base_dir, color)
    except PatternError as e:
        key = _ERROR_KEY[shape]
        if shape == "polygon" and "hole" in e.reason:
            key = "holes"
        raise (where / key).error(e.reason) from None


def _build(
    shape: str, d: dict[str, Any], w: Where, base: Path, color: tuple[int, int, int]
) -> Pattern:
    if shape == "disk":
        return P.disk(_xy(d, w, "center"), number(d["radius"], w / "radius", positive=True), color)
    if shape == "ring":
        r_in = number(d["r_inner"], w / "r_inner", positive=True)
        r_out = number(d["r_outer"], w / "r_outer", positive=True)
        return P.ring(_xy(d, w, "center"), r_in, r_out, color)
    if shape == "polygon":
        holes = d.get("holes", [])
        if not isinstance(holes, list):
            raise (w / "holes").error("must be a list of point lists")
        hole_pts = [array(h, w / "holes" / i, (None, 2)) for i, h in enumerate(holes)]
        return P.polygon(array(d["points"], w / "points", (None, 2)), color, holes=hole_pts)
    if shape == "polyline":
        closed = d.get("closed", False)
        if not isinstance(closed, bool):
            raise (w / "closed").error(f"must be true or false, got {closed!r}")
        return P.polyline(array(d["points"], w / "points", (None, 2)), color, closed=closed)
    if shape == "star":
        r_out = number(d["r_outer"], w / "r_outer", positive=True)
        r_in = number(d["r_inner"], w / "r_inner", positive=True)
        tips = integer(d["points"], w / "points", minimum=3)
        angle = number(d.get("angle", 0.0), w / "angle")
        return P.star(_xy(d, w, "center"), r_out, r_in, tips, color, angle=angle)
    if shape == "rectangle":
        size = array(d["size"], w / "size", (2,))
        if np.any(size <= 0):
            raise (w / "size").error(f"must be > 0, got {size.tolist()}")
        angle = number(d.get("angle", 0.0), w / "angle")
        return P.rectangle(_xy(d, w, "center"), size, color, angle=angle)
    file = base / string(d["file"], w / "file")
    box = array(d["box"], w / "box", (4,))
    if not (box[2] > box[0] and box[3] > box[1]):
        raise (w / "box").error(
            f"must be [x_min, y_min, x_max, y_max] with max > min, got {box.tolist()}"
        )
    if shape == "svg":
        mode = string(d.get("mode", "fill"), w / "mode")
        if mode not in ("fill", "stroke"):
            raise (w / "mode").error(f"must be 'fill' or 'stroke', got {mode!r}")
        return P.svg(file, box, color, mode=mode)
    threshold = number(d.get("threshold", 127), w / "threshold", nonneg=True)
    if threshold >= 255:
        raise (w / "threshold").error(f"must be < 255, got {threshold}")
    return P.image(file, threshold, box, color)


def _xy(d: dict[str, Any], w: Where, key: str) -> np.ndarray:
    return array(d[key], w / key, (2,))


def _color(data: Any, where: Where) -> tuple[int, int, int]:
    if not isinstance(data, list) or len(data) != 3:
        raise where.error(f"must be [r, g, b], got {data!r}")
    rgb = [integer(v, where / i, minimum=0) for i, v in enumerate(data)]
    if any(v > 255 for v in rgb):
        raise where.error(f"must be integers 0..255, got {rgb}")
    return (rgb[0], rgb[1], rgb[2])


def load_show_request(
    text: str,
    *,
    base: Path,
    robots: int,
    arena: ArenaConfig | None = None,
    robot: RobotType | None = None,
    fixed_arena: bool = False,
) -> LoadedShow:
    """A show given as text: a built-in name, a show file (relative to ``base``) or the TOML
    text of a show (an operator's "load" request, or a lab config's ``show``).

    A show drawn for fewer robots is scaled up with its arena; with ``fixed_arena`` (the lab,
    which cannot grow its arena) every scaled step must still fit inside ``arena``."""
    import tomllib

    if "\n" in text or "=" in text:
        where = Where("<show request>")
        try:
            data = tomllib.loads(text)
        except tomllib.TOMLDecodeError as e:
            raise ConfigError(f"<show request>: not valid TOML: {e}") from None
        show = prepare_show(
            parse_show(data, where, base), where, robots=robots, arena=arena, robot=robot
        )
        label = show.show.name
    else:
        local = base / text
        target: str | Path = local if local.is_file() else text
        show = load_show(target, robots=robots, arena=arena, robot=robot)
        label = text
    if fixed_arena and show.scale != 1.0:
        real = arena if arena is not None else load_arena().arena
        for i, step in enumerate(show.show.steps):
            try:
                validate_step(step, real.half_extent)
            except PatternError as e:
                raise ConfigError(
                    f"{label}: drawn for {show.show.robots} robots, scaled x{show.scale:.3f} "
                    f"for the fleet's {robots}, step {i} ({step.name}) no longer fits the "
                    f"{real.size[0]} x {real.size[1]} m arena: {e.reason}"
                ) from None
    return show
