"""A campaign's episodes: episode k drawn from (spec, seed, k) alone, its show built, run in the
full or the ideal loop, and its log line (docs/testing.md "Campaigns").

:func:`draw` is light (the client draws every episode: show family, robot count, run seed,
events); the show is sized and the run made in the episode's own process
(``python -m swarmstage.campaign.child``: the episode as JSON on stdin, its record as one
line ``EPISODE {json}`` on stdout), so a crash or a hang is that process's, never the campaign's.
"""

from __future__ import annotations

import json
import math
import os
import sys
from collections.abc import Callable
from typing import Any

import numpy as np

from swarmstage.campaign.spec import TRANSITIONS, CampaignSpec, Family, finite

RESULT_PREFIX = "EPISODE "
MIN_SPACING = 0.11  # m: e-puck diameter + 2 eps_max (the congested shows' goal spacing)
SHAPE_KINDS = ("disk", "ring", "polygon", "polyline", "star", "rectangle", "svg", "image")
# a test hook and a drill for a cluster's set-up: "K:crash,K:hang" makes episode K's process
# die of a segmentation fault or hang (docs/testing.md)
FAULT_ENV = "SWARMSTAGE_CAMPAIGN_FAULT"
VERDICTS = ("ok", "fail", "refused", "error")


# --------------------------------------------------------------------------------------------
# the draw


def draw(spec: CampaignSpec, seed: int, k: int) -> dict[str, Any]:
    """Episode ``k`` of the campaign (spec, seed): plain data (JSON) that says everything the
    run needs. A pure function of its arguments: every random number comes from
    ``numpy.random.default_rng([seed, k])``, drawn in a fixed order whatever the branches."""
    rng = np.random.default_rng([seed, k])
    w = np.array([f.weight for f in spec.families], np.float64)
    fam: Family = spec.families[int(rng.choice(len(w), p=w / w.sum()))]
    lo, hi = fam.robots or spec.robots
    n = int(rng.integers(lo, hi + 1))
    run_seed = int(rng.integers(0, 2**31 - 1))
    shape = {
        "angle": float(rng.uniform(0, math.pi)),
        "cross": float(rng.uniform(math.pi / 3, 2 * math.pi / 3)),
        "random_seed": int(rng.integers(0, 2**31 - 1)),
    }
    events: list[dict[str, Any]] = []
    p = spec.perturb
    u = rng.random(8)
    fraction = float(rng.uniform(*p.fraction))
    after = float(rng.uniform(*p.after))
    pw = np.array([wt for _, wt in p.places], np.float64)
    place = p.places[int(rng.choice(len(pw), p=pw / pw.sum()))][0]
    if u[0] < p.probability:
        events.append(
            {
                "kind": "perturb",
                "step_u": float(u[1]),
                "after": after,
                "fraction": fraction,
                "place": place,
            }
        )
    f = spec.fail
    count = int(rng.integers(f.robots[0], f.robots[1] + 1))
    ids = (rng.permutation(n)[: min(count, max(n - 1, 1))] + 1).tolist()
    fail_after = float(rng.uniform(*f.after))
    if u[2] < f.probability:
        events.append(
            {
                "kind": "fail",
                "step_u": float(u[3]),
                "after": fail_after,
                "robots": sorted(int(i) for i in ids),
            }
        )
    it = spec.intruder
    heading = float(rng.uniform(-math.pi, math.pi))
    offset = float(rng.uniform(-0.5, 0.5))
    intruder = {
        "kind": "intruder",
        "t0": float(rng.uniform(*it.start)),
        "radius": float(rng.uniform(*it.radius)),
        "speed": float(rng.uniform(*it.speed)),
        "heading": heading,  # rad: its direction of travel
        "offset": offset,  # of its line from the centre, in half extents
    }
    if u[4] < it.probability:
        events.append(intruder)
    ob = spec.obstacle
    m = int(rng.integers(ob.count[0], ob.count[1] + 1))
    boxes = [
        {
            "center": [float(x) for x in rng.uniform(-0.75, 0.75, 2)],  # in half extents
            "size": float(rng.uniform(*ob.size)),
            "angle": float(rng.uniform(0, math.pi / 2)),
        }
        for _ in range(ob.count[1])
    ][:m]
    if u[5] < ob.probability:
        events.append({"kind": "obstacles", "boxes": boxes})
    return {
        "k": k,
        "campaign_seed": seed,
        "seed": run_seed,
        "family": fam.name,
        "kind": fam.kind,
        "source": fam.source,
        "n": n,
        "shape": shape,
        "events": events,
        "loop": spec.loop,
        "camera": spec.camera,
        "time_cap": spec.time_cap,
        "timeout": spec.timeout,
        "step_timeout": list(spec.step_timeout),
        "noise": spec.noise,
        "spec": spec.name,
        "spec_digest": spec.digest,
    }


