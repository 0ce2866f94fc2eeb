"""Intruders (``--intruder T0:T1:X0,Y0:X1,Y1:R``), the referee's obstacle counts and the simulated
camera's dark obstacles (docs/architecture.md section 13)."""

from __future__ import annotations

import numpy as np
import pytest

from simrobots.intruders import Intruder, Intruders, ObstacleReferee
from simrobots.world import World


def test_parse_and_motion():
    it = Intruder.parse("2:12:-0.5,0:0.5,0:0.1")
    assert (it.t0, it.t1, it.start, it.end, it.radius) == (2.0, 12.0, (-0.5, 0.0), (0.5, 0.0), 0.1)
    np.testing.assert_allclose(it.velocity, [0.1, 0.0])
    many = Intruders([it, Intruder.parse("0:4:0,-0.6:0,0.6:0.05")])
    idx, pos, vel, rad = many.at(3.0)
    assert idx.tolist() == [0, 1]
    np.testing.assert_allclose(pos, [[-0.4, 0.0], [0.0, 0.3]])
    np.testing.assert_allclose(vel, [[0.1, 0.0], [0.0, 0.3]])
    assert many.at(13.0)[0].size == 0
    tr = many.trace(np.array([0.0, 3.0, 13.0]))
    assert tr.shape == (3, 2, 3)
    assert np.isnan(tr[0, 0]).all() and np.isnan(tr[2]).all()
    np.testing.assert_allclose(tr[1, 0], [-0.4, 0.0, 0.1])


@pytest.mark.parametrize(
    ("text", "problem"),
    [
        ("1:2:0,0:1,1", "5 fields"),
        ("1:2:0,0:1,1:x", "must be a number"),
        ("1:2:0:1,1:0.1", "two numbers each"),
        ("3:2:0,0:1,1:0.1", "T0 < T1"),
        ("1:2:0,0:1,1:0", "R > 0"),
        ("-1:2:0,0:1,1:0.1", "0 <= T0"),
    ],
)
def test_parse_errors(text, problem):
    with pytest.raises(ValueError, match=problem):
        Intruder.parse(text)


def test_cli_refuses_a_bad_intruder(capsys):
    from swarmstage.cli import main

    with pytest.raises(SystemExit) as e:
        main(["sim", "--intruder", "1:2:0,0:1,1"])
    assert e.value.code == 2
    err = capsys.readouterr().err
    assert "--intruder" in err and "T0:T1:X0,Y0:X1,Y1:R" in err and "5 fields" in err


def test_referee_counts_robots_touching_obstacles_and_intruders(epuck):
    box = np.array([[0.2, -0.1], [0.4, -0.1], [0.4, 0.1], [0.2, 0.1]])
    crossing = Intruders([Intruder(0.0, 2.0, (-0.2, -0.5), (-0.2, 0.5), 0.05)])
    world = World(epuck, np.array([[0.0, 0.0, 0.0], [-0.2, 0.0, 0.0]]))
    ref = ObstacleReferee([box], crossing)
    world.watch_obstacles(ref)
    world.set_command(np.array([0.1, 0.0]), np.zeros(2))  # robot 0 drives into the box
    world.advance(2.0)
    assert ref.obstacle_contacts == 1  # one new touching pair, however long it lasts
    assert ref.min_obstacle_clearance < 0
    assert ref.intruder_contacts == 1  # the intruder walks over robot 1
    assert ref.min_intruder_clearance < -0.05


