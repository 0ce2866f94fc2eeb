"""`swarmstage sim` end to end: every output file of docs/architecture.md section 9."""

from __future__ import annotations

import json
import logging
import os
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from swarmstage.bus import loopback_endpoint
from swarmstage.cli import main
from tests.swarmstage.backends.test_sim_backend import rrd_rows


def test_sim_ideal_writes_trace_summary_plot_record(tmp_path, capsys):
    out = {k: tmp_path / f"run.{k}" for k in ("npz", "json", "png", "rrd")}
    code = main(
        [
            "sim",
            "--robots",
            "4",
            "--loop",
            "ideal",
            "--seed",
            "7",
            "--trace",
            str(out["npz"]),
            "--summary",
            str(out["json"]),
            "--plot",
            str(out["png"]),
            "--record",
            str(out["rrd"]),
        ]
    )
    assert code == 0
    printed = capsys.readouterr().out
    assert "contacts 0, wheel-limit breaches 0" in printed and "completed" in printed
    trace = np.load(out["npz"])
    assert set(trace.files) == {"t", "pose", "goal", "cmd", "step", "alive", "id", "radius"} | {
        "anim",  # section 12: animation time (NaN outside animated steps)
        "obstacles",  # section 13: the static obstacles and intruders of the run
        "intruder",
    }
    T = trace["t"].shape[0]
    assert trace["anim"].shape == (T,) and np.all(np.isnan(trace["anim"]))  # no animated step
    assert trace["pose"].shape == (T, 4, 3) and trace["id"].tolist() == [1, 2, 3, 4]
    summary = json.loads(out["json"].read_text())
    assert summary["robots"] == 4 and summary["contacts"] == 0 and summary["completed"]
    assert [t["name"] for t in summary["transitions"]] == [
        "circle",
        "two lines",
        "ring",
        "triangle",
        "three stars",
    ]
    for t in summary["transitions"]:
        assert t["time"] <= 2 * t["bound"] + 2.0
        assert {"bound", "min_separation", "path_ratio_mean", "reassignments"} <= set(t)
    assert out["png"].read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    rows = rrd_rows(out["rrd"])
    assert rows["/arena/robots"] == T and rows["/arena/patterns"] == 5


def test_sim_full_loop_cli_short(tmp_path, capsys):
    summary = tmp_path / "s.json"
    code = main(
        ["sim", "--robots", "4", "--duration", "4", "--summary", str(summary)]
        + ["--endpoint", loopback_endpoint()]
    )
    assert code == 1  # stopped by --duration before the show ended: not completed
    s = json.loads(summary.read_text())
    assert s["loop"] == "full" and s["contacts"] == 0
    assert s["lockstep"]["missed"] == 0 and s["sim_time"] >= 4.0 - 1e-9


def test_sim_rejects_bad_arguments(capsys):
    import pytest

    with pytest.raises(SystemExit):
        main(["sim", "--perturb", "5:1.5"])
    assert "0 < FRACTION <= 1" in capsys.readouterr().err
    # --fail works in both loops now (docs/architecture.md section 13): only bad text is refused
    with pytest.raises(SystemExit):
        main(["sim", "--fail", "3"])
    assert "expected T:ID[,ID...]" in capsys.readouterr().err
    with pytest.raises(SystemExit, match="no robot with id 11"):
        main(["sim", "--loop", "ideal", "--fail", "3:11", "--duration", "1"])


ROOT = Path(__file__).resolve().parents[2]


def _sim(*args: str, **kw) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(ROOT), "CI": "1"}
    return subprocess.run(
        [sys.executable, "-m", "swarmstage", "sim", *args],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
        **kw,
    )


def test_sim_on_an_endpoint_in_use_is_a_clear_error():
    with socket.socket() as held:
        held.bind(("127.0.0.1", 0))
        held.listen()
        endpoint = f"tcp/127.0.0.1:{held.getsockname()[1]}"
        done = _sim("--robots", "4", "--duration", "1", "--endpoint", endpoint)
    assert done.returncode != 0
    assert f"endpoint {endpoint} is already in use" in done.stderr, done.stderr
    assert "Traceback" not in done.stderr


