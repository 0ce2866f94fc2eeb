"""`swarmstage node NAME`: the five nodes as five processes on loopback run a show together."""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

import pytest

from swarmstage.bus import loopback_endpoint
from tests.swarmstage.backends.test_sim_backend import rrd_rows

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.slow
def test_five_node_processes_run_a_show(tmp_path):
    endpoint = loopback_endpoint()
    common = ["--endpoint", endpoint, "--robots", "4", "--seed", "3", "--show", "paper"]

    def start(name, *extra, out=subprocess.DEVNULL):
        args = [sys.executable, "-m", "swarmstage", "node", name, *common, *extra]
        return subprocess.Popen(args, cwd=ROOT, stdout=out, stderr=subprocess.STDOUT, text=True)

    sim = start("sim", out=subprocess.PIPE)
    procs = []
    try:
        line = sim.stdout.readline()  # "sim: radio pty /dev/pts/N"
        assert line.startswith("sim: radio pty "), line
        port = line.split()[-1]
        rrd = tmp_path / "monitor.rrd"
        procs = [
            start("tracker", "--lockstep"),
            start("planner", "--lockstep"),
            start("radio", "--port", port),
            start("monitor", "--record", str(rrd)),
        ]
        out, _ = sim.communicate(timeout=300)
        summary = json.loads(out.strip().splitlines()[-1])
        assert sim.returncode == 0, summary
        assert summary["completed"] and summary["contacts"] == 0
        assert summary["lockstep"]["missed"] == 0
        assert len(summary["transitions"]) == 5
    finally:
        for p in procs:
            p.terminate()
        for p in procs:
            p.wait(timeout=20)
        if sim.poll() is None:
            sim.kill()
    time.sleep(0.2)
    rows = rrd_rows(rrd)
    assert rows["/arena/robots"] > 100 and rows["/arena/goals"] > 100
