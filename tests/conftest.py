"""Shared fixtures, the --campaign flag for the long randomized campaigns, and the default bus
endpoint taken under a machine-wide lock."""

from __future__ import annotations

import fcntl
import time
from collections.abc import Iterator

import pytest

DEFAULT_ENDPOINT = "tcp/127.0.0.1:7447"  # config/bus.toml's bus.listen
DEFAULT_PORT_LOCK = "/tmp/swarmstage-tcp-7447.lock"


def pytest_addoption(parser: pytest.Parser) -> None:
    parser.addoption(
        "--campaign",
        action="store_true",
        default=False,
        help="run the long randomized campaigns (500 episodes) instead of the default 50",
    )


@pytest.fixture(scope="session")
def campaign(request: pytest.FixtureRequest) -> bool:
    return bool(request.config.getoption("--campaign"))


@pytest.fixture(scope="session")
def epuck():
    from swarmstage.config import load_robot_type

    return load_robot_type("epuck")


@pytest.fixture
def default_endpoint() -> Iterator[str]:
    """The bus config's default endpoint (tcp/127.0.0.1:7447), for one test at a time on this
    machine: other test runs (other workers, other checkouts) may want it too, so it is held
    under an exclusive lock on DEFAULT_PORT_LOCK, taken once nothing listens there."""
    from swarmstage.bus import port_free

    with open(DEFAULT_PORT_LOCK, "a") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        try:
            deadline = time.monotonic() + 120.0
            while not port_free(DEFAULT_ENDPOINT):
                if time.monotonic() > deadline:
                    pytest.fail(f"{DEFAULT_ENDPOINT} stayed in use for 120 s (not by a test)")
                time.sleep(0.2)
            yield DEFAULT_ENDPOINT
        finally:
            fcntl.flock(lock, fcntl.LOCK_UN)
