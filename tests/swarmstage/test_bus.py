"""zenoh bus on loopback: keys, config, the listen/connect mesh, liveliness, large payloads."""

from __future__ import annotations

import json
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import zenoh

from swarmstage.bus import (
    AliveWatcher,
    BusError,
    check_loopback,
    keys,
    loopback_endpoint,
    open_session,
    zenoh_config,
)
from swarmstage.config import BusConfig, config_dir
from swarmstage.messages import FrameMsg, PosesMsg

BUS = BusConfig()


def wait(pred, timeout=5.0):
    deadline = time.monotonic() + timeout
    while not pred():
        if time.monotonic() > deadline:
            return False
        time.sleep(0.01)
    return True


def test_keys_follow_the_design():
    k = keys("arena0")
    assert k.frame == "swarmstage/arena0/camera/frame"
    assert k.poses == "swarmstage/arena0/poses"
    assert k.goals == "swarmstage/arena0/goals"
    assert k.cmd == "swarmstage/arena0/cmd"
    assert k.show == "swarmstage/arena0/show"
    assert k.clock == "swarmstage/arena0/clock"
    assert k.alive("planner") == "swarmstage/arena0/alive/planner"
    assert k.node_of("swarmstage/arena0/alive/planner") == "planner"
    for bad in ("a/b", "a*", "", "$x"):
        with pytest.raises(BusError):
            keys(bad)
        with pytest.raises(BusError):
            k.alive(bad)


def test_config_is_loopback_peer_without_multicast():
    ep = "tcp/127.0.0.1:17447"
    listen = zenoh_config(BUS, role="listen", endpoint=ep)
    assert json.loads(listen.get_json("mode")) == "peer"
    assert json.loads(listen.get_json("scouting/multicast/enabled")) is False
    assert json.loads(listen.get_json("listen/endpoints")) == [ep]
    assert json.loads(listen.get_json("connect/endpoints")) == []
    connect = zenoh_config(BUS, role="connect", endpoint=ep)
    assert json.loads(connect.get_json("connect/endpoints")) == [ep]
    assert json.loads(connect.get_json("listen/endpoints")) == ["tcp/127.0.0.1:0"]
    client = zenoh_config(BusConfig(mode="client"), role="connect", endpoint=ep)
    assert json.loads(client.get_json("mode")) == "client"
    assert json.loads(client.get_json("listen/endpoints")) == []
    with pytest.raises(BusError, match="cannot listen"):
        zenoh_config(BusConfig(mode="client"), role="listen", endpoint=ep)


@pytest.mark.parametrize(
    "endpoint", ["tcp/0.0.0.0:7447", "tcp/192.168.1.5:7447", "tls/127.0.0.1:7447", "tcp/[::]:0"]
)
def test_non_loopback_endpoints_are_refused(endpoint):
    with pytest.raises(BusError, match="loopback"):
        check_loopback(endpoint)
    with pytest.raises(BusError):
        zenoh_config(BusConfig(listen=endpoint), role="listen")


def test_a_loopback_endpoint_with_a_port_out_of_range_says_so():
    with pytest.raises(BusError, match=r"port 174616 is out of range \(0-65535\)"):
        check_loopback("tcp/127.0.0.1:174616")
    assert check_loopback("tcp/127.0.0.1:65535") == "tcp/127.0.0.1:65535"


def test_lab_config_file_is_loaded_for_the_listening_session_only():
    lab = config_dir() / "zenoh-lab.json5"
    bus = BusConfig(config_file=str(lab))
    cfg = zenoh_config(bus, role="listen")
    assert "tcp/127.0.0.1:7447" in json.loads(cfg.get_json("listen/endpoints"))
    acl = json.loads(cfg.get_json("access_control"))
    assert acl["enabled"] is True and acl["default_permission"] == "deny"
    assert json.loads(cfg.get_json("transport/link/tls/enable_mtls")) is True
    # the run's other sessions keep the loopback config
    other = zenoh_config(bus, role="connect")
    assert json.loads(other.get_json("connect/endpoints")) == ["tcp/127.0.0.1:7447"]
    with pytest.raises(BusError, match="not found"):
        zenoh_config(BusConfig(config_file="/nonexistent/z.json5"), role="listen")


def test_bad_lab_config_file_is_a_clear_error(tmp_path: Path):
    bad = tmp_path / "z.json5"
    bad.write_text("{ mode: 12, listen: ")
    with pytest.raises(BusError, match="not a valid zenoh config"):
        zenoh_config(BusConfig(config_file=str(bad)), role="listen")


def test_three_sessions_form_a_mesh_and_a_client_sees_all_keys():
    """Two connecting peers see each other's puts (not only the listener's), and a client
    session connected to the listening endpoint sees them all."""
    ep = loopback_endpoint()
    with (
        open_session(BUS, "listen", ep) as a,
        open_session(BUS, "connect", ep) as b,
        open_session(BUS, "connect", ep) as c,
        open_session(BusConfig(mode="client"), "connect", ep) as cl,
    ):
        got: dict[str, set] = {n: set() for n in "abcl"}
        lock = threading.Lock()

        def sink(name):
            def cb(sample):
                with lock:
                    got[name].add(sample.payload.to_bytes())

            return cb

        subs = [
            s.declare_subscriber("t/**", sink(n))
            for n, s in zip("abcl", (a, b, c, cl), strict=True)
        ]
        senders = {b"a": a, b"b": b, b"c": c, b"l": cl}
        everyone = set(senders)

        def all_seen():
            with lock:
                return all(v == everyone for v in got.values())

        deadline = time.monotonic() + 5
        while not all_seen() and time.monotonic() < deadline:
            for payload, s in senders.items():
                s.put("t/x", payload)
            time.sleep(0.05)
        assert all_seen(), got
        for s in subs:
            s.undeclare()