def legacy_episode(index: int, *, campaign: bool = True) -> dict[str, Any]:
    """Episode ``index`` of the full-loop campaign as the test suite drew it before the
    ``campaign`` command (its episodes 27, 34, 96, 105, 149, 158, 169 are cited in tests and
    docs/testing.md): 6-30 robots (6-10 with ``campaign`` False), the transition index % 3,
    run seed = index, 10-30 % of the robots put down anywhere 0.5-2.5 s into the second
    step. As an episode of the built-in spec ``quick`` (its caps and camera)."""
    from swarmstage.campaign.spec import load_spec

    rng = np.random.default_rng([2011, 9, index])
    n = int(rng.integers(6, 31 if campaign else 11))
    kind = TRANSITIONS[index % len(TRANSITIONS)]
    angle = cross = 0.0
    if kind == "bar-to-crossing-bar":
        angle = float(rng.uniform(0, np.pi))
        cross = float(rng.uniform(np.pi / 3, 2 * np.pi / 3))
    after = float(rng.uniform(0.5, 2.5))
    fraction = float(rng.uniform(0.1, 0.3))
    ep = draw(load_spec("quick"), 0, 0)
    ep.update(
        k=index,
        seed=index,
        family=kind,
        source=kind,
        n=n,
        shape={"angle": angle, "cross": cross, "random_seed": 0},
        events=[
            {
                "kind": "perturb",
                "step_u": 0.0,
                "after": after,
                "fraction": fraction,
                "place": "anywhere",
            }
        ],  # fmt: skip
        spec="legacy",
    )
    return ep


# --------------------------------------------------------------------------------------------
# shows


class Refused(Exception):
    """The show cannot hold the episode's robots (verdict ``refused``)."""


def build_show(ep: dict[str, Any], robot: Any) -> Any:
    """The episode's LoadedShow, its obstacles placed; Refused when n robots do not fit."""
    from planner.goals import CapacityError, generate_goals
    from swarmstage.config import ConfigError
    from swarmstage.shows import load_show

    n = ep["n"]
    if ep["kind"] == "transition":
        show = congested_show(
            ep["source"], n, ep["shape"]["angle"], ep["shape"]["cross"], ep["seed"]
        )
    elif ep["kind"] == "random":
        show = random_show(np.random.default_rng(ep["shape"]["random_seed"]), n)
    else:
        try:
            show = load_show(ep["source"], robots=n, robot=robot)
        except ConfigError as e:
            # refused when it is the robot count: every step's goals, unchecked, for n
            loose = load_show(ep["source"], robots=n, robot=robot, check_goals=False)
            try:
                for step in loose.show.steps:
                    generate_goals(step.patterns, n, seed=0, min_spacing=robot.min_goal_spacing)
            except CapacityError:
                raise Refused(str(e)) from None
            raise
    boxes = next((e["boxes"] for e in ep["events"] if e["kind"] == "obstacles"), None)
    if boxes:
        show = with_obstacles(show, boxes, robot)
        try:
            for step in show.show.steps:
                generate_goals(step.patterns, n, seed=0, min_spacing=robot.min_goal_spacing)
        except CapacityError as e:
            raise Refused(f"{n} robots do not fit beside the obstacles: {e}") from None
    return show


def _fits(patterns: tuple, n: int, seed: int) -> bool:
    """n robots fit, and two more (goals are regenerated for the robots seen), with the
    planner's seed (the run's)."""
    from planner.goals import CapacityError, generate_goals

    try:
        for k in (n, n + 2):
            generate_goals(patterns, k, seed=seed, min_spacing=MIN_SPACING)
    except CapacityError:
        return False
    return True


