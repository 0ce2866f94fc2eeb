"""Probe: does the installed zenoh-python do what swarmstage's secured bus assumes?

- TLS endpoints with client auth (transport/link/tls: root_ca_certificate, listen_certificate,
  listen_private_key, enable_mtls, connect_certificate, connect_private_key);
- access_control with cert_common_names subjects (default deny, a rule per role);
- a plain-TCP client and a certificate of another CA refused;
- what a sample's source_info says (set by the sender, or by zenoh?).

Run: python scripts/probe_zenoh_tls.py   (loopback only; prints what it saw)
"""

from __future__ import annotations

import json
import tempfile
import time
from pathlib import Path

import zenoh

from swarmstage.bus import free_port
from swarmstage.security import certs
from swarmstage.security.roles import access_control


def tls(config: zenoh.Config, folder: Path, cn: str, *, listen: bool) -> None:
    ca, cert, key = certs.role_files(folder, cn)
    base = "transport/link/tls"
    config.insert_json5(f"{base}/root_ca_certificate", json.dumps(str(ca)))
    config.insert_json5(f"{base}/enable_mtls", "true")
    side = "listen" if listen else "connect"
    config.insert_json5(f"{base}/{side}_certificate", json.dumps(str(cert)))
    config.insert_json5(f"{base}/{side}_private_key", json.dumps(str(key)))
    if listen:  # a listening peer also connects (gossip): give it the client side too
        config.insert_json5(f"{base}/connect_certificate", json.dumps(str(cert)))
        config.insert_json5(f"{base}/connect_private_key", json.dumps(str(key)))


def hub_config(folder: Path, endpoint: str) -> zenoh.Config:
    c = zenoh.Config()
    c.insert_json5("mode", '"peer"')
    c.insert_json5("scouting/multicast/enabled", "false")
    c.insert_json5("listen/endpoints", json.dumps([endpoint]))
    c.insert_json5("connect/endpoints", "[]")
    tls(c, folder, "sim", listen=True)
    c.insert_json5("access_control", json.dumps(access_control()))
    return c


def client_config(folder: Path | None, cn: str, endpoint: str) -> zenoh.Config:
    c = zenoh.Config()
    c.insert_json5("mode", '"client"')
    c.insert_json5("scouting/multicast/enabled", "false")
    c.insert_json5("connect/endpoints", json.dumps([endpoint]))
    c.insert_json5("listen/endpoints", "[]")
    if folder is not None:
        tls(c, folder, cn, listen=False)
    return c


def main() -> None:
    with tempfile.TemporaryDirectory() as tmp:
        lab = Path(tmp) / "lab"
        other = Path(tmp) / "other"
        certs.init_ca(lab)
        certs.init_ca(other, roles=("operator",))
        port = free_port()
        ep = f"tls/127.0.0.1:{port}"
        with zenoh.open(hub_config(lab, ep)) as hub:
            got: dict[str, list] = {"poses": [], "cmd": []}
            subs = [
                hub.declare_subscriber(f"swarmstage/a/{k}", lambda s, k=k: got[k].append(s))
                for k in got
            ]
            with zenoh.open(client_config(lab, "tracker", ep)) as tracker:
                time.sleep(0.5)
                tracker.put("swarmstage/a/poses", b"p1")
                tracker.put("swarmstage/a/cmd", b"c1")
                pub = tracker.declare_publisher("swarmstage/a/poses")
                pub.put(b"p2")
                time.sleep(0.5)
            print("tracker put poses -> hub got", len(got["poses"]), "(expect 2)")
            print("tracker put cmd   -> hub got", len(got["cmd"]), "(expect 0: denied)")
            s = got["poses"][0] if got["poses"] else None
            print("source_info of a plain put:", None if s is None else s.source_info)
            for what, cfg in (
                ("plain tcp client", client_config(None, "", f"tcp/127.0.0.1:{port}")),
                ("other-CA operator", client_config(other, "operator", ep)),
            ):
                t0 = time.monotonic()
                try:
                    with zenoh.open(cfg):
                        print(what, ": OPENED (unexpected)")
                except Exception as e:  # noqa: BLE001
                    print(f"{what}: refused after {time.monotonic() - t0:.1f} s: {e}")
            # a viewer may subscribe to everything and receive
            with zenoh.open(client_config(lab, "viewer", ep)) as viewer:
                seen = []
                viewer.declare_subscriber("swarmstage/a/**", lambda s: seen.append(str(s.key_expr)))
                time.sleep(0.5)
                hub.put("swarmstage/a/poses", b"x")
                hub.put("swarmstage/a/cmd", b"y")
                time.sleep(0.5)
                print("viewer received", seen)
            for s_ in subs:
                s_.undeclare()


if __name__ == "__main__":
    main()
