"""Config loading: TOML files into frozen, validated dataclasses.

Every error is a :class:`ConfigError` whose message names the file, the key and what was wrong,
e.g. ``config/robots/epuck.toml: robot.max_speed: must be > 0, got -1.0``.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
import types
import typing
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from planner.robot import RobotType
from planner.show import Obstacle, border_walls, check_obstacle


class ConfigError(ValueError):
    """A config or show file is wrong; the message names the file, the key and the problem."""


def config_dir() -> Path:
    """The folder holding the built-in config: the repository's ``config/`` in a source or
    editable install, ``swarmstage/_config`` inside a wheel."""
    here = Path(__file__).resolve().parent
    for candidate in (here / "_config", here.parent / "config"):
        if candidate.is_dir():
            return candidate
    raise ConfigError(f"{here}: no built-in config folder (looked for _config/ and ../config/)")


def read_toml(path: str | Path) -> dict[str, Any]:
    """Parse a TOML file; a missing or malformed file is a ConfigError naming it."""
    path = Path(path)
    try:
        with path.open("rb") as f:
            return tomllib.load(f)
    except FileNotFoundError:
        raise ConfigError(f"{path}: file not found") from None
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(f"{path}: not valid TOML: {e}") from None
    except OSError as e:
        raise ConfigError(f"{path}: cannot read: {e}") from None


class Where:
    """A place in a config file, for error messages: ``file: key.sub[2]: problem``."""

    def __init__(self, source: str | Path, key: str = "") -> None:
        self.source = str(source)
        self.key = key

    def __truediv__(self, sub: str | int) -> Where:
        if isinstance(sub, int):
            return Where(self.source, f"{self.key}[{sub}]")
        return Where(self.source, f"{self.key}.{sub}" if self.key else sub)

    def error(self, problem: str) -> ConfigError:
        return ConfigError(f"{self.source}: {self.key or '(top level)'}: {problem}")


def table(data: Any, where: Where) -> dict[str, Any]:
    if not isinstance(data, dict):
        raise where.error(f"must be a table, got {type(data).__name__}")
    return data


def number(data: Any, where: Where, *, positive: bool = False, nonneg: bool = False) -> float:
    if isinstance(data, bool) or not isinstance(data, (int, float)):
        raise where.error(f"must be a number, got {data!r}")
    value = float(data)
    if not math.isfinite(value):
        raise where.error(f"must be finite, got {value}")
    if positive and value <= 0:
        raise where.error(f"must be > 0, got {value}")
    if nonneg and value < 0:
        raise where.error(f"must be >= 0, got {value}")
    return value


def integer(data: Any, where: Where, *, minimum: int | None = None) -> int:
    if isinstance(data, bool) or not isinstance(data, int):
        raise where.error(f"must be an integer, got {data!r}")
    if minimum is not None and data < minimum:
        raise where.error(f"must be >= {minimum}, got {data}")
    return data


def string(data: Any, where: Where) -> str:
    if not isinstance(data, str) or not data:
        raise where.error(f"must be a non-empty string, got {data!r}")
    return data


def array(data: Any, where: Where, shape: tuple[int | None, ...]) -> np.ndarray:
    """A float64 array of the given shape (None = any length), finite."""
    try:
        arr = np.asarray(data, dtype=np.float64)
    except (TypeError, ValueError):
        raise where.error(f"must be a numeric array of shape {_shape_str(shape)}") from None
    wrong = arr.ndim != len(shape) or any(
        s is not None and s != a for s, a in zip(shape, arr.shape, strict=True)
    )
    if wrong:
        raise where.error(f"must have shape {_shape_str(shape)}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise where.error("must be finite")
    return arr


def _shape_str(shape: tuple[int | None, ...]) -> str:
    return "(" + ", ".join("N" if s is None else str(s) for s in shape) + ")"


def check_keys(data: dict[str, Any], where: Where, allowed: set[str], required: set[str]) -> None:
    unknown = sorted(set(data) - allowed)
    if unknown:
        raise (where / unknown[0]).error(f"unknown key (allowed: {', '.join(sorted(allowed))})")
    missing = sorted(required - set(data))
    if missing:
        raise (where / missing[0]).error("missing")


def fill_dataclass(cls: type, data: Any, where: Where, **extra: Any) -> Any:
    """Build a flat dataclass of float/int/str/bool fields from a TOML table, checking every key.

    Floats must be finite and > 0 unless the field has a default (then >= 0 is enough).
    """
    data = table(data, where)
    fields = {f.name: f for f in dataclasses.fields(cls) if f.name not in extra}
    hints = typing.get_type_hints(cls)
    required = {n for n, f in fields.items() if f.default is dataclasses.MISSING}
    check_keys(data, where, set(fields), required)
    values: dict[str, Any] = dict(extra)
    for name, value in data.items():
        hint = hints[name]
        w = where / name
        if isinstance(hint, types.UnionType):
            hint = next(h for h in typing.get_args(hint) if h is not type(None))
        if hint is float:
            has_default = fields[name].default is not dataclasses.MISSING
            values[name] = number(value, w, positive=not has_default, nonneg=has_default)
        elif hint is int:
            values[name] = integer(value, w, minimum=0)
        elif hint is bool:
            if not isinstance(value, bool):
                raise w.error(f"must be true or false, got {value!r}")
            values[name] = value
        elif hint is str:
            values[name] = string(value, w)
        else:
            values[name] = value
    return cls(**values)


# --------------------------------------------------------------------------------------------
# Robot types


def load_robot_type(name_or_path: str | Path) -> RobotType:
    """Load ``config/robots/<name>.toml`` (or a path to such a file) into a RobotType."""
    path = _resolve(name_or_path, "robots")
    data = read_toml(path)
    where = Where(path)
    check_keys(data, where, {"robot"}, {"robot"})
    robot = fill_dataclass(RobotType, data["robot"], where / "robot")
    w = where / "robot"
    if robot.steps_per_revolution < 1:
        raise (w / "steps_per_revolution").error("must be >= 1")
    if robot.max_wheel_steps < 1:
        raise (w / "max_wheel_steps").error("must be >= 1")
    if robot.max_neighbors < 1:
        raise (w / "max_neighbors").error("must be >= 1")
    if robot.orientation_time < robot.control_period:
        raise (w / "orientation_time").error(
            f"T_o must be >= the control period {robot.control_period} s (NH-ORCA needs T_o >= dt)"
        )
    if robot.slowdown_distance < robot.preferred_speed * robot.control_period:
        raise (w / "slowdown_distance").error(
            f"Ka must be >= Vp * dt = {robot.preferred_speed * robot.control_period:.4f} m "
            "or the robots oscillate around their goals (eq. 5)"
        )
    if robot.preferred_speed > robot.linear_speed_limit:
        raise (w / "preferred_speed").error(
            f"Vp {robot.preferred_speed} m/s exceeds the reachable speed "
            f"{robot.linear_speed_limit:.4f} m/s (min of max_speed and the wheel limit)"
        )
    return robot


def _resolve(name_or_path: str | Path, sub: str) -> Path:
    p = Path(name_or_path)
    if p.suffix == ".toml" or p.exists():
        return p
    return config_dir() / sub / f"{name_or_path}.toml"


def builtin_names(sub: str) -> list[str]:
    """Names of the built-in files in ``config/<sub>/`` (their stems, sorted)."""
    return sorted(p.stem for p in (config_dir() / sub).glob("*.toml"))


def builtin_path(name_or_path: str | Path, sub: str, what: str) -> Path:
    """A config file path: an existing file or a .toml path as given, else the built-in
    ``config/<sub>/<name>.toml``; a name without one is a ConfigError listing the built-in
    names (``what``: the kind of file, "show", "campaign spec")."""
    p = Path(name_or_path)
    if p.suffix == ".toml" or p.exists():
        return p
    path = config_dir() / sub / f"{name_or_path}.toml"
    if not path.exists():
        raise ConfigError(
            f"{name_or_path}: no such {what} (built-in: {', '.join(builtin_names(sub))}; "
            "or give a path to a .toml file)"
        )
    return path


# --------------------------------------------------------------------------------------------
# Arena and camera


@dataclass(frozen=True)
class ArenaConfig:
    """The arena: a rectangle in metres centred on the origin, and its static obstacles
    (``[[obstacle]]`` tables, docs/architecture.md section 13; ``walls``: the border is an
    obstacle too). A scaled arena (a simulated show for more robots) scales its obstacles."""

    name: str
    size: tuple[float, float]  # (width along x, height along y), m
    obstacles: tuple[Obstacle, ...] = ()
    walls: bool = False

    @property
    def half_extent(self) -> np.ndarray:
        """(2,) half width and half height, m."""
        return 0.5 * np.asarray(self.size, dtype=np.float64)

    def scaled(self, factor: float) -> ArenaConfig:
        return ArenaConfig(
            self.name,
            (self.size[0] * factor, self.size[1] * factor),
            tuple(o.scaled(factor) for o in self.obstacles),
            self.walls,
        )

    @property
    def all_obstacles(self) -> tuple[Obstacle, ...]:
        """The arena's obstacles, with the border's four walls when ``walls``."""
        return self.obstacles + (border_walls(self.half_extent) if self.walls else ())


def parse_obstacles(data: Any, where: Where, arena_half_extent: np.ndarray) -> tuple[Obstacle, ...]:
    """``[[obstacle]]`` tables (``name``, ``points``: counter-clockwise [x, y] m, 2 points a
    wall) into Obstacles, each checked by planner.show.check_obstacle; ``where`` is the
    ``obstacle`` key. Names must be unique."""
    if not isinstance(data, list):
        raise where.error("must be an array of [[obstacle]] tables")
    out: list[Obstacle] = []
    seen: dict[str, int] = {}
    for i, item in enumerate(data):
        w = where / i
        item = table(item, w)
        check_keys(item, w, {"name", "points"}, {"name", "points"})
        name = string(item["name"], w / "name")
        if name in seen:
            raise (w / "name").error(
                f"duplicate obstacle name {name!r} (also obstacle[{seen[name]}])"
            )
        seen[name] = i
        points = array(item["points"], w / "points", (None, 2))
        try:
            check_obstacle(points, arena_half_extent)
        except ValueError as e:
            raise (w / "points").error(f"obstacle {name!r}: {e}") from None
        out.append(Obstacle(name, points))
    return tuple(out)


@dataclass(frozen=True)
class CameraConfig:
    """Overhead camera: image size, frame rate, intrinsics, distortion, LED-plane homography.

    ``homography`` maps LED-plane metres (x, y, 1) to undistorted pixels (u, v, 1).
    """

    width: int
    height: int
    fps: float
    K: np.ndarray  # (3, 3) float64
    dist: np.ndarray  # (5,) float64, OpenCV (k1, k2, p1, p2, k3)
    homography: np.ndarray  # (3, 3) float64

    def __hash__(self) -> int:
        return hash((self.width, self.height, self.fps, self.homography.tobytes()))

    def __eq__(self, other: object) -> bool:
        return (
            isinstance(other, CameraConfig)
            and (self.width, self.height, self.fps) == (other.width, other.height, other.fps)
            and np.array_equal(self.K, other.K)
            and np.array_equal(self.dist, other.dist)
            and np.array_equal(self.homography, other.homography)
        )


@dataclass(frozen=True)
class ArenaFile:
    arena: ArenaConfig
    camera: CameraConfig


def load_arena(path: str | Path | None = None) -> ArenaFile:
    """Load ``config/arena.toml`` (or the given file): the arena and its camera."""
    path = Path(path) if path is not None else config_dir() / "arena.toml"
    data = read_toml(path)
    where = Where(path)
    check_keys(data, where, {"arena", "camera", "obstacle"}, {"arena", "camera"})
    a = table(data["arena"], where / "arena")
    wa = where / "arena"
    check_keys(a, wa, {"name", "size", "walls"}, {"name", "size"})
    size = array(a["size"], wa / "size", (2,))
    if np.any(size <= 0):
        raise (wa / "size").error(f"must be > 0, got {size.tolist()}")
    walls = a.get("walls", False)
    if not isinstance(walls, bool):
        raise (wa / "walls").error(f"must be true or false, got {walls!r}")
    obstacles = parse_obstacles(data.get("obstacle", []), where / "obstacle", 0.5 * size)
    arena = ArenaConfig(
        string(a["name"], wa / "name"), (float(size[0]), float(size[1])), obstacles, walls
    )
    camera = parse_camera(data["camera"], where / "camera")
    return ArenaFile(arena, camera)


def parse_camera(data: Any, where: Where) -> CameraConfig:
    c = table(data, where)
    keys = {"width", "height", "fps", "K", "dist", "homography"}
    check_keys(c, where, keys, keys)
    width = integer(c["width"], where / "width", minimum=1)
    height = integer(c["height"], where / "height", minimum=1)
    fps = number(c["fps"], where / "fps", positive=True)
    K = array(c["K"], where / "K", (3, 3))
    if K[0, 0] <= 0 or K[1, 1] <= 0 or not np.allclose(K[2], [0, 0, 1]):
        raise (where / "K").error("must be [[fx, 0, cx], [0, fy, cy], [0, 0, 1]] with fx, fy > 0")
    dist = array(c["dist"], where / "dist", (None,))
    if dist.shape[0] not in (4, 5, 8, 12, 14):
        raise (where / "dist").error(
            f"must have 4, 5, 8, 12 or 14 coefficients, got {dist.shape[0]}"
        )
    H = array(c["homography"], where / "homography", (3, 3))
    if abs(np.linalg.det(H)) < 1e-12:
        raise (where / "homography").error("is singular")
    return CameraConfig(width, height, fps, K, dist, H)


# --------------------------------------------------------------------------------------------
# Fleet


@dataclass(frozen=True)
class RobotEntry:
    """One robot of the fleet."""

    id: int  # the id used on the bus, in logs, on the CLI
    type: str  # robot type name, config/robots/<type>.toml
    address: int  # radio address (SSR1 record)
    code: str  # cyclic LED codeword, '1' = C LED on


@dataclass(frozen=True)
class FleetConfig:
    bit_period: float  # s per code bit of the C LED
    robots: tuple[RobotEntry, ...]

    @property
    def ids(self) -> np.ndarray:
        """(n,) int64 robot ids in fleet order."""
        return np.array([r.id for r in self.robots], dtype=np.int64)


def load_fleet(path: str | Path | None = None) -> FleetConfig:
    """Load ``config/fleet.toml`` (or the given file). Ids and addresses must be unique,
    codewords binary strings; the codebook properties are checked by ``tracker.ledcode``."""
    path = Path(path) if path is not None else config_dir() / "fleet.toml"
    return parse_fleet(read_toml(path), Where(path))


def parse_fleet(data: dict[str, Any], where: Where) -> FleetConfig:
    check_keys(data, where, {"fleet", "robot"}, {"fleet", "robot"})
    f = table(data["fleet"], where / "fleet")
    check_keys(f, where / "fleet", {"bit_period"}, {"bit_period"})
    bit_period = number(f["bit_period"], where / "fleet" / "bit_period", positive=True)
    items = data["robot"]
    if not isinstance(items, list) or not items:
        raise (where / "robot").error("must be a non-empty array of [[robot]] tables")
    robots = []
    seen_id: dict[int, int] = {}
    seen_addr: dict[int, int] = {}
    for i, item in enumerate(items):
        w = where / "robot" / i
        item = table(item, w)
        check_keys(item, w, {"id", "type", "address", "code"}, {"id", "type", "address", "code"})
        rid = integer(item["id"], w / "id", minimum=0)
        if rid > 0xFFFF:
            raise (w / "id").error(f"must fit in u16, got {rid}")
        addr = integer(item["address"], w / "address", minimum=0)
        if addr > 0xFFFF:
            raise (w / "address").error(f"must fit in u16, got {addr}")
        code = string(item["code"], w / "code")
        if set(code) - {"0", "1"}:
            raise (w / "code").error(f"must be a string of 0 and 1, got {code!r}")
        if rid in seen_id:
            raise (w / "id").error(f"duplicate id {rid} (also robot[{seen_id[rid]}])")
        if addr in seen_addr:
            raise (w / "address").error(f"duplicate address {addr} (also robot[{seen_addr[addr]}])")
        seen_id[rid] = i
        seen_addr[addr] = i
        robots.append(RobotEntry(rid, string(item["type"], w / "type"), addr, code))
    from tracker.ledcode import CodeError, validate_codebook

    try:
        validate_codebook([r.code for r in robots])
    except CodeError as e:
        raise (where / "robot").error(f"LED codebook: {e}") from None
    return FleetConfig(bit_period, tuple(robots))


# --------------------------------------------------------------------------------------------
# Bus


@dataclass(frozen=True)
class BusConfig:
    """zenoh session settings. Default: peer mode, loopback only, no multicast scouting."""

    mode: str = "peer"
    listen: str = "tcp/127.0.0.1:7447"
    multicast_scouting: bool = False
    config_file: str | None = None  # a full zenoh JSON5 config (lab network: TLS, ACL)
    # "none" (loopback TCP) or "mtls": TLS with a role certificate from `certs` on every
    # session, the role table's access control on the session the others connect to
    # (docs/bus.md "Security")
    security: str = "none"
    certs: str | None = None  # the certificate folder (`swarmstage certs init DIR`)


BUS_SECURITY = ("none", "mtls")


def load_bus(path: str | Path | None = None) -> BusConfig:
    path = Path(path) if path is not None else config_dir() / "bus.toml"
    data = read_toml(path)
    where = Where(path)
    check_keys(data, where, {"bus"}, {"bus"})
    bus = fill_dataclass(BusConfig, data["bus"], where / "bus")
    if bus.mode not in ("peer", "client"):
        raise (where / "bus" / "mode").error(f"must be 'peer' or 'client', got {bus.mode!r}")
    if bus.security not in BUS_SECURITY:
        raise (where / "bus" / "security").error(
            f"must be one of {', '.join(BUS_SECURITY)}, got {bus.security!r}"
        )
    if bus.security == "mtls":
        if not bus.certs:
            raise (where / "bus" / "certs").error(
                'security = "mtls" needs the certificate folder (swarmstage certs init DIR)'
            )
        certs = Path(bus.certs)
        if not certs.is_absolute():
            certs = path.resolve().parent / certs
        if not (certs / "ca.pem").is_file():
            raise (where / "bus" / "certs").error(f"{certs}: no ca.pem (swarmstage certs init)")
        bus = dataclasses.replace(bus, certs=str(certs))
    return bus


# --------------------------------------------------------------------------------------------
# Radio


def load_radio(path: str | Path | None = None):
    """Load ``config/radio.toml`` (or the given file) into a ``radio.settings.RadioConfig``."""
    from radio.settings import parse_radio

    path = Path(path) if path is not None else config_dir() / "radio.toml"
    data = read_toml(path)
    try:
        return parse_radio(data, str(path))
    except ValueError as e:
        raise ConfigError(str(e)) from None