def congested_show(kind: str, n: int, angle: float, cross: float, seed: int) -> Any:
    """A two-step show for n robots whose second step makes them cross or crowd: a bar to a
    bar crossing it (at ``angle`` rad, then ``angle + cross``), a ring to a disk as small as
    fits, a disk to a ring around it (sized with the planner's ``seed``)."""
    from planner import patterns as P
    from planner.show import Show, Step
    from swarmstage.config import load_arena
    from swarmstage.shows import LoadedShow

    scale = max(1.0, float(np.sqrt(n / 10.0)))
    arena = load_arena().arena.scaled(scale)
    half = float(arena.half_extent[0])
    a, b = (100, 200, 255), (255, 120, 40)
    if kind == "bar-to-crossing-bar":
        turn = angle + cross

        def bars(width: float) -> list:
            return [
                P.rectangle((0.0, 0.0), (1.5 * half, width), c, angle=t)
                for c, t in ((a, angle), (b, turn))
            ]

        width = MIN_SPACING
        while not all(_fits((p,), n, seed) for p in bars(width)):
            width *= 1.25  # as thin as the robots fit in (room for the goal seeds' spread)
        # goals packed at the minimum spacing along a bar leave no room to manoeuvre: 1.5 x
        first, second = ((p,) for p in bars(1.5 * width))
    elif kind in ("ring-to-small-disk", "disk-to-ring"):
        radius = 0.1 * half
        while not _fits((P.disk((0.0, 0.0), radius, b),), n, seed):
            radius *= 1.1
        ring = P.ring((0.0, 0.0), 0.6 * half, 0.75 * half, a)
        disk = P.disk((0.0, 0.0), radius, b)
        if kind == "ring-to-small-disk":
            first, second = (ring,), (disk,)
        else:
            first = (P.disk((0.0, 0.0), radius, a),)
            second = (P.ring((0.0, 0.0), 0.6 * half, 0.75 * half, b),)
    else:
        raise ValueError(f"no transition {kind!r} (known: {', '.join(TRANSITIONS)})")
    steps = (Step("first", 0.5, first), Step("second", 0.5, second))
    return LoadedShow(show=Show(name=kind, robots=n, steps=steps), scale=scale, arena=arena)


def _random_pattern(kind: str, rng: np.random.Generator, center, size: float, color) -> Any:
    from planner import patterns as P
    from swarmstage.config import config_dir

    c = np.asarray(center)
    if kind == "disk":
        return P.disk(c, size, color)
    if kind == "ring":
        return P.ring(c, 0.55 * size, size, color)
    if kind == "polygon":
        outer = c + size * np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]]) * 0.95
        hole = c + size * np.array([[-0.35, -0.35], [0.35, -0.35], [0.35, 0.35], [-0.35, 0.35]])
        return P.polygon(outer, color, holes=(hole,))
    if kind == "polyline":
        # a zig-zag across the box, rotated at random: long enough for a crowd
        a = rng.uniform(0, np.pi)
        rot = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
        x = np.linspace(-size, size, 5)
        y = np.array([-1, 1, -1, 1, -1]) * 0.3 * size
        return P.polyline(c + np.column_stack([x, y]) @ rot.T, color)
    if kind == "star":
        return P.star(c, size, 0.5 * size, 5, color)
    if kind == "rectangle":
        return P.rectangle(c, (1.6 * size, 1.0 * size), color, angle=float(rng.uniform(0, np.pi)))
    box = (c[0] - size, c[1] - size, c[0] + size, c[1] + size)
    if kind == "svg":
        return P.svg(config_dir() / "shows" / "assets" / "heart.svg", box, color)
    return P.image(config_dir() / "shows" / "assets" / "face.png", 128, box, color)


