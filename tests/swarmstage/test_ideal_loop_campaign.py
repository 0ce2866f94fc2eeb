"""Randomized campaign: random starts, random shows drawn from every shape kind, 4 to 30 robots,
actuation noise on. 50 episodes by default, 500 with `pytest --campaign`."""

from __future__ import annotations

import numpy as np
import pytest

from planner import patterns as P
from planner.goals import CapacityError, generate_goals
from planner.show import Show, Step
from swarmstage.config import config_dir, load_arena
from swarmstage.ideal_loop import run_ideal
from swarmstage.shows import LoadedShow
from swarmstage.simulation import SimOptions

KINDS = ("disk", "ring", "polygon", "polyline", "star", "rectangle", "svg", "image")
MIN_SPACING = 0.11  # e-puck diameter + 2 eps_max, m
DEFAULT_EPISODES = 50
CAMPAIGN_EPISODES = 500


def _random_pattern(kind: str, rng: np.random.Generator, center, size: float, color):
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
    if kind == "svg":
        box = (c[0] - size, c[1] - size, c[0] + size, c[1] + size)
        return P.svg(config_dir() / "shows" / "assets" / "heart.svg", box, color)
    box = (c[0] - size, c[1] - size, c[0] + size, c[1] + size)
    return P.image(config_dir() / "shows" / "assets" / "face.png", 128, box, color)


def random_show(rng: np.random.Generator, n: int) -> LoadedShow:
    """Two steps of random patterns sized for n robots; redrawn until n robots fit."""
    while True:
        show = _draw_show(rng, n)
        try:
            for step in show.show.steps:
                generate_goals(step.patterns, n, seed=0, min_spacing=MIN_SPACING)
        except CapacityError:
            continue
        return show


def _draw_show(rng: np.random.Generator, n: int) -> LoadedShow:
    arena = load_arena().arena
    scale = max(1.0, np.sqrt(n / 10.0))
    arena = arena.scaled(scale)
    half = arena.half_extent[0]
    steps = []
    for k in range(2):
        if rng.random() < 0.3:
            kinds = rng.choice(KINDS, size=2, replace=False)
            centers = [(-0.42 * half, 0.0), (0.42 * half, 0.0)]
            size = 0.3 * half
        else:
            kinds = [rng.choice(KINDS)]
            centers = [tuple(rng.uniform(-0.1, 0.1, 2) * half)]
            size = 0.62 * half
        pats = tuple(
            _random_pattern(str(kd), rng, ctr, size, tuple(int(x) for x in rng.integers(0, 256, 3)))
            for kd, ctr in zip(kinds, centers, strict=True)
        )
        steps.append(Step(name=f"s{k}:" + "+".join(str(x) for x in kinds), hold=0.5, patterns=pats))
    return LoadedShow(
        show=Show(name="random", robots=n, steps=tuple(steps)), scale=scale, arena=arena
    )


CHUNKS = 10  # separate test items so pytest-xdist spreads the campaign over the workers


@pytest.mark.slow
@pytest.mark.parametrize("chunk", range(CHUNKS))
def test_campaign(epuck, campaign, chunk):
    episodes = CAMPAIGN_EPISODES if campaign else DEFAULT_EPISODES
    failures = []
    for episode in range(chunk, episodes, CHUNKS):
        rng = np.random.default_rng([2011, episode])
        n = int(rng.integers(4, 31))
        show = random_show(rng, n)
        result = run_ideal(epuck, show, n, SimOptions(seed=episode, wheel_noise_rel=0.02))
        stuck = [t.name for t in result.transitions if t.stuck]
        if result.contacts or stuck or not result.completed or result.wheel_limit_breaches:
            failures.append((episode, n, result.contacts, result.wheel_limit_breaches, stuck))
    assert not failures, failures
