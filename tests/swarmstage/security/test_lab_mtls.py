"""`swarmstage run` with a lab config whose bus says ``security = "mtls"`` (issue 19): the lab
run's sessions present their roles' certificates, the run's listening session enforces the
policy, the operator's `swarmstage show` presents the operator's: the show starts on the
recorded camera and the operator's stop halts every robot (the robots' firmware in a process
of its own behind a pty, as in tests/swarmstage/backends/test_lab_backend.py). Like that
module's tests it needs a tracker that keeps up with the recording (the planner holds robots
whose poses are more than 0.25 s old): on a heavily loaded 2-core machine both fail alike."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from swarmstage.backends.lab import LabRun
from swarmstage.lab_config import load_lab
from swarmstage.security.certs import init_ca
from tests.swarmstage.backends.test_lab_backend import (  # the lab tests' robots and camera
    Robots,
    _why,
    halted,
    moving,
    write_lab,
)
from tests.swarmstage.backends.test_lab_backend import recording as recording  # noqa: F401

ROOT = Path(__file__).resolve().parents[3]


@pytest.fixture
def robots():
    r = Robots()
    yield r
    r.close()


def swarmstage_show(
    verb: str, lab_file: Path, *options: str, timeout: int = 20
) -> subprocess.CompletedProcess:
    """``swarmstage show VERB --config LAB_FILE [OPTIONS] --timeout TIMEOUT`` (the operator's
    command, ``timeout`` s for the planner's answer), in a process of its own."""
    command = ["show", verb, "--config", str(lab_file), *options, "--timeout", str(timeout)]
    return subprocess.run(
        [sys.executable, "-m", "swarmstage", *command],
        cwd=ROOT, capture_output=True, text=True, timeout=120,
    )  # fmt: skip


@pytest.mark.slow
def test_a_lab_run_over_mtls_and_the_operators_stop(recording, robots, tmp_path):  # noqa: F811
    lab_file = write_lab(tmp_path, recording, robots.port)
    certs = tmp_path / "lab-certs"
    init_ca(certs)
    bus = tmp_path / "bus.toml"
    listen = bus.read_text().split('"')[1].replace("tcp/", "tls/")
    bus.write_text(f'[bus]\nlisten = "{listen}"\nsecurity = "mtls"\ncerts = "lab-certs"\n')
    cfg = load_lab(lab_file)
    assert cfg.bus.security == "mtls" and cfg.bus.certs == str(certs.resolve())
    lab = LabRun(cfg)
    lab.start()
    try:
        assert robots.wait(moving, 180.0) is not None, "the show never started over mTLS"
        status = swarmstage_show("status", lab_file)
        assert status.returncode == 0, status.stderr
        assert status.stdout.startswith("ok: moving, show paper")
        # a viewer may not stop the show: the planner never hears it
        refused = swarmstage_show("stop", lab_file, "--role", "viewer", timeout=5)
        assert refused.returncode == 3, refused.stdout + refused.stderr
        # the show goes on: the planner's state is still moving, and the wheels turn (at once on
        # an idle machine; on a loaded one the planner may hold the robots a while for stale
        # poses, which is not a stop)
        again = swarmstage_show("status", lab_file)
        assert again.returncode == 0 and again.stdout.startswith("ok: moving"), again.stdout
        assert robots.wait(moving, 30.0) is not None, _why(lab)
        stop = swarmstage_show("stop", lab_file)
        assert stop.returncode == 0, stop.stderr
        assert stop.stdout.startswith("ok: stopped")
        assert robots.wait(halted, 5.0) is not None
        assert lab.stats.operator_stops == 1
    finally:
        lab.shutdown("test over")
