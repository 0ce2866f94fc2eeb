"""A campaign spec (``swarmstage campaign SPEC.toml``, docs/testing.md "Campaigns"): the show
families an episode is drawn from, the robot-count range, the probabilities and ranges of the
perturbations, failures, intruders and obstacles, the loop, the camera and the time caps.

Validated on load like every config: frozen dataclasses, a ConfigError naming the file, the key
and what is wrong. ``config/campaigns/*.toml`` are the built-in specs (``default``: what
``swarmstage campaign --episodes 50`` runs).
"""

from __future__ import annotations

import hashlib
import json
import math
from collections.abc import Callable
from dataclasses import asdict, dataclass, field, replace
from functools import partial
from pathlib import Path
from typing import Any

from swarmstage.config import (
    ConfigError,
    Where,
    builtin_names,
    builtin_path,
    check_keys,
    integer,
    number,
    read_toml,
    string,
    table,
)

TRANSITIONS = ("bar-to-crossing-bar", "ring-to-small-disk", "disk-to-ring")
LOOPS = ("full", "ideal")
CAMERAS = ("realistic", "ideal")
PLACES = ("anywhere", "beside-robot", "beside-reflection")


@dataclass(frozen=True)
class Family:
    """What an episode's show is drawn from. ``kind``: "transition" (a congested two-step
    transition, TRANSITIONS), "show" (a built-in show or a show file, ``source`` its name or
    absolute path) or "random" (two steps of random patterns of every shape kind). ``name``
    labels the family in the summary; ``weight`` its share of the draws; ``robots`` its own
    count range (inclusive) or None for the spec's."""

    name: str
    kind: str
    source: str = ""
    weight: float = 1.0
    robots: tuple[int, int] | None = None


@dataclass(frozen=True)
class PerturbSpec:
    """Robots picked up and put down by hand, ``after`` s (range) after a show step started
    (a transition's second step; a show's random step after the first): with ``probability``
    per episode, ``fraction`` (range) of the controlled robots, put down at a place drawn
    with the weights ``places`` (PLACES)."""

    probability: float = 0.0
    fraction: tuple[float, float] = (0.2, 0.6)
    after: tuple[float, float] = (0.5, 2.5)
    places: tuple[tuple[str, float], ...] = (("anywhere", 1.0),)


@dataclass(frozen=True)
class FailSpec:
    """Robots that stop dead ``after`` s (range) after the step started: with
    ``probability``, ``robots`` (count range) of them."""

    probability: float = 0.0
    robots: tuple[int, int] = (1, 2)
    after: tuple[float, float] = (0.5, 3.0)


@dataclass(frozen=True)
class IntruderSpec:
    """A disk (``radius`` m, range) walking straight across the arena at ``speed`` m/s
    (range), entering at ``start`` s (range) of the run: with ``probability``."""

    probability: float = 0.0
    radius: tuple[float, float] = (0.03, 0.06)
    speed: tuple[float, float] = (0.03, 0.08)
    start: tuple[float, float] = (2.0, 10.0)


@dataclass(frozen=True)
class ObstacleSpec:
    """Square static obstacles, ``size`` m (range, a side, before the arena's scaling),
    ``count`` (range) of them at random places: with ``probability``."""

    probability: float = 0.0
    count: tuple[int, int] = (1, 2)
    size: tuple[float, float] = (0.06, 0.12)


@dataclass(frozen=True)
class CampaignSpec:
    """A campaign spec. ``time_cap``: simulated s an episode may run (None: until its show
    ends or the run's own hard limit); ``timeout``: wall s before an episode counts as hung;
    ``step_timeout``: the show runner's (factor, pad s); ``noise``: relative wheel noise."""

    name: str
    source: str
    families: tuple[Family, ...]
    robots: tuple[int, int] = (6, 24)
    loop: str = "full"
    camera: str = "realistic"
    time_cap: float | None = None
    timeout: float = 1200.0
    step_timeout: tuple[float, float] = (3.0, 15.0)
    noise: float = 0.01
    perturb: PerturbSpec = field(default_factory=PerturbSpec)
    fail: FailSpec = field(default_factory=FailSpec)
    intruder: IntruderSpec = field(default_factory=IntruderSpec)
    obstacle: ObstacleSpec = field(default_factory=ObstacleSpec)

    def with_overrides(self, *, loop: str | None = None, camera: str | None = None):
        """The spec with ``--loop`` / ``--camera`` applied."""
        return replace(self, loop=loop or self.loop, camera=camera or self.camera)

    def as_dict(self) -> dict[str, Any]:
        """Plain data (JSON): what a worker needs to run the spec's episodes."""
        return asdict(self)

    @property
    def digest(self) -> str:
        """12 hex digits of the spec's content (not its file name): a log's episodes belong
        to one spec and seed."""
        d = self.as_dict()
        d.pop("source")
        text = json.dumps(d, sort_keys=True, default=list)
        return hashlib.sha256(text.encode()).hexdigest()[:12]