def random_show(rng: np.random.Generator, n: int) -> Any:
    """Two steps of random patterns of every shape kind sized for n robots (one pattern, or
    two side by side); redrawn until n robots fit."""
    from planner.goals import CapacityError, generate_goals
    from planner.show import Show, Step
    from swarmstage.config import load_arena
    from swarmstage.shows import LoadedShow

    while True:
        scale = max(1.0, np.sqrt(n / 10.0))
        arena = load_arena().arena.scaled(scale)
        half = arena.half_extent[0]
        steps = []
        for k in range(2):
            if rng.random() < 0.3:
                kinds = rng.choice(SHAPE_KINDS, size=2, replace=False)
                centers = [(-0.42 * half, 0.0), (0.42 * half, 0.0)]
                size = 0.3 * half
            else:
                kinds = [rng.choice(SHAPE_KINDS)]
                centers = [tuple(rng.uniform(-0.1, 0.1, 2) * half)]
                size = 0.62 * half
            pats = tuple(
                _random_pattern(
                    str(kd), rng, ctr, size, tuple(int(x) for x in rng.integers(0, 256, 3))
                )
                for kd, ctr in zip(kinds, centers, strict=True)
            )
            name = f"s{k}:" + "+".join(str(x) for x in kinds)
            steps.append(Step(name=name, hold=0.5, patterns=pats))
        show = LoadedShow(
            show=Show(name="random", robots=n, steps=tuple(steps)), scale=scale, arena=arena
        )
        try:
            for step in show.show.steps:
                generate_goals(step.patterns, n, seed=0, min_spacing=MIN_SPACING)
        except CapacityError:
            continue
        return show


def with_obstacles(show: Any, boxes: list[dict[str, Any]], robot: Any) -> Any:
    """The show with square obstacles (centres in half extents, sides scaled with the show)
    added; a box overlapping one placed before it is left out. Raises Refused when the
    obstacles cover a pattern entirely."""
    from dataclasses import replace

    from planner.show import Obstacle, Show
    from swarmstage.config import ConfigError, Where
    from swarmstage.shows import place_obstacles

    half = np.asarray(show.arena.half_extent, np.float64)
    arena_names = {o.name for o in show.arena.all_obstacles}
    own = tuple(o for o in show.show.obstacles if o.name not in arena_names)
    added: list[Obstacle] = []
    centres: list[tuple[np.ndarray, float]] = []
    for i, b in enumerate(boxes):
        c = np.asarray(b["center"], np.float64) * half
        side = float(b["size"]) * show.scale
        reach = side / math.sqrt(2.0)
        if any(np.linalg.norm(c - c2) < reach + r2 + 0.02 for c2, r2 in centres):
            continue
        a = float(b["angle"])
        rot = np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])
        corners = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]], np.float64) * (side / 2)
        added.append(Obstacle(f"campaign-box-{i}", c + corners @ rot.T))
        centres.append((c, reach))
    base = Show(
        show.show.name, show.show.robots, show.show.steps, show.show.bands, own + tuple(added)
    )
    try:
        placed = place_obstacles(base, show.arena, Where("<campaign obstacles>"), robot, show.scale)
    except ConfigError as e:
        raise Refused(f"the obstacles: {e}") from None
    return replace(show, show=placed)


# --------------------------------------------------------------------------------------------
# the run


def step_of(u: float, steps: int, kind: str) -> int:
    """The show step an event is timed from: a transition's second step; another show's
    step drawn (``u`` in [0, 1)) from its steps after the first (the first of a one-step
    show)."""
    if kind == "transition" or steps == 2:
        return 1 if steps > 1 else 0
    return 1 + int(u * (steps - 1)) if steps > 1 else 0


def sim_options(ep: dict[str, Any], show: Any) -> Any:
    """The SimOptions of the episode: its seed, camera, caps and events."""
    from simrobots.intruders import Intruder
    from swarmstage.simulation import SimOptions, StepEvent

    steps = len(show.show.steps)
    step_events = []
    intruders = []
    half = np.asarray(show.arena.half_extent, np.float64)
    for e in ep["events"]:
        if e["kind"] == "perturb":
            step = step_of(e["step_u"], steps, ep["kind"])
            step_events.append(
                StepEvent(step, e["after"], "perturb", fraction=e["fraction"], place=e["place"])
            )
        elif e["kind"] == "fail":
            step = step_of(e["step_u"], steps, ep["kind"])
            step_events.append(StepEvent(step, e["after"], "fail", robots=tuple(e["robots"])))
        elif e["kind"] == "intruder":
            # a straight walk across the whole arena, its line `offset` from the centre
            d = np.array([math.cos(e["heading"]), math.sin(e["heading"])])
            normal = np.array([-d[1], d[0]])
            reach = float(np.linalg.norm(half)) + e["radius"]
            mid = e["offset"] * float(np.min(half)) * normal
            start, end = mid - reach * d, mid + reach * d
            t1 = e["t0"] + 2 * reach / e["speed"]
            intruders.append(
                Intruder(e["t0"], t1, (start[0], start[1]), (end[0], end[1]), e["radius"])
            )
    factor, pad = ep["step_timeout"]
    return SimOptions(
        seed=ep["seed"],
        duration=ep["time_cap"],
        camera=ep["camera"],
        step_timeout_factor=factor,
        step_timeout_pad=pad,
        wheel_noise_rel=ep["noise"],
        intruders=tuple(intruders),
        step_events=tuple(step_events),
    )


