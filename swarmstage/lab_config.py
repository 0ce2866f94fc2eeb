"""The lab configuration (``swarmstage run --config FILE``, example ``config/lab.toml``): which
fleet, arena and camera calibration, radio, bus and show a lab run uses, validated once on load.

Every error is a ConfigError naming the file and the key (``lab.pose_timeout``), including the
tracker's checks of the fleet's codebook and the camera calibration (naming those files).
The format is described in docs/lab.md.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from planner.failures import STALE_AFTER
from planner.robot import RobotType
from swarmstage.bus import Keys, keys
from swarmstage.config import (
    ArenaFile,
    BusConfig,
    ConfigError,
    FleetConfig,
    Where,
    check_keys,
    config_dir,
    integer,
    load_arena,
    load_bus,
    load_fleet,
    load_radio,
    load_robot_type,
    number,
    read_toml,
    string,
    table,
)
from swarmstage.shows import LoadedShow, load_show_request

_LAB_KEYS = {"fleet", "arena", "radio", "bus", "robot_type", "show", "seed"}
_LAB_KEYS |= {"start_timeout", "pose_timeout", "stale_after", "all_stop_repeats", "processes"}
PROCESS_NODES = ("planner", "tracker")  # the nodes a lab run can start as processes of their own
_CAMERA_KEYS = {"source", "exposure", "loop", "max_lag"}
# the device keys (docs/lab.md, "The camera"; tracker.camera_settings.CameraSettings)
_DEVICE_KEYS = ("exposure_us", "gain_db", "frame_rate", "pixel_format", "roi", "trigger")
_DEVICE_KEYS += ("stamps", "emulator_images")
_CAMERA_KEYS |= set(_DEVICE_KEYS)
_MONITOR_KEYS = {"record", "serve"}


# ------------------------------------------------------------------------------ config
@dataclass(frozen=True)
class LabConfig:
    """A lab run, validated (every file it names loaded and checked).

    camera_source: "camera:N", a device path (/dev/videoN), "pylon:N" / "pylon:SERIAL" (a
    Basler camera) or a recording (absolute path); camera: the device keys of [camera]
    (tracker.camera_settings.CameraSettings, checked against what the source can honour);
    exposure: camera exposure in the backend's units (None: auto); loop: replay a recording
    forever; max_lag: s a recording frame may be overdue before it is dropped;
    start_timeout: s of poses after which the show starts with the robots identified so far;
    pose_timeout: s without new poses after which every robot is commanded to stand still;
    stale_after: s a robot may go undetected (its row's age plus the poses' age at the tick)
    before it is commanded to stand still, keeping its goal (docs/architecture.md section 13);
    all_stop_repeats: stop-flag frames sent to every robot on shutdown;
    processes: nodes (of PROCESS_NODES) run as processes of their own instead of threads;
    record: rerun .rrd file to write; serve: rerun gRPC port on 127.0.0.1 (None: neither).
    """

    path: Path
    robot: RobotType
    fleet: FleetConfig
    arena: ArenaFile
    fleet_path: Path
    arena_path: Path
    radio: Any  # radio.settings.RadioConfig, port set from [radio].port
    bus: BusConfig
    show: LoadedShow
    camera_source: str
    camera: Any = None  # tracker.camera_settings.CameraSettings (None: no device key)
    exposure: float | None = None
    loop: bool = False
    max_lag: float = 0.1
    seed: int = 0
    start_timeout: float = 10.0
    pose_timeout: float = 0.5
    stale_after: float = STALE_AFTER
    all_stop_repeats: int = 3
    processes: tuple[str, ...] = ()
    record: str | None = None
    serve: int | None = None

    @property
    def keys(self) -> Keys:
        return keys(self.arena.arena.name)

    @property
    def live(self) -> bool:
        """The camera shows the robots as they are: a live device, not a recording (nor the
        pylon emulator serving a recording's images: the poses would not follow the
        commands)."""
        emulated = self.camera is not None and self.camera.emulator_images is not None
        return is_live_spec(self.camera_source) and not emulated


def is_live_spec(spec: str) -> bool:
    """A live device (OpenCV or pylon), not a recording."""
    from tracker.frames import source_kind

    return source_kind(spec) != "recording"


def _file(value: Any, where: Where, base: Path) -> Path:
    p = Path(string(value, where))
    p = p if p.is_absolute() else base / p
    if not p.is_file():
        raise where.error(f"file not found: {p}")
    return p


def load_lab(path: str | Path) -> LabConfig:
    """Read and validate a lab config (``config/lab.toml`` is the example). Relative paths in
    it are relative to its folder; left-out files are the built-in config's. Every error is a
    ConfigError naming the file and the key."""
    path = Path(path)
    data = read_toml(path)
    where = Where(path)
    base = path.resolve().parent
    check_keys(data, where, {"lab", "camera", "radio", "monitor"}, {"lab", "camera", "radio"})
    wl = where / "lab"
    lab = table(data["lab"], wl)
    check_keys(lab, wl, _LAB_KEYS, {"show"})

    def sub_file(key: str, default: str) -> Path:
        return _file(lab[key], wl / key, base) if key in lab else config_dir() / default

    fleet_path, arena_path = sub_file("fleet", "fleet.toml"), sub_file("arena", "arena.toml")
    fleet = load_fleet(fleet_path)
    arena = load_arena(arena_path)
    # the codebook and the calibration as the tracker will use them, checked before anything
    # starts (the error names the file)
    from swarmstage.stack import check_tracking

    check_tracking(fleet, arena, fleet_source=fleet_path, arena_source=arena_path)
    bus = load_bus(sub_file("bus", "bus.toml"))
    radio = load_radio(sub_file("radio", "radio.toml"))
    robot = _robot_type(lab, wl, base, fleet)
    show = _show(lab, wl, base, len(fleet.robots), arena, robot)
    seed = integer(lab.get("seed", 0), wl / "seed", minimum=0)
    start_timeout = number(lab.get("start_timeout", 10.0), wl / "start_timeout", positive=True)
    pose_timeout = number(lab.get("pose_timeout", 0.5), wl / "pose_timeout", positive=True)
    if pose_timeout < robot.control_period:
        raise (wl / "pose_timeout").error(
            f"must be >= the control period {robot.control_period} s, got {pose_timeout}"
        )
    stale_after = number(lab.get("stale_after", STALE_AFTER), wl / "stale_after", positive=True)
    if stale_after > pose_timeout:
        raise (wl / "stale_after").error(
            f"must be <= pose_timeout ({pose_timeout} s), got {stale_after}: a robot would "
            "drive on a pose older than the one at which every robot stops"
        )
    repeats = integer(lab.get("all_stop_repeats", 3), wl / "all_stop_repeats", minimum=1)
    processes = lab.get("processes", [])
    if not isinstance(processes, list) or not set(processes) <= set(PROCESS_NODES):
        raise (wl / "processes").error(
            f"must be a list of node names out of {list(PROCESS_NODES)}, got {processes!r}"
        )

    wc = where / "camera"
    cam = table(data["camera"], wc)
    check_keys(cam, wc, _CAMERA_KEYS, {"source"})
    source = _camera_source(cam["source"], wc / "source", base, arena)
    exposure = None
    if "exposure" in cam:
        exposure = number(cam["exposure"], wc / "exposure", positive=True)
    loop = cam.get("loop", False)
    if not isinstance(loop, bool):
        raise (wc / "loop").error(f"must be true or false, got {loop!r}")
    if loop and is_live_spec(source):
        raise (wc / "loop").error("only a recording can loop, not a live camera")
    max_lag = number(cam.get("max_lag", 0.1), wc / "max_lag", positive=True)
    settings = camera_settings(cam, wc, base, source)
    if exposure is not None and settings.exposure_us is not None:
        raise (wc / "exposure").error("give exposure_us or exposure (backend units), not both")
    if exposure is not None and source.startswith("pylon:"):
        raise (wc / "exposure").error(
            f"{source}: exposure (backend units) is for OpenCV cameras; use exposure_us (us)"
        )

    wr = where / "radio"
    rad = table(data["radio"], wr)
    check_keys(rad, wr, {"port"}, {"port"})
    radio = dataclasses.replace(radio, port=string(rad["port"], wr / "port"))

    record, serve = None, None
    if "monitor" in data:
        wm = where / "monitor"
        mon = table(data["monitor"], wm)
        check_keys(mon, wm, _MONITOR_KEYS, set())
        if "record" in mon:
            record = string(mon["record"], wm / "record")
        if "serve" in mon:
            serve = integer(mon["serve"], wm / "serve", minimum=1)
            if serve > 65535:
                raise (wm / "serve").error(f"must be a TCP port 1..65535, got {serve}")
    return LabConfig(
        path=path,
        robot=robot,
        fleet=fleet,
        arena=arena,
        fleet_path=fleet_path,
        arena_path=arena_path,
        radio=radio,
        bus=bus,
        show=show,
        camera_source=source,
        camera=settings,
        exposure=exposure,
        loop=loop,
        max_lag=max_lag,
        seed=seed,
        start_timeout=start_timeout,
        pose_timeout=pose_timeout,
        stale_after=stale_after,
        all_stop_repeats=repeats,
        processes=tuple(n for n in PROCESS_NODES if n in processes),
        record=record,
        serve=serve,
    )


def lab_bus(path: str | Path) -> tuple[BusConfig, str]:
    """Only the bus config and the arena name of a lab config (what an operator's client needs
    to reach the run), without loading the rest: a stop must not wait for shows to load."""
    path = Path(path)
    data = read_toml(path)
    where = Where(path)
    wl = where / "lab"
    lab = table(data.get("lab"), wl)
    base = path.resolve().parent

    def sub_file(key: str, default: str) -> Path:
        return _file(lab[key], wl / key, base) if key in lab else config_dir() / default

    return load_bus(sub_file("bus", "bus.toml")), load_arena(
        sub_file("arena", "arena.toml")
    ).arena.name


def _robot_type(lab: dict, wl: Where, base: Path, fleet: FleetConfig) -> RobotType:
    types = sorted({r.type for r in fleet.robots})
    if "robot_type" in lab:
        name = string(lab["robot_type"], wl / "robot_type")
        if types != [name] and Path(name).stem not in types:
            raise (wl / "robot_type").error(
                f"{name!r} but the fleet's robots are of type {', '.join(types)}"
            )
        p = base / name
        target: str | Path = p if p.suffix == ".toml" and p.is_file() else name
    elif len(types) == 1:
        target = types[0]
    else:
        raise (wl / "robot_type").error(
            f"missing, and the fleet mixes robot types ({', '.join(types)}): the planner runs one"
        )
    try:
        return load_robot_type(target)
    except ConfigError as e:
        if "file not found" in str(e):
            raise (wl / "robot_type").error(f"no robot type {target!r} ({e})") from None
        raise


def _show(
    lab: dict, wl: Where, base: Path, robots: int, arena: ArenaFile, robot: RobotType
) -> LoadedShow:
    w = wl / "show"
    name = string(lab["show"], w)
    try:
        return load_show_request(
            name, base=base, robots=robots, arena=arena.arena, robot=robot, fixed_arena=True
        )
    except ConfigError as e:
        raise w.error(str(e)) from None


def camera_settings(cam: dict, wc: Where, base: Path, source: str) -> Any:
    """The device keys of a ``[camera]`` table as a CameraSettings, each checked (ConfigError
    naming file and key), and checked against what ``source`` can honour."""
    from tracker.camera_settings import CameraError, CameraSettings, refuse
    from tracker.frames import OPENCV_HONOURS, source_kind

    values: dict[str, Any] = {}
    for key in ("exposure_us", "frame_rate"):
        if key in cam:
            values[key] = number(cam[key], wc / key, positive=True)
    if "gain_db" in cam:
        values["gain_db"] = number(cam["gain_db"], wc / "gain_db", nonneg=True)
    for key in ("pixel_format", "trigger", "stamps"):
        if key in cam:
            values[key] = string(cam[key], wc / key)
    if "roi" in cam:
        roi = cam["roi"]
        if not isinstance(roi, list) or len(roi) != 4:
            raise (wc / "roi").error(f"must be [x, y, w, h] (px), got {roi!r}")
        values["roi"] = tuple(
            integer(v, wc / "roi" / i, minimum=0 if i < 2 else 1) for i, v in enumerate(roi)
        )
    if "emulator_images" in cam:
        w = wc / "emulator_images"
        p = Path(string(cam["emulator_images"], w))
        p = p if p.is_absolute() else base / p
        if not p.is_dir():
            raise w.error(f"{p}: not a folder")
        values["emulator_images"] = str(p)
    for key, value in values.items():
        try:
            CameraSettings(**{key: value})
        except CameraError as e:
            raise (wc / key).error(str(e).split(": ", 1)[1]) from None
    settings = CameraSettings(**values)
    kind = source_kind(source)
    try:
        if kind == "recording":
            refuse(settings, source, "recording", {})
        elif kind == "opencv":
            refuse(settings, source, "OpenCV (UVC)", OPENCV_HONOURS)
    except CameraError as e:
        key = next(k for k in _DEVICE_KEYS if f"setting {k}" in str(e))
        raise (wc / key).error(str(e)) from None
    return settings


def _camera_source(value: Any, where: Where, base: Path, arena: ArenaFile) -> str:
    from tracker.frames import FrameError, RecordingSource

    spec = string(value, where)
    cam = arena.camera
    if spec.startswith("pylon:"):
        if not spec.split(":", 1)[1]:
            raise where.error(f"{spec!r}: expected pylon:N (device index) or pylon:SERIAL")
        return spec
    if spec.startswith("camera:"):
        try:
            index = int(spec.split(":", 1)[1])
        except ValueError:
            index = -1
        if index < 0:
            raise where.error(f"{spec!r}: expected camera:N with N a camera index >= 0")
        return spec
    if spec.startswith("/dev/video"):
        if not Path(spec).exists():
            raise where.error(f"{spec}: no such camera device")
        return spec
    p = Path(spec)
    p = p if p.is_absolute() else base / p
    try:
        rec = RecordingSource(p)
    except FrameError as e:
        raise where.error(
            f"{e} (a camera source is camera:N, /dev/videoN or a recording folder/video)"
        ) from None
    try:
        first = next(iter(rec), None)
    finally:
        rec.close()
    if first is None:
        raise where.error(f"{p}: no readable frame in the recording")
    h, w = first.image.shape
    if (w, h) != (cam.width, cam.height):
        raise where.error(
            f"{p}: frames are {w}x{h} px, the arena's camera is {cam.width}x{cam.height}"
        )
    return str(p)