def builtin_specs() -> list[str]:
    """Names of the specs in config/campaigns/."""
    return builtin_names("campaigns")


def spec_path(name_or_path: str | Path) -> Path:
    """A spec file path: an existing file or a .toml path as given, else a built-in name."""
    return builtin_path(name_or_path, "campaigns", "campaign spec")


def load_spec(name_or_path: str | Path = "default") -> CampaignSpec:
    """Load and validate a spec (a built-in name or a file)."""
    path = spec_path(name_or_path)
    return parse_spec(read_toml(path), Where(path), path.parent)


_TOP = {
    "name",
    "description",
    "family",
    "robots",
    "loop",
    "camera",
    "time_cap",
    "timeout",
    "step_timeout",
    "noise",
    "perturb",
    "fail",
    "intruder",
    "obstacle",
}


def parse_spec(data: dict[str, Any], where: Where, base_dir: Path) -> CampaignSpec:
    """A CampaignSpec from a parsed spec file (``base_dir`` resolves show files)."""
    check_keys(data, where, _TOP, {"name", "family"})
    name = string(data["name"], where / "name")
    if "description" in data:
        string(data["description"], where / "description")
    robots = _int_range(data.get("robots", [6, 24]), where / "robots", minimum=1)
    loop = _choice(data.get("loop", "full"), where / "loop", LOOPS)
    camera = _choice(data.get("camera", "realistic"), where / "camera", CAMERAS)
    time_cap = None
    if "time_cap" in data:
        time_cap = number(data["time_cap"], where / "time_cap", positive=True)
    timeout = number(data.get("timeout", 1200.0), where / "timeout", positive=True)
    step_timeout = _range(data.get("step_timeout", [3.0, 15.0]), where / "step_timeout")
    if step_timeout[0] <= 0:
        raise (where / "step_timeout").error(f"the factor must be > 0, got {step_timeout[0]}")
    step_timeout = (step_timeout[0], step_timeout[1])  # (factor, pad): pad may be below
    noise = number(data.get("noise", 0.01), where / "noise", nonneg=True)
    items = data["family"]
    if not isinstance(items, list) or not items:
        raise (where / "family").error("must be a non-empty array of [[family]] tables")
    families = tuple(
        _family(item, where / "family" / i, base_dir, robots) for i, item in enumerate(items)
    )
    names = [f.name for f in families]
    for i, f in enumerate(families):
        if names.index(f.name) != i:
            raise (where / "family" / i / "name").error(
                f"family name {f.name!r} used twice (give each a distinct `name`)"
            )
    return CampaignSpec(
        name=name,
        source=where.source,
        families=families,
        robots=robots,
        loop=loop,
        camera=camera,
        time_cap=time_cap,
        timeout=timeout,
        step_timeout=step_timeout,
        noise=noise,
        perturb=_perturb(data.get("perturb", {}), where / "perturb"),
        fail=_fail(data.get("fail", {}), where / "fail"),
        intruder=_intruder(data.get("intruder", {}), where / "intruder"),
        obstacle=_obstacle(data.get("obstacle", {}), where / "obstacle"),
    )


def _family(data: Any, where: Where, base_dir: Path, robots: tuple[int, int]) -> Family:
    data = table(data, where)
    kinds = [k for k in ("transition", "show", "random") if k in data]
    if len(kinds) != 1:
        raise where.error("needs exactly one of `transition`, `show` or `random = true`")
    check_keys(data, where, {kinds[0], "name", "weight", "robots"}, set())
    kind = kinds[0]
    weight = number(data.get("weight", 1.0), where / "weight", positive=True)
    fam_robots = None
    if "robots" in data:
        fam_robots = _int_range(data["robots"], where / "robots", minimum=1)
    if kind == "transition":
        source = _choice(data["transition"], where / "transition", TRANSITIONS)
        default_name = source
    elif kind == "show":
        text = string(data["show"], where / "show")
        source, default_name = _show_source(text, where / "show", base_dir)
    else:
        if data["random"] is not True:
            raise (where / "random").error(f"must be true, got {data['random']!r}")
        source, default_name = "", "random"
    name = string(data.get("name", default_name), where / "name")
    return Family(name, kind, source, weight, fam_robots)


def _show_source(text: str, where: Where, base_dir: Path) -> tuple[str, str]:
    """A built-in show name, or a show file (relative to the spec's folder) as an absolute
    path; checked to exist and to parse (its robot counts are checked per episode)."""
    from swarmstage.shows import builtin_shows, load_show

    if text.endswith(".toml") or "/" in text:
        p = Path(text)
        p = p if p.is_absolute() else (base_dir / p)
        if not p.exists():
            raise where.error(f"show file {str(p)!r} not found")
        source = str(p.resolve())
        label = p.stem
    else:
        if text not in builtin_shows():
            raise where.error(
                f"no built-in show {text!r} (built-in: {', '.join(builtin_shows())}; or a "
                "path to a .toml file)"
            )
        source, label = text, text
    try:
        load_show(source, check_goals=False)
    except ConfigError as e:
        raise where.error(f"the show does not load: {e}") from None
    return source, label


