"""The campaign's perturbations (swarmstage.simulation): robots put down anywhere, right beside
another robot or beside a reflection, never touching a robot or a static obstacle; events
timed from a show step's start; the realistic camera's reflections in arena metres."""

from __future__ import annotations

import json

import numpy as np
import pytest

from simrobots.intruders import ObstacleReferee
from simrobots.world import World, random_free_poses
from swarmstage.campaign.episodes import congested_show
from swarmstage.ideal_loop import run_ideal
from swarmstage.simulation import (
    BESIDE_REFLECTION_GAP,
    BESIDE_ROBOT_GAP,
    Events,
    SimOptions,
    StepEvent,
    perturb,
)

HALF = np.array([0.75, 0.75])


def _world(epuck, n: int, seed: int = 0) -> World:
    rng = np.random.default_rng(seed)
    return World(epuck, random_free_poses(n, HALF, 0.2, rng, margin=epuck.diameter))


def _nearest_other(world: World, i: int) -> float:
    d = np.linalg.norm(world.positions - world.positions[i], axis=1)
    d[i] = np.inf
    return float(d.min())


def _robot_1_put_beside_robot_0(epuck, speeds: list[float], seed: int) -> World:
    """Two robots, 0 at the origin and 1 at (0.5, 0.5) m, both heading +x, driving forward at
    ``speeds`` (2,) m/s; robot 1 put down beside a robot (the only one there is, 0) with the
    random stream ``seed``: the world after."""
    world = World(epuck, np.array([[0.0, 0.0, 0.0], [0.5, 0.5, 0.0]]))
    world.set_command(np.array(speeds), np.zeros(2))
    rng = np.random.default_rng(seed)
    moved, used = perturb(
        world, 0.5, rng, HALF, epuck, np.array([False, True]), place="beside-robot"
    )
    assert used == "beside-robot" and moved.tolist() == [1]
    return world


@pytest.mark.parametrize("seed", range(5))
def test_beside_robot_puts_each_robot_down_right_beside_another(epuck, seed):
    world = _world(epuck, 12, seed)
    rng = np.random.default_rng(100 + seed)
    moved, used = perturb(world, 0.5, rng, HALF, epuck, np.ones(12, bool), place="beside-robot")
    assert used == "beside-robot" and moved.size == 6
    lo, hi = epuck.diameter + BESIDE_ROBOT_GAP[0], epuck.diameter + BESIDE_ROBOT_GAP[1]
    for i in moved:  # 5-30 mm from another robot's edge: touching none
        assert lo - 1e-9 <= _nearest_other(world, i) <= hi + 1e-9
    assert np.all(np.abs(world.positions[moved]) <= HALF - epuck.diameter + 1e-9)
    assert world.referee.contacts == 0


def test_beside_reflection_puts_robots_down_at_the_reflections(epuck):
    world = _world(epuck, 10)
    spots = np.array([[0.2, 0.1], [-0.3, -0.25], [0.4, -0.4]])
    moved, used = perturb(
        world,
        0.4,
        np.random.default_rng(3),
        HALF,
        epuck,
        np.ones(10, bool),
        place="beside-reflection",
        reflections=spots,
    )
    assert used == "beside-reflection" and moved.size == 4
    for i in moved:
        gap = np.linalg.norm(spots - world.positions[i], axis=1).min() - epuck.radius
        assert BESIDE_REFLECTION_GAP[0] - 1e-9 <= gap <= BESIDE_REFLECTION_GAP[1] + 1e-9
        assert _nearest_other(world, i) >= epuck.diameter + 0.005 - 1e-9
    # no reflection known (the ideal loop): anywhere, and said so
    world = _world(epuck, 10)
    _, used = perturb(
        world, 0.4, np.random.default_rng(3), HALF, epuck, np.ones(10, bool),
        place="beside-reflection",
    )  # fmt: skip
    assert used == "anywhere"


def test_robots_are_never_put_down_on_an_obstacle(epuck):
    # a wall of boxes over the left half of the arena
    box = np.array([[-0.75, -0.75], [0.0, -0.75], [0.0, 0.75], [-0.75, 0.75]])
    for place in ("anywhere", "beside-robot"):
        for seed in range(5):
            rng = np.random.default_rng(seed)
            # every robot on the right half, x in [0.1, 0.7]
            start = random_free_poses(8, np.array([0.3, 0.6]), 0.2, rng) + [0.4, 0.0, 0.0]
            world = World(epuck, start)
            world.watch_obstacles(ObstacleReferee([box]))
            moved, _ = perturb(world, 0.5, rng, HALF, epuck, np.ones(8, bool), place=place)
            assert np.all(world.positions[moved, 0] >= epuck.radius + 0.01 - 1e-9), place
            assert world.obstacle_referee.obstacle_contacts == 0


def test_step_events_are_timed_from_the_steps_start(epuck):
    options = SimOptions(
        step_events=(
            StepEvent(1, 0.5, "perturb", fraction=0.3, place="beside-robot"),
            StepEvent(1, 2.0, "fail", robots=(2,)),
        )
    )
    events = Events(options, np.arange(1, 5))
    events.at_step(0, 0.0)
    assert events.perturbs == [] and events.fails == []
    events.at_step(1, 3.0)
    assert events.perturbs == [(3.5, 0.3, "beside-robot")] and events.fails == [(5.0, (2,))]
    events.at_step(1, 4.0)  # a step is scheduled once
    assert len(events.perturbs) == 1 and len(events.fails) == 1
    with pytest.raises(ValueError, match="no robot with id 9"):
        Events(SimOptions(step_events=(StepEvent(0, 1.0, "fail", robots=(9,)),)), np.arange(1, 5))
    with pytest.raises(ValueError, match="place must be one of"):
        StepEvent(0, 1.0, "perturb", fraction=0.2, place="on-top")


