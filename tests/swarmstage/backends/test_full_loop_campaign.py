"""Randomized full-loop campaign on the realistic camera (docs/architecture.md sections 13, 14):
congested transitions (a bar to a bar crossing it, a ring to a small disk, a disk to a ring),
6 to 30 robots, robots picked up and put down mid-transition (the paper's Fig. 7): zero contacts
and every step converging. 20 episodes by default (small counts, two-step shows), 200 with
`pytest --campaign`.

Each episode is one full loop (SimCamera frames over zenoh on a free loopback port, the tracker,
the planner, SSR1 through a pty to the firmware emulators). The pick-up is scheduled from the
measurement listener's view of the show: a given time after the second step started.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass

import numpy as np
import pytest

from planner import patterns as P
from planner.goals import CapacityError, generate_goals
from planner.show import Show, Step
from swarmstage.backends.sim import run_sim
from swarmstage.bus import loopback_endpoint
from swarmstage.config import load_arena
from swarmstage.shows import LoadedShow
from swarmstage.simulation import SimOptions
from swarmstage.stack import Stack

TRANSITIONS = ("bar-to-crossing-bar", "ring-to-small-disk", "disk-to-ring")
MIN_SPACING = 0.11  # e-puck diameter + 2 eps_max, m
DEFAULT_EPISODES = 20
CAMPAIGN_EPISODES = 200
CHUNKS = 4  # separate test items so pytest-xdist spreads the campaign over the workers


@dataclass(frozen=True)
class Episode:
    index: int
    robots: int
    transition: str
    show: LoadedShow
    perturb_after: float  # s after the second step started
    perturb_fraction: float


def _fits(patterns, n: int, seed: int) -> bool:
    """n robots fit, and two more (goals are regenerated for the robots seen), with the
    planner's seed (the run's)."""
    try:
        for k in (n, n + 2):
            generate_goals(patterns, k, seed=seed, min_spacing=MIN_SPACING)
    except CapacityError:
        return False
    return True


def congested_show(kind: str, n: int, rng: np.random.Generator, seed: int = 0) -> LoadedShow:
    """A two-step show for n robots whose second step makes them cross or crowd: a bar to a
    bar crossing it at 60-120 degrees, a ring to a disk as small as fits, a disk to a ring
    around it."""
    scale = max(1.0, float(np.sqrt(n / 10.0)))
    arena = load_arena().arena.scaled(scale)
    half = float(arena.half_extent[0])
    a, b = (100, 200, 255), (255, 120, 40)
    if kind == "bar-to-crossing-bar":
        angle = float(rng.uniform(0, np.pi))
        cross = angle + float(rng.uniform(np.pi / 3, 2 * np.pi / 3))
        width = MIN_SPACING
        while True:  # as thin as the robots fit in (with room for the goal seeds' spread)
            bars = [
                P.rectangle((0.0, 0.0), (1.5 * half, width), c, angle=t)
                for c, t in ((a, angle), (b, cross))
            ]
            if all(_fits((p,), n, seed) for p in bars):
                break
            width *= 1.25
        # goals packed at the minimum spacing along a bar leave no room to manoeuvre: 1.5 x
        width *= 1.5
        bars = [
            P.rectangle((0.0, 0.0), (1.5 * half, width), c, angle=t)
            for c, t in ((a, angle), (b, cross))
        ]
        first, second = (bars[0],), (bars[1],)
    elif kind == "ring-to-small-disk":
        radius = 0.1 * half
        while not _fits((P.disk((0.0, 0.0), radius, b),), n, seed):
            radius *= 1.1
        first = (P.ring((0.0, 0.0), 0.6 * half, 0.75 * half, a),)
        second = (P.disk((0.0, 0.0), radius, b),)
    elif kind == "disk-to-ring":
        radius = 0.1 * half
        while not _fits((P.disk((0.0, 0.0), radius, a),), n, seed):
            radius *= 1.1
        first = (P.disk((0.0, 0.0), radius, a),)
        second = (P.ring((0.0, 0.0), 0.6 * half, 0.75 * half, b),)
    else:
        raise ValueError(f"no transition {kind!r}")
    steps = (Step("first", 0.5, first), Step("second", 0.5, second))
    return LoadedShow(show=Show(name=kind, robots=n, steps=steps), scale=scale, arena=arena)


def draw_episode(index: int, *, campaign: bool) -> Episode:
    """Episode ``index``: its robots (6-10 by default, 6-30 in the campaign), transition, show
    and pick-up, all from its own seed."""
    rng = np.random.default_rng([2011, 9, index])
    n = int(rng.integers(6, 31 if campaign else 11))
    kind = TRANSITIONS[index % len(TRANSITIONS)]
    return Episode(
        index=index,
        robots=n,
        transition=kind,
        show=congested_show(kind, n, rng, seed=index),
        perturb_after=float(rng.uniform(0.5, 2.5)),
        perturb_fraction=float(rng.uniform(0.1, 0.3)),
    )


def run_episode(robot, episode: Episode, *, camera: str = "realistic"):
    """One full-loop run of ``episode``; returns (RunResult, time of the pick-up or None)."""
    stack = Stack.for_sim(
        robot,
        episode.show,
        episode.robots,
        seed=episode.index,
        endpoint=loopback_endpoint(),
        step_timeout=(3.0, 15.0),
        camera=camera,
    )
    events: dict[str, float] = {}

    def hook(ctx, tick: int, t: float) -> None:
        m = ctx.measure
        if "second" not in events and m is not None and m.step == 1:
            events["second"] = t
            events["perturb"] = t + episode.perturb_after
            # the simulator applies it at the first tick at or after that time
            ctx.sim.events.perturbs.append((events["perturb"], episode.perturb_fraction))

    options = SimOptions(
        seed=episode.index, camera=camera, step_timeout_factor=3.0, step_timeout_pad=15.0
    )
    result = run_sim(stack, options, on_tick=hook)
    return result, events.get("perturb")


def failures_of(result, episode: Episode, perturbed_at: float | None) -> list:
    stuck = [t.name for t in result.transitions if t.stuck or t.time is None]
    bad = (
        result.contacts
        or stuck
        or not result.completed
        or result.wheel_limit_breaches
        or perturbed_at is None
    )
    if not bad:
        return []
    return [
        (
            episode.index,
            episode.transition,
            episode.robots,
            result.contacts,
            result.wheel_limit_breaches,
            stuck,
            perturbed_at,
        )
    ]


def log_episode(path: str, episode: Episode, result, perturbed_at: float | None) -> None:
    """Append one JSON line with the episode's figures to ``path`` (``CAMPAIGN_LOG``)."""
    with open(path, "a") as f:
        f.write(json.dumps(episode_figures(episode, result, perturbed_at), default=float) + "\n")


