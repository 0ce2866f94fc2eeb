"""Well-formed lies on an open bus (issue 19): an outside process sends messages with the
right layout and values no honest sender sends -- clock ticks far ahead and times of 1e300 or
-5 s, a show state "stopped" from a session that is not the planner's, a forged "step started"
while the operator's stop holds, random poses -- against a running simulation (6 robots, the
paper show, plain TCP on loopback). Each is refused, counted, logged once, and the run
finishes. One run serves every test of the module."""

from __future__ import annotations

import logging
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from swarmstage.backends.sim import run_sim
from swarmstage.bus import loopback_endpoint
from swarmstage.shows import load_show
from swarmstage.simulation import SimOptions
from swarmstage.stack import Stack
from tests.swarmstage.security.outsiders import Collect, ask_show, reports

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[2]
LIAR = HERE / "liar.py"
N = 6
STOP_TICK, NEXT_TICK = 200, 250


@pytest.fixture(scope="module")
def lied_to(epuck):
    show = load_show("paper", robots=N)
    stack = Stack.for_sim(epuck, show, N, seed=6, endpoint=loopback_endpoint())
    arena = stack.keys.arena
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    procs: dict[str, subprocess.Popen] = {}
    seen: dict = {}
    operator: dict = {}

    def lie(mode: str, seconds: float = 5.0) -> None:
        args = [sys.executable, str(LIAR), mode, stack.endpoint, arena, str(seconds)]
        procs[mode] = subprocess.Popen(args, stdout=subprocess.PIPE, text=True, env=env)

    def hook(ctx, tick: int, t: float) -> None:
        radio, planner = ctx.run.core("radio"), ctx.run.core("planner")
        seen["radio"], seen["planner"] = radio, planner
        if tick == 20:
            lie("clock")
        elif tick == 80:
            lie("poses")
        elif tick == 140:
            lie("stopped")
        elif tick == STOP_TICK - 1:
            seen["halts_before_stop"] = radio.gate.halts
            seen["state_halts_before_stop"] = radio.tap.state_halts
        elif tick == STOP_TICK:
            ask_show(operator, ctx.sim.node.session, stack.keys.show, "stop", t)
            lie("started")
        elif tick == NEXT_TICK - 1:
            seen["closed_before_next"] = radio.gate.closed
            seen["state_releases_before_next"] = radio.tap.state_releases
        elif tick == NEXT_TICK:
            ask_show(operator, ctx.sim.node.session, stack.keys.show, "next", t)

    collect = Collect()
    watched = [logging.getLogger("swarmstage.bus"), logging.getLogger("swarmstage.safety")]
    for lg in watched:
        lg.addHandler(collect)
    try:
        result = run_sim(stack, SimOptions(seed=6), on_tick=hook)
    finally:
        for lg in watched:
            lg.removeHandler(collect)
        reported = reports(procs)
    return {"result": result, "reports": reported, "log": collect.lines, "seen": seen,
            "operator": operator}  # fmt: skip


def _logged(log: list[str], text: str) -> int:
    return sum(text in line for line in log)


def test_a_forged_clock_is_refused_and_the_lockstep_goes_on(lied_to):
    assert lied_to["reports"]["clock"]["sent"] > 50
    counts = lied_to["seen"]["planner"].gate.guard.refused.counts
    assert counts["a clock jumping ahead"] > 50
    assert counts["a clock time no clock has"] > 100  # 1e300 and -5 s
    log = lied_to["log"]
    assert _logged(log, "planner: clock: refused a clock jumping ahead") == 1
    assert _logged(log, "planner: clock: refused a clock time no clock has") == 1
    lock = lied_to["result"].extra["lockstep"]
    assert lock["missed"] <= 2, lock


def test_forged_poses_are_refused(lied_to):
    assert lied_to["reports"]["poses"]["sent"] > 50
    counts = lied_to["seen"]["planner"].pose_guard.refused.counts
    assert sum(counts.values()) > 50, counts
    assert _logged(lied_to["log"], "planner: poses: refused poses") >= 1
    assert all(_logged(lied_to["log"], f"planner: poses: refused {k}:") == 1 for k in counts)


def test_a_forged_stopped_state_halts_nothing(lied_to):
    assert lied_to["reports"]["stopped"]["sent"] > 50
    seen = lied_to["seen"]
    assert seen["halts_before_stop"] == 0 and seen["state_halts_before_stop"] == 0
    assert seen["radio"].tap.foreign_states > 100  # the stopped and the started ones
    assert _logged(lied_to["log"], "stop tap: refused a show state from session") == 1


def _displacement_per_tick(trace, t0: float, t1: float) -> float:
    sel = (trace["t"] >= t0) & (trace["t"] <= t1)
    pose = trace["pose"][sel][:, :, :2]
    return float(np.max(np.linalg.norm(np.diff(pose, axis=0), axis=2)))


def test_a_forged_step_start_does_not_release_the_operators_stop(lied_to):
    assert lied_to["reports"]["started"]["sent"] > 50
    seen, op = lied_to["seen"], lied_to["operator"]
    assert op["stop"].ok and op["next"].ok
    assert seen["closed_before_next"] is True and seen["state_releases_before_next"] == 0
    trace = lied_to["result"].trace
    assert _displacement_per_tick(trace, op["stop_t"] + 0.1, op["next_t"]) < 2e-4


def test_the_run_finishes_despite_the_lies(lied_to):
    result = lied_to["result"]
    assert result.contacts == 0 and result.wheel_limit_breaches == 0
    assert result.completed, [(t.name, t.time, t.stuck) for t in result.transitions]
