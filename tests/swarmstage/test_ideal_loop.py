"""Scenario tests: the paper's show on the real loop (ideal: planner on the simulated truth).

They check the physics of docs/architecture.md section 10: zero contacts and zero wheel-limit
breaches, every step converges, each transition within 2x its bound + 2 s.
"""

from __future__ import annotations

import numpy as np
import pytest

from swarmstage.ideal_loop import run_ideal
from swarmstage.shows import load_show
from swarmstage.simulation import SimOptions


def _check_run(result, *, bound_factor=2.0, pad=2.0):
    assert result.contacts == 0
    assert result.wheel_limit_breaches == 0
    assert result.completed, [(t.name, t.time, t.stuck) for t in result.transitions]
    assert result.min_separation > 0.0
    for t in result.transitions:
        assert not t.stuck, t.name
        assert t.time is not None
        assert t.time <= bound_factor * t.bound + pad, (t.name, t.time, t.bound)
        assert t.min_separation > 0.0
        # smooth, near-straight paths: the paper's "visually appealing" trajectories
        assert t.path_ratio_mean < 1.3, (t.name, t.path_ratio_mean)


@pytest.mark.parametrize("robots", [4, 7, 10])
def test_paper_show_small_fleets(epuck, robots):
    show = load_show("paper", robots=robots)
    result = run_ideal(epuck, show, robots, SimOptions(seed=robots))
    _check_run(result)
    assert len(result.transitions) == len(show.show.steps)
    # the trace follows docs/architecture.md section 9's layout
    tr = result.trace
    T = tr["t"].shape[0]
    assert tr["pose"].shape == (T, robots, 3)
    assert tr["goal"].shape == (T, robots, 2)
    assert tr["cmd"].shape == (T, robots, 2)
    assert tr["step"].shape == (T,) and tr["alive"].shape == (T, robots)
    assert np.all(np.diff(tr["t"]) > 0)
    np.testing.assert_allclose(np.diff(tr["t"]), epuck.control_period, atol=1e-9)


@pytest.mark.slow
def test_paper_show_fifty_robots(epuck):
    show = load_show("paper", robots=50)
    assert show.scale == pytest.approx(np.sqrt(5.0))
    result = run_ideal(epuck, show, 50, SimOptions(seed=50))
    _check_run(result)


def test_same_seed_same_run(epuck):
    show = load_show("paper", robots=4)
    a = run_ideal(epuck, show, 4, SimOptions(seed=11, duration=8.0))
    b = run_ideal(epuck, show, 4, SimOptions(seed=11, duration=8.0))
    np.testing.assert_array_equal(a.trace["pose"], b.trace["pose"])
    c = run_ideal(epuck, show, 4, SimOptions(seed=12, duration=8.0))
    assert not np.array_equal(a.trace["pose"][0], c.trace["pose"][0])


def test_perturbation_reforms_pattern(epuck):
    # the paper's Fig. 7: ten robots showing the circle, 40 % moved by hand while they hold it
    show = load_show("paper", robots=10)
    first = show.show.steps[0]
    from dataclasses import replace

    single = replace(show, show=replace(show.show, steps=(replace(first, hold=25.0),)))
    result = run_ideal(epuck, single, 10, SimOptions(seed=3, perturb=((22.0, 0.4),)))
    assert result.contacts == 0
    assert result.completed
    (rec,) = result.recoveries
    assert rec.kind == "perturb" and len(rec.robots) == 4
    assert rec.recovered_after is not None and rec.recovered_after < 30.0
    # after recovery every robot sits on a goal again: final distances below 1 cm
    final_goal = result.trace["goal"][-1]
    final_pos = result.trace["pose"][-1, :, :2]
    assert np.all(np.linalg.norm(final_goal - final_pos, axis=1) < 0.01)


def test_failure_is_avoided_and_pattern_reformed(epuck):
    show = load_show("paper", robots=10)
    result = run_ideal(epuck, show, 10, SimOptions(seed=5, fail=((12.0, (3,)),)))
    assert result.contacts == 0
    assert result.wheel_limit_breaches == 0
    assert result.completed
    alive = result.trace["alive"]
    assert alive[-1].sum() == 9 and not alive[-1][2]
    # the failed robot stays exactly where it stopped
    pose = result.trace["pose"]
    after = result.trace["t"] >= 12.0 + 0.1
    np.testing.assert_array_equal(
        pose[after, 2], np.broadcast_to(pose[after][0, 2], (after.sum(), 3))
    )
    # its goal is NaN from then on, the nine others converge
    assert np.all(np.isnan(result.trace["goal"][after, 2]))
    for t in result.transitions:
        assert not t.stuck
