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


def test_a_robot_lost_for_good_is_reported_out_of_the_pattern(epuck):
    # the paper show on 10 robots; the planner stops seeing robot 4 at 3 s (the tracker lost
    # it for good): it stops, loses its goal 1 s later, the nine others draw the steps; the
    # summary lists id 4 out of the pattern at the end of every step and the run is not
    # completed, though the show ran to its end with no step timed out
    show = load_show("paper", robots=10)
    lost = run_ideal(epuck, show, 10, SimOptions(seed=10, lose=((3.0, (4,)),)))
    assert lost.contacts == 0 and not any(t.stuck for t in lost.transitions)
    assert len(lost.transitions) == len(show.show.steps)
    assert [t.out_of_pattern for t in lost.transitions] == [[4]] * len(show.show.steps)
    assert all(t.time is None for t in lost.transitions)  # never all in the pattern
    assert not lost.completed
    s = lost.summary()
    assert s["out_of_pattern_steps"] == len(show.show.steps) and not s["completed"]
    # the lost robot stands still from the tick after it was lost (commanded v = w = 0)
    t, pose = lost.trace["t"], lost.trace["pose"]
    after = t >= 3.0 + 0.1 + 1e-9
    drift = np.linalg.norm(pose[after, 3, :2] - pose[after][0, 3, :2], axis=1)
    assert drift.max() < 0.005  # the wheels' noise at v = 0 (0.5 mm/s 1-sigma) only
    # a clean run of the same show reports 0 out of the pattern, completed
    clean = run_ideal(epuck, show, 10, SimOptions(seed=10))
    assert clean.completed and [t.out_of_pattern for t in clean.transitions] == [[]] * len(
        show.show.steps
    )
    assert clean.summary()["out_of_pattern_steps"] == 0


def test_lose_names_fleet_ids(epuck):
    show = load_show("paper", robots=4)
    with pytest.raises(ValueError, match="no robot with id 9"):
        run_ideal(epuck, show, 4, SimOptions(seed=1, lose=((1.0, (9,)),)))