def episode_figures(episode: Episode, result, perturbed_at: float | None) -> dict:
    """The episode's figures: contacts, minimum separation, transition times, safety counters
    (a campaign log line; scripts/campaign_episode.py prints the same)."""
    return {
        "index": episode.index,
        "transition": episode.transition,
        "robots": episode.robots,
        "contacts": result.contacts,
        "min_separation_m": result.min_separation,
        "completed": result.completed,
        "transition_times_s": [t.time for t in result.transitions],
        "wheel_limit_breaches": result.wheel_limit_breaches,
        "perturbed_at_s": perturbed_at,
        "sim_time_s": result.sim_time,
        "wall_time_s": result.wall_time,
        "safety": result.extra.get("safety", {}),
    }


@pytest.mark.slow
@pytest.mark.parametrize("chunk", range(CHUNKS))
def test_full_loop_campaign_realistic_camera_with_pickups(epuck, campaign, chunk):
    """Every episode runs (a bad one is listed, not fatal to its chunk); with the environment
    variable CAMPAIGN_LOG=FILE each episode's figures are appended to FILE as a JSON line."""
    episodes = CAMPAIGN_EPISODES if campaign else DEFAULT_EPISODES
    log_path = os.environ.get("CAMPAIGN_LOG")
    failures = []
    for index in range(chunk, episodes, CHUNKS):
        episode = draw_episode(index, campaign=campaign)
        try:
            result, perturbed_at = run_episode(epuck, episode)
        except Exception as e:  # noqa: BLE001 - listed with the others, the chunk goes on
            failures.append((episode.index, "raised", repr(e)))
            if log_path:
                with open(log_path, "a") as f:
                    f.write(json.dumps({"index": episode.index, "raised": repr(e)}) + "\n")
            continue
        if log_path:
            log_episode(log_path, episode, result, perturbed_at)
        failures += failures_of(result, episode, perturbed_at)
        # the put-down robots were avoided as obstacles until identified, and held while stale
        safety = result.extra["safety"]
        if not (safety["obstacle_ticks"] > 0 and safety["obstacles_dropped"] == 0):
            failures.append((episode.index, "safety", safety))
        # the pick-up happened mid-show (the listener saw it)
        if [r.kind for r in result.recoveries] != ["perturb"]:
            failures.append((episode.index, "recoveries", result.recoveries))
    assert not failures, failures


@pytest.mark.slow
@pytest.mark.parametrize("index", [27, 96, 158])
def test_campaign_episodes_that_did_not_converge(epuck, index):
    """The 200-episode campaign's episodes whose steps never converged (issue 9): 96, a robot
    that must pass between two resting 0.21 m apart (they make way: planner.yielding); 27 and
    158, a goal within the spacing of a lost robot's coast path or moved pose (goals are kept
    clear of both). Each converges with zero contacts."""
    episode = draw_episode(index, campaign=True)
    result, perturbed_at = run_episode(epuck, episode)
    assert failures_of(result, episode, perturbed_at) == []
    assert all(t.time is not None and t.time <= 20.0 for t in result.transitions), [
        (t.name, t.time) for t in result.transitions
    ]


@pytest.mark.slow
def test_paper_show_full_loop_realistic_camera_ten_robots(epuck):
    """The paper's show through the realistic camera: zero contacts, every step converged."""
    from swarmstage.backends.sim import run_full
    from swarmstage.shows import load_show

    show = load_show("paper", robots=10)
    result = run_full(epuck, show, 10, SimOptions(seed=1), endpoint=loopback_endpoint())
    assert result.contacts == 0 and result.wheel_limit_breaches == 0
    assert result.completed, [(t.name, t.time, t.stuck) for t in result.transitions]
    assert len(result.transitions) == len(show.show.steps)
    assert all(t.time is not None and not t.stuck for t in result.transitions)
    # every tick had its frame's obstacles (no frame of lag between poses and obstacles)
    assert result.extra["safety"]["obstacles_dropped"] == 0, result.extra["safety"]