def test_liveliness_token_appears_and_disappears_with_the_session():
    k = keys("arena0")
    ep = loopback_endpoint()
    changes = []
    with open_session(BUS, "listen", ep) as a:
        with AliveWatcher(a, k, lambda node, alive: changes.append((node, alive))) as watch:
            with open_session(BUS, "connect", ep) as b:
                token = b.liveliness().declare_token(k.alive("tracker"))  # noqa: F841 (kept alive)
                assert watch.wait_for("tracker", alive=True)
                assert watch.alive == {"tracker"}
            # the session closed: its token goes with it
            assert watch.wait_for("tracker", alive=False)
            assert watch.alive == frozenset()
        assert changes == [("tracker", True), ("tracker", False)]


def test_liveliness_history_reports_nodes_already_up():
    k = keys("arena1")
    ep = loopback_endpoint()
    with open_session(BUS, "listen", ep) as a, open_session(BUS, "connect", ep) as b:
        token = a.liveliness().declare_token(k.alive("radio"))
        time.sleep(0.1)
        with AliveWatcher(b, k) as watch:
            assert watch.wait_for("radio")
        token.undeclare()


def test_full_camera_frame_over_loopback():
    """A 1280x1024 frame arrives intact; on loopback zenoh's transport moves it through shared
    memory (transport_optimization for payloads > 3 KiB; the pool is created lazily, so the
    very first frame may still travel over TCP)."""
    ep = loopback_endpoint()
    image = np.random.default_rng(1).integers(0, 256, (1024, 1280), dtype=np.uint8)
    msg = FrameMsg(frame=3, stamp=0.1, image=image)
    got = []
    lock = threading.Lock()
    with open_session(BUS, "listen", ep) as a, open_session(BUS, "connect", ep) as b:

        def on_frame(sample):
            with lock:
                got.append((FrameMsg.decode(sample.payload.to_bytes()), sample.payload.as_shm()))

        sub = b.declare_subscriber("f", on_frame)
        pub = a.declare_publisher("f")
        deadline = time.monotonic() + 5
        while time.monotonic() < deadline:
            pub.put(msg.encode())
            time.sleep(0.05)
            with lock:
                if any(shm is not None for _, shm in got):
                    break
        sub.undeclare()
    assert got
    assert all(back == msg for back, _ in got)
    assert any(shm is not None for _, shm in got)  # delivered as a shared-memory buffer


def test_poses_put_and_receive_between_sessions():
    ep = loopback_endpoint()
    msg = PosesMsg(5, 0.5, [1, 2], [[0.1, 0.2, 0.3], [0, 0, 0]], [0, 0], [1, 1], [1, 0])
    got = []
    with open_session(BUS, "listen", ep) as a, open_session(BUS, "connect", ep) as b:
        sub = a.declare_subscriber("p", lambda s: got.append(PosesMsg.decode(s.payload.to_bytes())))
        assert wait(lambda: (b.put("p", msg.encode()) or True) and bool(got), 5)
        sub.undeclare()
    assert got[0].frame == 5 and np.array_equal(got[0].ids, [1, 2])


def test_open_session_on_a_port_in_use_is_a_bus_error():
    ep = loopback_endpoint()
    with open_session(BUS, "listen", ep):
        with pytest.raises(BusError, match="cannot open"):
            with open_session(BUS, "listen", ep):
                pass


def test_zenoh_binding_exposes_shared_memory():
    # the frames path relies on zenoh's transport SHM (documented in docs/bus.md)
    assert hasattr(zenoh, "shm") and hasattr(zenoh.shm, "ShmProvider")
    cfg = json.loads(zenoh.Config().get_json("transport/shared_memory"))
    assert cfg["enabled"] is True


def test_bench_section_quick():
    from swarmstage.bench import bus as bench

    report = bench.run(quick=True)
    assert report["codec"]["poses_50"]["bytes"] == 22 + 50 * 19
    assert report["codec"]["frame_1280x1024"]["bytes"] == 26 + 1280 * 1024
    assert report["latency"]["poses_50"]["n"] == 50
    assert 0 < report["latency"]["poses_50"]["median_ms"] < 50
    lock = report["lockstep"]
    assert lock["missed"] == 0 and lock["speedup_vs_realtime"] > 1


def test_auto_role_listens_first_then_connects():
    from swarmstage.bus import _someone_listens

    ep = loopback_endpoint()
    got = []
    assert not _someone_listens(ep)
    with open_session(BUS, "auto", ep) as first:
        assert _someone_listens(ep)  # the first one took the endpoint
        with open_session(BUS, "auto", ep) as second:  # ... the second connects to it
            sub = first.declare_subscriber("auto/x", lambda s: got.append(s.payload.to_bytes()))
            assert wait(lambda: (second.put("auto/x", b"hi") or True) and bool(got), 5)
            sub.undeclare()
    assert got[0] == b"hi"


def test_a_peer_started_before_the_listener_connects_when_it_comes_up():
    ep = loopback_endpoint()
    got = []
    with open_session(BUS, "connect", ep) as early:
        sub = early.declare_subscriber("late/x", lambda s: got.append(1))
        with open_session(BUS, "listen", ep) as late:
            assert wait(lambda: (late.put("late/x", b"1") or True) and bool(got), 10)
        sub.undeclare()
