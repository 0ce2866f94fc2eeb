"""`[bus] security = "mtls"`: the bus config's keys, and the zenoh configs of the secured
sessions (swarmstage/bus.py secured_config)."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from swarmstage.bus import BusError, tls_endpoint, zenoh_config
from swarmstage.config import BusConfig, ConfigError, load_bus
from swarmstage.security.certs import init_ca


def test_bus_security_keys_are_validated(tmp_path):
    f = tmp_path / "bus.toml"
    f.write_text('[bus]\nsecurity = "tls"\n')
    with pytest.raises(ConfigError, match=r"bus.toml: bus.security: must be one of none, mtls"):
        load_bus(f)
    f.write_text('[bus]\nsecurity = "mtls"\n')
    with pytest.raises(ConfigError, match=r"bus.certs: security = \"mtls\" needs the certificate"):
        load_bus(f)
    f.write_text('[bus]\nsecurity = "mtls"\ncerts = "nowhere"\n')
    with pytest.raises(ConfigError, match="bus.certs: .*nowhere: no ca.pem"):
        load_bus(f)
    init_ca(tmp_path / "lab-certs", roles=("planner",))
    f.write_text('[bus]\nsecurity = "mtls"\ncerts = "lab-certs"\n')
    bus = load_bus(f)
    assert bus.security == "mtls" and bus.certs == str((tmp_path / "lab-certs").resolve())
    assert load_bus().security == "none"  # the default stays plain loopback


def test_endpoints_become_tls(tmp_path):
    assert tls_endpoint("tcp/127.0.0.1:7447") == "tls/127.0.0.1:7447"
    assert tls_endpoint("tls/192.0.2.10:7448") == "tls/192.0.2.10:7448"
    with pytest.raises(BusError, match="udp"):
        tls_endpoint("udp/127.0.0.1:7447")


def _json(config, key):
    return json.loads(config.get_json(key))


def test_the_secured_sessions_configs(tmp_path):
    init_ca(tmp_path, roles=("sim", "tracker", "router"))
    bus = BusConfig(security="mtls", certs=str(tmp_path))
    hub = zenoh_config(bus, role="listen", endpoint="tcp/127.0.0.1:7000", identity="sim")
    assert _json(hub, "mode") == "peer"
    assert _json(hub, "listen/endpoints") == ["tls/127.0.0.1:7000"]
    tls = _json(hub, "transport/link/tls")
    assert tls["enable_mtls"] is True and tls["root_ca_certificate"] == str(tmp_path / "ca.pem")
    assert tls["listen_certificate"] == str(tmp_path / "sim.pem")
    acl = _json(hub, "access_control")
    assert acl["enabled"] and acl["default_permission"] == "deny"
    node = zenoh_config(bus, role="connect", endpoint="tls/127.0.0.1:7000", identity="tracker")
    assert _json(node, "mode") == "client"  # every other session goes through the hub
    assert _json(node, "listen/endpoints") == []
    assert _json(node, "transport/link/tls")["connect_certificate"] == str(tmp_path / "tracker.pem")
    router = zenoh_config(
        bus, role="listen", endpoint="tls/127.0.0.1:7000", identity="router", router=True
    )
    assert _json(router, "mode") == "router"
    with pytest.raises(BusError, match="planner.pem: not found"):
        zenoh_config(bus, role="connect", endpoint="tls/127.0.0.1:7000", identity="planner")
    with pytest.raises(BusError, match="needs a role certificate"):
        zenoh_config(bus, role="connect", endpoint="tls/127.0.0.1:7000")


def test_the_router_refuses_an_unsecured_bus():
    out = subprocess.run(
        [sys.executable, "-m", "swarmstage", "router"], capture_output=True, text=True, timeout=60
    )
    assert out.returncode == 2 and 'security = "mtls"' in out.stderr


def test_swarmstage_sim_with_certs_runs_the_stack_over_mtls(tmp_path):
    """The command line: `swarmstage sim --certs DIR` (a tcp/ endpoint becomes tls/), a short
    full-loop run whose every node session presents its role's certificate."""
    from pathlib import Path

    from swarmstage.bus import free_port

    init_ca(tmp_path / "certs")
    root = Path(__file__).resolve().parents[3]
    summary = tmp_path / "s.json"
    out = subprocess.run(
        [sys.executable, "-m", "swarmstage", "sim", "--robots", "4", "--duration", "4"]
        + ["--certs", str(tmp_path / "certs"), "--endpoint", f"tcp/127.0.0.1:{free_port()}"]
        + ["--quiet", "--summary", str(summary)],
        cwd=root, capture_output=True, text=True, timeout=600,
        env={**__import__("os").environ, "CI": "1"},
    )  # fmt: skip
    assert out.returncode in (0, 1), out.stderr  # 1: a 4 s run does not complete the show
    s = json.loads(summary.read_text())
    assert s["contacts"] == 0 and s["sim_time"] >= 3.9
    assert s["lockstep"]["missed"] == 0 and s["lockstep"]["answered"] >= 39
    assert "refused" not in out.stderr  # the run's own sessions were all let in