def _perturb(data: Any, where: Where) -> PerturbSpec:
    data = table(data, where)
    check_keys(data, where, {"probability", "fraction", "after", "place"}, set())
    fraction = _range(data.get("fraction", [0.2, 0.6]), where / "fraction")
    if not 0 < fraction[0] <= fraction[1] <= 1:
        raise (where / "fraction").error(f"need 0 < lo <= hi <= 1, got {list(fraction)}")
    places: tuple[tuple[str, float], ...] = (("anywhere", 1.0),)
    if "place" in data:
        pw = where / "place"
        tbl = table(data["place"], pw)
        if not tbl:
            raise pw.error(f"must name at least one place ({', '.join(PLACES)})")
        check_keys(tbl, pw, set(PLACES), set())
        places = tuple((k, number(v, pw / k, nonneg=True)) for k, v in tbl.items())
        if sum(w for _, w in places) <= 0:
            raise pw.error("the weights must not all be 0")
    return PerturbSpec(
        probability=_probability(data.get("probability", 0.0), where / "probability"),
        fraction=fraction,
        after=_range(data.get("after", [0.5, 2.5]), where / "after", nonneg=True),
        places=places,
    )


def _fail(data: Any, where: Where) -> FailSpec:
    return _event(
        FailSpec,
        data,
        where,
        robots=partial(_int_range, minimum=1),
        after=partial(_range, nonneg=True),
    )


def _intruder(data: Any, where: Where) -> IntruderSpec:
    return _event(
        IntruderSpec,
        data,
        where,
        radius=partial(_range, positive=True),
        speed=partial(_range, positive=True),
        start=partial(_range, nonneg=True),
    )


def _obstacle(data: Any, where: Where) -> ObstacleSpec:
    return _event(
        ObstacleSpec,
        data,
        where,
        count=partial(_int_range, minimum=1),
        size=partial(_range, positive=True),
    )


def _event(cls: type, data: Any, where: Where, **parsers: Callable[[Any, Where], Any]) -> Any:
    """An event's table (``[fail]``, ``[intruder]``, ``[obstacle]``) into ``cls``: an optional
    ``probability`` and the keys of ``parsers``, each validated by its parser; a key left out
    keeps the dataclass's default."""
    data = table(data, where)
    check_keys(data, where, {"probability", *parsers}, set())
    values: dict[str, Any] = {}
    if "probability" in data:
        values["probability"] = _probability(data["probability"], where / "probability")
    for key, parse in parsers.items():
        if key in data:
            values[key] = parse(data[key], where / key)
    return cls(**values)


def _probability(data: Any, where: Where) -> float:
    p = number(data, where, nonneg=True)
    if p > 1:
        raise where.error(f"a probability must be in [0, 1], got {p}")
    return p


def _choice(data: Any, where: Where, allowed: tuple[str, ...]) -> str:
    if data not in allowed:
        raise where.error(f"must be one of {', '.join(allowed)}, got {data!r}")
    return str(data)


def _range(
    data: Any, where: Where, *, positive: bool = False, nonneg: bool = False
) -> tuple[float, float]:
    """[lo, hi] (lo <= hi) or a single number (lo = hi)."""
    if isinstance(data, (int, float)) and not isinstance(data, bool):
        data = [data, data]
    if not isinstance(data, list) or len(data) != 2:
        raise where.error(f"must be [lo, hi] or a number, got {data!r}")
    lo = number(data[0], where, positive=positive, nonneg=nonneg)
    hi = number(data[1], where, positive=positive, nonneg=nonneg)
    if lo > hi:
        raise where.error(f"need lo <= hi, got [{lo:g}, {hi:g}]")
    return (lo, hi)


def _int_range(data: Any, where: Where, *, minimum: int) -> tuple[int, int]:
    """[lo, hi] integers, inclusive (lo <= hi), or a single integer."""
    if isinstance(data, int) and not isinstance(data, bool):
        data = [data, data]
    if not isinstance(data, list) or len(data) != 2:
        raise where.error(f"must be [lo, hi] or an integer, got {data!r}")
    lo = integer(data[0], where, minimum=minimum)
    hi = integer(data[1], where, minimum=minimum)
    if lo > hi:
        raise where.error(f"need lo <= hi, got [{lo}, {hi}]")
    return (lo, hi)


def finite(x: float | None) -> float | None:
    """x, or None for None / NaN / inf (JSON has no inf)."""
    return None if x is None or not math.isfinite(x) else float(x)