def test_ideal_loop_applies_a_step_event_after_its_steps_start(epuck):
    show = congested_show("disk-to-ring", 5, 0.0, 0.0, seed=3)
    options = SimOptions(seed=3, step_events=(StepEvent(1, 1.0, "perturb", fraction=0.4),))
    result = run_ideal(epuck, show, 5, options)
    assert [r.kind for r in result.recoveries] == ["perturb"]
    assert len(result.recoveries[0].robots) == 2
    second = result.transitions[1].start
    # applied at the first tick at or after start + 1.0 s (10 Hz ticks)
    assert 1.0 - 1e-6 <= result.recoveries[0].time - second <= 1.1 + 1e-6
    assert result.contacts == 0 and result.completed


def test_the_realistic_cameras_reflections_in_arena_metres():
    from swarmstage.backends.sim import reflection_points, sim_camera
    from swarmstage.config import load_robot_type
    from swarmstage.stack import Stack

    show = congested_show("disk-to-ring", 6, 0.0, 0.0, seed=0)
    stack = Stack.for_sim(load_robot_type("epuck"), show, 6)
    realistic = sim_camera(stack, SimOptions(camera="realistic"))
    spots = reflection_points(realistic)
    assert spots.shape == (realistic._realistic.profile.hot_spots, 2) == (5, 2)
    assert np.all(np.abs(spots) <= show.arena.half_extent + 0.1)  # in the camera's view
    # back to pixels: the hot spots' centres (the renderer's model, to 0.01 px)
    uv = realistic.render_model.arena_to_pixels(spots)
    np.testing.assert_allclose(uv, realistic._realistic.hot_spot_centres, atol=0.01)
    assert reflection_points(sim_camera(stack, SimOptions(camera="ideal"))).shape == (0, 2)


def test_beside_a_moving_robot_is_never_in_its_way(epuck):
    """Put down beside a robot driving at 0.1 m/s along +x: 5-30 mm from its edge now, and
    the diameter + 5 mm from its path over the next BESIDE_CLEAR_AHEAD s (never in front)."""
    from swarmstage.simulation import BESIDE_CLEAR_AHEAD

    ahead = []
    for seed in range(20):
        world = _robot_1_put_beside_robot_0(epuck, [0.1, 0.0], seed)
        p = world.positions[1]
        end = 0.1 * BESIDE_CLEAR_AHEAD
        closest = np.array([np.clip(p[0], 0.0, end), 0.0])
        assert np.linalg.norm(p - closest) >= epuck.diameter + 0.005 - 1e-9
        assert np.linalg.norm(p) <= epuck.diameter + BESIDE_ROBOT_GAP[1] + 1e-9
        ahead.append(p[0])
    assert max(ahead) < epuck.diameter  # none straight ahead of it


def test_sim_place_puts_the_perturbed_robots_beside_others(tmp_path, epuck):
    """`swarmstage sim --perturb T:F --place beside-robot` (ideal loop): the robots moved at T
    stand 5-30 mm from another robot's edge in the trace's first pose after T."""
    from swarmstage.cli import main

    summary, trace = tmp_path / "s.json", tmp_path / "t.npz"
    code = main(
        ["sim", "--loop", "ideal", "--robots", "6", "--show", "paper", "--duration", "6",
         "--perturb", "3:0.5", "--place", "beside-robot", "--summary", str(summary),
         "--trace", str(trace), "--quiet"]
    )  # fmt: skip
    assert code == 1  # 6 s: the show is not over (not completed: exit status 1)
    rec = json.loads(summary.read_text())["recoveries"]
    assert [r["kind"] for r in rec] == ["perturb"] and len(rec[0]["robots"]) == 3
    data = np.load(trace)
    i = int(np.searchsorted(data["t"], rec[0]["time"] - 1e-9))
    pose = data["pose"][i]
    for rid in rec[0]["robots"]:
        j = int(np.flatnonzero(data["id"] == rid)[0])
        d = np.linalg.norm(pose[:, :2] - pose[j, :2], axis=1)
        d[j] = np.inf
        gap = d.min() - epuck.diameter
        assert BESIDE_ROBOT_GAP[0] - 1e-9 <= gap <= BESIDE_ROBOT_GAP[1] + 1e-9, gap


def test_a_robot_put_down_driving_is_not_headed_into_its_neighbour(epuck):
    """The moved robot keeps its last command (0.1 m/s) until the loop sees it: put down beside
    a robot at rest, its straight path over the next BESIDE_CLEAR_AHEAD s keeps the diameter
    + 5 mm from it."""
    from swarmstage.simulation import BESIDE_CLEAR_AHEAD

    for seed in range(20):
        world = _robot_1_put_beside_robot_0(epuck, [0.0, 0.1], seed)
        x, y, th = world.poses[1]
        path = np.array([x, y]) + np.outer(
            np.linspace(0, 0.1 * BESIDE_CLEAR_AHEAD, 50), [np.cos(th), np.sin(th)]
        )
        assert np.linalg.norm(path, axis=1).min() >= epuck.diameter + 0.005 - 1e-9
        assert np.hypot(x, y) <= epuck.diameter + BESIDE_ROBOT_GAP[1] + 1e-9
