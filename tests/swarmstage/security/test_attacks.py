"""Attacks on the secured bus, the way an attacker on the lab network would try them (issue
19): a simulated run over mutual TLS (6 robots, the paper show, real zenoh, real TLS, the
firmware emulators behind a pty) while attacker processes of their own try to join without a
certificate, with another CA's, with an expired one, and with lab certificates of roles that
may not do what they try. Each test checks what one attack got and that nothing the stack
did changed; the last ones check the operator's stop over mTLS and that the show ran to its
end. One run serves every test of the module (a full show is minutes of wall time)."""

from __future__ import annotations

import datetime as dt
import logging
import os
import subprocess
import sys
import threading
from pathlib import Path

import numpy as np
import pytest

from swarmstage.backends.sim import run_sim
from swarmstage.bus import free_port, open_session, tls_endpoint
from swarmstage.security.certs import init_ca, issue
from swarmstage.shows import load_show
from swarmstage.simulation import SimOptions
from swarmstage.stack import Stack
from tests.swarmstage.security.outsiders import Collect, ask_show, reports

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[2]
ATTACKER = HERE / "attacker.py"
N = 6
STOP_TICK, NEXT_TICK = 200, 230
VIEWER_MARKER = "<!-- outside-client-viewer -->"


def viewer_example() -> str:
    """The ```python block after the viewer marker of docs/bus.md."""
    lines = (ROOT / "docs" / "bus.md").read_text(encoding="utf-8").splitlines()
    start = lines.index(VIEWER_MARKER)
    begin = next(i for i in range(start + 1, len(lines)) if lines[i].strip() == "```python")
    end = next(i for i in range(begin + 1, len(lines)) if lines[i].strip() == "```")
    return "\n".join(lines[begin + 1 : end]) + "\n"


@pytest.fixture(scope="module")
def attacked(epuck, tmp_path_factory):
    tmp = tmp_path_factory.mktemp("attacks")
    lab, other = tmp / "lab", tmp / "other"
    init_ca(lab)
    init_ca(other, roles=("operator",))  # another CA; its certificate claims CN operator
    issue(lab, "operator", "old", not_before=dt.datetime(2024, 1, 1, tzinfo=dt.UTC), days=30)
    port = free_port()
    show = load_show("paper", robots=N)
    stack = Stack.for_sim(epuck, show, N, seed=5, endpoint=f"tcp/127.0.0.1:{port}")
    stack = stack.secured(str(lab))
    tls = tls_endpoint(stack.endpoint)
    arena = stack.keys.arena
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    procs: dict[str, subprocess.Popen] = {}

    def attack(name: str, mode: str, certs: str, cn: str, seconds: float, endpoint=tls) -> None:
        args = [sys.executable, str(ATTACKER), mode, endpoint, certs, cn, arena, str(seconds)]
        procs[name] = subprocess.Popen(args, stdout=subprocess.PIPE, text=True, env=env)

    # the docs' viewer client, unchanged, with the lab's viewer certificate in certs/
    client_dir = tmp / "client"
    (client_dir / "certs").mkdir(parents=True)
    for f in ("ca.pem", "viewer.pem", "viewer-key.pem"):
        (client_dir / "certs" / f).write_bytes((lab / f).read_bytes())
    (client_dir / "client.py").write_text(viewer_example())
    viewer_rows: list[list[str]] = []

    def viewer_client() -> None:
        p = procs["viewer-client"] = subprocess.Popen(
            [sys.executable, "client.py"],
            cwd=client_dir,
            env={**{k: v for k, v in os.environ.items() if k != "PYTHONPATH"},
                 "SWARMSTAGE_ENDPOINT": tls},
            stdout=subprocess.PIPE,
            text=True,
        )  # fmt: skip
        for line in p.stdout:
            viewer_rows.append(line.split())
            if len(viewer_rows) >= 60:
                break
        p.kill()

    seen: dict = {"wheels": [], "alive": set()}
    operator: dict = {}
    m = epuck.max_wheel_steps

    def hook(ctx, tick: int, t: float) -> None:
        radio = ctx.run.core("radio")
        seen["radio"] = radio
        seen["wheels"].append(ctx.sim.bank.wheel_steps(stack.addresses.tolist()).copy())
        if ctx.sim.alive is not None:
            seen["alive"] |= set(ctx.sim.alive.alive)
        if tick == 10:
            attack("plain", "open", "-", "-", 1.0, endpoint=f"tcp/127.0.0.1:{port}")
            attack("other-ca", "open", str(other), "operator", 1.0)
            attack("expired", "open", str(lab), "operator.old", 1.0)
            threading.Thread(target=viewer_client, daemon=True).start()
        elif tick == 40:
            attack("viewer", "drive", str(lab), "viewer", 3.0)
        elif tick == 90:
            attack("tracker", "drive", str(lab), "tracker", 3.0)
        elif tick == 140:
            attack("impostor", "impostor", str(lab), "planner", 3.0)
        elif tick == STOP_TICK - 1:
            seen["tap_stops_before"] = radio.tap.stops
            seen["halts_before"] = radio.gate.halts
            seen["foreign_states_before"] = radio.tap.foreign_states
        elif tick == STOP_TICK:
            cm = open_session(stack.bus, "connect", tls, identity="operator")
            operator["cm"], operator["session"] = cm, cm.__enter__()
            ask_show(operator, operator["session"], stack.keys.show, "stop", t)
        elif tick == NEXT_TICK:
            ask_show(operator, operator["session"], stack.keys.show, "next", t)

    collect = Collect()
    watched = logging.getLogger("swarmstage.bus")
    watched.addHandler(collect)
    watched.setLevel(logging.INFO)
    try:
        result = run_sim(stack, SimOptions(seed=5), on_tick=hook)
    finally:
        watched.removeHandler(collect)
        if "cm" in operator:
            operator["cm"].__exit__(None, None, None)
        reported = reports(procs, skip=("viewer-client",))
    return {
        "result": result,
        "reports": reported,
        "log": collect.lines,
        "seen": seen,
        "operator": operator,
        "viewer_rows": viewer_rows,
        "max_wheel": m,
        "arena": arena,
    }