def run_episode(ep: dict[str, Any]) -> dict[str, Any]:
    """Run the episode in this process; its record (the log line's figures and verdict)."""
    from swarmstage.config import load_robot_type

    robot = load_robot_type("epuck")
    try:
        show = build_show(ep, robot)
    except Refused as e:
        return {**blank_record(ep), "verdict": "refused", "reason": str(e)}
    options = sim_options(ep, show)
    if ep["loop"] == "ideal":
        from swarmstage.ideal_loop import run_ideal

        result = run_ideal(robot, show, ep["n"], options)
    else:
        placed: list = []
        result = run_full(robot, show, ep, options, placed)
        record = figures(ep, result, show)
        # where the put-downs went (a "beside" place falls back to anywhere when none is free)
        record["placed"] = [{"t": t, "place": p, "robots": k} for t, p, k in placed]
        return record
    return figures(ep, result, show)


def run_full(
    robot: Any,
    show: Any,
    ep: dict[str, Any],
    options: Any,
    placed: list,
    on_tick: Callable[[Any, int, float], None] | None = None,
) -> Any:
    """The full loop on a free loopback endpoint of its own (another free one if a process
    took it between the look and the bind); ``placed`` gets the simulator's put-downs
    (time s, place used, robots); ``on_tick`` (ctx, tick, t) is called after each tick too
    (scripts/campaign_trace.py reads the planner node's core from ctx)."""

    def keep(ctx: Any, tick: int, t: float) -> None:
        placed[:] = ctx.sim.events.placements
        if on_tick is not None:
            on_tick(ctx, tick, t)

    from swarmstage.backends.sim import run_sim
    from swarmstage.bus import BusError, loopback_endpoint
    from swarmstage.stack import Stack

    for attempt in range(3):
        stack = Stack.for_sim(
            robot,
            show,
            ep["n"],
            seed=ep["seed"],
            endpoint=loopback_endpoint(),
            step_timeout=tuple(ep["step_timeout"]),
            camera=ep["camera"],
        )
        try:
            return run_sim(stack, options, on_tick=keep)
        except BusError as e:
            if "in use" not in str(e) or attempt == 2:
                raise


def blank_record(ep: dict[str, Any]) -> dict[str, Any]:
    """The log line's keys with nothing measured (refused and error episodes)."""
    return {
        "k": ep["k"],
        "seed": ep["seed"],
        "campaign_seed": ep["campaign_seed"],
        "family": ep["family"],
        "show": ep["source"] or ep["family"],
        "n": ep["n"],
        "loop": ep["loop"],
        "camera": ep["camera"],
        "events": ep["events"],
        "verdict": "error",
        "reason": "",
        "contacts": None,
        "min_separation": None,
        "ratios": [],
        "goals_dropped": None,
        "completed": None,
        "applied": [],
        "sim_s": None,
        "wall_s": None,
        "worker": None,
        "spec": ep["spec"],
        "spec_digest": ep["spec_digest"],
    }


def out_of_pattern(step: dict[str, Any]) -> int:
    """Robots alive but out of the pattern at a step's end, from a summary transition's
    fields named ``out_of_pattern`` (a count or a list of ids); 0 when there is none."""
    total = 0
    for key, v in step.items():
        if "out_of_pattern" not in key:
            continue
        if isinstance(v, bool):
            total += int(v)
        elif isinstance(v, (int, float)):
            total += int(v)
        elif isinstance(v, (list, tuple)):
            total += len(v)
    return total


