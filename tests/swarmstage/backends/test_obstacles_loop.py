"""Obstacles, failures and intruders in the simulated loops (docs/architecture.md section 13): a
show through a pillar and past a wall, a robot that dies in the full loop, an intruder crossing a
formation. The figures are the simulator's referee's (100 Hz sub-steps)."""

from __future__ import annotations

import numpy as np
import pytest

from simrobots.intruders import Intruder
from swarmstage.backends.sim import run_full
from swarmstage.bus import loopback_endpoint
from swarmstage.ideal_loop import run_ideal
from swarmstage.shows import load_show
from swarmstage.simulation import SimOptions

PILLAR_AND_WALL = """
name = "pillar_wall"
robots = 6

[[obstacle]]
name = "pillar"
points = [[-0.1, -0.1], [0.1, -0.1], [0.1, 0.1], [-0.1, 0.1]]

[[obstacle]]
name = "wall"
points = [[0.4, -0.35], [0.4, 0.35]]

[[step]]
name = "left"
hold = 1
[[step.pattern]]
shape = "rectangle"
center = [-0.5, 0.0]
size = [0.3, 0.6]
color = [255, 0, 0]

[[step]]
name = "behind the wall"
hold = 1
[[step.pattern]]
shape = "rectangle"
center = [0.6, 0.0]
size = [0.2, 0.6]
color = [0, 120, 255]
"""

HOLD = """
name = "hold"
robots = 6

[[step]]
name = "block"
hold = 25
[[step.pattern]]
shape = "rectangle"
center = [0.0, 0.0]
size = [0.4, 0.4]
color = [255, 0, 0]
"""


@pytest.fixture(scope="module")
def pillar_show(tmp_path_factory):
    path = tmp_path_factory.mktemp("shows") / "pillar_wall.toml"
    path.write_text(PILLAR_AND_WALL)
    return load_show(path, robots=6)


def _no_touching(result):
    ob = result.extra["obstacles"]
    assert result.contacts == 0
    assert ob["obstacle_contacts"] == 0 and ob["intruder_contacts"] == 0, ob
    return ob


def _all_converged(result):
    assert result.completed, [(t.name, t.time, t.stuck) for t in result.transitions]
    for t in result.transitions:
        assert t.time is not None and not t.stuck, (t.name, t.time)


@pytest.mark.slow
def test_full_loop_through_a_pillar_and_past_a_wall(epuck, pillar_show):
    result = run_full(epuck, pillar_show, 6, SimOptions(seed=1), endpoint=loopback_endpoint())
    _all_converged(result)
    ob = _no_touching(result)
    assert ob["min_obstacle_clearance"] > 0.0
    assert result.min_separation > 0.0
    assert result.extra["lockstep"]["missed"] == 0
    obstacles = result.trace["obstacles"]
    assert obstacles.dtype == object and [p.shape for p in obstacles] == [(4, 2), (2, 2)]
    # the second step is behind the wall: every robot went round one of its ends
    last = result.trace["pose"][-1]
    assert np.all(last[:, 0] > 0.45)


@pytest.mark.slow
def test_full_loop_fail_frees_the_dead_robots_goal(epuck, tmp_path):
    # the last step holds 8 s: the failure and its detection fall inside a step whatever
    # the machine's load (a show that had finished would have no goals to free)
    path = tmp_path / "pillar_wall_hold.toml"
    path.write_text("hold = 8".join(PILLAR_AND_WALL.rsplit("hold = 1", 1)))
    show = load_show(path, robots=6)
    assert show.show.steps[-1].hold == 8.0
    t_fail, dead = 4.0, 3
    options = SimOptions(seed=1, fail=((t_fail, (dead,)),))
    result = run_full(epuck, show, 6, options, endpoint=loopback_endpoint())
    _all_converged(result)
    _no_touching(result)
    tr = result.trace
    row = int(np.flatnonzero(tr["id"] == dead)[0])
    after = tr["t"] >= t_fail
    freed = np.isnan(tr["goal"][:, row, 0]) & after
    latency = float(tr["t"][np.argmax(freed)] - t_fail)
    assert freed.any() and latency <= 2.0, latency
    # once freed it stays freed (the simulated robot never works again)
    first = int(np.argmax(freed))
    assert np.isnan(tr["goal"][first:, row]).all()
    # the survivors keep their goals to the end of the show (the trace may run a tick past it)
    others = np.delete(np.arange(tr["id"].shape[0]), row)
    in_show = np.flatnonzero(np.isfinite(tr["goal"][:, others, 0]).any(axis=1))
    assert in_show[-1] > first
    assert np.isfinite(tr["goal"][in_show[-1], others]).all()


@pytest.mark.parametrize("radius", [0.08])
def test_ideal_loop_intruder_crosses_a_formation_untouched(epuck, tmp_path, radius):
    path = tmp_path / "hold.toml"
    path.write_text(HOLD)
    show = load_show(path, robots=6)
    # 1.5 m in 15 s: 0.1 m/s, straight through the formation once it has formed
    walk = Intruder(10.0, 25.0, (-0.75, 0.02), (0.75, 0.02), radius)
    result = run_ideal(epuck, show, 6, SimOptions(seed=2, intruders=(walk,), duration=30.0))
    ob = _no_touching(result)
    assert ob["min_intruder_clearance"] > 0.0, ob
    tr = result.trace["intruder"]
    assert tr.shape == (result.trace["t"].shape[0], 1, 3)
    seen = np.isfinite(tr[:, 0, 0])
    assert seen.any() and not seen.all()
    # it really went through where the robots stood
    assert np.nanmin(np.abs(tr[:, 0, 0])) < 0.01


@pytest.mark.slow
def test_full_loop_intruder_crosses_a_formation_untouched(epuck, tmp_path):
    """The same crossing in the full loop: the simulator publishes the intruder on the
    obstacles key (as motion capture would) and draws it dark in the camera frames, where it
    hides the LEDs it covers; the planner node avoids it beside the tracker's own disks."""
    path = tmp_path / "hold.toml"
    path.write_text(HOLD)
    show = load_show(path, robots=6)
    walk = Intruder(10.0, 25.0, (-0.75, 0.02), (0.75, 0.02), 0.08)
    options = SimOptions(seed=2, intruders=(walk,), duration=30.0)
    result = run_full(epuck, show, 6, options, endpoint=loopback_endpoint())
    ob = _no_touching(result)
    assert ob["min_intruder_clearance"] > 0.0, ob
    assert result.extra["safety"]["obstacle_ticks"] > 0  # the planner node had the intruder
    tr = result.trace["intruder"]
    assert np.nanmin(np.abs(tr[:, 0, 0])) < 0.01  # it went through where the robots stood