def _refusals(log: list[str], cn: str, verb: str, key: str) -> list[str]:
    return [
        line
        for line in log
        if line.startswith(f"bus: refused {cn} ") and f": {verb} on {key} " in line
    ]


def _no_forged_wheels(attacked) -> None:
    """No robot's firmware ever received the forged command (spin at full wheel speed, v 0,
    w 4 rad/s, for every robot), and the radio never sent the forged tick."""
    m = attacked["max_wheel"]
    wheels = np.array(attacked["seen"]["wheels"])  # (T, n, 2) left, right wheel steps/s
    spinning = np.all((wheels[:, :, 0] == -m) & (wheels[:, :, 1] == m), axis=1)
    assert not spinning.any()
    radio = attacked["seen"]["radio"]
    assert 999_999 not in radio.radio.sent_at
    assert radio.radio.unknown_ids == 0
    extra = attacked["result"].extra
    # every SSR1 frame the firmware received was one of the radio's: a tick (one frame for 6
    # robots), a halt of the stop, the all-stop on the way out
    assert extra["firmware_frames"] <= radio.radio.ticks + radio.gate.halts + 3 + 2


def test_plain_tcp_client_is_refused(attacked):
    r = attacked["reports"]["plain"]
    assert r["opened"] is False
    assert any(line.startswith("bus: refused a TLS connection") for line in attacked["log"])


def test_another_cas_certificate_claiming_operator_is_refused(attacked):
    r = attacked["reports"]["other-ca"]
    assert r["opened"] is False and r["cn"] == "operator"
    assert not _refusals(
        attacked["log"], "operator", "Query", f"swarmstage/{attacked['arena']}/show"
    )


def test_an_expired_lab_certificate_is_refused(attacked):
    assert attacked["reports"]["expired"]["opened"] is False


