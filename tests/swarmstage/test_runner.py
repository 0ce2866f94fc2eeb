"""The runner: the run's listening session (an endpoint in use named), node threads whose
failure is reported, a node process (`swarmstage node`) waited for by its ready token and
ended by the shutdown, a node process that dies before it is ready."""

from __future__ import annotations

import socket

import pytest

from swarmstage.bus import BusError, loopback_endpoint
from swarmstage.lab_config import load_lab
from swarmstage.runner import Run
from swarmstage.shows import load_show
from swarmstage.stack import Stack
from tests.swarmstage.recordings import fleet_on_a_ring


@pytest.fixture
def sim_stack(epuck):
    return Stack.for_sim(epuck, load_show("paper", robots=4), 4, endpoint=loopback_endpoint())


def test_an_endpoint_in_use_is_named(sim_stack):
    with socket.socket() as held:
        held.bind(("127.0.0.1", 0))
        held.listen()
        sim_stack.endpoint = f"tcp/127.0.0.1:{held.getsockname()[1]}"
        with pytest.raises(BusError, match=f"endpoint {sim_stack.endpoint} is already in use"):
            Run(sim_stack).open()
    run = Run(sim_stack)
    run.open()  # free again
    try:
        with pytest.raises(BusError, match="already in use"):
            Run(sim_stack).open()  # a second run on the same endpoint
    finally:
        run.shutdown()


def test_a_node_that_fails_to_build_is_reported(sim_stack):
    run = Run(sim_stack)
    run.open()
    try:
        t = run.start("camera")  # a simulated stack has no camera device: the sim renders
        with pytest.raises(RuntimeError, match="node camera did not start: .*needs a lab config"):
            run.wait_ready(30.0)
        assert t.done.is_set() and run.failure().startswith("node camera stopped")
    finally:
        run.shutdown("test")
    assert run.stats.shutdown_reason == "test" and run.session is None


def test_a_node_process_is_waited_for_and_ended(sim_stack, tmp_path):
    run = Run(sim_stack, log_dir=tmp_path)
    run.open()
    try:
        proc = run.spawn("planner")
        run.wait_ready(180.0)  # its alive/planner.ready token
        assert proc.poll() is None and run.failure() is None
    finally:
        run.shutdown("test")
    assert run.stats.stop_reply == "stopped"  # the planner answered the shutdown's stop
    assert proc.returncode is not None
    assert "swarmstage node planner: ready" in (tmp_path / "planner.log").read_text()


def test_a_node_process_that_dies_before_it_is_ready(tmp_path):
    rec = fleet_on_a_ring(tmp_path / "rec", 2)
    lab = tmp_path / "lab.toml"
    lab.write_text(
        f'[lab]\nshow = "paper"\n[camera]\nsource = "{rec}"\n[radio]\nport = "loop://"\n'
    )
    stack = Stack.for_lab(load_lab(lab), endpoint=loopback_endpoint())
    lab.unlink()  # the node process cannot load the run's config
    run = Run(stack, log_dir=tmp_path)
    run.open()
    try:
        run.spawn("tracker")
        with pytest.raises(
            RuntimeError, match=r"node tracker \(process \d+\) exited with status 2"
        ):
            run.wait_ready(180.0)
    finally:
        run.shutdown("test")
    assert "lab.toml" in (tmp_path / "tracker.log").read_text()
