"""The issue-10 show for a thousand: `swarmstage sim --robots 1000 --show thousand --loop ideal`
runs the whole show with zero contacts and every step converged (about a minute on 2 cores,
so behind --campaign; its speed is a bench figure, `swarmstage bench --section ideal`)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from swarmstage.ideal_loop import run_ideal
from swarmstage.shows import load_show
from swarmstage.simulation import SimOptions


@pytest.mark.slow
@pytest.mark.skipif("not config.getoption('--campaign')")
def test_thousand_robots_ideal_run_has_no_contact(epuck):
    show = load_show("thousand", robots=1000)
    result = run_ideal(epuck, show, 1000, SimOptions(seed=0))
    assert result.contacts == 0
    assert result.wheel_limit_breaches == 0
    assert result.min_separation > 0.0
    assert result.completed
    assert len(result.transitions) == len(show.show.steps) == 5
    for tr in result.transitions:
        assert tr.robots == 1000 and not tr.stuck and tr.time is not None
        assert tr.ratio is not None and tr.ratio < 2.0  # time to converge over its bound
    # every robot ends on its goal of the last step
    last = result.trace["pose"][-1, :, :2] - result.trace["goal"][-1]
    assert np.all(np.hypot(last[:, 0], last[:, 1]) < 0.02)
    assert math.isfinite(result.sim_time) and result.sim_time > 60.0


def test_thirty_robots_thousand_show_start(epuck):
    # the same show and loop at a small count, for the default suite: 8 s without contact
    show = load_show("thousand", robots=30)
    result = run_ideal(epuck, show, 30, SimOptions(seed=0, duration=8.0))
    assert result.contacts == 0
    assert result.sim_time == pytest.approx(8.0, abs=0.11)
    assert result.transitions and result.transitions[0].robots == 30