def test_a_viewer_cannot_drive_the_robots_or_stop_the_show(attacked):
    r = attacked["reports"]["viewer"]
    assert r["opened"] is True and r["puts"] > 50
    assert r["stop_replies"] == 0  # nobody answered its stop: it never reached the planner
    seen = attacked["seen"]
    assert seen["tap_stops_before"] == 0 and seen["halts_before"] == 0  # the radio's tap neither
    _no_forged_wheels(attacked)
    key = f"swarmstage/{attacked['arena']}"
    # zenoh's writer-side filtering: once a client knows no one may receive cmd from it (its
    # ACL row forwards it no subscriber there), its puts never leave its process. Only those
    # sent in the first milliseconds reach the hub, and so the log, and only on some runs.
    # The show "stop" queries are decided on every attempt: logged, once.
    assert len(_refusals(attacked["log"], "viewer", "Put", f"{key}/cmd")) <= 1  # never per put
    assert len(_refusals(attacked["log"], "viewer", "Query", f"{key}/show")) == 1


def test_a_tracker_cannot_drive_the_robots(attacked):
    r = attacked["reports"]["tracker"]
    assert r["opened"] is True and r["puts"] > 50
    _no_forged_wheels(attacked)
    key = f"swarmstage/{attacked['arena']}"
    # (the viewer's test says why a Put refusal is logged on some runs only; the reading of
    # zenoh's log itself is tested line by line in test_refusals.py)
    assert len(_refusals(attacked["log"], "tracker", "Put", f"{key}/cmd")) <= 1
    assert len(_refusals(attacked["log"], "tracker", "Query", f"{key}/show")) == 1


def test_a_planner_certificate_claiming_to_be_the_radio_gets_nothing(attacked):
    r = attacked["reports"]["impostor"]
    assert r["opened"] is True
    assert r["received"] == {"cmd": 0, "show/state": 0}
    assert "radio.spare" not in attacked["seen"]["alive"]  # its token never reached the run
    key = f"swarmstage/{attacked['arena']}"
    assert _refusals(attacked["log"], "planner", "Declare Subscriber", f"{key}/cmd")
    assert _refusals(attacked["log"], "planner", "Liveliness Token", f"{key}/alive/radio.spare")


def test_the_viewer_client_of_the_docs_reads_the_poses(attacked):
    rows = attacked["viewer_rows"]
    assert len(rows) >= 60
    ids = {int(r[1]) for r in rows}
    assert ids == set(range(1, N + 1))
    xy = np.array([[float(r[2]), float(r[3])] for r in rows])
    assert np.all(np.abs(xy) < 0.8)


def _displacement_per_tick(trace, t0: float, t1: float) -> float:
    sel = (trace["t"] >= t0) & (trace["t"] <= t1)
    pose = trace["pose"][sel][:, :, :2]
    return float(np.max(np.linalg.norm(np.diff(pose, axis=0), axis=2)))


def test_the_operators_stop_over_mtls_halts_every_robot_within_one_tick(attacked):
    op = attacked["operator"]
    assert op["stop"].ok and op["stop"].state == "stopped"
    assert op["next"].ok and op["next"].state == "moving"
    trace = attacked["result"].trace
    stop, nxt = op["stop_t"], op["next_t"]
    after = (trace["t"] >= stop) & (trace["t"] < nxt)
    assert np.all(trace["cmd"][after] == 0.0)
    assert _displacement_per_tick(trace, stop + 0.1, nxt) < 2e-4
    assert _displacement_per_tick(trace, stop - 1.0, stop) > 1e-3
    assert attacked["seen"]["radio"].tap.stops >= 1


def test_the_show_ran_to_its_end_over_mtls(attacked):
    result = attacked["result"]
    assert result.contacts == 0 and result.wheel_limit_breaches == 0
    assert result.completed, [(t.name, t.time, t.stuck) for t in result.transitions]
    assert all(t.time is not None and not t.stuck for t in result.transitions)
    assert result.extra["firmware_rejected"] == 0
    # the honest show states were all the planner's: none refused by the radio's tap
    assert attacked["seen"]["foreign_states_before"] == 0