def test_sim_full_loop_listens_on_the_endpoint_given(tmp_path):
    """--endpoint E: the run listens on E (an operator's client finds the planner there)."""
    endpoint = loopback_endpoint()
    summary = tmp_path / "s.json"
    proc = subprocess.Popen(
        [sys.executable, "-m", "swarmstage", "sim", "--robots", "4", "--duration", "6"]
        + ["--realtime", "--endpoint", endpoint, "--summary", str(summary)],
        cwd=ROOT,
        env={**os.environ, "PYTHONPATH": str(ROOT), "CI": "1"},
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        time.sleep(1.0)
        code = main(["show", "status", "--endpoint", endpoint, "--timeout", "60"])
        assert code == 0
        out, err = proc.communicate(timeout=300)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert json.loads(summary.read_text())["robots"] == 4, err


def _progress_lines(text: str) -> list[str]:
    return [part for part in text.split("\r") if part.startswith("sim: t ")]


def test_progress_on_a_terminal_only(tmp_path):
    """A real pty as stderr: the progress line, rewritten in place at most twice a second;
    --quiet: nothing; stderr not a terminal: nothing."""
    import pty

    args = [sys.executable, "-m", "swarmstage", "sim", "--loop", "ideal", "--robots", "4"]
    env = {**os.environ, "PYTHONPATH": str(ROOT), "CI": "1"}

    def on_a_pty(*extra: str) -> tuple[str, float]:
        master, slave = pty.openpty()
        t0 = time.monotonic()
        proc = subprocess.Popen(
            [*args, *extra], cwd=ROOT, env=env, stdout=subprocess.DEVNULL, stderr=slave
        )
        os.close(slave)
        chunks = []
        while True:
            try:
                data = os.read(master, 4096)
            except OSError:  # EIO: the child closed its end
                break
            if not data:
                break
            chunks.append(data)
        proc.wait(600)
        os.close(master)
        return b"".join(chunks).decode(), time.monotonic() - t0

    text, wall = on_a_pty()
    lines = _progress_lines(text)
    assert lines, text
    assert len(lines) <= 2 * wall + 2  # at most ~2 updates per wall second
    last = lines[-1]
    assert "step " in last and "/5 " in last and "real time" in last, last
    assert all("\n" not in line.rstrip("\n") for line in lines)  # one line, updated in place
    assert text.endswith("\n")  # the line is closed at the end
    sim_t = [float(line.split()[2]) for line in lines]
    assert sim_t == sorted(sim_t) and sim_t[-1] > 10.0
    text, _ = on_a_pty("--quiet")
    assert _progress_lines(text) == [] and "\r" not in text
    done = _sim("--loop", "ideal", "--robots", "4", "--duration", "20")
    assert done.returncode in (0, 1) and done.stderr == "", done.stderr


@pytest.mark.parametrize("command, native", [("run", True), ("show", False)])
def test_entry_leaves_node_commands_without_finalization(monkeypatch, command, native):
    """swarmstage.cli.entry: `run` (zenoh's Rust threads live) ends in os._exit with main's
    code, after flushing; `show` exits normally."""
    import swarmstage.cli as cli

    exits: list[tuple[str, int]] = []
    monkeypatch.setattr(cli, "main", lambda: 2)
    monkeypatch.setattr(sys, "argv", ["swarmstage", command, "--config", "x.toml"])
    monkeypatch.setattr(os, "_exit", lambda code: exits.append(("os._exit", code)))
    monkeypatch.setattr(logging, "shutdown", lambda: None)  # (pytest's own handlers)
    with pytest.raises(SystemExit) as e:  # (os._exit, mocked here, never returns)
        cli.entry()
    assert exits == ([("os._exit", 2)] if native else []) and e.value.code == 2