def figures(ep: dict[str, Any], result: Any, show: Any) -> dict[str, Any]:
    """The record of a finished run: its figures from the run's summary and the verdict
    ``ok`` or ``fail`` with every reason found."""
    s = result.summary()
    steps = s["transitions"]
    safety = s.get("safety") or {}
    obstacles = s.get("obstacles") or {}
    reasons = []
    if s["contacts"]:
        reasons.append(f"{s['contacts']} contacts")
    touched = obstacles.get("obstacle_contacts", 0)
    hit = obstacles.get("intruder_contacts", 0)
    if touched:
        reasons.append(f"{touched} obstacle contacts")
    if hit:
        reasons.append(f"{hit} intruder contacts")
    if s["wheel_limit_breaches"]:
        reasons.append(f"{s['wheel_limit_breaches']} wheel-limit breaches")
    stuck = [f"{t['step']}:{t['name']}" for t in steps if t["stuck"] or t["time"] is None]
    if stuck:
        reasons.append("stuck: " + ", ".join(stuck))
    out = [out_of_pattern(t) for t in steps]
    if any(out):
        reasons.append("robots out of the pattern")
    if len(steps) < len(show.show.steps):
        reasons.append(f"{len(steps)} of {len(show.show.steps)} steps (time cap)")
    if not s["completed"] and not reasons:
        reasons.append("not completed")
    applied = [(r["kind"], r["time"]) for r in s["recoveries"]]
    wanted = [e["kind"] for e in ep["events"] if e["kind"] in ("perturb", "fail")]
    if sorted(wanted) != sorted(k for k, _ in applied) and s["completed"]:
        reasons.append("an event was never applied (the show ended first)")
    if safety.get("obstacles_dropped"):
        reasons.append(f"{safety['obstacles_dropped']} obstacle messages too old")
    return {
        **blank_record(ep),
        "verdict": "fail" if reasons else "ok",
        "reason": "; ".join(reasons),
        "contacts": int(s["contacts"]),
        "min_separation": finite(s["min_separation"]),
        "ratios": [finite(t["ratio"]) for t in steps],
        "times": [finite(t["time"]) for t in steps],
        "out_of_pattern": out,
        "goals_dropped": safety.get("goals_dropped_lost"),
        "completed": bool(s["completed"]),
        "applied": [{"kind": k, "t": float(t)} for k, t in applied],
        "obstacles": obstacles or None,
        "safety": safety or None,
        "sim_s": float(s["sim_time"]),
        "run_wall_s": float(s["wall_time"]),
    }


# --------------------------------------------------------------------------------------------
# the episode's own process


def _fault(k: int) -> None:
    """The drill of FAULT_ENV for episode k: crash (a segmentation fault) or hang."""
    spec = os.environ.get(FAULT_ENV, "")
    for item in filter(None, spec.split(",")):
        index, _, what = item.partition(":")
        if index.strip() != str(k):
            continue
        if what == "crash":
            import ctypes
            import faulthandler

            faulthandler.enable()
            print(f"episode {k}: {FAULT_ENV} drill: crashing", file=sys.stderr, flush=True)
            ctypes.string_at(0)  # SIGSEGV
        elif what == "hang":
            import time

            print(f"episode {k}: {FAULT_ENV} drill: hanging", file=sys.stderr, flush=True)
            while True:
                time.sleep(3600)


def main() -> int:
    """Read one episode (JSON) from stdin, run it, print its record as ``EPISODE {json}``
    (run as ``python -m swarmstage.campaign.child``, which first ties the process's life to
    its parent's)."""
    os.environ.setdefault("CI", "1")  # rerun never opens a viewer
    ep = json.loads(sys.stdin.read())
    _fault(int(ep["k"]))
    record = run_episode(ep)
    record["pid"] = os.getpid()
    import resource

    use = resource.getrusage(resource.RUSAGE_SELF)
    record["cpu_s"] = use.ru_utime + use.ru_stime  # CPU s of the episode's process, all threads
    sys.stdout.write(RESULT_PREFIX + json.dumps(record, default=float) + "\n")
    sys.stdout.flush()
    return 0


if __name__ == "__main__":
    sys.exit(main())
