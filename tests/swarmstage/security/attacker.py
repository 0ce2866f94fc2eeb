"""An attacker on the lab network, as its own process (tests/swarmstage/security/test_attacks.py).

    python attacker.py MODE ENDPOINT CERTS CN ARENA SECONDS

MODE: "open" (only try to join), "drive" (publish forged wheel commands on cmd and query the
show "stop"), "impostor" (read what the radio reads, declare the radio's tokens). CERTS "-":
no TLS at all (plain TCP). Prints one JSON line of what it got.
"""

from __future__ import annotations

import json
import sys
import time

import numpy as np
import zenoh

from swarmstage.messages import CommandsMsg, ShowRequest

FORGED_TICK = 999_999


def config(endpoint: str, certs: str, cn: str) -> zenoh.Config:
    c = zenoh.Config()
    c.insert_json5("mode", '"client"')
    c.insert_json5("scouting/multicast/enabled", "false")
    c.insert_json5("connect/endpoints", json.dumps([endpoint]))
    if certs != "-":
        tls = {
            "root_ca_certificate": f"{certs}/ca.pem",
            "connect_certificate": f"{certs}/{cn}.pem",
            "connect_private_key": f"{certs}/{cn}-key.pem",
            "enable_mtls": True,
        }
        c.insert_json5("transport/link/tls", json.dumps(tls))
    return c


def main() -> None:
    mode, endpoint, certs, cn, arena, seconds = sys.argv[1:7]
    base = f"swarmstage/{arena}"
    out: dict = {"mode": mode, "cn": cn, "opened": False}
    try:
        session = zenoh.open(config(endpoint, certs, cn))
    except Exception as e:  # noqa: BLE001 - refused: that is the point
        out["error"] = str(e)[:200]
        print(json.dumps(out), flush=True)
        return
    out["opened"] = True
    with session:
        end = time.monotonic() + float(seconds)
        if mode == "drive":
            n = 6
            forged = CommandsMsg(
                FORGED_TICK, 0.0, np.arange(1, n + 1), np.zeros(n), np.full(n, 4.0),
                np.full((n, 3, 3, 3), 255, np.uint8),
            ).encode()  # fmt: skip
            pub = session.declare_publisher(f"{base}/cmd")
            puts = stop_replies = 0
            while time.monotonic() < end:
                pub.put(forged)
                session.put(f"{base}/cmd", forged)
                puts += 2
                if puts % 20 == 0:
                    for reply in session.get(
                        f"{base}/show", payload=ShowRequest("stop").encode(), timeout=0.3
                    ):
                        stop_replies += 1 if reply.ok is not None else 0
                time.sleep(0.01)
            out.update(puts=puts, stop_replies=stop_replies)
        elif mode == "impostor":
            got = {"cmd": 0, "show/state": 0}

            def count(key: str):
                return lambda sample: got.__setitem__(key, got[key] + 1)

            subs = [session.declare_subscriber(f"{base}/{k}", count(k)) for k in got]
            tokens = [
                session.liveliness().declare_token(f"{base}/alive/{name}")
                for name in ("radio.spare", "radio")
            ]
            while time.monotonic() < end:
                time.sleep(0.05)
            out.update(received=got)
            for t in tokens:
                t.undeclare()
            for s in subs:
                s.undeclare()
        else:
            time.sleep(float(seconds))
    print(json.dumps(out), flush=True)


if __name__ == "__main__":
    main()
