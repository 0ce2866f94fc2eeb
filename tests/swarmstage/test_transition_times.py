"""Transition times of the paper show in the ideal loop (deterministic for a seed: simulated
seconds, not wall clock), so that a change that slows the swarm down fails a test.

Issue 17: the driving robots' slowed turns spent their whole eps_i and the 50-robot show's
worst transition over seeds 1-4 and 4242 went from 1.49-1.54 x its bound (commit 9cc1cc8)
to 1.78-2.41 (e05d11e; seed 1: two lines 11.9 s, triangle 10.5 s); spending at most
planner.control.SMOOTH_TRACKING_ERROR (4 mm) brought it back to 1.46-1.71
(scripts/transition_ratios.py).
"""

from __future__ import annotations

import pytest

from swarmstage.ideal_loop import run_ideal
from swarmstage.shows import load_show
from swarmstage.simulation import SimOptions


def _run(epuck, robots: int, seed: int):
    result = run_ideal(epuck, load_show("paper", robots=robots), robots, SimOptions(seed=seed))
    assert result.completed and result.contacts == 0
    assert all(t.time is not None for t in result.transitions)
    return result.transitions


@pytest.mark.parametrize("seed", [1, 2])
def test_ten_robots_transition_times(epuck, seed):
    # seeds 1, 2: 21.2 s over the five steps, each step's time 1.44-2.05 x its bound (1.64 and
    # 1.68 x the bounds' sum); 9cc1cc8 and e05d11e took the same within 0.5 s
    steps = _run(epuck, 10, seed)
    total = sum(t.time for t in steps)
    assert total <= 1.8 * sum(t.bound for t in steps), [(t.name, t.time, t.bound) for t in steps]
    assert max(t.ratio for t in steps) <= 2.25, [(t.name, t.ratio) for t in steps]


@pytest.mark.slow
@pytest.mark.parametrize("seed", [1, 4242])
def test_fifty_robots_worst_transition_ratio(epuck, seed):
    # seed 1: worst 1.54 (three stars; two lines 8.6 s), 4242: 1.50 (two lines 9.6 s); on
    # e05d11e 1.99 and 2.41 (two lines 11.9 and 15.4 s), on 9cc1cc8 1.54 and 1.49 (8.2 s)
    steps = _run(epuck, 50, seed)
    worst = max(t.ratio for t in steps)
    assert worst <= 1.65, [(t.name, round(t.time, 1), round(t.bound, 1)) for t in steps]
    lines = next(t for t in steps if t.name == "two lines")
    assert lines.time <= 10.0, lines