def test_camera_draws_obstacles_and_intruders_dark_hiding_leds(epuck):
    from simrobots.camera import SimCamera
    from swarmstage.config import load_arena
    from swarmstage.stack import fleet_for
    from tracker.camera_model import CameraModel

    arena = load_arena()
    fleet = fleet_for(2)
    cam = SimCamera.from_config(arena.camera, fleet, seed=0, background=40.0, noise_sigma=0.0)
    poses = np.array([[-0.4, 0.0, 0.0], [0.4, 0.0, 0.0]])
    before = cam.render(poses, 0.0).astype(int)
    box = np.array([[-0.1, -0.1], [0.1, -0.1], [0.1, 0.1], [-0.1, 0.1]])
    cam.set_scene([box], Intruders([Intruder(0.0, 10.0, (0.4, 0.0), (0.4, 0.0), 0.08)]))
    after = cam.render(poses, 0.0).astype(int)
    model = CameraModel(arena.camera)
    u, v = (
        np.rint(model.arena_to_pixels(np.array([[0.0, 0.0], [0.4, 0.0], [-0.4, 0.0]])))
        .astype(int)
        .T
    )
    assert before[v[0], u[0]] == 40 and after[v[0], u[0]] == 0  # the pillar is dark
    # the intruder stands on robot 1: its LEDs are gone, robot 0's are not
    near1 = (slice(v[1] - 30, v[1] + 30), slice(u[1] - 30, u[1] + 30))
    near0 = (slice(v[2] - 30, v[2] + 30), slice(u[2] - 30, u[2] + 30))
    assert before[near1].max() > 200 and after[near1].max() == 0
    assert after[near0].max() > 200


def test_simulator_publishes_intruders_on_the_obstacles_key():
    """SimNode.publish_intruders on a real loopback session: SSOB with the intruders present
    at the world's time, positions and velocities as a motion-capture system reports them."""
    import time
    from types import SimpleNamespace

    from swarmstage.bus import keys, loopback_endpoint, open_session
    from swarmstage.config import load_bus
    from swarmstage.messages import ObstaclesMsg
    from swarmstage.node import Node
    from swarmstage.nodes.sim_node import SimNode

    walkers = Intruders(
        [Intruder.parse("2:12:-0.5,0:0.5,0:0.1"), Intruder.parse("5:6:0,0:0,1:0.2")]
    )
    with open_session(load_bus(), "listen", loopback_endpoint()) as session:
        k = keys("unit")
        sim = Node("sim", session, k)
        listener = Node("planner", session, k)
        got: list[ObstaclesMsg] = []
        listener.subscribe(k.obstacles, ObstaclesMsg, got.append)
        sim.advertise(k.obstacles)
        # the simulator's side of it: its node, its intruders, the world's clock
        side = SimpleNamespace(node=sim, intruders=walkers, world=SimpleNamespace(time=3.0))
        deadline = time.monotonic() + 10.0
        while not got and time.monotonic() < deadline:
            SimNode.publish_intruders(side)
            listener.spin_once(0.05)
        sim.close()
        listener.close()
    assert got, "no SSOB message arrived"
    msg = got[0]
    assert msg.stamp == 3.0 and msg.ids.tolist() == [0]  # the second is not there yet
    np.testing.assert_allclose(msg.positions, [[-0.4, 0.0]], atol=1e-6)
    np.testing.assert_allclose(msg.velocities, [[0.1, 0.0]], atol=1e-6)
    np.testing.assert_allclose(msg.radii, [0.1], atol=1e-6)


def test_an_intruder_walking_into_a_dead_robot_is_counted_apart(epuck):
    # An intruder does not react: walking into a robot stopped dead it touches it whatever the
    # planner does (campaign default seed 0 episode 6 failed on that alone). Those contacts are
    # counted apart; the intruder figures are of the robots that can move.
    crossing = Intruders([Intruder(0.0, 2.0, (-0.2, -0.5), (-0.2, 0.5), 0.05)])
    world = World(epuck, np.array([[0.3, 0.0, 0.0], [-0.2, 0.0, 0.0]]))
    world.fail([1])
    ref = ObstacleReferee([], crossing)
    world.watch_obstacles(ref)
    world.set_command(np.zeros(2), np.zeros(2))
    world.advance(2.0)
    assert ref.intruder_contacts == 0
    assert ref.intruder_contacts_dead == 1
    # robot 0, 0.5 m east of the intruder's line, is the one the clearance is of
    assert ref.min_intruder_clearance == pytest.approx(0.5 - 0.045 - 0.05, abs=1e-9)
    summary = ref.summary()
    assert summary["intruder_contacts"] == 0 and summary["intruder_contacts_dead"] == 1
