"""The planner node on a real (loopback) zenoh session: lost robots become static obstacles (and
lose their goal after 1 s), operator requests, the state file."""

from __future__ import annotations

import json
import threading
import time

import numpy as np
import pytest

from planner import patterns as P
from planner.show import Show, Step
from swarmstage.bus import keys, loopback_endpoint, open_session
from swarmstage.config import load_bus
from swarmstage.messages import PosesMsg, ShowReply, ShowRequest
from swarmstage.node import Node
from swarmstage.nodes.planner_node import PlannerNode

IDS = np.arange(1, 5)


def _show():
    d = P.disk((0.0, 0.0), 0.3, (255, 0, 0))
    return Show("unit", 4, (Step("a", 1.0, (d,)), Step("b", 1.0, (d,))))


def _poses(valid, locked=None, frame=1, stamp=0.1):
    xy = np.array([[-0.5, 0.0, 0.0], [0.5, 0.0, np.pi], [0.0, 0.5, 0.0], [0.0, -0.5, 0.0]])
    n = len(IDS)
    return PosesMsg(
        frame,
        stamp,
        IDS,
        xy,
        np.zeros(n),
        np.asarray(valid, bool),
        np.ones(n, bool) if locked is None else np.asarray(locked, bool),
    )


@pytest.fixture
def node():
    with open_session(load_bus(), "listen", loopback_endpoint()) as session:
        n = Node("planner", session, keys("unit"))
        yield n
        n.close()


def test_lost_robot_is_a_static_obstacle_until_seen_again(node, epuck, tmp_path):
    p = PlannerNode(
        node, epuck, IDS, show=_show(), lockstep=False, state_path=tmp_path / "state.json"
    )
    p.on_poses(_poses([True, True, True, True]))
    cmds = p.step(0, 0.1)
    assert p.runner.state == "moving" and np.all(cmds.goal_index >= 0)
    assert json.loads((tmp_path / "state.json").read_text()) == {
        "show": "unit",
        "step": 0,
        "state": "moving",
    }
    # robot 2 lost (coasted too long), last detected at 0.1 s: it keeps its goal, stopped,
    # while it has been lost for at most 1 s (docs/architecture.md section 13)
    goal = cmds.goal_index.copy()
    p.on_poses(_poses([True, False, True, True], frame=2, stamp=0.2))
    cmds = p.step(1, 0.2)
    assert cmds.goal_index[1] == goal[1] and cmds.v[1] == 0.0 and cmds.w[1] == 0.0
    assert p.planner.goals.positions.shape[0] == 4 and p.planner.active[1]
    # lost for more than 1 s: no goal, no motion, goals remade for the three others
    p.on_poses(_poses([True, False, True, True], frame=3, stamp=1.2))
    cmds = p.step(2, 1.2)
    assert cmds.goal_index[1] == -1 and cmds.v[1] == 0.0 and cmds.w[1] == 0.0
    assert p.planner.goals.positions.shape[0] == 3
    assert not p.planner.active[1]
    # seen again: back in the pattern
    p.on_poses(_poses([True, True, True, True], frame=4, stamp=1.3))
    cmds = p.step(3, 1.3)
    assert np.all(cmds.goal_index >= 0) and p.planner.goals.positions.shape[0] == 4


def test_unlocked_rows_and_unknown_ids_are_not_used(node, epuck):
    p = PlannerNode(node, epuck, IDS, show=_show(), lockstep=False, start_timeout=100.0)
    p.on_poses(_poses([True] * 4, locked=[True, True, True, False]))
    assert np.isnan(p.poses[3]).all()  # never locked: no pose at all
    cmds = p.step(0, 0.1)
    assert p.runner.state == "idle"  # waits for every ID before starting the show
    assert np.all(cmds.v == 0.0)
    msg = PosesMsg(
        2, 0.2, np.array([1, 99]), np.zeros((2, 3)), np.zeros(2), np.ones(2, bool), np.ones(2, bool)
    )
    p.on_poses(msg)
    assert p.unknown_ids == 1


def test_show_requests(node, epuck):
    p = PlannerNode(node, epuck, IDS, show=_show(), lockstep=False)
    p.on_poses(_poses([True] * 4))
    p.step(0, 0.1)
    reply = p.on_show_request(ShowRequest("goto", step=1))
    assert reply.ok and reply.step == 1 and reply.step_name == "b"
    reply = p.on_show_request(ShowRequest("goto", step=7))
    assert not reply.ok and "no step 7" in reply.message
    reply = p.on_show_request(ShowRequest("stop"))
    assert reply.ok and reply.state == "stopped"
    cmds = p.step(1, 0.2)
    assert np.all(cmds.v == 0.0) and np.all(cmds.w == 0.0)
    reply = p.on_show_request(ShowRequest("load", text="x"))
    assert not reply.ok and "cannot load" in reply.message
    reply = p.on_show_request(ShowRequest("status"))
    assert reply.ok and reply.show == "unit" and reply.steps == 2


def test_step_timeout_and_show_state_on_the_bus(node, epuck):
    """The show runner's timeout (factor x bound + pad) moves the show on; every change goes
    out on show/state with its reason."""
    got: list[ShowReply] = []
    sub = node.session.declare_subscriber(
        node.keys.show_state, lambda s: got.append(ShowReply.decode(s.payload.to_bytes()))
    )
    p = PlannerNode(node, epuck, IDS, show=_show(), lockstep=False, step_timeout=(0.0, 0.5))
    assert node.wait_matched(node.keys.show_state, 5.0)
    p.on_poses(_poses([True] * 4))
    p.step(0, 0.1)  # starts the show: step a
    p.step(1, 0.4)
    p.step(2, 0.7)  # 0.6 s into step a, never converged (nobody moved): timed out
    assert p.runner.step == 1 and p.runner.timed_out == [0]
    p.on_show_request(ShowRequest("stop"))
    deadline = time.monotonic() + 5.0
    while len(got) < 3 and time.monotonic() < deadline:
        time.sleep(0.01)
    sub.undeclare()
    assert [(r.message, r.state, r.step, r.step_name) for r in got] == [
        ("start", "moving", 0, "a"),
        ("timeout", "moving", 1, "b"),
        ("stop", "stopped", 1, "b"),
    ]


def test_wall_clock_ticks_stop_every_robot_on_stale_poses(node, epuck):
    p = PlannerNode(node, epuck, IDS, show=_show(), lockstep=False, pose_timeout=0.2)
    # poses stamped 0.3 s ahead: fresh for the first ticks, stale 0.5 s in (never renewed)
    p.on_poses(_poses([True] * 4, stamp=time.monotonic() + 0.3))
    stop = threading.Event()
    timer = threading.Timer(1.0, stop.set)
    timer.start()
    ticks = p.run_wall_clock(stop)
    assert 1 <= p.stale_ticks < ticks
    assert not p.valid.any()
