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
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from planner import patterns as P
from planner.goals import CapacityError, fit_lines, generate_goals
from planner.patterns import Pattern, PatternError
from planner.robot import RobotType
from planner.show import Obstacle, Show, Step, check_obstacle, clip_step, validate_step
from swarmstage.config import (
    ArenaConfig,
    ConfigError,
    Where,
    array,
    builtin_names,
    builtin_path,
    check_keys,
    integer,
    load_arena,
    load_robot_type,
    number,
    parse_obstacles,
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
    return builtin_names("shows")


def show_path(name_or_path: str | Path) -> Path:
    """A show file path: an existing file or a .toml path as given, else a built-in name."""
    return builtin_path(name_or_path, "shows", "show")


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
    robot = robot or load_robot_type("epuck")
    spacing = robot.min_goal_spacing
    if show.bands:
        # lines too crowded for n robots become bands (planner.goals.fit_lines)
        fitted = []
        for i, s in enumerate(show.steps):
            try:
                fitted.append(
                    replace(s, patterns=fit_lines(s.patterns, n, spacing, check=check_goals))
                )
            except CapacityError as e:  # too few robots for the step's patterns
                raise (where / "step" / i).error(f"{n} robots: {e}") from None
        steps = tuple(fitted)
        show = Show(show.name, show.robots, steps, show.bands, show.obstacles)
    show = place_obstacles(show, arena, where, robot, scale)
    for i, step in enumerate(show.steps):
        try:
            validate_step(step, arena.half_extent)
            if step.dynamic:
                check_moving_patterns(step, arena.half_extent, where / "step" / i)
        except PatternError as e:
            w = where / "step" / i
            if e.pattern_index is not None:
                w = w / "pattern" / step.source_index(e.pattern_index)
            raise w.error(
                f"{e.reason} (scaled by {scale:.3f} for {n} robots)" if scale != 1 else e.reason
            ) from None
    if check_goals:
        for i, step in enumerate(show.steps):
            try:
                goals = generate_goals(step.patterns, n, seed=0, min_spacing=spacing)
            except CapacityError as e:
                w = where / "step" / i
                if e.pattern_index is not None:
                    w = w / "pattern" / step.source_index(e.pattern_index)
                raise w.error(f"{n} robots: {e}") from None
            if step.dynamic:
                check_dynamic_step(
                    step,
                    goals,
                    where / "step" / i,
                    min_spacing=spacing,
                    max_goal_speed=max_goal_speed(robot or load_robot_type("epuck")),
                )
    return LoadedShow(show, scale, arena, n, where.source)


def parse_show(data: dict[str, Any], where: Where, base_dir: Path) -> Show:
    """Build an unscaled Show from a parsed show file (``base_dir`` resolves asset files)."""
    check_keys(
        data,
        where,
        {"name", "robots", "step", "description", "bands", "obstacle"},
        {"name", "robots", "step"},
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
    return Show(name, robots, steps, bands, parse_show_obstacles(data, where))


def parse_show_obstacles(data: dict[str, Any], where: Where) -> tuple[Obstacle, ...]:
    """A show file's top-level ``[[obstacle]]`` tables (unscaled; docs/architecture.md section
    13). Their place in the arena is checked once the show is scaled (prepare_show)."""
    if "obstacle" not in data:
        return ()
    # the arena is not known yet: only the form here, the bounds in prepare_show
    return parse_obstacles(data["obstacle"], where / "obstacle", np.array([np.inf, np.inf]))


def place_obstacles(
    show: Show, arena: ArenaConfig, where: Where, robot: RobotType, scale: float
) -> Show:
    """The scaled show with every obstacle of the run (the arena's, the border walls, the
    show's own) and its patterns clipped by them inflated by the robot radius + eps_max.
    ConfigError naming the obstacle or pattern: a show obstacle that leaves the arena or
    overlaps another, a pattern the obstacles cover entirely."""
    half = arena.half_extent
    scaled_note = f" (scaled by {scale:.3f})" if scale != 1 else ""
    for i, ob in enumerate(show.obstacles):
        try:
            check_obstacle(ob.points, half)
        except ValueError as e:
            raise (where / "obstacle" / i / "points").error(
                f"obstacle {ob.name!r}{scaled_note}: {e}"
            ) from None
    everything = arena.all_obstacles + show.obstacles
    names = [o.name for o in arena.all_obstacles]
    for i, ob in enumerate(show.obstacles):
        if ob.name in names:
            raise (where / "obstacle" / i / "name").error(
                f"obstacle {ob.name!r} is already an obstacle of the arena (or its walls)"
            )
        names.append(ob.name)
    if not everything:
        return show
    clearance = robot.radius + robot.max_tracking_error
    steps = []
    for i, step in enumerate(show.steps):
        try:
            steps.append(clip_step(step, everything, clearance))
        except PatternError as e:
            w = where / "step" / i
            if e.pattern_index is not None:
                w = w / "pattern" / e.pattern_index
            raise w.error(e.reason + scaled_note) from None
    return Show(show.name, show.robots, tuple(steps), show.bands, everything)


def parse_step(data: Any, where: Where, base_dir: Path) -> Step:
    data = table(data, where)
    check_keys(data, where, {"name", "hold", "pattern"} | _STEP_ANIMATION, {"name", "pattern"})
    name = string(data["name"], where / "name")
    hold = number(data.get("hold", 0.0), where / "hold", nonneg=True)
    items = data["pattern"]
    if not isinstance(items, list) or not items:
        raise (where / "pattern").error("must be a non-empty array of [[step.pattern]] tables")
    if not _animated(data, items):
        patterns = tuple(
            parse_pattern(item, where / "pattern" / j, base_dir) for j, item in enumerate(items)
        )
        return Step(name, hold, patterns)
    return parse_dynamic_step(data, items, where, base_dir, name, hold)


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


# --------------------------------------------------------------------------------------------
# dynamic steps: keyframes, frame sequences, colour images (docs/architecture.md section 12)

_STEP_ANIMATION = {"duration", "loop"}
_PATTERN_ANIMATION = {"key", "pivot"}
_KEY_KEYS = {"t", "translate", "rotate", "scale"}
_FRAMES_KEYS = {"shape", "color", "files", "file", "fps", "box", "threshold"}
_COLOR_IMAGE_KEYS = {"shape", "colors", "file", "box", "max_colors"}


def _animated(data: dict[str, Any], items: list) -> bool:
    """A step that needs the dynamic parser: step timing keys, or a pattern with keys, pivot,
    frames or colours from the image."""
    if _STEP_ANIMATION & data.keys():
        return True
    for item in items:
        if isinstance(item, dict) and (
            _PATTERN_ANIMATION & item.keys() or item.get("shape") == "frames" or "colors" in item
        ):
            return True
    return False


def parse_dynamic_step(
    data: dict[str, Any], items: list, where: Where, base_dir: Path, name: str, hold: float
) -> Step:
    """A step with keyframes, frame sequences or colour images (docs/patterns.md)."""
    duration = None
    if "duration" in data:
        duration = number(data["duration"], where / "duration", nonneg=True)
    loop = data.get("loop", False)
    if not isinstance(loop, bool):
        raise (where / "loop").error(f"must be true or false, got {loop!r}")
    patterns: list[Pattern] = []
    motions: list[Any] = []
    origin: list[int] = []
    for j, item in enumerate(items):
        ps, motion = _parse_moving_pattern(item, where / "pattern" / j, base_dir, duration, loop)
        patterns.extend(ps)
        motions.extend([motion] * len(ps))
        origin.extend([j] * len(ps))
    if not any(m is not None for m in motions):
        if duration is not None or loop:
            key = "duration" if duration is not None else "loop"
            raise (where / key).error(
                "a step with duration or loop needs a pattern with [[step.pattern.key]] or "
                'shape = "frames"'
            )
        return Step(name, hold, tuple(patterns), origin=tuple(origin))
    length = max(_motion_duration(m) for m in motions if m is not None)
    return Step(
        name,
        hold,
        tuple(patterns),
        motions=tuple(motions),
        duration=length if duration is None else duration,
        loop=loop,
        origin=tuple(origin),
    )


def _motion_duration(motion: Any) -> float:
    return float(motion.duration)


def _parse_moving_pattern(
    data: Any, where: Where, base_dir: Path, duration: float | None, loop: bool
) -> tuple[list[Pattern], Any]:
    """(patterns, motion) of one [[step.pattern]] of a dynamic step: a colour image gives
    several patterns sharing one motion; a frame sequence's pattern is its frame 0."""
    from planner.animation import AnimationError, make_animation
    from planner.morph import MorphError, make_sequence

    data = table(data, where)
    shape = data.get("shape")
    if shape == "frames":
        if _PATTERN_ANIMATION & data.keys():
            bad = sorted(_PATTERN_ANIMATION & data.keys())[0]
            raise (where / bad).error("a frame sequence moves by its frames, not by keys")
        frames = _parse_frames(data, where, base_dir)
        fps = number(data.get("fps", 1.0), where / "fps", positive=True)
        try:
            seq = make_sequence(frames, fps, duration=duration, loop=loop)
        except MorphError as e:
            raise (where / ("fps" if "fps" in e.reason else "files")).error(e.reason) from None
        return [frames[0]], seq
    rest = {k: v for k, v in data.items() if k not in _PATTERN_ANIMATION}
    if "colors" in data:
        patterns = _parse_color_image(rest, where, base_dir)
    else:
        patterns = [parse_pattern(rest, where, base_dir)]
    if "key" not in data:
        if "pivot" in data:
            raise (where / "pivot").error("pivot needs [[step.pattern.key]] tables")
        return patterns, None
    items = data["key"]
    if not isinstance(items, list) or not items:
        raise (where / "key").error("must be a non-empty array of [[step.pattern.key]] tables")
    keys = [_parse_key(item, where / "key" / i) for i, item in enumerate(items)]
    pivot = _xy(data, where, "pivot") if "pivot" in data else None
    import shapely

    centroid = shapely.union_all([p.geometry for p in patterns]).centroid
    try:
        animation = make_animation(
            keys, pivot=pivot, centroid=(centroid.x, centroid.y), duration=duration, loop=loop
        )
    except AnimationError as e:
        w = where / "key" / e.key if e.key is not None else where / "key"
        raise w.error(e.reason) from None
    return patterns, animation


def _parse_key(data: Any, where: Where):
    from planner.animation import AnimationError, Key

    data = table(data, where)
    check_keys(data, where, _KEY_KEYS, {"t"})
    t = number(data["t"], where / "t", nonneg=True)
    translate = _xy(data, where, "translate") if "translate" in data else (0.0, 0.0)
    rotate = number(data.get("rotate", 0.0), where / "rotate")
    scale = number(data.get("scale", 1.0), where / "scale", positive=True)
    try:
        return Key(t, tuple(float(v) for v in translate), rotate, scale)
    except AnimationError as e:
        raise where.error(e.reason) from None


def _parse_box(data: dict[str, Any], w: Where) -> np.ndarray:
    box = array(data["box"], w / "box", (4,))
    if not (box[2] > box[0] and box[3] > box[1]):
        raise (w / "box").error(
            f"must be [x_min, y_min, x_max, y_max] with max > min, got {box.tolist()}"
        )
    return box


def _parse_frames(data: dict[str, Any], w: Where, base: Path) -> list[Pattern]:
    """shape = "frames": PNG masks ``files`` or an animated GIF ``file`` fitted into ``box``."""
    from planner.morph import MorphError, load_frames, load_gif

    check_keys(data, w, _FRAMES_KEYS, {"shape", "color", "box"})
    if ("files" in data) == ("file" in data):
        raise w.error("a frame sequence needs either files = [PNG, ...] or file = GIF")
    color = _color(data["color"], w / "color")
    box = _parse_box(data, w)
    threshold = number(data.get("threshold", 127), w / "threshold", nonneg=True)
    if threshold >= 255:
        raise (w / "threshold").error(f"must be < 255, got {threshold}")
    key = "files" if "files" in data else "file"
    try:
        if key == "files":
            files = data["files"]
            if not isinstance(files, list) or not files:
                raise (w / "files").error("must be a non-empty list of PNG files")
            paths = [base / string(f, w / "files" / i) for i, f in enumerate(files)]
            return list(load_frames(paths, threshold, box, color))
        return list(load_gif(base / string(data["file"], w / "file"), threshold, box, color))
    except (PatternError, MorphError) as e:
        raise (w / key).error(e.reason) from None


def _parse_color_image(data: dict[str, Any], w: Where, base: Path) -> list[Pattern]:
    """shape = "image" with colors = "image": one pattern per colour region."""
    from planner.color_image import DEFAULT_MAX_COLORS, color_image

    check_keys(data, w, _COLOR_IMAGE_KEYS, {"shape", "colors", "file", "box"})
    if data["shape"] != "image":
        raise (w / "colors").error(f'colors = "image" needs shape = "image", not {data["shape"]!r}')
    if data["colors"] != "image":
        raise (w / "colors").error(
            f'must be "image" (use color = [r, g, b] for one colour), got {data["colors"]!r}'
        )
    box = _parse_box(data, w)
    max_colors = integer(data.get("max_colors", DEFAULT_MAX_COLORS), w / "max_colors", minimum=1)
    try:
        return color_image(base / string(data["file"], w / "file"), box, max_colors=max_colors)
    except PatternError as e:
        raise (w / "file").error(e.reason) from None


def check_moving_patterns(step: Step, half_extent: np.ndarray, where: Where) -> None:
    """A dynamic step's patterns stay in the arena and apart at every animation time (sampled
    at the keys and every 5 deg of rotation between them; every frame of a frame sequence)."""
    from planner.animation import Animation
    from planner.morph import FrameSequence

    times = {0.0}
    for m in step.motions:
        if isinstance(m, Animation):
            times.update(m.sample_times().tolist())
    for m in step.motions:
        if isinstance(m, FrameSequence):  # frame k at a = k / fps
            times.update((np.arange(len(m)) / m.fps).tolist())
    for a in sorted(times):
        moved = []
        for p, m in zip(step.patterns, step.motions, strict=False):
            if isinstance(m, Animation):
                p = Pattern(p.kind, m.apply_geometry(p.geometry, a), p.color)
            elif isinstance(m, FrameSequence):
                p = m.patterns[min(int(math.floor(a * m.fps + 1e-9)), len(m) - 1)]
            moved.append(p)
        try:
            validate_step(Step(step.name, step.hold, tuple(moved)), half_extent)
        except PatternError as e:
            w = (
                where
                if e.pattern_index is None
                else where / "pattern" / step.source_index(e.pattern_index)
            )
            raise w.error(f"at animation time {a:g} s: {e.reason}") from None


def check_dynamic_step(
    step: Step, goals: Any, where: Where, *, min_spacing: float, max_goal_speed: float
) -> None:
    """Load-time refusals of a dynamic step whose goals (planner.goals.Goals at rest) would move
    faster than ``max_goal_speed`` m/s or come closer than ``min_spacing`` m by scaling
    (docs/architecture.md section 12), naming step, pattern and figure."""
    from planner.animation import (
        AnimationError,
        check_goal_spacing,
        check_goal_speed,
        hull_points,
    )
    from planner.goals import _closest_pair
    from planner.morph import FrameSequence, MorphError
    from planner.motion import sequence_goals

    for j, motion in enumerate(step.motions):
        if motion is None:
            continue
        w = where / "pattern" / step.source_index(j)
        sel = goals.pattern == j
        rest = goals.positions[sel]
        if isinstance(motion, FrameSequence):
            try:
                fg = sequence_goals(motion, rest)
            except MorphError as e:
                raise (w / "files").error(f"step {step.name!r} pattern[{j}]: {e.reason}") from None
            speed, frame, _ = fg.max_speed()
            if speed > max_goal_speed + 1e-12:
                raise (w / "fps").error(
                    f"step {step.name!r} pattern[{j}]: goals move at up to {speed:.3g} m/s "
                    f"(frame {frame} to {frame + 1}), faster than max_goal_speed "
                    f"{max_goal_speed:.3g} m/s; lower fps"
                )
            continue
        try:
            # the hull's vertices bound every goal inside the pattern (planner.animation)
            hull = hull_points(step.patterns[j].geometry)
            check_goal_speed(motion, hull, max_goal_speed, step=step.name, pattern=j)
            pair = _closest_pair(rest)
            if pair is not None:
                check_goal_spacing(motion, pair[2], min_spacing, step=step.name, pattern=j)
        except AnimationError as e:
            raise (w / "key").error(e.reason) from None


def _xy(d: dict[str, Any], w: Where, key: str) -> np.ndarray:
    return array(d[key], w / key, (2,))


def _color(data: Any, where: Where) -> tuple[int, int, int]:
    if not isinstance(data, list) or len(data) != 3:
        raise where.error(f"must be [r, g, b], got {data!r}")
    rgb = [integer(v, where / i, minimum=0) for i, v in enumerate(data)]
    if any(v > 255 for v in rgb):
        raise where.error(f"must be integers 0..255, got {rgb}")
    return (rgb[0], rgb[1], rgb[2])


def max_goal_speed(robot: RobotType) -> float:
    """The robot type's max_goal_speed, m/s (default 0.5 vmax, docs/architecture.md 12)."""
    from planner.animation import default_max_goal_speed

    own = getattr(robot, "max_goal_speed", None)
    return float(own) if own is not None else default_max_goal_speed(robot.max_speed)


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
